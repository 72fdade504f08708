"""Request and response models of the HTTP API, one family per resource (XCreate / XPublic).

Units: metres for positions, extents and lengths; seconds for times; degrees for
latitude and longitude. Positions are (x east, y north) from the home point at the
space's south-west corner. Grids travel as ``shape`` [ny, nx] and ``values``, a flat
row-major list indexed [y, x] (row 0 is the southern edge). Every number must be finite.
"""

from __future__ import annotations

import math
import uuid
from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from mission_service.core.config import is_loopback

MAX_GRID_SIDE = 256
MIN_GRID_SIDE = 8
MAX_DRONES = 20
MAX_HORIZON = 200
MAX_MODES = 12
MAX_ITER = 3000
MAX_TARGETS = 32
MAX_FIRES = 16
MAX_FRAMES = 1000
MAX_OBSERVATIONS = 2000
MAX_SMOKE_GRID = 128
MAX_EXTENT_M = 100_000.0

EIDName = Literal["baseline", "mask", "shannon"]
JobStatus = Literal["queued", "running", "succeeded", "failed"]

Metres = Annotated[float, Field(ge=-MAX_EXTENT_M, le=MAX_EXTENT_M)]
Length = Annotated[float, Field(gt=0, le=MAX_EXTENT_M)]
Side = Annotated[int, Field(ge=MIN_GRID_SIDE, le=MAX_GRID_SIDE)]
Point = Annotated[list[Metres], Field(min_length=2, max_length=2, description="(x, y) metres")]
Shape = Annotated[list[Side], Field(min_length=2, max_length=2, description="[ny, nx] cells")]
Extent = Annotated[list[Length], Field(min_length=2, max_length=2, description="(Lx, Ly) metres")]
Pair = Annotated[list[float], Field(min_length=2, max_length=2)]
IntPair = Annotated[list[int], Field(min_length=2, max_length=2)]


class Model(BaseModel):
    """Base of every API model: finite numbers only, unknown fields refused."""

    model_config = ConfigDict(allow_inf_nan=False, extra="forbid")


class Page(Model):
    """A list of resources and how many there are."""

    count: int


# -- shared parts ------------------------------------------------------------------------


class Home(Model):
    """The origin of the local frame: WGS-84 position and altitude above mean sea level."""

    latitude_deg: float = Field(ge=-90, le=90)
    longitude_deg: float = Field(ge=-180, le=180)
    altitude_m: float = Field(default=0.0, ge=-500, le=10_000)


DEFAULT_HOME = Home(latitude_deg=38.2912, longitude_deg=-122.4568, altitude_m=35.0)


class Grid(Model):
    """A grid (ny, nx): ``values`` flat, row-major, indexed [y, x]."""

    shape: Shape
    values: list[float] = Field(max_length=MAX_GRID_SIDE * MAX_GRID_SIDE)

    @model_validator(mode="after")
    def _length_matches(self) -> Grid:
        ny, nx = self.shape
        if len(self.values) != ny * nx:
            raise ValueError(f"values must hold ny * nx = {ny * nx} numbers, got {len(self.values)}")
        return self


class UncertaintyGrid(Grid):
    """An uncertainty grid: nonnegative values."""

    values: list[Annotated[float, Field(ge=0)]] = Field(max_length=MAX_GRID_SIDE * MAX_GRID_SIDE)

    model_config = ConfigDict(json_schema_extra={"examples": [{"shape": [8, 8], "values": [0.01] * 64}]})


class Target(Model):
    """A target and the Gaussian uncertainty peak it puts on the map."""

    x: Metres
    y: Metres
    peak: float = Field(gt=0, le=1e6, description="height of its peak, the map's units")
    sigma: float = Field(gt=0, le=MAX_EXTENT_M, description="standard deviation of the peak, metres")
    moving: bool = False


class Fire(Model):
    """A fire source: a disc that emits smoke and heat."""

    x: Metres
    y: Metres
    radius: float = Field(default=2.0, ge=0, le=MAX_EXTENT_M, description="metres")
    smoke_rate: float = Field(default=1.0, ge=0, le=1e3, description="density units per second")
    heat_rate: float = Field(default=3.0, ge=0, le=1e3, description="kelvin per second")


