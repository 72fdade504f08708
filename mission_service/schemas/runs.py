"""Request, response and event models of the closed-loop runs (``/runs``).

A run flies a team through the service: plan, upload MAVLink missions, apply the drones'
observations arriving over Zenoh, re-plan every ``t_update_s`` and when a drone is lost,
until ``t_final_s``. Times are sim seconds since the run's missions started; positions
are (x east, y north) metres from the scenario's home.
"""

from __future__ import annotations

import uuid
from typing import Literal

from pydantic import ConfigDict, Field, field_validator, model_validator

from mission_service.planning.episode import Method
from mission_service.schemas.common import (
    MAX_DRONES,
    MAX_HORIZON,
    MAX_MODES,
    EIDName,
    Model,
    Page,
)
from protocols.zenoh.keys import check_scenario
from protocols.zenoh.session import parse_endpoint

RunState = Literal["starting", "running", "finished", "failed", "stopped"]
DroneRunState = Literal["starting", "flying", "lost", "landed"]
ReplanReason = Literal["start", "period", "drone_lost", "drone_rejoined"]
TERMINAL: tuple[str, ...] = ("finished", "failed", "stopped")

XY = tuple[float, float]


class RunCreate(Model):
    """Start a closed-loop run of a scenario's team.

    By default the service launches a simulated swarm for the run (the scenario's truth:
    its targets and its smoke forecast, simulated first when it has none) on free ports
    of 127.0.0.1, with its own Zenoh listener. With ``swarm: "external"`` it connects to
    an already running ``mission-service swarm`` instead: its Zenoh endpoint, MAVLink
    base port (drone i on UDP base + i, system id i + 1) and scenario key name, from the
    request or the ``MISSION_SERVICE_SWARM_*`` settings
    (:class:`~mission_service.runs.config.SwarmSettings`).
    """

    scenario_id: uuid.UUID
    drones: int | None = Field(
        default=None, ge=1, le=MAX_DRONES, description="team size: the scenario's first drones (default all)"
    )
    method: Method = "ergodic-shannon"
    t_update_s: float = Field(default=20.0, gt=0, le=3600, description="t_u: sim seconds between re-plans")
    t_final_s: float = Field(default=100.0, ge=1, le=3600, description="t_f: sim seconds of the run")
    speedup: float = Field(default=10.0, gt=0, le=100, description="sim seconds per wall second (own swarm)")
    horizon: int = Field(default=40, ge=2, le=MAX_HORIZON, description="plan length, steps of 1 s")
    modes: int | None = Field(
        default=None, ge=1, le=MAX_MODES, description="Fourier modes per axis (default 5; 10 for ergodic-forecast)"
    )
    forecast_error: bool = Field(
        default=False,
        description="own swarm: the drones fly in a truth the forecast gets wrong (a seeded wind, emission and heat "
        "error, sim.forecast_error) while the service plans on the forecast; needs a forecast simulated here",
    )
    forecast_error_seed: int | None = Field(
        default=None, ge=0, le=2**32 - 1, description="seed of the forecast error (default: drawn for the run)"
    )
    swarm: Literal["own", "external"] = Field(
        default="own", description="launch a simulated swarm, or use a running one"
    )
    zenoh: str | None = Field(
        default=None,
        description="external swarm: its Zenoh endpoint, tcp/HOST:PORT (default MISSION_SERVICE_SWARM_ZENOH)",
    )
    mavlink_base_port: int | None = Field(
        default=None,
        ge=1,
        le=65535,
        description="external swarm: drone i on UDP base + i (default MISSION_SERVICE_SWARM_MAVLINK_BASE_PORT)",
    )
    mavlink_host: str | None = Field(
        default=None,
        max_length=253,
        description="external swarm: the autopilots' "
        "address (default MISSION_SERVICE_SWARM_MAVLINK_HOST, else 127.0.0.1)",
    )
    zenoh_scenario: str | None = Field(
        default=None,
        max_length=64,
        description="external swarm: the scenario name "
        "in its Zenoh keys, its --scenario (default MISSION_SERVICE_SWARM_SCENARIO, "
        'else "default")',
    )

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "scenario_id": "3f2b8c1e-0000-4000-8000-000000000000",
                    "drones": 5,
                    "method": "ergodic-shannon",
                    "t_update_s": 20,
                    "t_final_s": 100,
                    "speedup": 10,
                    "horizon": 40,
                    "modes": 5,
                },
                {
                    "scenario_id": "3f2b8c1e-0000-4000-8000-000000000000",
                    "drones": 5,
                    "swarm": "external",
                    "zenoh": "tcp/127.0.0.1:7447",
                    "mavlink_base_port": 14540,
                },
            ]
        }
    )

    @field_validator("zenoh")
    @classmethod
    def _endpoint(cls, value: str | None) -> str | None:
        return None if value is None else parse_endpoint(value)

    @field_validator("zenoh_scenario")
    @classmethod
    def _key(cls, value: str | None) -> str | None:
        return None if value is None else check_scenario(value)

    @model_validator(mode="after")
    def _addresses_are_for_an_external_swarm(self) -> RunCreate:
        given = (self.zenoh, self.mavlink_base_port, self.mavlink_host, self.zenoh_scenario)
        if self.swarm == "own" and any(v is not None for v in given):
            raise ValueError("zenoh, mavlink_* and zenoh_scenario are for an external swarm (swarm: external)")
        return self


