"""Liveness and readiness."""

from __future__ import annotations

from fastapi import APIRouter, Response

from mission_service.api.deps import ServiceDep
from mission_service.schemas import Health, Readiness

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="Liveness: the process answers")
async def read_health() -> dict:
    return {"status": "ok"}


@router.get(
    "/readyz",
    response_model=Readiness,
    summary="Readiness: storage and every worker process up",
    responses={503: {"model": Readiness, "description": "not ready"}},
)
def read_readiness(service: ServiceDep, response: Response) -> dict:
    storage, workers, expected = service.ready()
    ready = storage and workers == expected
    if not ready:
        response.status_code = 503
    return {
        "status": "ready" if ready else "not ready",
        "storage": storage,
        "workers": workers,
        "workers_expected": expected,
    }