class Sensor(Model):
    """A drone's downward camera footprint (sim.sensor.Sensor)."""

    radius: float = Field(default=1.0, gt=0, le=10_000, description="metres")
    kind: Literal["gaussian", "disc"] = "gaussian"
    cutoff: float = Field(default=0.45, gt=0, le=1e3, description="cutoff density of the visibility model")


def _check_inside(name: str, x: float, y: float, extent: tuple[float, float]) -> None:
    if not (0 <= x <= extent[0] and 0 <= y <= extent[1]):
        raise ValueError(f"{name}: ({x:g}, {y:g}) lies outside the space [0, {extent[0]:g}] x [0, {extent[1]:g}]")


# -- scenarios ---------------------------------------------------------------------------


class ScenarioCreate(Model):
    """An exploration space with its targets (or an uncertainty grid), fires and drones."""

    name: str = Field(default="", max_length=200)
    extent: Extent
    shape: Shape
    home: Home = DEFAULT_HOME
    targets: list[Target] = Field(default_factory=list, max_length=MAX_TARGETS)
    uncertainty: UncertaintyGrid | None = Field(
        default=None, description="background uncertainty grid of the scenario's shape (default: uniform `background`)"
    )
    background: float = Field(default=0.005, ge=0, le=1e6, description="uniform background uncertainty without a grid")
    fires: list[Fire] = Field(default_factory=list, max_length=MAX_FIRES)
    starts: list[Point] = Field(min_length=1, max_length=MAX_DRONES, description="drone start positions (x, y), metres")
    sensor: Sensor = Sensor()

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "name": "ridge",
                    "extent": [100.0, 100.0],
                    "shape": [50, 50],
                    "home": {"latitude_deg": 38.2912, "longitude_deg": -122.4568, "altitude_m": 35.0},
                    "targets": [
                        {"x": 30.0, "y": 60.0, "peak": 1.0, "sigma": 4.0},
                        {"x": 70.0, "y": 40.0, "peak": 0.7, "sigma": 4.0, "moving": True},
                    ],
                    "fires": [{"x": 50.0, "y": 15.0, "radius": 6.0}],
                    "starts": [[5.0, 5.0], [95.0, 5.0]],
                }
            ]
        }
    )

    @model_validator(mode="after")
    def _inside_space(self) -> ScenarioCreate:
        for i, t in enumerate(self.targets):
            _check_inside(f"targets[{i}]", t.x, t.y, self.extent)
        for i, f in enumerate(self.fires):
            _check_inside(f"fires[{i}]", f.x, f.y, self.extent)
        for i, (x, y) in enumerate(self.starts):
            _check_inside(f"starts[{i}]", x, y, self.extent)
        if self.uncertainty is not None and tuple(self.uncertainty.shape) != tuple(self.shape):
            raise ValueError(
                f"uncertainty: shape {list(self.uncertainty.shape)} differs from the scenario's {list(self.shape)}"
            )
        return self


class ScenarioGenerate(Model):
    """A random scenario from a seed (sim.world.generate_scenario): the authors' defaults."""

    seed: int = Field(ge=0, le=2**32 - 1)
    name: str = Field(default="", max_length=200)
    n_drones: int = Field(default=5, ge=1, le=MAX_DRONES)
    side: Side = Field(default=100, description="cells a side")
    cell_size_m: float = Field(default=1.0, gt=0, le=1000, description="metres a cell side")
    n_targets: int = Field(default=8, ge=0, le=MAX_TARGETS)
    moving: bool = False
    n_fires: int = Field(default=1, ge=1, le=MAX_FIRES)
    home: Home = DEFAULT_HOME
    sensor: Sensor = Sensor()

    model_config = ConfigDict(json_schema_extra={"examples": [{"seed": 7, "n_drones": 5}]})

    @model_validator(mode="after")
    def _bounded_space(self) -> ScenarioGenerate:
        if self.side * self.cell_size_m > MAX_EXTENT_M:
            raise ValueError(f"cell_size_m: side x cell_size_m must be at most {MAX_EXTENT_M:g} m")
        return self


