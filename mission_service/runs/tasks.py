"""Jobs of the runs that run in the service's worker processes (:mod:`mission_service.jobs`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mission_service.jobs import Report
from mission_service.planning.baselines import greedy_plan


def greedy_job(payload: dict[str, Any], report: Report) -> list:
    """Greedy search plans (N, T, 2) on a normalised EID: :func:`~mission_service.planning.baselines.greedy_plan`.

    Payload: ``eid`` (ny, nx), ``starts`` (N, 2), ``extent``, ``horizon``, ``max_step``, ``claim_radius``.
    """
    report({"stage": "greedy"})
    plan = greedy_plan(payload["eid"], np.asarray(payload["starts"], dtype=float), tuple(payload["extent"]),
                       payload["horizon"], payload["max_step"], claim_radius=payload["claim_radius"])
    return np.asarray(plan, dtype=float).tolist()
