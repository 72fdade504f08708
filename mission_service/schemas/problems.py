"""Error answers as RFC 9457 problem details (``application/problem+json``).

Every error the API answers (4xx and 5xx) is a :class:`Problem`: ``type`` (``about:blank``:
nothing beyond what the status says), ``title`` (the status's phrase), ``status``, ``detail``
(what went wrong, for a person). A 422 adds the ``errors`` extension: the fields at fault,
each with its ``loc`` (where, FastAPI style: ``["body", "extent"]``, ``["path", "scenario_id"]``)
and ``msg``. Bodies stay small: long inputs are cut, long lists of faults truncated.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

PROBLEM_MEDIA_TYPE = "application/problem+json"
MAX_FIELD_ERRORS = 20
"""Fields at fault listed at most in one answer (``detail`` says how many there were)."""
MAX_ECHO_CHARS = 200
"""Longest echoed ``input`` (a string or number), characters; longer ones are cut."""


class FieldError(BaseModel):
    """One field at fault."""

    loc: list[str | int] = Field(description='where: "body", "path", "query" or "header", then the field names')
    msg: str = Field(description="what is wrong with it")
    type: str = Field(description="the kind of fault (pydantic's error type, or value_error)")
    input: str | int | float | bool | None = Field(
        default=None, description=f"the value sent, when short: a string cut at {MAX_ECHO_CHARS} characters"
    )

    model_config = ConfigDict(allow_inf_nan=False)


class Problem(BaseModel):
    """An error, as RFC 9457 problem details; clients ignore members they do not know."""

    type: str = Field(description="URI of the kind of problem; about:blank: the status says it")
    title: str = Field(description="the status's phrase, e.g. Not Found")
    status: int = Field(ge=400, le=599, description="the HTTP status code")
    detail: str = Field(description="what went wrong with this request")
    errors: list[FieldError] | None = Field(
        default=None, description=f"422 only: the fields at fault, the first {MAX_FIELD_ERRORS}"
    )

    model_config = ConfigDict(
        extra="allow",
        json_schema_extra={
            "examples": [
                {
                    "type": "about:blank",
                    "title": "Unprocessable Content",
                    "status": 422,
                    "detail": "1 field at fault: body.extent: Input should be greater than 0",
                    "errors": [
                        {
                            "loc": ["body", "extent", 0],
                            "msg": "Input should be greater than 0",
                            "type": "greater_than",
                            "input": 0,
                        }
                    ],
                }
            ]
        },
    )