class ScenarioPublic(Model):
    """A stored scenario."""

    id: uuid.UUID
    name: str
    created_at: datetime
    extent: Pair
    shape: IntPair
    cell_size: Pair = Field(description="(dx, dy) metres")
    home: Home
    targets: list[Target]
    fires: list[Fire]
    starts: list[Pair]
    sensor: Sensor
    seed: int | None
    n_drones: int


class ScenariosPublic(Page):
    data: list[ScenarioPublic]


# -- the uncertainty map -----------------------------------------------------------------


class Observation(Model):
    """One measurement: where a drone was and the visibility it measured there."""

    x: Metres
    y: Metres
    visibility: float = Field(ge=0, le=1, description="measured visibility m in [0, 1] (1: clear air)")


class ObservationBatch(Model):
    """Measurements applied together: V <- prod_i (1 - m_i w_i) V, w_i the sensor footprint at (x_i, y_i)."""

    observations: list[Observation] = Field(min_length=1, max_length=MAX_OBSERVATIONS)

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"observations": [{"x": 30.0, "y": 60.0, "visibility": 1.0}, {"x": 31.0, "y": 60.0, "visibility": 0.4}]}
            ]
        }
    )


class MapSummary(Model):
    """The state of a scenario's uncertainty map, without its values."""

    scenario_id: uuid.UUID
    version: int = Field(description="increases with every change")
    updated_at: datetime
    shape: IntPair
    extent: Pair
    total: float = Field(description="sum of V over the grid")
    initial_total: float
    reduction_pct: float = Field(description="(1 - total / initial_total) x 100")
    peaks: int = Field(description="target peaks kept as layers (for moving targets)")


class MapPublic(MapSummary):
    """The uncertainty map V with its values."""

    values: list[float]


# -- smoke forecast ----------------------------------------------------------------------


class ForecastSimulate(Model):
    """Simulate the scenario's fires with the built-in smoke solver (sim.world.scenario_smoke)."""

    duration_s: float = Field(default=100.0, gt=0, le=3600, description="mission time of the last frame")
    n_frames: int = Field(default=21, ge=1, le=MAX_FRAMES, description="frames evenly from t = 0 to duration_s")
    grid: int = Field(default=64, ge=8, le=MAX_SMOKE_GRID, description="solver cells a side")
    spin_up_s: float = Field(default=60.0, ge=0, le=3600, description="how long the fires have burnt at t = 0")
    seed: int | None = Field(default=None, ge=0, le=2**32 - 1, description="default: the scenario's seed")

    model_config = ConfigDict(json_schema_extra={"examples": [{"duration_s": 100.0, "n_frames": 6, "grid": 32}]})

    @model_validator(mode="after")
    def _frames_apart(self) -> ForecastSimulate:
        if self.n_frames > 1 and self.duration_s / (self.n_frames - 1) < 0.5:
            raise ValueError("n_frames: frames must be at least the solver step (0.5 s) apart")
        return self


class ForecastPublic(Model):
    """A scenario's smoke forecast: frames (T, ny, nx) at increasing times."""

    scenario_id: uuid.UUID
    status: Literal["running", "ready", "failed"]
    source: Literal["upload", "simulated"]
    created_at: datetime
    updated_at: datetime
    error: str | None = None
    n_frames: int
    shape: IntPair | None
    extent: Pair
    times: list[float] = Field(description="frame times, seconds")


class FramePublic(Model):
    """One smoke frame: the forecast's frame nearest the requested time."""

    scenario_id: uuid.UUID
    t: float = Field(description="requested time, seconds")
    time_s: float = Field(description="the frame's time, seconds")
    index: int
    shape: IntPair
    extent: Pair
    max: float
    values: list[float]


# -- EIDs --------------------------------------------------------------------------------


class EIDPublic(Model):
    """An expected information distribution at time t over the scenario's grid."""

    scenario_id: uuid.UUID
    method: EIDName
    t: float = Field(description="requested time, seconds")
    frame_time_s: float | None = Field(description="time of the smoke frame used; null: no forecast (clear air)")
    normalised: bool
    map_version: int
    shape: IntPair
    extent: Pair
    total: float
    max: float
    values: list[float]


# -- plans -------------------------------------------------------------------------------


