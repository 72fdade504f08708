"""The runs of the service: create, read, stop, stream; resumed after a restart.

:class:`RunManager` keeps one :class:`~mission_service.runs.loop.RunLoop` per active run
and the fan-out of their events to the event streams. :func:`lifespan` is the app
extension (``create_app(..., lifespans=(lifespan,))``): it makes the manager, resumes
every run the storage holds as ``starting`` or ``running``, and on shutdown suspends the
active runs (their swarms stopped by pid, their state kept for the next start).
"""

from __future__ import annotations

import asyncio
import functools
import secrets
import shutil
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from mission_service.runs.config import SwarmSettings, WatchdogSettings, external_addresses
from mission_service.runs.loop import RunLoop
from mission_service.runs.progress import initial_progress, run_public
from mission_service.runs.store import UNFINISHED, RunRow, RunStore
from mission_service.runs.swarm_link import RUN_FILES
from mission_service.schemas.runs import TERMINAL, RunCreate
from mission_service.service import (
    Conflict,
    EventHub,
    InputError,
    MissionService,
    NotFound,
    ScenarioSpec,
)

STOP_TIMEOUT_S = 30.0


class RunManager:
    """Active runs and the stored ones; see the module docstring."""

    def __init__(self, service: MissionService, loop: asyncio.AbstractEventLoop) -> None:
        self.service = service
        self.store = RunStore(service.ctx.storage)
        self.events = EventHub()
        self.events.bind(loop)
        self.swarm = SwarmSettings()
        self.watchdog = WatchdogSettings()
        self._loops: dict[str, RunLoop] = {}

    async def resume(self) -> None:
        """Start a loop for every unfinished stored run (after a restart), once the run
        folders a killed service left behind are removed (each loop makes its own anew)."""
        await asyncio.to_thread(shutil.rmtree, self.service.settings.data_dir / RUN_FILES, True)
        for row in await asyncio.to_thread(self.store.list, UNFINISHED):
            try:
                spec = await asyncio.to_thread(self.service.scenarios.spec, row.scenario_id)
            except NotFound:
                continue
            self._start(row, spec)

    async def close(self) -> None:
        """Suspend every active run: it stays unfinished in storage and resumes on the next start."""
        await asyncio.gather(*(loop.stop("suspended") for loop in list(self._loops.values())))

    def _start(self, row: RunRow, spec: ScenarioSpec) -> None:
        """Start the loop of a stored run."""
        self._loops[row.id] = RunLoop(
            self.service,
            self.store,
            row,
            spec,
            publish=functools.partial(self.events.publish, row.id),
            on_end=functools.partial(self._loops.pop, row.id, None),
            zenoh_config=self.swarm.zenoh_config,
            mavlink_key_file=self.swarm.mavlink_key_file,
            world_key_file=self.swarm.world_key_file,
            watchdog=self.watchdog,
        )

    # -- the API ------------------------------------------------------------------------

    async def create(self, body: RunCreate) -> dict:
        """Store a run and start its loop; returns its public fields (state ``starting``)."""
        scenario_id = str(body.scenario_id)
        try:
            spec = await asyncio.to_thread(self.service.scenarios.spec, scenario_id)
        except NotFound:
            raise NotFound(f"scenario_id: no scenario {scenario_id}") from None
        team = spec.n_drones
        drones = team if body.drones is None else body.drones
        if drones > team:
            raise InputError(("body", "drones"), f"the scenario has {team} drones, the run asks for {drones}")
        if any(loop.scenario_id == scenario_id for loop in self._loops.values()):
            raise Conflict(f"scenario {scenario_id} has a run in progress (its map is the run's belief)")
        request = body.model_dump(mode="json")
        request["drones"] = drones
        if body.forecast_error and body.swarm != "own":
            raise InputError(
                ("body", "forecast_error"), "a forecast error is for a swarm the run launches (swarm: own)"
            )
        if body.forecast_error and body.forecast_error_seed is None:
            request["forecast_error_seed"] = secrets.randbelow(2**32)
        elif not body.forecast_error:
            request["forecast_error_seed"] = None
        if body.swarm == "external":
            try:
                request.update(external_addresses(body, self.swarm))
            except ValueError as exc:
                raise InputError(("body", "swarm"), str(exc)) from None
        row = await asyncio.to_thread(
            self.store.insert, str(uuid.uuid4()), scenario_id, request, initial_progress(spec, drones)
        )
        self._start(row, spec)
        return run_public(row, spec)

    async def row(self, run_id: str) -> tuple[RunRow, ScenarioSpec]:
        """The run now (live when active) and its scenario's spec."""
        loop = self._loops.get(run_id)
        if loop is not None:
            return loop.snapshot(), loop.spec
        row = await asyncio.to_thread(self.store.get, run_id)
        if row is None:
            raise NotFound(f"no run {run_id}")
        return row, await asyncio.to_thread(self.service.scenarios.spec, row.scenario_id)

    async def get(self, run_id: str) -> dict:
        return run_public(*await self.row(run_id))

    async def list(self, offset: int = 0, limit: int | None = None) -> tuple[list[dict], int]:
        """A page of runs, oldest first: from the ``offset``-th, at most ``limit`` (None: all);
        and how many runs there are."""
        rows = await asyncio.to_thread(self.store.list)
        count = len(rows)
        specs: dict[str, ScenarioSpec] = {}
        out = []
        for row in rows[offset : None if limit is None else offset + limit]:
            loop = self._loops.get(row.id)
            if loop is not None:
                row = loop.snapshot()
            if row.scenario_id not in specs:
                specs[row.scenario_id] = await asyncio.to_thread(self.service.scenarios.spec, row.scenario_id)
            out.append(run_public(row, specs[row.scenario_id]))
        return out, count

    async def stop(self, run_id: str) -> dict:
        """Stop a run: its loop ends, the swarm it launched is stopped by pid; state ``stopped``."""
        loop = self._loops.get(run_id)
        if loop is None:
            row, _ = await self.row(run_id)
            raise Conflict(
                f"run {run_id} is {row.state} already"
                if row.state in TERMINAL
                else f"run {run_id} is not active in this service"
            )
        await asyncio.wait_for(loop.stop("stopped"), STOP_TIMEOUT_S)
        return await self.get(run_id)


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """The app extension: ``app.state.runs``, resumed runs, suspended on shutdown."""
    manager = RunManager(app.state.service, asyncio.get_running_loop())
    app.state.runs = manager
    await manager.resume()
    try:
        yield
    finally:
        await manager.close()
