"""A scenario's uncertainty map V: read, replace, apply observations."""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from typing import Annotated

import numpy as np
from fastapi import APIRouter, File, UploadFile

from mission_service.api.deps import ServiceDep
from mission_service.api.errors import NOT_FOUND
from mission_service.planning.belief import UncertaintyMap, uncertainty_reduction_pct
from mission_service.schemas import (
    MapPublic,
    MapSummary,
    ObservationBatch,
    UncertaintyGrid,
)
from mission_service.service.storage import MapRow

router = APIRouter(prefix="/scenarios/{scenario_id}/map", tags=["maps"], responses=NOT_FOUND)


def _summary(scenario_id: str, belief: UncertaintyMap, meta: MapRow) -> dict:
    """The :class:`MapSummary` fields of a map."""
    total = belief.total()
    reduction = uncertainty_reduction_pct(meta.initial_total, total) if meta.initial_total > 0 else 0.0
    return {
        "scenario_id": scenario_id,
        "version": meta.version,
        "updated_at": datetime.fromtimestamp(meta.updated_at, UTC),
        "shape": belief.shape,
        "extent": belief.extent,
        "total": total,
        "initial_total": meta.initial_total,
        "reduction_pct": reduction,
        "peaks": len(belief.peaks),
    }


@router.get("", response_model=MapPublic, summary="Read the uncertainty map V")
def read_map(scenario_id: uuid.UUID, service: ServiceDep) -> dict:
    belief, meta = service.maps.get(str(scenario_id))
    return {**_summary(str(scenario_id), belief, meta), "values": belief.values.ravel().tolist()}


@router.put("", response_model=MapSummary, summary="Replace V with a JSON grid (its total becomes the initial one)")
def replace_map(scenario_id: uuid.UUID, body: UncertaintyGrid, service: ServiceDep) -> dict:
    grid = np.asarray(body.values, dtype=float).reshape(body.shape)
    return _summary(str(scenario_id), *service.maps.replace(str(scenario_id), grid, field=("body", "shape")))


@router.put("/file", response_model=MapSummary, summary="Replace V with an uploaded .npy grid (ny, nx)")
def upload_map_file(
    scenario_id: uuid.UUID, file: Annotated[UploadFile, File(description=".npy, (ny, nx) float")], service: ServiceDep
) -> dict:
    return _summary(str(scenario_id), *service.maps.replace_file(str(scenario_id), file.file.read()))


@router.post(
    "/observations",
    response_model=MapSummary,
    summary="Apply measurements: V <- prod_i (1 - m_i w_i) V, w_i the sensor footprint at (x_i, y_i)",
)
def apply_observations(scenario_id: uuid.UUID, body: ObservationBatch, service: ServiceDep) -> dict:
    positions = np.array([(o.x, o.y) for o in body.observations], dtype=float)
    visibility = np.array([o.visibility for o in body.observations], dtype=float)
    return _summary(str(scenario_id), *service.maps.apply_observations(str(scenario_id), positions, visibility))
