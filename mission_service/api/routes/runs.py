"""Runs: the closed loop through the service, with a simulated or an external swarm.

The router brings its lifespan (:func:`mission_service.runs.manager.lifespan`), which the
app enters once the service is up: it puts the :class:`~mission_service.runs.manager.RunManager`
on ``app.state.runs``, resumes unfinished runs, and suspends active ones on shutdown.
"""

from __future__ import annotations

import uuid
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Depends, Request, Response, status
from fastapi.responses import StreamingResponse

from mission_service.api.deps import LimitDep, OffsetDep
from mission_service.api.errors import CONFLICT, NOT_FOUND, UNAVAILABLE, Responses
from mission_service.api.sse import Event, event_stream, sse_response
from mission_service.runs.manager import RunManager, lifespan
from mission_service.schemas.runs import (
    TERMINAL,
    DroneLostEvent,
    DroneRejoinedEvent,
    EndEvent,
    ProgressEvent,
    ReplanEvent,
    RunCreate,
    RunPublic,
    RunsPublic,
)

router = APIRouter(prefix="/runs", tags=["runs"], lifespan=lifespan)

EVENT_KINDS = {
    "progress": ProgressEvent,
    "replan": ReplanEvent,
    "drone_lost": DroneLostEvent,
    "drone_rejoined": DroneRejoinedEvent,
    "finished": EndEvent,
    "failed": EndEvent,
    "stopped": EndEvent,
}
EVENT_SCHEMA = {
    "type": "object",
    "required": ["event", "data"],
    "properties": {
        "event": {"type": "string", "enum": list(EVENT_KINDS)},
        "data": {
            "type": "string",
            "contentMediaType": "application/json",
            "contentSchema": {
                "oneOf": [
                    m.model_json_schema()
                    for m in (ProgressEvent, ReplanEvent, DroneLostEvent, DroneRejoinedEvent, EndEvent)
                ]
            },
        },
    },
}
EVENTS_RESPONSE: Responses = {
    200: {
        "description": "Server-sent events: `progress` about every 0.5 s, `replan` for each re-plan (start, "
        "period, drone_lost, drone_rejoined), `drone_lost`, `drone_rejoined`, and a last `finished`, `failed` or "
        "`stopped`, after which the stream ends. `data:` is JSON (ProgressEvent, ReplanEvent, DroneLostEvent, "
        "DroneRejoinedEvent, EndEvent). A stream opened on an ended run sends its last event only.",
        "content": {
            "text/event-stream": {
                "schema": EVENT_SCHEMA,
                "example": 'event: replan\ndata: {"sim_time_s": 21.0, "reason": "period", '
                '"plans": {"0": [[10.0, 12.0], [11.5, 13.0]]}}\n\n',
            }
        },
    }
}


def get_runs(request: Request) -> RunManager:
    """The app's :class:`RunManager` (made by the runs lifespan)."""
    return request.app.state.runs


RunsDep = Annotated[RunManager, Depends(get_runs)]


@router.post(
    "",
    response_model=RunPublic,
    status_code=status.HTTP_202_ACCEPTED,
    responses={**NOT_FOUND, **CONFLICT, **UNAVAILABLE},
    summary="Start a closed-loop run: plan, upload, fly, apply observations, re-plan every t_u, until t_f",
)
async def create_run(body: RunCreate, runs: RunsDep, response: Response) -> dict:
    run = await runs.create(body)
    response.headers["Location"] = f"/runs/{run['id']}"
    return run


@router.get("", response_model=RunsPublic, summary="List runs, oldest first")
async def list_runs(runs: RunsDep, offset: OffsetDep = 0, limit: LimitDep = 100) -> dict:
    data, count = await runs.list(offset, limit)
    return {"data": data, "count": count, "offset": offset, "limit": limit}


@router.get(
    "/{run_id}",
    response_model=RunPublic,
    responses=NOT_FOUND,
    summary="Read a run: state, time, uncertainty over time, drones with trails and plans, counters",
)
async def read_run(run_id: uuid.UUID, runs: RunsDep) -> dict:
    return await runs.get(str(run_id))


@router.post(
    "/{run_id}/stop",
    response_model=RunPublic,
    responses={**NOT_FOUND, **CONFLICT},
    summary="Stop a run (the swarm it launched is stopped)",
)
async def stop_run(run_id: uuid.UUID, runs: RunsDep) -> dict:
    return await runs.stop(str(run_id))


def _stream(runs: RunManager, run_id: str, request: Request) -> AsyncIterator[str]:
    """The run's state now (its end, or its progress), then each event, until it ends."""

    async def opening() -> list[Event]:
        run = await runs.get(run_id)
        if run["state"] in TERMINAL:
            return [(run["state"], {"state": run["state"], "error": run["error"]})]
        totals = run["total_uncertainty"]
        return [
            (
                "progress",
                {
                    "sim_time_s": run["sim_time_s"],
                    "total_uncertainty": totals[-1][1] if totals else None,
                    "drones": [{k: d[k] for k in ("id", "state", "position")} for d in run["drones"]],
                },
            )
        ]

    return event_stream(
        runs.events, run_id, opening, final=lambda name: name in TERMINAL, max_s=request.app.state.settings.sse_max_s
    )


@router.get(
    "/{run_id}/events",
    response_class=StreamingResponse,
    responses={**EVENTS_RESPONSE, **NOT_FOUND},
    summary="Server-sent events of a run until it ends",
)
async def stream_run_events(run_id: uuid.UUID, runs: RunsDep, request: Request) -> StreamingResponse:
    await runs.get(str(run_id))
    return sse_response(_stream(runs, str(run_id), request))
