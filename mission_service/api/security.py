"""Bearer-token check and request-size limit, applied before the app reads a request.

Both run as one pure ASGI middleware, so a request without the token is answered 401
before its body is read (an unauthenticated upload is never buffered) and an oversized
body 413 before it is parsed. The rule of which requests need the token lives in
:func:`requires_token`; :func:`document_guard` writes the same rules into the OpenAPI
schema (a bearer scheme and a 401 response on each protected operation, a 400 and a 413
on each operation with a body).
"""

from __future__ import annotations

import json
import secrets
from collections.abc import Sequence
from typing import Any

from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from mission_service.api.errors import problem_body
from mission_service.schemas import PROBLEM_MEDIA_TYPE

OPEN_PATHS = frozenset({"/healthz", "/readyz", "/openapi.json", "/docs", "/docs/oauth2-redirect", "/redoc", "/"})
OPEN_PREFIXES = ("/static/",)
"""With ``OPEN_PATHS``: open even when reads are protected (health, the API docs, the dashboard's
page and files, which hold no data; the page sends the token on its own requests)."""
READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
SCHEME = "bearerAuth"
UNAUTHORIZED = "missing or wrong bearer token"


def requires_token(method: str, path: str, *, protect_reads: bool) -> bool:
    """Whether a request needs the token: every change of state, and reads when protected."""
    if path in OPEN_PATHS or path.startswith(OPEN_PREFIXES):
        return False
    return method.upper() not in READ_METHODS or protect_reads


def _problem_response(
    status: int, detail: str, extra_headers: Sequence[tuple[bytes, bytes]] = ()
) -> tuple[Message, Message]:
    body = json.dumps(problem_body(status, detail)).encode()
    start = {
        "type": "http.response.start",
        "status": status,
        "headers": [
            (b"content-type", PROBLEM_MEDIA_TYPE.encode()),
            (b"content-length", str(len(body)).encode()),
            *extra_headers,
        ],
    }
    return start, {"type": "http.response.body", "body": body}


class GuardMiddleware:
    """Refuse requests without the bearer token (401) and bodies over ``max_body_bytes`` (413).

    ``token`` None turns the token check off (the ``auth`` setting).
    """

    def __init__(self, app: ASGIApp, *, token: str | None, protect_reads: bool, max_body_bytes: int) -> None:
        self.app = app
        self.token = token.encode() if token is not None else None
        self.protect_reads = protect_reads
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        if self.token is not None and requires_token(scope["method"], scope["path"], protect_reads=self.protect_reads):
            scheme, _, credentials = headers.get("authorization", "").partition(" ")
            if scheme.lower() != "bearer" or not secrets.compare_digest(credentials.strip().encode(), self.token):
                for message in _problem_response(401, UNAUTHORIZED, [(b"www-authenticate", b"Bearer")]):
                    await send(message)
                return
        limit = self.max_body_bytes
        too_large = f"request body larger than {limit} bytes"
        length = headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > limit):
            status, detail = (413, too_large) if length.isdigit() else (400, "bad Content-Length")
            for message in _problem_response(status, detail):
                await send(message)
            return
        received = 0

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise HTTPException(413, too_large)
            return message

        await self.app(scope, limited_receive, send)


def document_guard(schema: dict[str, Any], *, auth: bool, protect_reads: bool) -> dict[str, Any]:
    """Document what happens before a route runs: 400 (unparsable) and 413 (too large) on
    operations with a body; with ``auth``, the bearer scheme and a 401 on each operation
    :func:`requires_token` protects."""
    error = {"content": {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}}
    if auth:
        schema.setdefault("components", {}).setdefault("securitySchemes", {})[SCHEME] = {
            "type": "http",
            "scheme": "bearer",
            "description": "the service token (MISSION_SERVICE_TOKEN, or printed by serve)",
        }
    for path, operations in schema.get("paths", {}).items():
        for method, operation in operations.items():
            responses = operation.setdefault("responses", {})
            if "requestBody" in operation:
                responses["400"] = {"description": "the body cannot be parsed (e.g. not UTF-8)", **error}
                responses["413"] = {"description": "request body too large", **error}
            if auth and requires_token(method, path, protect_reads=protect_reads):
                operation["security"] = [{SCHEME: []}]
                responses["401"] = {"description": UNAUTHORIZED, **error}
    return schema
