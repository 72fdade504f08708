"""Server-sent events: the wire format of one event and the streaming response of a stream."""

from __future__ import annotations

import json
from collections.abc import AsyncIterator

from fastapi.responses import StreamingResponse


def sse_event(name: str, data: dict, *, event_id: int | None = None) -> str:
    """One event in the text/event-stream format: its optional id, name and JSON data."""
    head = f"id: {event_id}\n" if event_id is not None else ""
    return f"{head}event: {name}\ndata: {json.dumps(data)}\n\n"


def sse_response(events: AsyncIterator[str]) -> StreamingResponse:
    """A response that streams ``events`` to the client, unbuffered by proxies and caches."""
    return StreamingResponse(
        events, media_type="text/event-stream", headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}
    )
