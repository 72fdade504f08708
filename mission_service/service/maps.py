"""The uncertainty map V of a scenario: read, replace, apply measurements, reset moved targets' peaks."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mission_service import schemas
from mission_service.planning.belief import UncertaintyMap
from mission_service.service.arrays import ArrayLimits, read_npy
from mission_service.service.context import ServiceContext, load_map, require_spec
from mission_service.service.errors import InputError
from mission_service.service.storage import MapRow


class Maps:
    """The uncertainty maps resource; every change is one transaction."""

    def __init__(self, ctx: ServiceContext) -> None:
        self._ctx = ctx

    def get(self, scenario_id: str) -> tuple[UncertaintyMap, MapRow]:
        """The scenario's belief V (as layers) and its version."""
        with self._ctx.storage.session() as s:
            return load_map(s, scenario_id)

    def replace(
        self, scenario_id: str, grid: np.ndarray, *, field: Sequence[str] = ("body", "values")
    ) -> tuple[UncertaintyMap, MapRow]:
        """Make ``grid`` (ny, nx) the scenario's belief (no peaks); its total becomes the initial one.

        ``field`` names the input the grid came from, for errors. Returns the new map.
        """
        with self._ctx.storage.session() as s, s.transaction(immediate=True):
            spec = require_spec(s, scenario_id)
            if np.shape(grid) != spec.shape:
                raise InputError(
                    field, f"grid shape {list(np.shape(grid))} differs from the scenario's {list(spec.shape)}"
                )
            try:
                belief = UncertaintyMap.from_grid(grid, spec.extent)
            except ValueError as exc:
                raise InputError(field, str(exc)) from None
            return belief, s.put_map(scenario_id, belief.layers, belief.peaks, reset=True)

    def replace_file(
        self, scenario_id: str, data: bytes, *, field: Sequence[str] = ("body", "file")
    ) -> tuple[UncertaintyMap, MapRow]:
        """:meth:`replace` with the grid of an ``.npy`` file's bytes, its header checked before
        the grid is read (:func:`~mission_service.service.arrays.read_npy`)."""
        side = (schemas.MIN_GRID_SIDE, schemas.MAX_GRID_SIDE)
        limits = ArrayLimits((side, side), max_cells=self._ctx.settings.max_upload_cells, layout="(ny, nx)")
        grid = read_npy(data, field, limits)
        return self.replace(scenario_id, grid.astype(float), field=field)

    def apply_observations(
        self, scenario_id: str, positions: np.ndarray, visibility: np.ndarray
    ) -> tuple[UncertaintyMap, MapRow]:
        """Apply measurements atomically: V <- prod_i (1 - m_i w_i) V; returns the new map.

        ``positions`` (K, 2) metres, ``visibility`` (K,) the measured m_i in [0, 1], w_i the
        footprint of the scenario's sensor (:class:`sim.sensor.Sensor`) at position i.
        Every position must lie inside the map, [0, Lx] x [0, Ly]; InputError names the first that does not.
        """
        positions = np.asarray(positions, dtype=float).reshape(-1, 2)
        visibility = np.asarray(visibility, dtype=float).reshape(-1)
        if len(positions) != len(visibility):
            raise InputError(("body", "observations"), "positions and visibility differ in length")
        if not (np.all(np.isfinite(positions)) and np.all((visibility >= 0) & (visibility <= 1))):
            raise InputError(("body", "observations"), "positions must be finite and visibility in [0, 1]")
        with self._ctx.storage.session() as s, s.transaction(immediate=True):
            belief, _ = load_map(s, scenario_id)
            sensor = require_spec(s, scenario_id).sensor
            (lx, ly), (x, y) = belief.extent, positions.T
            outside = np.flatnonzero((x < 0) | (x > lx) | (y < 0) | (y > ly))
            if outside.size:
                i = int(outside[0])
                raise InputError(
                    ("body", "observations", i),
                    f"observation {i} at ({x[i]:g}, {y[i]:g}) lies outside the map [0, {lx:g}] x [0, {ly:g}] m"
                    f" ({outside.size} outside)",
                )
            belief.apply_factor(sensor.measurement_factor(positions, visibility, belief.extent, belief.shape))
            return belief, s.put_map(scenario_id, belief.layers, belief.peaks)

    def reset_peaks(self, scenario_id: str, moved: Mapping[int, tuple[float, float]]) -> tuple[UncertaintyMap, MapRow]:
        """Targets moved: redraw each one's peak (target index -> new (x, y) metres) at its
        initial height, atomically (paper, section IV-B); returns the new map."""
        with self._ctx.storage.session() as s, s.transaction(immediate=True):
            belief, _ = load_map(s, scenario_id)
            for index, position in moved.items():
                try:
                    belief.reset_peak(int(index), np.asarray(position, dtype=float))
                except ValueError as exc:
                    raise InputError(("moved", index), str(exc)) from None
            return belief, s.put_map(scenario_id, belief.layers, belief.peaks)