class MissionOptions(Model):
    """How trajectories become MAVLink missions (protocols.mavlink.plan_to_missions)."""

    altitude_m: float = Field(default=30.0, gt=0, le=1000, description="first drone's altitude above home")
    layer_spacing_m: float = Field(default=5.0, ge=0, le=100, description="altitude step between drones")
    speed_m_s: float = Field(default=8.0, gt=0, le=100)
    acceptance_radius_m: float = Field(default=2.0, gt=0, le=1000)
    tolerance_m: float = Field(default=1.0, ge=0, le=1000, description="waypoint thinning cross-track tolerance")
    end: Literal["loiter", "rtl", "land"] = "rtl"


class PlanCreate(Model):
    """Plan ergodic trajectories for a scenario's team on the EID at time t."""

    scenario_id: uuid.UUID
    eid: EIDName = "shannon"
    t: float = Field(default=0.0, ge=0, le=1e6, description="time of the smoke frame and map, seconds")
    starts: list[Point] | None = Field(
        default=None,
        min_length=1,
        max_length=MAX_DRONES,
        description="current positions (x, y); default: the scenario's starts",
    )
    horizon: int = Field(default=40, ge=2, le=MAX_HORIZON, description="states per drone, the start included")
    modes: int = Field(default=5, ge=1, le=MAX_MODES, description="Fourier modes per axis")
    max_step_m: float | None = Field(
        default=None, gt=0, le=MAX_EXTENT_M, description="metres per step; default a tenth of the shorter side"
    )
    dynamics: Literal["single", "double"] = "single"
    control_weight: float = Field(default=1e-4, ge=0, le=1e3)
    max_iter: int = Field(default=500, ge=1, le=MAX_ITER)
    mission: MissionOptions = MissionOptions()

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"scenario_id": "3f2b8c1e-0000-4000-8000-000000000000", "eid": "shannon", "horizon": 40, "modes": 5}
            ]
        }
    )


class PlanResult(Model):
    """A solved plan: trajectories and how the solver did."""

    trajectories: list[list[Pair]] = Field(description="(N, T, 2) positions, metres")
    extent: Pair
    ergodic_metric: float = Field(description="metric against the EID, 1 / m^2")
    ergodic_metric_unit: float = Field(description="the same on the unit square (scale free)")
    cost: float
    iterations: int
    solver_seconds: float = Field(description="IPOPT's solve, wall seconds")
    solver_status: str
    eid_seconds: float = Field(description="computing the EID, wall seconds")
    plan_seconds: float | None = Field(
        default=None, description="the whole planner call (set-up, solve, metric), wall s"
    )
    frame_time_s: float | None


class PlanPublic(Model):
    """A plan job: its request, state and, once succeeded, its result."""

    id: uuid.UUID
    scenario_id: uuid.UUID
    status: JobStatus
    stage: str | None = Field(description="what a running job is doing (eid, solving)")
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    error: str | None
    request: PlanCreate
    result: PlanResult | None


class PlansPublic(Page):
    data: list[PlanPublic]


class PlanEvent(Model):
    """One event of a plan's stream: its state at that moment."""

    plan_id: uuid.UUID
    status: JobStatus
    stage: str | None
    error: str | None
    ergodic_metric_unit: float | None = None
    iterations: int | None = None


class JobAccepted(Model):
    """A job was queued; poll ``location`` or follow ``events``."""

    id: uuid.UUID
    status: JobStatus
    location: str
    events: str | None = None


# -- missions ----------------------------------------------------------------------------


class MissionItemPublic(Model):
    """One MISSION_ITEM_INT in SI units and degrees; null params mean the vehicle's default."""

    seq: int
    command: int
    frame: int
    param1: float | None
    param2: float | None
    param3: float | None
    param4: float | None
    latitude_deg: float
    longitude_deg: float
    altitude_m: float
    autocontinue: bool


class MissionPublic(Model):
    """One drone's mission."""

    plan_id: uuid.UUID
    drone: int
    n_items: int
    items: list[MissionItemPublic]


class MissionsPublic(Page):
    plan_id: uuid.UUID
    data: list[MissionPublic]


class Assignment(Model):
    """Which registered vehicle flies which drone's mission."""

    drone: int = Field(ge=0, lt=MAX_DRONES)
    system_id: int = Field(ge=1, le=254)


