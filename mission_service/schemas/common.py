"""Limits, the base model and the parts every resource shares (home, grids, targets, fires, sensor).

Units and conventions: see :mod:`mission_service.schemas`.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from protocols.mavlink import DEFAULT_HOME as HOME_POINT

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
MIN_CELL_M = 0.1
"""The smallest map cell side, metres: finer grids than a drone can resolve only make plans fail."""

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
    """One page of a list: ``data`` (in the subclass), from item ``offset`` on, at most ``limit`` of them,
    and ``count``, how many there are in all. Every list answers ``?offset=&limit=`` so."""

    count: int = Field(description="items in the whole list")
    offset: int = Field(description="items skipped before this page")
    limit: int = Field(description="the most items a page holds")


class Home(Model):
    """The origin of the local frame: WGS-84 position and altitude above mean sea level."""

    latitude_deg: float = Field(ge=-90, le=90)
    longitude_deg: float = Field(ge=-180, le=180)
    altitude_m: float = Field(default=0.0, ge=-500, le=10_000)


DEFAULT_HOME = Home(
    latitude_deg=HOME_POINT.latitude_deg, longitude_deg=HOME_POINT.longitude_deg, altitude_m=HOME_POINT.altitude_m
)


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


def check_inside(name: str, x: float, y: float, extent: tuple[float, float]) -> None:
    if not (0 <= x <= extent[0] and 0 <= y <= extent[1]):
        raise ValueError(f"{name}: ({x:g}, {y:g}) lies outside the space [0, {extent[0]:g}] x [0, {extent[1]:g}]")
