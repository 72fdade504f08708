"""Vehicles: MAVLink endpoints on loopback, with live status."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated

from fastapi import APIRouter, Path, Response, status

from mission_service.api.deps import LimitDep, OffsetDep, ServiceDep
from mission_service.api.errors import CONFLICT, NOT_FOUND
from mission_service.schemas import VehicleCreate, VehiclePublic, VehiclesPublic
from mission_service.service import MissionService
from mission_service.service.storage import VehicleRow

router = APIRouter(prefix="/vehicles", tags=["vehicles"])

SystemId = Annotated[int, Path(ge=1, le=254, description="MAVLink system id")]


def vehicle_public(service: MissionService, row: VehicleRow) -> dict:
    """The :class:`VehiclePublic` fields of a vehicle, with its live status."""
    return {
        "system_id": row.system_id,
        "address": row.address,
        "name": row.name,
        "scenario_id": row.scenario_id,
        "drone": row.drone,
        "created_at": datetime.fromtimestamp(row.created_at, UTC),
        "status": service.vehicles.status(row),
    }


@router.post(
    "",
    response_model=VehiclePublic,
    status_code=status.HTTP_201_CREATED,
    responses=CONFLICT,
    summary="Register a MAVLink vehicle (UDP endpoint on loopback, system id)",
)
def register_vehicle(body: VehicleCreate, service: ServiceDep, response: Response) -> dict:
    row = service.vehicles.register(body)
    response.headers["Location"] = f"/vehicles/{row.system_id}"
    return vehicle_public(service, row)


@router.get("", response_model=VehiclesPublic, summary="List vehicles with live status")
def list_vehicles(service: ServiceDep, offset: OffsetDep = 0, limit: LimitDep = 100) -> dict:
    rows = service.vehicles.list()
    data = [vehicle_public(service, row) for row in rows[offset : offset + limit]]
    return {"data": data, "count": len(rows), "offset": offset, "limit": limit}


@router.get("/{system_id}", response_model=VehiclePublic, responses=NOT_FOUND, summary="Read a vehicle's live status")
def read_vehicle(system_id: SystemId, service: ServiceDep) -> dict:
    return vehicle_public(service, service.vehicles.get(system_id))


@router.delete("/{system_id}", status_code=status.HTTP_204_NO_CONTENT, responses=NOT_FOUND, summary="Forget a vehicle")
def delete_vehicle(system_id: SystemId, service: ServiceDep) -> Response:
    service.vehicles.remove(system_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
