"""Missions of a plan, per drone: MAVLink items, .plan and .waypoints files, upload to vehicles."""

from __future__ import annotations

import uuid
from typing import Annotated

from fastapi import APIRouter, Body, Path, Response

from mission_service.api.deps import LimitDep, OffsetDep, ServiceDep
from mission_service.api.errors import CONFLICT, NOT_FOUND
from mission_service.schemas import (
    MAX_DRONES,
    MissionPublic,
    MissionsPublic,
    UploadPublic,
    UploadRequest,
)
from mission_service.service import MissionService, NotFound
from mission_service.service.missions import mission_item_dict
from protocols.mavlink import MissionItem, plan_to_json, waypoints_to_text

router = APIRouter(prefix="/plans/{plan_id}", tags=["missions"], responses={**NOT_FOUND, **CONFLICT})

Drone = Annotated[int, Path(ge=0, lt=MAX_DRONES, description="index of the drone in the plan's team")]


def _mission(service: MissionService, plan_id: uuid.UUID, drone: int) -> list[MissionItem]:
    missions = service.missions.of_plan(str(plan_id))
    if drone >= len(missions):
        raise NotFound(f"plan {plan_id} has drones 0..{len(missions) - 1}")
    return missions[drone]


def _download(text: str, media_type: str, filename: str) -> Response:
    return Response(text, media_type=media_type, headers={"Content-Disposition": f'attachment; filename="{filename}"'})


@router.get("/missions", response_model=MissionsPublic, summary="Every drone's MAVLink mission items")
def list_missions(plan_id: uuid.UUID, service: ServiceDep, offset: OffsetDep = 0, limit: LimitDep = 100) -> dict:
    missions = service.missions.of_plan(str(plan_id))
    data = [
        {
            "plan_id": plan_id,
            "drone": d,
            "n_items": len(missions[d]),
            "items": [mission_item_dict(i, it) for i, it in enumerate(missions[d])],
        }
        for d in range(len(missions))[offset : offset + limit]
    ]
    return {"plan_id": plan_id, "data": data, "count": len(missions), "offset": offset, "limit": limit}


@router.get(
    "/missions/{drone}.plan",
    response_class=Response,
    summary="A drone's QGroundControl .plan file",
    responses={
        200: {
            "content": {"application/json": {"schema": {"type": "object"}}},
            "description": "the .plan document, as a download",
        }
    },
)
def download_plan_file(plan_id: uuid.UUID, drone: Drone, service: ServiceDep) -> Response:
    text = plan_to_json(_mission(service, plan_id, drone), service.missions.home(str(plan_id)))
    return _download(text, "application/json", f"plan-{plan_id}-drone-{drone}.plan")


@router.get(
    "/missions/{drone}.waypoints",
    response_class=Response,
    summary="A drone's QGC WPL 110 waypoints file",
    responses={
        200: {
            "content": {"text/plain": {"schema": {"type": "string"}}},
            "description": "the waypoints file, as a download",
        }
    },
)
def download_waypoints(plan_id: uuid.UUID, drone: Drone, service: ServiceDep) -> Response:
    text = waypoints_to_text(_mission(service, plan_id, drone), service.missions.home(str(plan_id)))
    return _download(text, "text/plain", f"plan-{plan_id}-drone-{drone}.waypoints")


@router.get("/missions/{drone}", response_model=MissionPublic, summary="A drone's MAVLink mission items")
def read_mission(plan_id: uuid.UUID, drone: Drone, service: ServiceDep) -> dict:
    items = _mission(service, plan_id, drone)
    return {
        "plan_id": plan_id,
        "drone": drone,
        "n_items": len(items),
        "items": [mission_item_dict(i, it) for i, it in enumerate(items)],
    }


@router.post(
    "/upload",
    response_model=UploadPublic,
    summary="Upload every drone's mission to its vehicle at once; a result per vehicle",
)
def upload_missions(
    plan_id: uuid.UUID, service: ServiceDep, body: Annotated[UploadRequest | None, Body()] = None
) -> dict:
    assignments = None
    if body is not None and body.assignments is not None:
        assignments = {a.drone: a.system_id for a in body.assignments}
    results = service.missions.upload(str(plan_id), assignments)
    return {"plan_id": plan_id, "ok": all(r["ok"] for r in results), "results": results}
