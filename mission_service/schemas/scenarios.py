"""Scenario models: create from a description, generate from a seed, the public view.

Units and conventions: see :mod:`mission_service.schemas`.
"""

from __future__ import annotations

import uuid
from datetime import datetime

from pydantic import ConfigDict, Field, model_validator

from mission_service.schemas.common import (
    DEFAULT_HOME,
    MAX_DRONES,
    MAX_EXTENT_M,
    MAX_FIRES,
    MAX_TARGETS,
    MIN_CELL_M,
    Extent,
    Fire,
    Home,
    IntPair,
    Model,
    Page,
    Pair,
    Point,
    Sensor,
    Shape,
    Side,
    Target,
    UncertaintyGrid,
    check_inside,
)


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
        lx, ly = self.extent  # a list of two (Lx, Ly), validated
        extent = (lx, ly)
        ny, nx = self.shape
        if min(lx / nx, ly / ny) < MIN_CELL_M:
            raise ValueError(
                f"extent: cells of {lx / nx:g} x {ly / ny:g} m (extent / shape) are below the {MIN_CELL_M:g} m minimum"
            )
        for i, t in enumerate(self.targets):
            check_inside(f"targets[{i}]", t.x, t.y, extent)
        for i, f in enumerate(self.fires):
            check_inside(f"fires[{i}]", f.x, f.y, extent)
        for i, (x, y) in enumerate(self.starts):
            check_inside(f"starts[{i}]", x, y, extent)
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
    cell_size_m: float = Field(default=1.0, ge=MIN_CELL_M, le=1000, description="metres a cell side")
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
