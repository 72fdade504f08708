"""A stored scenario's description, typed: what the service and the runs read of it.

Scenarios are stored as a JSON document (``ScenarioRow.spec``, the fields of
:class:`~mission_service.schemas.ScenarioPublic` less the derived ones); :class:`ScenarioSpec`
is that document parsed once, with the simulator's and the planner's types.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mission_service.schemas.common import MIN_CELL_M
from mission_service.service.errors import InputError
from protocols.mavlink import Home
from sim.sensor import Sensor
from sim.smoke import FireSource
from sim.world import Scenario, Target


@dataclass(frozen=True)
class ScenarioSpec:
    """A scenario as stored.

    Attributes
    ----------
    name : the operator's name for it.
    extent : (Lx, Ly) metres.
    shape : (ny, nx) cells of the map grid.
    home : the origin of the local frame (the space's south-west corner).
    sensor : the drones' camera.
    starts : (N, 2) drone start positions, metres; N is the team's size.
    targets : the targets and their peaks.
    fires : the smoke sources.
    seed : the seed it was generated from, or None.
    """

    name: str
    extent: tuple[float, float]
    shape: tuple[int, int]
    home: Home
    sensor: Sensor
    starts: np.ndarray
    targets: tuple[Target, ...]
    fires: tuple[FireSource, ...]
    seed: int | None

    @classmethod
    def from_stored(cls, spec: dict[str, Any]) -> ScenarioSpec:
        """Parse a stored document (raises InputError on one that makes no scenario, or whose
        cells are smaller than :data:`~mission_service.schemas.MIN_CELL_M`)."""
        try:
            parsed = cls(
                name=str(spec["name"]),
                extent=(float(spec["extent"][0]), float(spec["extent"][1])),
                shape=(int(spec["shape"][0]), int(spec["shape"][1])),
                home=Home(**spec["home"]),
                sensor=Sensor(
                    radius=spec["sensor"]["radius"], kind=spec["sensor"]["kind"], cutoff=spec["sensor"]["cutoff"]
                ),
                starts=np.asarray(spec["starts"], dtype=float).reshape(-1, 2),
                targets=tuple(Target((t["x"], t["y"]), t["peak"], t["sigma"], t["moving"]) for t in spec["targets"]),
                fires=tuple(
                    FireSource((f["x"], f["y"]), f["radius"], f["smoke_rate"], f["heat_rate"]) for f in spec["fires"]
                ),
                seed=spec["seed"],
            )
        except ValueError as exc:
            raise InputError(("body",), str(exc)) from None
        (lx, ly), (ny, nx) = parsed.extent, parsed.shape
        if not min(lx / nx, ly / ny) >= MIN_CELL_M:
            raise InputError(("body", "extent"), f"cells of {lx / nx:g} x {ly / ny:g} m are below {MIN_CELL_M:g} m")
        return parsed

    @property
    def n_drones(self) -> int:
        """The team's size."""
        return len(self.starts)

    def world(self, noise_floor: np.ndarray) -> Scenario:
        """The simulator's :class:`sim.world.Scenario` of this scenario over ``noise_floor`` (ny, nx)."""
        try:
            return Scenario(
                extent=self.extent,
                shape=self.shape,
                targets=self.targets,
                fires=self.fires,
                starts=self.starts,
                noise_floor=noise_floor,
                seed=self.seed,
            )
        except ValueError as exc:
            raise InputError(("body",), str(exc)) from None
