"""Plans: ergodic plan jobs in the worker pool (submit, read, list, delete, wait), and greedy plans for the runs."""

from __future__ import annotations

import asyncio
import time
import uuid
from concurrent.futures import Future
from dataclasses import asdict
from typing import Any

import numpy as np

from mission_service import schemas
from mission_service.planning.optimizer import PlannerConfig
from mission_service.planning.windows import FORECAST_SCHEDULE, horizon_windows
from mission_service.service.context import ServiceContext, frame_on_grid, load_map, nearest_frame
from mission_service.service.errors import InputError, NotFound
from mission_service.service.scenario_spec import ScenarioSpec
from mission_service.service.storage import PlanRow, Session, frame_key
from mission_service.service.tasks import greedy_job, solve_plan
from mission_service.service.workers import JobError
from sim.forecast import SmokeForecast

FINISHED = ("succeeded", "failed")


def plan_event(plan: PlanRow) -> dict:
    """The :class:`~mission_service.schemas.PlanEvent` fields of a plan's current state."""
    result = plan.result or {}
    return {
        "plan_id": plan.id,
        "status": plan.status,
        "stage": plan.stage,
        "error": plan.error,
        "ergodic_metric_unit": result.get("ergodic_metric_unit"),
        "iterations": result.get("iterations"),
    }


def _window_frames(
    s: Session, scenario_id: str, t: float, horizon: int, count: int, shape: tuple[int, int]
) -> dict[str, np.ndarray] | None:
    """The windows of a plan at ``t`` s (a step a second): ``starts`` (W,) and ``densities``
    (W, M, ny, nx), the forecast's and its members' frames nearest each window's middle, on the
    map grid; None without a forecast."""
    forecast = s.get_forecast(scenario_id)
    if forecast is None or not forecast.times:
        return None
    starts, mids = horizon_windows(horizon, count)
    densities = np.empty((len(mids), 1 + forecast.members, *shape))
    for w, mid in enumerate(mids):
        index = nearest_frame(forecast.times, t + mid)
        for member in range(1 + forecast.members):
            frame = s.get_array(scenario_id, frame_key(index, member))
            if frame is None:
                return None
            if frame.shape != shape:
                one = SmokeForecast(density=frame[None], times=np.array([0.0]), extent=forecast.extent)
                frame = one.resampled(shape).density[0]
            densities[w, member] = frame
    return {"starts": starts, "densities": densities}