class UploadRequest(Model):
    """Vehicles to upload to; default: those registered for the plan's scenario with a drone index."""

    assignments: list[Assignment] | None = Field(default=None, min_length=1, max_length=MAX_DRONES)

    model_config = ConfigDict(json_schema_extra={"examples": [{"assignments": [{"drone": 0, "system_id": 1}]}]})

    @field_validator("assignments")
    @classmethod
    def _distinct(cls, value: list[Assignment] | None) -> list[Assignment] | None:
        if value is not None:
            if len({a.drone for a in value}) != len(value):
                raise ValueError("each drone may be assigned once")
            if len({a.system_id for a in value}) != len(value):
                raise ValueError("each vehicle may be assigned once")
        return value


class UploadResult(Model):
    """How one vehicle's upload went."""

    drone: int
    system_id: int
    ok: bool
    n_items: int
    seconds: float
    error: str | None


class UploadPublic(Model):
    """Per-vehicle results of uploading a plan's missions."""

    plan_id: uuid.UUID
    ok: bool = Field(description="every vehicle accepted its mission")
    results: list[UploadResult]


# -- vehicles ----------------------------------------------------------------------------


def parse_loopback_udp(text: str) -> tuple[str, int]:
    """(host, port) of ``udp:HOST:PORT`` or ``HOST:PORT``; the host must be loopback."""
    parts = text.split(":")
    if len(parts) == 3 and parts[0] in ("udp", "udpout"):
        parts = parts[1:]
    if len(parts) != 2 or not parts[1].isdigit():
        raise ValueError(f"address must be udp:HOST:PORT, got {text!r}")
    host, port = parts[0], int(parts[1])
    if not is_loopback(host):
        raise ValueError(f"address must be on loopback (127.0.0.1), got host {host!r}")
    if not 0 < port < 65536:
        raise ValueError(f"UDP port {port} is out of range")
    return host, port


class VehicleCreate(Model):
    """A MAVLink vehicle to talk to: its UDP endpoint on loopback and system id."""

    system_id: int = Field(ge=1, le=254)
    address: str = Field(max_length=64, description="udp:127.0.0.1:PORT, where the autopilot listens")
    name: str = Field(default="", max_length=100)
    scenario_id: uuid.UUID | None = Field(default=None, description="the scenario whose drone it flies")
    drone: int | None = Field(
        default=None, ge=0, lt=MAX_DRONES, description="index of the drone in that scenario's team"
    )

    model_config = ConfigDict(
        json_schema_extra={"examples": [{"system_id": 1, "address": "udp:127.0.0.1:14540", "name": "alpha"}]}
    )

    @field_validator("address")
    @classmethod
    def _loopback(cls, value: str) -> str:
        parse_loopback_udp(value)
        return value


class VehiclePosition(Model):
    """Last GLOBAL_POSITION_INT; x, y are metres from the scenario's home when the vehicle has one."""

    latitude_deg: float
    longitude_deg: float
    relative_altitude_m: float
    x_m: float | None
    y_m: float | None


class VehicleMission(Model):
    """Mission progress from MISSION_CURRENT and MISSION_ITEM_REACHED (-1: unknown)."""

    current: int
    total: int
    last_reached: int
    state: int


class VehicleStatus(Model):
    """Live telemetry of a vehicle."""

    connected: bool = Field(description="a heartbeat arrived within the last 3 s")
    heartbeat_age_s: float | None
    armed: bool
    mode: str | None
    position: VehiclePosition | None
    battery_pct: int | None
    mission: VehicleMission


class VehiclePublic(Model):
    """A registered vehicle and its live status."""

    system_id: int
    address: str
    name: str
    scenario_id: uuid.UUID | None
    drone: int | None
    created_at: datetime
    status: VehicleStatus


class VehiclesPublic(Page):
    data: list[VehiclePublic]


# -- health ------------------------------------------------------------------------------


class Health(Model):
    status: Literal["ok"]


class Readiness(Model):
    """Whether the service can take work: storage answers and every worker is up."""

    status: Literal["ready", "not ready"]
    storage: bool
    workers: int = Field(description="worker processes up")
    workers_expected: int


class ErrorPublic(Model):
    """An error: what went wrong."""

    detail: str


def finite_or_none(value: float) -> float | None:
    """``value``, or None for NaN (JSON has no NaN)."""
    return None if math.isnan(value) else value
