"""The smoke forecast of a scenario: upload one, simulate one as a job, read it and its frames."""

from __future__ import annotations

import uuid
from concurrent.futures import Future

import numpy as np

from mission_service import schemas
from mission_service.service.arrays import ArrayLimits, read_npz
from mission_service.service.context import (
    ServiceContext,
    nearest_frame,
    require_scenario,
    require_spec,
)
from mission_service.service.errors import InputError, NotFound
from mission_service.service.storage import NOISE_FLOOR, ForecastRow, frame_key
from mission_service.service.tasks import simulate_smoke
from mission_service.service.workers import JobError
from sim.forecast import SmokeForecast
from sim.forecast_error import Perturbation


class Forecasts:
    """The smoke forecasts resource."""

    def __init__(self, ctx: ServiceContext) -> None:
        self._ctx = ctx

    def get(self, scenario_id: str) -> ForecastRow:
        with self._ctx.storage.session() as s:
            require_scenario(s, scenario_id)
            row = s.get_forecast(scenario_id)
        if row is None:
            raise NotFound(f"scenario {scenario_id} has no forecast")
        return row

    def upload(self, scenario_id: str, data: bytes) -> ForecastRow:
        """Replace the forecast with an ``.npz`` of ``density`` (T, ny, nx), ``times`` (T,) seconds and
        optionally ``extent`` (2,) metres; every header is checked before an array is read
        (:func:`~mission_service.service.arrays.read_npz`)."""
        loc = ("body", "file")
        with self._ctx.storage.session() as s:
            extent = require_spec(s, scenario_id).extent
        cells = self._ctx.settings.max_upload_cells
        side = (2, schemas.MAX_GRID_SIDE)
        members = {
            "density": ArrayLimits(((1, schemas.MAX_FRAMES), side, side), max_cells=cells, layout="(T, ny, nx)"),
            "times": ArrayLimits(((1, schemas.MAX_FRAMES),), max_cells=schemas.MAX_FRAMES, layout="(T,)"),
            "extent": ArrayLimits(((2, 2),), max_cells=2, layout="(Lx, Ly)"),
        }
        arrays = read_npz(data, loc, members, max_bytes=cells * 8 + 1_000_000, required=("density", "times"))
        density, times = arrays["density"], arrays["times"]
        if "extent" in arrays and not np.allclose(arrays["extent"].astype(float), extent):
            raise InputError(loc, f"extent {arrays['extent'].tolist()} differs from the scenario's {list(extent)}")
        if density.dtype not in (np.float32, np.float64):
            density = density.astype(float)
        try:
            forecast = SmokeForecast(density=density, times=times, extent=extent)
        except (ValueError, TypeError) as exc:
            raise InputError(loc, str(exc)) from None
        with self._ctx.storage.session() as s:
            s.put_forecast(scenario_id, forecast.density, forecast.times, extent, source="upload")
            row = s.get_forecast(scenario_id)
        if row is None:
            raise NotFound(f"no scenario {scenario_id}")
        return row

    def simulate(self, scenario_id: str, body: schemas.ForecastSimulate) -> ForecastRow:
        """Start simulating the scenario's smoke as a job; the forecast is ``running`` until it ends."""
        with self._ctx.storage.session() as s:
            spec = require_spec(s, scenario_id)
            noise = s.get_array(scenario_id, NOISE_FLOOR)
        assert noise is not None
        ny, nx = spec.shape
        if (1 + body.ensemble) * body.n_frames * ny * nx > self._ctx.settings.max_upload_cells:
            raise InputError(
                ("body", "n_frames"),
                f"(1 + ensemble) x n_frames x ny x nx must be at most {self._ctx.settings.max_upload_cells}",
            )
        times = np.linspace(0.0, body.duration_s, body.n_frames) if body.n_frames > 1 else np.array([body.duration_s])
        payload = {
            "scenario": spec.world(noise),
            "times": times,
            "grid": body.grid,
            "spin_up_s": body.spin_up_s,
            "seed": body.seed,
            "ensemble": body.ensemble,
        }
        job_id = str(uuid.uuid4())
        with self._ctx.storage.session() as s, s.transaction(immediate=True):
            require_scenario(s, scenario_id)
            s.start_forecast_job(scenario_id, job_id, spec.extent)
            forecast = s.get_forecast(scenario_id)
        try:
            future = self._ctx.pool.submit(simulate_smoke, payload, job_id=job_id)
        except JobError as exc:
            with self._ctx.storage.session() as s:
                s.fail_forecast_job(scenario_id, job_id, str(exc))
            raise
        simulation = body.model_dump(mode="json")
        future.add_done_callback(lambda f: self._ctx.updates.submit(self._done, scenario_id, job_id, f, simulation))
        assert forecast is not None
        return forecast

    def _done(self, scenario_id: str, job_id: str, future: Future, simulation: dict) -> None:
        with self._ctx.storage.session() as s:
            exc = future.exception()
            if exc is not None:
                s.fail_forecast_job(scenario_id, job_id, str(exc))
                return
            result = future.result()
            s.put_forecast(
                scenario_id,
                result["density"],
                result["times"],
                result["extent"],
                source="simulated",
                job_id=job_id,
                members=result["members"],
                simulation=simulation,
            )

    def frame(self, scenario_id: str, t: float) -> tuple[int, float, np.ndarray, ForecastRow]:
        """The forecast frame nearest ``t`` s: (index, its time, density (ny, nx), forecast)."""
        with self._ctx.storage.session() as s:
            require_scenario(s, scenario_id)
            forecast = s.get_forecast(scenario_id)
            if forecast is None or not forecast.times:
                raise NotFound(f"scenario {scenario_id} has no forecast frames")
            index = nearest_frame(forecast.times, t)
            density = s.get_array(scenario_id, frame_key(index))
        if density is None:
            raise NotFound(f"scenario {scenario_id} has no forecast frames")
        return index, forecast.times[index], density, forecast

    def frames(self, scenario_id: str) -> list[SmokeForecast]:
        """The whole ready forecast, then its perturbed members: each density (T, ny, nx) on its own
        grid and times (T,) s."""
        with self._ctx.storage.session() as s:
            require_scenario(s, scenario_id)
            forecast = s.get_forecast(scenario_id)
            if forecast is None or forecast.status != "ready" or not forecast.times:
                raise NotFound(f"scenario {scenario_id} has no ready forecast")
            members = [
                [s.get_array(scenario_id, frame_key(i, member)) for i in range(len(forecast.times))]
                for member in range(1 + forecast.members)
            ]
        out = []
        for frames in members:
            density = [d for d in frames if d is not None]
            if len(density) != len(forecast.times):
                raise NotFound(f"scenario {scenario_id} has no ready forecast")
            out.append(
                SmokeForecast(density=np.stack(density), times=np.asarray(forecast.times), extent=forecast.extent)
            )
        return out

    def truth(self, scenario_id: str, perturbation: Perturbation) -> Future:
        """Simulate the scenario's smoke as the stored simulated forecast was, with ``perturbation``
        applied: a job whose result is :func:`~mission_service.service.tasks.simulate_smoke`'s."""
        with self._ctx.storage.session() as s:
            spec = require_spec(s, scenario_id)
            noise = s.get_array(scenario_id, NOISE_FLOOR)
            forecast = s.get_forecast(scenario_id)
        if forecast is None or forecast.status != "ready" or forecast.simulation is None:
            raise InputError(
                ("body", "forecast_error"), "a forecast error needs the scenario's forecast simulated here"
            )
        assert noise is not None
        simulation = forecast.simulation
        payload = {
            "scenario": spec.world(noise),
            "times": np.asarray(forecast.times),
            "grid": simulation["grid"],
            "spin_up_s": simulation["spin_up_s"],
            "seed": simulation["seed"],
            "perturbation": perturbation,
        }
        return self._ctx.pool.submit(simulate_smoke, payload)