class Plans:
    """The plans resource; each state change is published on the context's event hub (topic: the plan id)."""

    def __init__(self, ctx: ServiceContext) -> None:
        self._ctx = ctx

    def _publish(self, plan: PlanRow) -> None:
        self._ctx.events.publish(plan.id, plan.status, plan_event(plan))

    def submit(self, body: schemas.PlanCreate) -> PlanRow:
        """Queue a plan job: the EID at ``body.t`` on the current V, then the ergodic planner."""
        scenario_id = str(body.scenario_id)
        with self._ctx.storage.session() as s:
            row = s.get_scenario(scenario_id)
            if row is None:
                raise NotFound(f"scenario_id: no scenario {scenario_id}")
            spec = ScenarioSpec.from_stored(row.spec)
            extent = spec.extent
            starts = np.asarray(body.starts, dtype=float) if body.starts is not None else spec.starts
            for i, (x, y) in enumerate(starts):
                if not (0 <= x <= extent[0] and 0 <= y <= extent[1]):
                    raise InputError(("body", "starts", i), f"({x:g}, {y:g}) lies outside the space {list(extent)}")
            # a plan on the forecast's windows is ergodic-forecast's, solved on its schedule
            schedule: dict[str, Any] = dict(FORECAST_SCHEDULE) if body.forecast_windows is not None else {}
            try:
                config = PlannerConfig(
                    horizon=body.horizon,
                    n_modes=body.modes,
                    max_step=body.max_step_m,
                    dynamics=body.dynamics,
                    control_weight=body.control_weight,
                    max_iter=body.max_iter,
                    **schedule,
                )
            except ValueError as exc:
                raise InputError(("body",), str(exc)) from None
            belief, _ = load_map(s, scenario_id)
            density, frame_time = frame_on_grid(s, scenario_id, body.t, belief.shape)
            windows = None
            if body.forecast_windows is not None:
                windows = _window_frames(s, scenario_id, body.t, body.horizon, body.forecast_windows, belief.shape)
            plan_id = str(uuid.uuid4())
            plan = s.insert_plan(plan_id, scenario_id, body.model_dump(mode="json"))
        payload = {
            "v": belief.values,
            "density": density,
            "frame_time_s": frame_time,
            "windows": windows,
            "method": body.eid,
            "starts": starts,
            "extent": extent,
            "config": asdict(config),
        }

        def on_event(event: dict) -> None:
            self._ctx.updates.submit(self._progress, plan_id, event)

        try:
            future = self._ctx.pool.submit(solve_plan, payload, job_id=plan_id, on_event=on_event)
        except JobError as exc:
            with self._ctx.storage.session() as s:
                s.update_plan(plan_id, status="failed", error=str(exc), finished_at=time.time())
            raise
        future.add_done_callback(lambda f: self._ctx.updates.submit(self._done, plan_id, f))
        self._publish(plan)
        return plan

    def _progress(self, plan_id: str, event: dict) -> None:
        with self._ctx.storage.session() as s:
            plan = s.get_plan(plan_id)
            if plan is None or plan.finished:
                return
            fields: dict[str, Any] = {"status": "running", "stage": event.get("stage")}
            if plan.started_at is None:
                fields["started_at"] = time.time()
            plan = s.update_plan(plan_id, **fields)
        if plan is not None:
            self._publish(plan)

    def _done(self, plan_id: str, future: Future) -> None:
        exc = future.exception()
        now = time.time()
        with self._ctx.storage.session() as s:
            if exc is None:
                plan = s.update_plan(plan_id, status="succeeded", stage=None, result=future.result(), finished_at=now)
            else:
                plan = s.update_plan(plan_id, status="failed", stage=None, error=str(exc), finished_at=now)
        if plan is not None:
            self._publish(plan)

    def get(self, plan_id: str) -> PlanRow:
        with self._ctx.storage.session() as s:
            plan = s.get_plan(plan_id)
        if plan is None:
            raise NotFound(f"no plan {plan_id}")
        return plan

    def list(self, scenario_id: str | None, offset: int, limit: int) -> tuple[list[PlanRow], int]:
        with self._ctx.storage.session() as s:
            return s.list_plans(scenario_id, offset, limit)

    def delete(self, plan_id: str) -> None:
        """Delete a plan; a queued or running job is stopped."""
        with self._ctx.storage.session() as s:
            plan = s.get_plan(plan_id)
            if plan is None:
                raise NotFound(f"no plan {plan_id}")
            s.delete_plan(plan_id)
        if not plan.finished:
            self._ctx.pool.cancel(plan_id)

    async def wait(self, plan_id: str, timeout_s: float | None = None) -> PlanRow:
        """The plan once it has succeeded or failed (TimeoutError after ``timeout_s``)."""
        with self._ctx.events.subscribe(plan_id) as queue:
            async with asyncio.timeout(timeout_s):
                while True:
                    plan = await asyncio.to_thread(self.get, plan_id)
                    if plan.finished:
                        return plan
                    name, _ = await queue.get()
                    while name not in FINISHED:
                        name, _ = await queue.get()

    async def plan_from(
        self, scenario_id: str, positions: np.ndarray, t: float, *, timeout_s: float | None = None, **options: Any
    ) -> PlanRow:
        """Plan from the drones' current ``positions`` (N, 2) metres at time ``t`` s and wait for it.

        ``options`` are :class:`~mission_service.schemas.PlanCreate` fields (eid, horizon, modes, ...).
        """
        body = schemas.PlanCreate(
            scenario_id=uuid.UUID(scenario_id),
            t=t,
            starts=[[float(x), float(y)] for x, y in np.asarray(positions, float)],
            **options,
        )
        plan = await asyncio.to_thread(self.submit, body)
        return await self.wait(plan.id, timeout_s)

    async def greedy(
        self,
        eid: np.ndarray,
        starts: np.ndarray,
        extent: tuple[float, float],
        *,
        horizon: int,
        max_step: float,
        claim_radius: float,
    ) -> np.ndarray:
        """Greedy search plans (N, T, 2) metres on a normalised EID (ny, nx), solved in the worker pool."""
        payload = {
            "eid": eid,
            "starts": starts,
            "extent": extent,
            "horizon": horizon,
            "max_step": max_step,
            "claim_radius": claim_radius,
        }
        return np.asarray(await asyncio.wrap_future(self._ctx.pool.submit(greedy_job, payload)), dtype=float)