class DroneObservations(Model):
    """The observations taken in from one drone's current boot (incarnation), each once."""

    count: int = Field(description="taken in; with none missing, last_seq - first_seq + 1")
    boot: int | None = Field(description="the sender's incarnation")
    first_seq: int | None = Field(description="the first sequence number taken in")
    last_seq: int | None


class RunDrone(Model):
    """One drone of a run."""

    id: int = Field(description="index in the scenario's team")
    system_id: int = Field(description="MAVLink system id (id + 1)")
    state: DroneRunState
    position: XY | None = Field(description="last reported (x, y), metres")
    trail: list[XY] = Field(description="where it measured, one point a step")
    plan: list[XY] = Field(description="the path it flies now, one point a second")
    battery_pct: float | None
    lost_reason: str | None = Field(
        default=None, description="why it is lost, while it is: its token went, or it went silent or froze"
    )
    observations: DroneObservations


class RunObservations(Model):
    """The observations the run took in: validated exactly once by sequence numbers, and refused."""

    applied: int = Field(description="observations validated and taken in (each once)")
    malformed: int = Field(description="payloads that failed to decode or validate, dropped")
    duplicates: int = Field(description="sequence numbers seen already, dropped")
    out_of_order: int = Field(description="older than a newer one of the same sender, dropped")
    missing: int = Field(description="sequence numbers skipped by a sender (lost on the way)")
    unexpected_boot: int = Field(default=0, description="messages of a boot the drone did not re-join with, dropped")
    seq_jumps: int = Field(default=0, description="sequence numbers further ahead than the sender can be, dropped")
    off_map: int = Field(default=0, description="positions outside the map, dropped")
    not_from_world: int = Field(default=0, description="clock and target events without the world's seal, dropped")
    from_lost: int = Field(default=0, description="messages of a drone given up on that has not re-joined, dropped")
    oversized: int = Field(default=0, description="payloads above the size limit, dropped before queueing")
    queue_full: int = Field(default=0, description="samples dropped because the ingest's queue was full")
    measurements: int = Field(description="per-drone, per-step measurements applied to the map")
    late: int = Field(description="observations of a step already closed, dropped")


class RunHome(Model):
    """The scenario's home: WGS-84 degrees and metres above mean sea level."""

    lat: float
    lon: float
    alt: float


class RunReplanTiming(Model):
    """How long one re-plan took, wall seconds, from its trigger."""

    reason: ReplanReason
    sim_time_s: float
    plan_s: float = Field(description="trigger to plan ready (EID and solver)")
    upload_s: float = Field(description="plan ready to every mission uploaded")
    total_s: float = Field(description="trigger to every mission uploaded")


class RunSwarm(Model):
    """Where the run's swarm is."""

    mode: Literal["own", "external"]
    zenoh: str | None
    zenoh_scenario: str
    mavlink_host: str
    mavlink_base_port: int | None
    pids: dict[str, int] = Field(description="processes the service launched: world, drone/<id>")


class RunPublic(Model):
    """A run: its state, progress and team."""

    id: uuid.UUID
    scenario_id: uuid.UUID
    method: Method
    state: RunState
    sim_time_s: float
    t_final_s: float
    t_update_s: float
    speedup: float
    replans: int
    failed_replans: int
    initial_uncertainty: float | None
    total_uncertainty: list[XY] = Field(description="[t_s, total of V] once per step")
    uncertainty_reduction_pct: float
    drones: list[RunDrone]
    observations: RunObservations
    error: str | None
    extent: XY
    home: RunHome
    swarm: RunSwarm
    replan_timings: list[RunReplanTiming]
    created_at: float = Field(description="Unix time")
    updated_at: float


class RunsPublic(Page):
    data: list[RunPublic]


class DroneProgress(Model):
    id: int
    state: DroneRunState
    position: XY | None


class ProgressEvent(Model):
    """``event: progress``, about every 0.5 s wall."""

    sim_time_s: float
    total_uncertainty: float | None = Field(description="sum of V now (null before the run has its map)")
    drones: list[DroneProgress]


class ReplanEvent(Model):
    """``event: replan``: new missions went up; ``plans`` by drone id, one point a second."""

    sim_time_s: float
    reason: ReplanReason
    plans: dict[str, list[XY]]


class DroneLostEvent(Model):
    """``event: drone_lost``: its liveliness token went away, or it went silent or froze."""

    id: int
    sim_time_s: float
    reason: str = Field(description="why: its liveliness token went away, or what the watchdog saw")


class DroneRejoinedEvent(Model):
    """``event: drone_rejoined``: a lost drone's liveliness token is back (its link was cut, not
    the drone); it flies in the run again from the next re-plan."""

    id: int
    sim_time_s: float


class EndEvent(Model):
    """The last event, named after the state: ``finished``, ``failed`` or ``stopped``."""

    state: Literal["finished", "failed", "stopped"]
    error: str | None


class MethodPublic(Model):
    """A search method the service plans with (``POST /runs``'s ``method``)."""

    name: Method
    label: str = Field(description="what an operator reads")
    eid: EIDName | None = Field(description="the EID it plans on; null: none (lawnmower)")


class MethodsPublic(Page):
    data: list[MethodPublic]
