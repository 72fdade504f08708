"""A run's stored progress: what the run knows of each drone, its first state, and its public view.

The progress is one JSON document per run (:mod:`mission_service.runs.store`): time, totals,
drones with trails and plans, counters, and what a resumed run needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mission_service.planning.belief import uncertainty_reduction_pct
from mission_service.runs.store import RunRow
from mission_service.service import ScenarioSpec

INGEST_COUNTERS = (
    "malformed",
    "duplicates",
    "out_of_order",
    "missing",
    "unexpected_boot",
    "seq_jumps",
    "off_map",
    "not_from_world",
    "from_lost",
    "oversized",
    "queue_full",
)
"""What the ingest refused or found missing (:class:`~mission_service.runs.ingest.IngestStats`);
``applied`` counts what the loop took from it."""
OBSERVATION_COUNTERS = ("applied", *INGEST_COUNTERS, "measurements", "late")
"""A run's ``observations`` counters: those and what the loop applied, measured and found late."""


@dataclass
class Track:
    """What the run knows of one drone."""

    id: int
    state: str = "starting"
    position: tuple[float, float] | None = None
    position_t: float | None = None
    """Run time of ``position``."""
    airborne: bool = False
    flown: bool = False
    battery_pct: float | None = None
    lost_reason: str | None = None
    """Why it is lost, while it is."""
    trail: list[tuple[float, float]] = field(default_factory=list)
    plan: np.ndarray | None = None
    plan_origin: float = 0.0
    """Run time of the plan's first state."""
    observations: dict = field(default_factory=lambda: {"count": 0, "boot": None, "first_seq": None, "last_seq": None})
    """Observations taken in from its current boot (incarnation): how many, first and last sequence numbers."""

    def took(self, boot: int, seq: int) -> None:
        """One more observation taken in (exactly once, by the ingest)."""
        seen = self.observations
        if seen["boot"] != boot:
            seen.update(count=0, boot=boot, first_seq=seq)
        seen["count"] += 1
        seen["last_seq"] = seq

    def stored(self) -> dict:
        """Its :class:`~mission_service.schemas.runs.RunDrone` fields and what a resumed run needs."""
        return {
            "id": self.id,
            "system_id": self.id + 1,
            "state": self.state,
            "position": self.position,
            "trail": self.trail,
            "plan": [] if self.plan is None else self.plan.tolist(),
            "battery_pct": self.battery_pct,
            "lost_reason": self.lost_reason,
            "observations": dict(self.observations),
            "position_t": self.position_t,
            "flown": self.flown,
            "plan_origin": self.plan_origin,
        }

    @classmethod
    def load(cls, data: dict) -> Track:
        plan = np.asarray(data["plan"], dtype=float) if data["plan"] else None
        position = tuple(data["position"]) if data["position"] is not None else None
        return cls(
            id=data["id"],
            state=data["state"],
            position=position,
            position_t=data["position_t"],
            flown=data["flown"],
            battery_pct=data["battery_pct"],
            lost_reason=data.get("lost_reason"),
            trail=[tuple(p) for p in data["trail"]],
            plan=plan,
            plan_origin=data["plan_origin"],
            observations=dict(data["observations"]),
        )

    def at(self, t: float) -> np.ndarray | None:
        """Where its plan puts it at run time ``t`` (clamped to the plan), or None without one."""
        if self.plan is None:
            return None
        return self.plan[int(np.clip(round(t - self.plan_origin), 0, len(self.plan) - 1))]


def initial_progress(spec: ScenarioSpec, n_drones: int) -> dict:
    """The progress of a run that has not started: its drones at the scenario's starts."""
    drones = [
        Track(i, position=(float(x), float(y)), position_t=0.0).stored()
        for i, (x, y) in enumerate(spec.starts[:n_drones])
    ]
    return {
        "sim_time_s": 0.0,
        "step": 0,
        "replans": 0,
        "failed_replans": 0,
        "initial_uncertainty": None,
        "totals": [],
        "drones": drones,
        "targets": {},
        "latency_s": None,
        "replan_timings": [],
        "observations": dict.fromkeys(OBSERVATION_COUNTERS, 0),
        "swarm": {
            "mode": "own",
            "zenoh": None,
            "zenoh_scenario": "",
            "mavlink_host": "127.0.0.1",
            "mavlink_base_port": None,
            "pids": {},
        },
    }


def run_public(row: RunRow, spec: ScenarioSpec) -> dict:
    """The :class:`~mission_service.schemas.runs.RunPublic` fields of a run's row (or live snapshot)."""
    p, request = row.progress, row.request
    totals = p["totals"]
    initial = p["initial_uncertainty"]
    current = totals[-1][1] if totals else initial
    reduction = uncertainty_reduction_pct(initial, current) if initial and current is not None else 0.0
    home = spec.home
    return {
        "id": row.id,
        "scenario_id": row.scenario_id,
        "method": request["method"],
        "state": row.state,
        "sim_time_s": p["sim_time_s"],
        "t_final_s": request["t_final_s"],
        "t_update_s": request["t_update_s"],
        "speedup": request["speedup"],
        "replans": p["replans"],
        "failed_replans": p["failed_replans"],
        "initial_uncertainty": initial,
        "total_uncertainty": totals,
        "uncertainty_reduction_pct": reduction,
        "drones": [
            {k: d[k] for k in ("id", "system_id", "state", "position", "trail", "plan", "battery_pct", "observations")}
            | {"lost_reason": d.get("lost_reason")}
            for d in p["drones"]
        ],
        "observations": dict.fromkeys(INGEST_COUNTERS, 0) | p["observations"],
        "error": row.error,
        "extent": list(spec.extent),
        "home": {"lat": home.latitude_deg, "lon": home.longitude_deg, "alt": home.altitude_m},
        "swarm": p["swarm"],
        "replan_timings": p["replan_timings"],
        "created_at": row.created_at,
        "updated_at": row.updated_at,
    }
