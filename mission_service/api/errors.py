"""Exception handlers: every error as RFC 9457 problem details, never a 500 for bad input.

Each answer is ``application/problem+json`` (:class:`~mission_service.schemas.Problem`):
``type`` ``about:blank``, ``title`` the status's phrase, ``status``, ``detail``; a 422 lists
the fields at fault in ``errors``. Echoed inputs and messages are cut short, so an answer
stays small whatever was sent (a 60 000-character id, a grid of 65 536 bad values).
:func:`document_problems` writes the same into the OpenAPI schema.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic.json_schema import models_json_schema
from starlette.exceptions import HTTPException as StarletteHTTPException

from mission_service.schemas import MAX_ECHO_CHARS, MAX_FIELD_ERRORS, PROBLEM_MEDIA_TYPE, Problem
from mission_service.service import Conflict, InputError, NotFound
from mission_service.service.workers import JobError

Responses = dict[int | str, dict[str, Any]]
"""Documented responses of a route, as FastAPI's ``responses=`` takes them."""

NOT_FOUND: Responses = {404: {"description": "no such resource"}}
CONFLICT: Responses = {409: {"description": "the resource's state does not allow this"}}
UNAVAILABLE: Responses = {503: {"description": "the worker pool is not running"}}
MAX_DETAIL_CHARS = 500
"""Longest ``detail`` and ``msg``, characters."""


class ProblemResponse(JSONResponse):
    """A JSON answer of media type ``application/problem+json``."""

    media_type = PROBLEM_MEDIA_TYPE


def _cut(text: str, limit: int) -> str:
    """``text``, cut to ``limit`` characters with a note of how long it was."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _echo(value: Any) -> str | int | float | bool | None:
    """What a field error echoes of the input: a short scalar (a string cut short), else nothing."""
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, str):
        return _cut(value, MAX_ECHO_CHARS)
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, int) and abs(value) < 2**63:
        return value
    return None


RFC_9110_TITLES = {413: "Content Too Large", 422: "Unprocessable Content"}
"""Phrases RFC 9110 renamed, where Python's ``http.HTTPStatus`` has the old ones."""


def _title(status: int) -> str:
    """The HTTP status's phrase (RFC 9110)."""
    if status in RFC_9110_TITLES:
        return RFC_9110_TITLES[status]
    try:
        return HTTPStatus(status).phrase
    except ValueError:
        return "Error"


def problem_body(status: int, detail: str) -> dict[str, Any]:
    """The members of a problem of ``status`` every answer has: type, title, status, detail."""
    return {"type": "about:blank", "title": _title(status), "status": status, "detail": _cut(detail, MAX_DETAIL_CHARS)}


def problem(
    status: int,
    detail: str,
    *,
    errors: Sequence[Mapping[str, Any]] | None = None,
    headers: Mapping[str, str] | None = None,
) -> ProblemResponse:
    """The problem-details answer of ``status`` with ``detail`` (and, for a 422, its field ``errors``)."""
    body = problem_body(status, detail)
    if errors is not None:
        body["errors"] = [dict(e) for e in errors[:MAX_FIELD_ERRORS]]
    return ProblemResponse(body, status_code=status, headers=dict(headers) if headers else None)


def _field_error(error: Mapping[str, Any]) -> dict[str, Any]:
    """One of pydantic's errors as a :class:`~mission_service.schemas.FieldError`."""
    loc = [part if isinstance(part, int) else _cut(str(part), MAX_ECHO_CHARS) for part in error.get("loc", ())]
    return {
        "loc": loc,
        "msg": _cut(str(error.get("msg", "")), MAX_DETAIL_CHARS),
        "type": str(error.get("type", "value_error")),
        "input": _echo(error.get("input")),
    }


def invalid(errors: Sequence[Mapping[str, Any]]) -> ProblemResponse:
    """The 422 answer of the fields at fault ``errors`` (dicts with loc and msg)."""
    listed = [_field_error(e) for e in errors[:MAX_FIELD_ERRORS]]
    where = "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in listed[:3])
    count = len(errors)
    detail = f"{count} field{'s' if count != 1 else ''} at fault: {where}"
    if count > MAX_FIELD_ERRORS:
        detail += f" (the first {MAX_FIELD_ERRORS} listed)"
    return problem(422, detail, errors=listed)


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""

    @app.exception_handler(RequestValidationError)
    async def invalid_request(_: Request, exc: RequestValidationError) -> ProblemResponse:
        return invalid(exc.errors())

    @app.exception_handler(InputError)
    async def bad_input(_: Request, exc: InputError) -> ProblemResponse:
        return invalid([{"type": "value_error", "loc": list(exc.loc), "msg": str(exc)}])

    @app.exception_handler(NotFound)
    async def not_found(_: Request, exc: NotFound) -> ProblemResponse:
        return problem(404, str(exc))

    @app.exception_handler(Conflict)
    async def conflict(_: Request, exc: Conflict) -> ProblemResponse:
        return problem(409, str(exc))

    @app.exception_handler(JobError)
    async def no_workers(_: Request, exc: JobError) -> ProblemResponse:
        return problem(503, str(exc))

    @app.exception_handler(StarletteHTTPException)
    async def http_error(_: Request, exc: StarletteHTTPException) -> ProblemResponse:
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        return problem(exc.status_code, detail, headers=exc.headers)

    @app.exception_handler(Exception)
    async def server_error(_: Request, exc: Exception) -> ProblemResponse:
        """A bug: answered as a problem too; Starlette re-raises ``exc`` after, so the server logs it."""
        return problem(500, "the service failed to answer; its log says why")


def problem_components() -> dict[str, Any]:
    """The OpenAPI components of :class:`~mission_service.schemas.Problem` and its parts."""
    _, schema = models_json_schema([(Problem, "serialization")], ref_template="#/components/schemas/{model}")
    return schema["$defs"]


def document_problems(schema: dict[str, Any]) -> dict[str, Any]:
    """Make every 4xx and 5xx response of ``schema`` a Problem in ``application/problem+json``
    (FastAPI's 422 included), and drop the components nothing refers to any more. A response
    that documents a body of its own (``/readyz``'s 503, a Readiness) keeps it."""
    content = {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}
    fastapi_422 = {"application/json": {"schema": {"$ref": "#/components/schemas/HTTPValidationError"}}}
    for operations in schema.get("paths", {}).values():
        for operation in operations.values():
            for code, response in operation.get("responses", {}).items():
                if str(code)[0] in "45" and response.get("content", fastapi_422) in (fastapi_422, content):
                    response["content"] = content
                    if str(code) == "422":
                        response["description"] = "the fields at fault, in errors"
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    components.update(problem_components())
    for unused in ("HTTPValidationError", "ValidationError"):
        components.pop(unused, None)
    return schema
