"""Scenarios: the exploration space, its targets, fires, home and drones."""

from __future__ import annotations

import uuid
from datetime import UTC, datetime

from fastapi import APIRouter, Response, status

from mission_service.api.deps import LimitDep, OffsetDep, ServiceDep
from mission_service.api.errors import NOT_FOUND
from mission_service.schemas import (
    ScenarioCreate,
    ScenarioGenerate,
    ScenarioPublic,
    ScenariosPublic,
)
from mission_service.service.storage import ScenarioRow

router = APIRouter(prefix="/scenarios", tags=["scenarios"])


def scenario_public(row: ScenarioRow) -> dict:
    """The :class:`ScenarioPublic` fields of a stored scenario."""
    spec = row.spec
    (lx, ly), (ny, nx) = spec["extent"], spec["shape"]
    return {
        "id": row.id,
        "name": row.name,
        "created_at": datetime.fromtimestamp(row.created_at, UTC),
        "extent": spec["extent"],
        "shape": spec["shape"],
        "cell_size": (lx / nx, ly / ny),
        "home": spec["home"],
        "targets": spec["targets"],
        "fires": spec["fires"],
        "starts": spec["starts"],
        "sensor": spec["sensor"],
        "seed": spec["seed"],
        "n_drones": len(spec["starts"]),
    }


def _created(row: ScenarioRow, response: Response) -> dict:
    response.headers["Location"] = f"/scenarios/{row.id}"
    return scenario_public(row)


@router.post(
    "",
    response_model=ScenarioPublic,
    status_code=status.HTTP_201_CREATED,
    summary="Create a scenario from its description",
)
def create_scenario(body: ScenarioCreate, service: ServiceDep, response: Response) -> dict:
    return _created(service.scenarios.create(body), response)


@router.post(
    "/generate",
    response_model=ScenarioPublic,
    status_code=status.HTTP_201_CREATED,
    summary="Create a random scenario from a seed (sim.world.generate_scenario)",
)
def generate_scenario(body: ScenarioGenerate, service: ServiceDep, response: Response) -> dict:
    return _created(service.scenarios.generate(body), response)


@router.get("", response_model=ScenariosPublic, summary="List scenarios, oldest first")
def list_scenarios(service: ServiceDep, offset: OffsetDep = 0, limit: LimitDep = 100) -> dict:
    rows, count = service.scenarios.list(offset, limit)
    return {"data": [scenario_public(r) for r in rows], "count": count, "offset": offset, "limit": limit}


@router.get("/{scenario_id}", response_model=ScenarioPublic, responses=NOT_FOUND, summary="Read a scenario")
def read_scenario(scenario_id: uuid.UUID, service: ServiceDep) -> dict:
    return scenario_public(service.scenarios.get(str(scenario_id)))


@router.delete(
    "/{scenario_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses=NOT_FOUND,
    summary="Delete a scenario with its map, forecast and plans",
)
def delete_scenario(scenario_id: uuid.UUID, service: ServiceDep) -> Response:
    service.scenarios.delete(str(scenario_id))
    return Response(status_code=status.HTTP_204_NO_CONTENT)
