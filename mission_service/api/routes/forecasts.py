"""A scenario's smoke forecast: upload frames, simulate them as a job, read one frame."""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from typing import Annotated

from fastapi import APIRouter, File, Query, Response, UploadFile, status

from mission_service.api.deps import PngDep, ServiceDep
from mission_service.api.errors import NOT_FOUND, UNAVAILABLE
from mission_service.api.images import PNG_RESPONSE, png_response
from mission_service.schemas import ForecastPublic, ForecastSimulate, FramePublic
from mission_service.service.storage import ForecastRow

router = APIRouter(prefix="/scenarios/{scenario_id}/forecast", tags=["forecasts"], responses=NOT_FOUND)


def forecast_public(row: ForecastRow) -> dict:
    """The :class:`ForecastPublic` fields of a stored forecast."""
    return {
        "scenario_id": row.scenario_id,
        "status": row.status,
        "source": row.source,
        "created_at": datetime.fromtimestamp(row.created_at, UTC),
        "updated_at": datetime.fromtimestamp(row.updated_at, UTC),
        "error": row.error,
        "n_frames": len(row.times),
        "shape": row.shape,
        "extent": row.extent,
        "times": row.times,
        "members": row.members,
    }


@router.get("", response_model=ForecastPublic, summary="Read the forecast: status, frame times, shape")
def read_forecast(scenario_id: uuid.UUID, service: ServiceDep) -> dict:
    return forecast_public(service.forecasts.get(str(scenario_id)))


@router.put(
    "",
    response_model=ForecastPublic,
    summary="Replace the forecast with an .npz of density (T, ny, nx) and times (T,) seconds",
)
def upload_forecast(
    scenario_id: uuid.UUID,
    service: ServiceDep,
    file: Annotated[UploadFile, File(description=".npz with density, times and optionally extent")],
) -> dict:
    return forecast_public(service.forecasts.upload(str(scenario_id), file.file.read()))


@router.post(
    "/simulate",
    response_model=ForecastPublic,
    status_code=status.HTTP_202_ACCEPTED,
    responses=UNAVAILABLE,
    summary="Simulate the scenario's fires' smoke as a job; the forecast is running until it is ready",
)
def simulate_forecast(scenario_id: uuid.UUID, body: ForecastSimulate, service: ServiceDep, response: Response) -> dict:
    row = service.forecasts.simulate(str(scenario_id), body)
    response.headers["Location"] = f"/scenarios/{scenario_id}/forecast"
    return forecast_public(row)


@router.get(
    "/frame",
    response_model=FramePublic,
    responses={200: PNG_RESPONSE},
    summary="The frame nearest time t (JSON, or PNG when Accept prefers image/png)",
)
def read_forecast_frame(
    scenario_id: uuid.UUID,
    service: ServiceDep,
    png: PngDep,
    t: Annotated[float, Query(ge=-1e9, le=1e9, description="seconds")] = 0.0,
) -> dict | Response:
    index, time_s, density, forecast = service.forecasts.frame(str(scenario_id), t)
    if png:
        return png_response(density, cmap="magma")
    return {
        "scenario_id": scenario_id,
        "t": t,
        "time_s": time_s,
        "index": index,
        "shape": density.shape,
        "extent": forecast.extent,
        "max": float(density.max()),
        "values": density.ravel().tolist(),
    }
