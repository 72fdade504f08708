"""Plans: ergodic planning jobs, their results and an event stream of their progress."""

from __future__ import annotations

import uuid
from collections.abc import AsyncIterator
from datetime import UTC, datetime
from typing import Annotated

from fastapi import APIRouter, Query, Request, Response, status
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from mission_service.api.deps import LimitDep, OffsetDep, ServiceDep
from mission_service.api.errors import NOT_FOUND, UNAVAILABLE, Responses
from mission_service.api.sse import Event, event_stream, sse_response
from mission_service.schemas import (
    JobAccepted,
    PlanCreate,
    PlanEvent,
    PlanPublic,
    PlansPublic,
)
from mission_service.service import MissionService, NotFound
from mission_service.service.plans import FINISHED, plan_event
from mission_service.service.storage import PlanRow

router = APIRouter(prefix="/plans", tags=["plans"])

EVENT_SCHEMA = {
    "type": "object",
    "required": ["data"],
    "properties": {
        "id": {"type": "string"},
        "event": {"type": "string", "enum": ["queued", "running", "succeeded", "failed"]},
        "data": {
            "type": "string",
            "contentMediaType": "application/json",
            "contentSchema": PlanEvent.model_json_schema(),
        },
    },
}
EVENTS_RESPONSE: Responses = {
    200: {
        "description": "Server-sent events, one per state change: `event:` the status, "
        "`data:` a PlanEvent as JSON; the stream ends when the plan has finished",
        "content": {"text/event-stream": {"schema": EVENT_SCHEMA}},
    }
}


def _time(value: float | None) -> datetime | None:
    return None if value is None else datetime.fromtimestamp(value, UTC)


def plan_public(plan: PlanRow) -> dict:
    """The :class:`PlanPublic` fields of a stored plan."""
    return {
        "id": plan.id,
        "scenario_id": plan.scenario_id,
        "status": plan.status,
        "stage": plan.stage,
        "created_at": _time(plan.created_at),
        "started_at": _time(plan.started_at),
        "finished_at": _time(plan.finished_at),
        "error": plan.error,
        "request": plan.request,
        "result": plan.result,
    }


@router.post(
    "",
    response_model=JobAccepted,
    status_code=status.HTTP_202_ACCEPTED,
    responses={**NOT_FOUND, **UNAVAILABLE},
    summary="Queue a plan: the EID at t on the current map, then the ergodic planner, in a worker",
)
def create_plan(body: PlanCreate, service: ServiceDep, response: Response) -> dict:
    plan = service.plans.submit(body)
    location = f"/plans/{plan.id}"
    response.headers["Location"] = location
    return {"id": plan.id, "status": plan.status, "location": location, "events": f"{location}/events"}


@router.get("", response_model=PlansPublic, summary="List plans, oldest first")
def list_plans(
    service: ServiceDep,
    offset: OffsetDep = 0,
    limit: LimitDep = 100,
    scenario_id: Annotated[uuid.UUID | None, Query(description="only this scenario's")] = None,
) -> dict:
    rows, count = service.plans.list(None if scenario_id is None else str(scenario_id), offset, limit)
    return {"data": [plan_public(p) for p in rows], "count": count, "offset": offset, "limit": limit}


@router.get(
    "/{plan_id}",
    response_model=PlanPublic,
    responses=NOT_FOUND,
    summary="Read a plan: status, trajectories, ergodic metric, solver statistics",
)
def read_plan(plan_id: uuid.UUID, service: ServiceDep) -> dict:
    return plan_public(service.plans.get(str(plan_id)))


@router.delete(
    "/{plan_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses=NOT_FOUND,
    summary="Delete a plan (a running job is stopped)",
)
def delete_plan(plan_id: uuid.UUID, service: ServiceDep) -> Response:
    service.plans.delete(str(plan_id))
    return Response(status_code=status.HTTP_204_NO_CONTENT)


def _stream(service: MissionService, plan_id: str, request: Request) -> AsyncIterator[str]:
    """The plan's state now, then each change, until it has finished (or the stream's time is up)."""

    async def opening() -> list[Event] | None:
        try:
            plan = await run_in_threadpool(service.plans.get, plan_id)
        except NotFound:
            return None
        return [(plan.status, plan_event(plan))]

    async def alive() -> bool:
        try:
            await run_in_threadpool(service.plans.get, plan_id)
        except NotFound:
            return False
        return True

    return event_stream(
        service.ctx.events,
        plan_id,
        opening,
        final=lambda name: name in FINISHED,
        max_s=request.app.state.settings.sse_max_s,
        alive=alive,
        numbered=True,
    )


@router.get(
    "/{plan_id}/events",
    response_class=StreamingResponse,
    responses={**EVENTS_RESPONSE, **NOT_FOUND},
    summary="Server-sent events of the plan's progress until it has finished",
)
async def stream_plan_events(plan_id: uuid.UUID, service: ServiceDep, request: Request) -> StreamingResponse:
    await run_in_threadpool(service.plans.get, str(plan_id))
    return sse_response(_stream(service, str(plan_id), request))
