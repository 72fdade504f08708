"""Whether a drone alive on Zenoh has gone silent or frozen: the run's watchdog rule.

A drone's liveliness token says its Zenoh session lives, not that it flies: an autopilot
whose loop stopped (a bad datagram, a crash of its thread) leaves the token up while the
drone sends nothing, or the same position over and over. :func:`silence` tells, from what
the ingest knows of the drone (:class:`~mission_service.runs.ingest.DroneState`), why the
run should give up on it, or None; the loop marks it lost with that reason
(:meth:`~mission_service.runs.ingest.ObservationIngest.mark_lost`) and re-plans without
it. The bounds are :class:`~mission_service.runs.config.WatchdogSettings`.
"""

from __future__ import annotations

import math

from mission_service.runs.ingest import DroneState

__all__ = ["OBSERVING_ALTITUDE_M", "silence"]

OBSERVING_ALTITUDE_M = 1.0
"""A drone airborne at or above this altitude, metres, observes (the swarm's drones do from 1 m)."""


def silence(
    drone: DroneState, *, now: float, since: float, bound_s: float, plan_moved_m: float, plan_moves_m: float
) -> str | None:
    """Why ``drone`` counts as silent or frozen at ``now``, or None.

    Parameters
    ----------
    drone : what the ingest knows of it (times are ``time.monotonic()`` seconds).
    now : ``time.monotonic()`` now.
    since : when it began flying in the run (nothing is held against it before).
    bound_s : wall seconds of silence or standstill that make it lost.
    plan_moved_m : how far its plan moved it over the last ``bound_s``, metres.
    plan_moves_m : the least ``plan_moved_m`` for a standstill to count.
    """

    def quiet(at: float | None) -> float:
        return now - max(-math.inf if at is None else at, since)

    if (t := quiet(drone.telemetry_at)) > bound_s:
        return f"silent: no telemetry for {t:.1f} s"
    telemetry = drone.telemetry
    airborne = telemetry is not None and not telemetry.landed and telemetry.altitude_m >= OBSERVING_ALTITUDE_M
    if airborne and (t := quiet(drone.observation_at)) > bound_s:
        return f"silent: no observation for {t:.1f} s while airborne"
    if plan_moved_m >= plan_moves_m and (t := quiet(drone.progress_at)) > bound_s:
        return f"frozen: no progress for {t:.1f} s while its plan moved it {plan_moved_m:.0f} m"
    return None
