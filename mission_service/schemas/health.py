"""Health and readiness models.

Units and conventions: see :mod:`mission_service.schemas`.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field

from mission_service.schemas.common import Model


class Health(Model):
    status: Literal["ok"]


class Readiness(Model):
    """Whether the service can take work: storage answers and every worker is up."""

    status: Literal["ready", "not ready"]
    storage: bool
    workers: int = Field(description="worker processes up")
    workers_expected: int


def finite_or_none(value: float) -> float | None:
    """``value``, or None for NaN (JSON has no NaN)."""
    return None if math.isnan(value) else value
