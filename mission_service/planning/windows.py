"""Planning on a forecast over the horizon: the horizon cut into windows, each with its own EID.

``ergodic-forecast`` splits the T states of a plan into W windows of consecutive steps and plans
each window on the EID of the forecast at the window's middle (the planner's windowed ergodic
metric, :func:`mission_service.planning.ergodic.windowed_ergodic_metric`): the spatio-temporal
form of the metric, sum_w beta_w sum_k Lambda_k (c_k^w - phi_k^w)^2, c_k^w the time average of
the Fourier modes over window w's states (Mathew and Mezic 2011 for the metric; Mavrommati et
al. 2018 for re-planning it on a receding horizon over an information distribution that
changes; here the distribution of each window is the forecast's own). The forecast's uncertainty
enters through its members: the sensor performance of a window is the mean over the forecast
and its perturbed members, so a cell that only some members call clear counts for less, not
nothing.
"""

from __future__ import annotations

from typing import TypedDict

import numpy as np

from mission_service.planning.eid import EID_CUTOFF, ShannonOptions, eid_of_performance, normalise, sensor_performance

FORECAST_WINDOWS = 4
"""Windows ``ergodic-forecast`` cuts its horizon into (chosen on the tuning maps)."""
ENSEMBLE_SIZE = 4
"""Perturbed forecasts ``ergodic-forecast`` weighs beside the forecast (its known error drawn again)."""


class Schedule(TypedDict):
    """A planner's solve schedule (:class:`~mission_service.planning.optimizer.PlannerConfig` fields)."""

    continuation: int | None
    stage_iterations: int
    round_iterations: int


FORECAST_SCHEDULE = Schedule(continuation=3, stage_iterations=3, round_iterations=5)
"""``ergodic-forecast``'s solve: fewer continuation stages and iterations than a one-window plan; on the tuning maps its
uncertainty reduction did not change while its Newton iterations fell from 92 to 37."""


def horizon_windows(horizon: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """First steps (W,) and middle steps (W,) of ``count`` nearly equal windows of a T-state horizon."""
    count = max(1, min(count, horizon))
    starts = np.floor(np.arange(count) * horizon / count).astype(int)
    ends = np.append(starts[1:], horizon)
    return starts, 0.5 * (starts + ends - 1)


def window_targets(
    v: np.ndarray,
    densities: np.ndarray,
    *,
    method: str = "shannon",
    cutoff: float = EID_CUTOFF,
    shannon: ShannonOptions | None = None,
) -> np.ndarray:
    """One normalised EID (W, ny, nx) per window from V (ny, nx) and the smoke of each window's
    middle in each member, ``densities`` (W, M, ny, nx): the EID of V and the members' mean
    sensor performance."""
    out = []
    for frames in densities:
        m = np.mean([sensor_performance(f, cutoff=cutoff) for f in frames], axis=0)
        out.append(normalise(eid_of_performance(method, v, m, **(shannon or {}))))
    return np.stack(out)
