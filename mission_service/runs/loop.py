"""One run's closed loop through the service: the paper's Algorithm 1 with real drones.

:class:`RunLoop` drives a run from its stored request to its end:

1. *Prepare*: the scenario's smoke forecast (simulated in the worker pool if it has
   none), the swarm (launched, or an external one connected), every drone up on Zenoh
   and MAVLink.
2. *Start*: plan from the drones' positions (the service's planner in its worker pool:
   :meth:`MissionService.plan_from` for the ergodic methods, lawnmower and greedy as
   the in-process loop runs them); every drone takes off where it stands, the world is
   launched (own swarm: sim time starts when the team is ready), and once all are at
   their altitude each drone's timed mission goes up (:mod:`mission_service.runs.missions`):
   run time 0 is when it is on board.
3. *Fly*: every 0.1 s wall, drain the ingest (exactly once by sequence numbers, malformed
   and out-of-order samples counted and dropped), bin the observations one per drone per
   step of 1 s (:mod:`mission_service.runs.steps`) and apply each closed step with the
   paper's rule V <- prod (1 - m w) V, then reset the peaks of the targets that moved.
   Every ``t_update_s`` (after that step's measurements), and at once when a drone's
   liveliness token goes or comes back, re-plan on the EID of the current map and forecast frame: a few
   seconds ahead (the re-plan latency seen so far, with a margin), from where each drone
   will be by then (its reported position moved along its plan); then
   :meth:`Vehicle.replace_mission` puts the rest of its old plan up to that point and the
   new plan on board, so it keeps its schedule.
4. *End* at ``t_final_s``: stored, streamed, the launched swarm stopped by pid.

Progress is stored (with the map, in one transaction) about every second, so a service
restart resumes the run: from the last stored step, with the map of that step, the lost
drones left out, an own swarm relaunched where its drones were. A drone is lost when its
liveliness token goes, or when it is alive but silent or frozen for the watchdog's bound
(:mod:`mission_service.runs.watchdog`); the drone's state says why (``lost_reason``). A
lost drone whose token comes back (its link was cut, the router restarted, the drone
restarted) flies in the run again. A run with no drone left waits the service's
``rejoin_grace_s`` (wall seconds, :attr:`~mission_service.core.config.Settings.rejoin_grace_s`)
for one to come back and fails after that. It never finishes without a drone: reaching
``t_final_s`` while every drone is lost, it waits for a re-join within the same grace (then
finishes) or fails, so that a run whose drones all vanished (its Zenoh link gone for good) is
not reported as a finished search. The run's folder (its swarm's truth and keys) is removed
when the run ends, and replaced when a restarted service resumes the run.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
import uuid
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from mission_service import schemas
from mission_service.planning.baselines import Lawnmower
from mission_service.planning.belief import UncertaintyMap
from mission_service.planning.episode import EpisodeConfig, method_eid
from mission_service.planning.optimizer import PlannerConfig
from mission_service.planning.windows import ENSEMBLE_SIZE, FORECAST_WINDOWS
from mission_service.runs.config import WatchdogSettings
from mission_service.runs.ingest import DroneJoined, DroneLost, ObservationIngest
from mission_service.runs.missions import MIN_SPEED_M_S, drone_altitude, timed_mission
from mission_service.runs.progress import INGEST_COUNTERS, OBSERVATION_COUNTERS, Track
from mission_service.runs.steps import Step, StepBinner
from mission_service.runs.store import RunRow, RunStore
from mission_service.runs.swarm_link import SwarmLink, run_folder, truth_for
from mission_service.runs.watchdog import silence
from mission_service.schemas.runs import TERMINAL, RunCreate
from mission_service.service import MissionService, NotFound, ScenarioSpec
from protocols.mavlink import LinkTiming, Vehicle
from protocols.zenoh.messages import Observation, TargetMoved
from sim.forecast import SmokeForecast
from sim.forecast_error import ForecastError

log = logging.getLogger(__name__)

TICK_S = 0.1
"""Wall seconds between two passes of the loop."""
PROGRESS_EVERY_S = 0.5
"""Wall seconds between progress events."""
SAVE_EVERY_S = 1.0
"""Wall seconds between stored snapshots of the progress."""
UP_TIMEOUT_S = 60.0
"""Wall seconds the drones (and an external world) have to come up."""
PLAN_TIMEOUT_S = 180.0
FORECAST_FRAME_S = 5.0
"""Frame spacing of a forecast the run simulates for a scenario that has none."""
LATENCY_MARGIN = 1.25
"""Re-plans start the plan this many expected latencies ahead (plus a step)."""
URGENT = ("drone_lost", "drone_rejoined")
"""Re-plan reasons that outrank a periodic re-plan."""


class RunError(RuntimeError):
    """The run cannot go on; the message says why."""


class RunLoop:
    """The closed loop of one run; :meth:`task` is its asyncio task (see the module docstring).

    Parameters
    ----------
    service : the service whose planner, maps and forecasts the run uses.
    store : the runs table, where the loop saves the run's progress (with the map).
    row : the stored run: a fresh one, or one to resume.
    spec : its scenario.
    publish : ``publish(name, data)`` sends one of the run's events to its subscribers.
    on_end : called once the loop has ended and everything it launched has stopped.
    zenoh_config : the Zenoh configuration file an external swarm's session starts from
        (:attr:`~mission_service.runs.config.SwarmSettings.zenoh_config`).
    mavlink_key_file : the MAVLink 2 signing key file of an external swarm's autopilots
        (:attr:`~mission_service.runs.config.SwarmSettings.mavlink_key_file`); an own swarm
        gets a key of its own.
    world_key_file : the key an external swarm's world seals its clock and target events
        with (:attr:`~mission_service.runs.config.SwarmSettings.world_key_file`).
    watchdog : when an alive drone counts as silent or frozen (default: from the environment).
    """

    def __init__(
        self,
        service: MissionService,
        store: RunStore,
        row: RunRow,
        spec: ScenarioSpec,
        *,
        publish: Callable[[str, dict], None],
        on_end: Callable[[], object],
        zenoh_config: Path | None = None,
        mavlink_key_file: Path | None = None,
        world_key_file: Path | None = None,
        watchdog: WatchdogSettings | None = None,
    ) -> None:
        self.service = service
        self.store = store
        self.publish = publish
        self.on_end = on_end
        self.zenoh_config = zenoh_config
        self.mavlink_key_file = mavlink_key_file
        self.world_key_file = world_key_file
        self.watchdog = watchdog if watchdog is not None else WatchdogSettings()
        self.id = row.id
        self.scenario_id = row.scenario_id
        self.request = RunCreate(**row.request)
        self.spec = spec
        # a resumed run is starting again until its plans are back on board (then running)
        self.state = "starting" if row.state == "running" else row.state
        self.error = row.error
        self.created_at = row.created_at
        self.updated_at = row.updated_at
        p = row.progress
        self.n_drones = len(p["drones"])
        self.n_steps = math.floor(self.request.t_final_s + 1e-9)
        self.t_update = max(1, round(self.request.t_update_s))
        self.extent = spec.extent
        self.home = spec.home
        self.sensor = spec.sensor
        self.max_step = PlannerConfig(horizon=self.request.horizon).step_bound(self.extent)
        self.tracks = [Track.load(d) for d in p["drones"]]
        # run time at the start of this session of the run: a resumed run goes on from its last
        # stored step; t0 is the swarm's clock at that run time, once the plans are on board
        self.base = float(p["step"])
        self.t0: float | None = None
        self.totals: list[tuple[float, float]] = [tuple(t) for t in p["totals"]]
        self.initial: float | None = p["initial_uncertainty"]
        self.replans = p["replans"]
        self.failed_replans = p["failed_replans"]
        self.targets: dict[str, list[float]] = dict(p["targets"])
        self.latency_s: float | None = p["latency_s"]
        self.timings: list[dict] = list(p["replan_timings"])
        self.counts_base = {name: p["observations"].get(name, 0) for name in OBSERVATION_COUNTERS}
        self.measurements = self.counts_base["measurements"]
        self.applied = self.counts_base["applied"]
        self.binner = StepBinner(lag_s=max(1.0, 0.3 * self.request.speedup), first=p["step"] + 1)
        self.binner.late = self.counts_base["late"]
        self.sim_time = float(p["sim_time_s"])
        self.belief: UncertaintyMap | None = None
        self.lawnmower = Lawnmower.build(
            spec.starts[: self.n_drones], self.extent, self.max_step, lane_spacing=2.0 * self.sensor.radius
        )
        self.link: SwarmLink | None = None
        self._swarm_info: dict = dict(p["swarm"])
        self._executor = ThreadPoolExecutor(self.n_drones + 2, thread_name_prefix=f"run-{self.id[:8]}")
        self._save_lock = asyncio.Lock()
        self._pending: str | None = None
        self._replanning: asyncio.Task | None = None
        self._ending: str | None = None
        self._fatal: BaseException | None = None
        self._none_since: float | None = None
        self._flying_since: dict[int, float] = {}
        self.task: asyncio.Task = asyncio.get_running_loop().create_task(self._main(), name=f"run-{self.id}")

    # -- public -------------------------------------------------------------------------

    def snapshot(self) -> RunRow:
        """The run as it is now, as a row."""
        return RunRow(
            self.id,
            self.scenario_id,
            self.state,
            self.request.model_dump(mode="json"),
            self._progress(),
            self.error,
            self.created_at,
            self.updated_at,
        )

    async def stop(self, reason: str) -> None:
        """End the loop: ``"stopped"`` (a user's stop: the run ends) or ``"suspended"`` (the
        service shuts down: the run stays unfinished in storage, to resume). A run that has
        already ended is not interrupted: its teardown (the swarm stopped, its folder removed)
        is waited for."""
        if self._ending is None and self.state not in TERMINAL:
            self._ending = reason
            self.task.cancel()
        await asyncio.shield(self.task)

    # -- the life of the run ------------------------------------------------------------

    async def _main(self) -> None:
        try:
            await self._prepare()
            await self._start_flight()
            await self._fly()
            await self._end("finished", None)
        except asyncio.CancelledError:
            if self._ending == "stopped":
                await self._end("stopped", None)
            else:
                await self._save()
        except Exception as exc:  # the run failed: say why, in the run
            log.exception("run %s failed", self.id)
            await self._end("failed", str(exc) or type(exc).__name__)
        finally:
            await self._teardown()
            if self.state in TERMINAL:  # announced once everything it launched has stopped
                self.publish(self.state, {"state": self.state, "error": self.error})
            self.on_end()

    async def _end(self, state: str, error: str | None) -> None:
        self.state, self.error = state, error
        await self._save()

    async def _teardown(self) -> None:
        if self._replanning is not None:
            self._replanning.cancel()
        link = self.link
        if link is not None:
            if link.mode == "external" and self.state in ("finished", "stopped"):
                await self._each(lambda v: v.return_to_launch(), timeout_s=5.0)
            await asyncio.to_thread(link.close)
        self._executor.shutdown(wait=False, cancel_futures=True)

    # -- prepare ------------------------------------------------------------------------

    async def _forecast(self) -> SmokeForecast:
        """The smoke the run's own swarm flies in: the scenario's forecast (simulated first if missing,
        with the members ``ergodic-forecast`` weighs), or the truth it gets wrong with a forecast error."""
        try:
            forecast = await asyncio.to_thread(self.service.forecasts.get, self.scenario_id)
        except NotFound:
            duration = float(self.request.t_final_s)
            frames = max(2, min(schemas.MAX_FRAMES, int(duration // FORECAST_FRAME_S) + 1))
            ensemble = ENSEMBLE_SIZE if self.request.method == "ergodic-forecast" else 0
            body = schemas.ForecastSimulate(duration_s=duration, n_frames=frames, ensemble=ensemble)
            forecast = await asyncio.to_thread(self.service.forecasts.simulate, self.scenario_id, body)
        while forecast.status == "running":
            await asyncio.sleep(0.2)
            forecast = await asyncio.to_thread(self.service.forecasts.get, self.scenario_id)
        if forecast.status != "ready":
            raise RunError(f"the scenario's smoke forecast failed: {forecast.error}")
        seed = self.request.forecast_error_seed
        if self.request.swarm != "own" or seed is None:
            return (await asyncio.to_thread(self.service.forecasts.frames, self.scenario_id))[0]
        perturbation = ForecastError().draw(self.spec.fires, seed)
        job = await asyncio.to_thread(self.service.forecasts.truth, self.scenario_id, perturbation)
        result = await asyncio.wrap_future(job)
        return SmokeForecast(density=result["density"], times=result["times"], extent=result["extent"])

    async def _prepare(self) -> None:
        belief, _ = await asyncio.to_thread(self.service.maps.get, self.scenario_id)
        self.belief = belief
        if self.initial is None:
            self.initial = belief.total()
            self.totals = [(0.0, self.initial)]
        forecast = await self._forecast()
        active = self._active()
        if not active:
            raise RunError("every drone of the run was lost")
        r = self.request
        key = uuid.UUID(self.id).hex if r.swarm == "own" else r.zenoh_scenario
        assert key is not None
        self.link = link = SwarmLink(
            self.n_drones,
            active,
            key,
            LinkTiming(
                timeout_s=self.service.settings.mavlink_timeout_s, retries=self.service.settings.mavlink_retries
            ),
            workdir=run_folder(self.service.settings.data_dir, self.id),
            extent=(float(self.extent[0]), float(self.extent[1])),
        )
        if r.swarm == "own":
            starts = np.array([t.position for t in self.tracks], dtype=float)
            targets = np.array([self.targets.get(str(i), t.position) for i, t in enumerate(self.spec.targets)])
            truth = truth_for(self.spec, starts, targets, forecast, self.base)
            await asyncio.to_thread(
                link.launch, truth, speedup=r.speedup, home=self.home, sensor_radius_m=self.sensor.radius
            )
        else:
            assert r.zenoh is not None and r.mavlink_host is not None and r.mavlink_base_port is not None
            await asyncio.to_thread(
                link.connect,
                r.zenoh,
                r.mavlink_host,
                r.mavlink_base_port,
                self.zenoh_config,
                self.mavlink_key_file,
                self.world_key_file,
            )
        self._swarm_info = {
            "mode": link.mode,
            "zenoh": link.endpoint,
            "zenoh_scenario": key,
            "mavlink_host": link.mavlink_host,
            "mavlink_base_port": link.mavlink_base_port,
            "pids": link.pids,
        }
        ingest = self._ingest()
        if not await asyncio.to_thread(ingest.wait, lambda i: set(active) <= i.alive(), UP_TIMEOUT_S):
            raise RunError(f"drones {sorted(set(active) - ingest.alive())} did not come up on Zenoh")
        await self._each(lambda v: v.wait_heartbeat(UP_TIMEOUT_S), timeout_s=UP_TIMEOUT_S + 5)
        if r.swarm == "external":
            ready = await asyncio.to_thread(
                ingest.wait,
                lambda i: i.clock is not None and all(i.drones()[d].telemetry is not None for d in active),
                UP_TIMEOUT_S,
            )
            if not ready:
                raise RunError("the external swarm sends no clock or telemetry")
            self._refresh()

    # -- start --------------------------------------------------------------------------

    async def _start_flight(self) -> None:
        """Plan, take off (a take-off and a loiter where each drone stands), then, all at their
        altitude, upload the plans: run time ``base`` is when they start flying them.

        A drone lost meanwhile (its token gone: killed, cut off, the router restarting) is left
        out and left to the events (lost, then back in the run if it re-joins). When every drone
        was lost before its plan was on board, the start waits for one to come back (the
        service's ``rejoin_grace_s``) and is made again with the drones then alive."""
        while not await self._try_start():
            grace = self.service.settings.rejoin_grace_s
            log.warning("run %s: every drone was lost while the run started; waiting %g s for one", self.id, grace)
            if not await asyncio.to_thread(self._ingest().wait, self._any_alive(set(self._active())), grace):
                raise RunError(
                    f"every drone of the run was lost while it started, and none came back within {grace:g} s"
                )

    @staticmethod
    def _any_alive(team: set[int]) -> Callable[[ObservationIngest], bool]:
        """An ingest predicate: a drone of ``team`` has its token up."""
        return lambda ingest: bool(team & ingest.alive())

    async def _try_start(self) -> bool:
        """One start of the drones alive now (see :meth:`_start_flight`); whether one got its plan."""
        began = time.perf_counter()
        ingest = self._ingest()

        def alive(ids: list[int]) -> list[int]:
            up = ingest.alive()
            return [i for i in ids if i in up]

        active = alive(self._active())
        if not active:
            return False
        starts = np.array([self._track(i).position for i in active], dtype=float)
        trajectories = await self._plan(starts, self.base, active)
        planned = time.perf_counter()
        rows = {i: j for j, i in enumerate(active)}
        staging = {
            i: timed_mission(trajectories[rows[i]][:1], self.home, altitude_m=drone_altitude(i), takeoff=True)
            for i in active
        }
        self._raise_failures(
            await self._each(lambda v: v.upload_mission(staging[v.system_id - 1]), timeout_s=60.0, only=alive(active)),
            "uploading the take-off",
        )
        if self.link is not None and self.link.mode == "own" and "world" not in self.link.pids:
            await asyncio.to_thread(self.link.start_world)
            if not await asyncio.to_thread(ingest.wait, lambda i: i.clock is not None, UP_TIMEOUT_S):
                raise RunError("the world's clock did not start")
        self._raise_failures(await self._each(lambda v: v.arm(), timeout_s=30.0, only=alive(active)), "arming")
        self._raise_failures(
            await self._each(lambda v: v.start_mission(), timeout_s=30.0, only=alive(active)), "taking off"
        )

        def climbed(vehicle: Vehicle) -> bool:
            altitude = drone_altitude(vehicle.system_id - 1) - 0.1
            return vehicle.position is not None and vehicle.position.relative_altitude_m >= altitude

        self._raise_failures(
            await self._each(
                lambda v: v.wait_until(climbed, UP_TIMEOUT_S, "its altitude"),
                timeout_s=UP_TIMEOUT_S + 5,
                only=alive(active),
            ),
            "climbing",
        )
        missions = {i: timed_mission(trajectories[rows[i]], self.home, altitude_m=drone_altitude(i)) for i in active}
        started: dict[int, float] = {}

        def upload(vehicle: Vehicle) -> None:
            vehicle.upload_mission(missions[vehicle.system_id - 1])
            now = ingest.sim_time_s()
            assert now is not None  # the world's clock was heard before the take-off
            started[vehicle.system_id - 1] = now

        uploading = time.perf_counter()
        self._raise_failures(await self._each(upload, timeout_s=60.0, only=alive(active)), "uploading the plan")
        if not started:  # every drone was lost on the way: no plan is on board, no run time 0
            return False
        self.t0 = float(np.mean(list(started.values())))
        self._swarm_info["pids"] = self.link.pids if self.link is not None else {}
        self.state = "running"
        for i, clock in started.items():
            self._track(i).plan, self._track(i).plan_origin = trajectories[rows[i]], self._run_time(clock)
        self._adopt(
            "start",
            self.base,
            {i: trajectories[rows[i]] for i in started},
            plan_s=planned - began,
            upload_s=time.perf_counter() - uploading,
        )
        await self._save()
        return True

    @staticmethod
    def _raise_failures(results: dict[int, str | None], what: str) -> None:
        failed = {i: e for i, e in results.items() if e is not None}
        if failed:
            raise RunError(f"{what} failed: " + "; ".join(f"drone {i}: {e}" for i, e in sorted(failed.items())))

    # -- fly ----------------------------------------------------------------------------

    async def _fly(self) -> None:
        last_progress = last_save = time.monotonic()
        ended = False  # the last step is applied: the run finishes once a drone is in it
        while True:
            await asyncio.sleep(TICK_S)
            self._take_events()
            self._refresh()
            self._watch()
            now = self._now()
            self.sim_time = min(max(now, self.sim_time), float(self.n_steps))
            expecting = [t.id for t in self.tracks if t.state == "flying"]
            while not ended and (step := self.binner.close_next(now, expecting)) is not None:
                self._apply(step)
                if step.index >= self.n_steps:
                    self.sim_time, ended = float(self.n_steps), True
                elif step.index % self.t_update == 0:
                    self._want("period")
            if ended and self._active():
                return
            if ended:
                self._pending = None  # nothing left to plan; only a re-join (or the grace) ends it
            elif self._pending is not None and self._replanning is None:
                reason, self._pending = self._pending, None
                self._replanning = asyncio.get_running_loop().create_task(self._replan(reason))
                self._replanning.add_done_callback(self._replanned)
            self._check_swarm()
            wall = time.monotonic()
            if wall - last_progress >= PROGRESS_EVERY_S:
                last_progress = wall
                self.publish(
                    "progress",
                    {
                        "sim_time_s": self.sim_time,
                        "total_uncertainty": self.totals[-1][1],
                        "drones": [{"id": t.id, "state": t.state, "position": t.position} for t in self.tracks],
                    },
                )
            if wall - last_save >= SAVE_EVERY_S:
                last_save = wall
                await self._save()

    def _replanned(self, task: asyncio.Task) -> None:
        self._replanning = None
        if not task.cancelled() and task.exception() is not None:
            self._fatal = task.exception()

    def _check_swarm(self) -> None:
        if self._fatal is not None:
            raise self._fatal
        if self._active():
            self._none_since = None
        elif self._none_since is None:
            self._none_since = time.monotonic()
        elif time.monotonic() - self._none_since > (grace := self.service.settings.rejoin_grace_s):
            raise RunError(f"every drone of the run was lost, and none came back within {grace:g} s")
        if self.link is not None and "world" in self.link.exited():
            raise RunError(f"the swarm's world process exited (status {self.link.exited()['world']})")

    def _take_events(self) -> None:
        for event in self._ingest().drain():
            if isinstance(event, Observation):
                self.applied += 1
                self._track(event.drone_id).took(event.boot, event.seq)
                t = self._run_time(event.sim_time_s)
                if self.t0 is not None and t > self.base:  # not what drones saw before this session began
                    self.binner.add(event.drone_id, t, (event.x_m, event.y_m), event.visibility)
            elif isinstance(event, TargetMoved):
                self.binner.add_move(self._run_time(event.sim_time_s), event.target_id, (event.x_m, event.y_m))
            elif isinstance(event, DroneLost):
                track = self._track(event.drone_id)
                if track.state != "lost":
                    log.warning("run %s: drone %d lost (%s)", self.id, track.id, event.reason)
                    track.state, track.plan, track.lost_reason = "lost", None, event.reason
                    self.publish("drone_lost", {"id": track.id, "sim_time_s": self._now(), "reason": event.reason})
                    self._want("drone_lost")
            elif isinstance(event, DroneJoined):
                track = self._track(event.drone_id)
                if track.state == "lost" and self.link is not None and self.link.station is not None:
                    log.warning("run %s: drone %d back (its Zenoh liveliness token came back)", self.id, track.id)
                    self.link.add_vehicle(track.id)
                    track.state, track.lost_reason = "starting", None  # flying again once its telemetry says so
                    self.publish("drone_rejoined", {"id": track.id, "sim_time_s": self._now()})
                    self._want("drone_rejoined")

    def _refresh(self) -> None:
        """Positions, battery and state of the drones from their telemetry."""
        drones = self._ingest().drones()
        for track in self.tracks:
            seen = drones.get(track.id)
            if track.state == "lost" or seen is None or seen.telemetry is None:
                continue
            tel = seen.telemetry
            track.position, track.position_t = (tel.x_m, tel.y_m), self._run_time(tel.sim_time_s)
            track.battery_pct, track.airborne = tel.battery_pct, not tel.landed
            if track.airborne:
                if track.state != "flying":
                    self._flying_since[track.id] = time.monotonic()
                track.flown, track.state = True, "flying"
            else:
                track.state = "landed" if track.flown else "starting"

    def _watch(self) -> None:
        """Give up on the flying drones that are alive but silent or frozen (:mod:`~mission_service.runs.watchdog`):
        each is lost with its reason, as a drone whose token went."""
        ingest = self._ingest()
        seen = ingest.drones()
        wall = time.monotonic()
        bound = self.watchdog.wall_bound_s(self.request.speedup)
        now = self._now()
        for track in self.tracks:
            drone, since = seen.get(track.id), self._flying_since.get(track.id)
            if track.state != "flying" or drone is None or not drone.alive or since is None:
                continue
            ahead, before = track.at(now), track.at(now - bound * self.request.speedup)
            moved = float(np.hypot(*(ahead - before))) if ahead is not None and before is not None else 0.0
            reason = silence(
                drone, now=wall, since=since, bound_s=bound, plan_moved_m=moved, plan_moves_m=self.watchdog.plan_moves_m
            )
            if reason is not None and ingest.mark_lost(track.id, reason):
                log.warning("run %s: drone %d lost: %s", self.id, track.id, reason)

    def _apply(self, step: Step) -> None:
        """A closed step: its measurements, then the targets that moved, then the total."""
        assert self.belief is not None
        if step.measurements:
            positions = np.array([p for p, _ in step.measurements.values()], dtype=float)
            visibility = np.array([m for _, m in step.measurements.values()], dtype=float)
            self.belief.apply_factor(
                self.sensor.measurement_factor(positions, visibility, self.extent, self.belief.shape)
            )
            self.measurements += len(step.measurements)
        for target_id, position in step.moves:
            if 0 <= target_id < len(self.belief.peaks):
                self.belief.reset_peak(target_id, np.asarray(position, dtype=float))
                self.targets[str(target_id)] = [float(position[0]), float(position[1])]
        self.totals.append((float(step.index), self.belief.total()))
        for track in self.tracks:
            where = step.measurements.get(track.id, (track.position if track.flown else None, None))[0]
            if track.state != "lost" and where is not None:
                track.trail.append((float(where[0]), float(where[1])))

    # -- re-plans -----------------------------------------------------------------------

    def _want(self, reason: str) -> None:
        """Ask for a re-plan; a lost or rejoined drone's outranks a periodic one."""
        if self._pending not in URGENT:
            self._pending = reason

    async def _replan(self, reason: str) -> None:
        """Re-plan the active drones and replace their missions in flight.

        The plan starts ``lead`` s ahead (the expected latency, with a margin, on a step),
        where each drone will be by then; the new mission first flies the rest of the old
        plan up to that point, then the new one, so the drone keeps its schedule.
        """
        began = time.perf_counter()
        active = self._active()
        if not active:
            return
        speedup = self.request.speedup
        expected = self.latency_s if self.latency_s is not None else 1.0
        lead = min(math.ceil(LATENCY_MARGIN * expected * speedup) + 1.0, self.request.horizon - 1.0)
        start_t = float(math.ceil(self._now() + lead))  # on a step, as the in-process loop's plans
        starts = np.array([self._predict(self._track(i), start_t) for i in active], dtype=float)
        await self._save()
        try:
            trajectories = await self._plan(starts, start_t, active)
        except Exception as exc:  # a failed re-plan: the team flies on along its plans
            log.warning("run %s: re-plan (%s) failed: %s", self.id, reason, exc)
            self.failed_replans += 1
            return
        planned = time.perf_counter()
        rows = {i: j for j, i in enumerate(active)}
        active = [i for i in active if self._track(i).state != "lost"]
        uploads = [t["upload_s"] for t in self.timings if t["reason"] != "start"]
        switch_t = math.ceil(self._now() + LATENCY_MARGIN * (uploads[-1] if uploads else 0.1) * speedup + 0.5)
        paths = {i: self._spliced(self._track(i), trajectories[rows[i]], switch_t, start_t) for i in active}
        missions = {
            i: timed_mission(path, self.home, altitude_m=drone_altitude(i), approach_speed_m_s=approach)
            for i, (path, _, approach) in paths.items()
        }
        results = await self._each(
            lambda v: v.replace_mission(missions[v.system_id - 1], 0),
            timeout_s=self.service.settings.upload_timeout_s,
            only=active,
        )
        uploaded = [i for i in active if results.get(i, "lost") is None]
        for i, error in results.items():
            if error is not None:
                log.warning("run %s: drone %d kept its mission: %s", self.id, i, error)
        done = time.perf_counter()
        for i in uploaded:
            path, origin, _ = paths[i]
            self._track(i).plan, self._track(i).plan_origin = path, origin
        self._adopt(
            reason,
            start_t,
            {i: trajectories[rows[i]] for i in uploaded},
            plan_s=planned - began,
            upload_s=done - planned,
        )

    def _spliced(
        self, track: Track, trajectory: np.ndarray, switch_t: float, start_t: float
    ) -> tuple[np.ndarray, float, float]:
        """(path, its origin, approach speed): the old plan from ``switch_t`` to ``start_t``, then ``trajectory``.

        The old plan's states are moved by the drone's offset from it (its reported position
        against where the plan had it then), as the new plan's start was predicted.
        """

        def planned(t: float) -> np.ndarray:
            state = track.at(t)
            assert state is not None  # only asked with an old plan (``times`` is empty without one)
            return state

        then = track.at(track.position_t if track.position_t is not None else start_t)
        offset = np.asarray(track.position, dtype=float) - then if then is not None else np.zeros(2)
        times = np.arange(switch_t, start_t) if track.plan is not None else np.zeros(0)
        lead_in = [np.clip(planned(t) + offset, 0.0, self.extent) for t in times]
        if lead_in:
            path = np.vstack([*lead_in, trajectory])
            approach = float(np.hypot(*(planned(switch_t) - planned(switch_t - 1))))
            origin = float(times[0])
        else:
            path = np.asarray(trajectory, dtype=float)
            approach = float(np.hypot(*(np.asarray(track.position, dtype=float) - path[0]))) / max(
                start_t - self._now(), 0.5
            )
            origin = start_t
        return path, origin, float(np.clip(approach, MIN_SPEED_M_S, self.max_step))

    def _adopt(
        self, reason: str, start_t: float, plans: dict[int, np.ndarray], *, plan_s: float, upload_s: float
    ) -> None:
        """A plan is on board: count it, learn the re-plan latency, announce it."""
        self.replans += 1
        if reason != "start":  # the start's upload (take-off and all) says little of a re-plan's
            latency = plan_s + upload_s
            self.latency_s = latency if self.latency_s is None else 0.5 * (self.latency_s + latency)
        elif self.latency_s is None:
            self.latency_s = plan_s
        self.timings.append(
            {
                "reason": reason,
                "sim_time_s": start_t,
                "plan_s": plan_s,
                "upload_s": upload_s,
                "total_s": plan_s + upload_s,
            }
        )
        self.publish(
            "replan",
            {
                "sim_time_s": start_t,
                "reason": reason,
                "plans": {str(i): np.asarray(p, dtype=float).tolist() for i, p in plans.items()},
            },
        )

    def _predict(self, track: Track, t: float) -> np.ndarray:
        """Where ``track`` will be at run time ``t``: its reported position moved along its plan."""
        position = np.asarray(track.position, dtype=float)
        ahead, then = track.at(t), track.at(track.position_t if track.position_t is not None else t)
        if ahead is not None and then is not None:
            position = position + ahead - then
        return np.clip(position, 0.0, self.extent)

    async def _plan(self, starts: np.ndarray, t: float, ids: list[int]) -> np.ndarray:
        """Plans (len(ids), T, 2) from ``starts`` at run time ``t`` with the run's method."""
        r = self.request
        starts = np.clip(starts, 0.0, self.extent)
        if r.method.startswith("ergodic-"):
            forecasting = r.method == "ergodic-forecast"
            episode = EpisodeConfig(method=r.method)
            options: dict[str, Any] = {
                "eid": method_eid(r.method),
                "horizon": r.horizon,
                "modes": r.modes or (episode.forecast_modes if forecasting else episode.planner.n_modes),
            }
            if forecasting:
                options |= {"forecast_windows": FORECAST_WINDOWS, "control_weight": episode.forecast_control_weight}
            plan = await self.service.plans.plan_from(
                self.scenario_id, starts, max(t, 0.0), timeout_s=PLAN_TIMEOUT_S, **options
            )
            if plan.status != "succeeded" or plan.result is None:
                raise RunError(f"plan {plan.id} failed: {plan.error}")
            return np.asarray(plan.result["trajectories"], dtype=float)
        if r.method == "lawnmower":
            return self.lawnmower.plan(round(t), r.horizon)[ids]
        eid = await asyncio.to_thread(
            self.service.eids.compute, self.scenario_id, "shannon", max(t, 0.0), normalised=True
        )
        return await self.service.plans.greedy(
            eid.values, starts, self.extent, horizon=r.horizon, max_step=self.max_step, claim_radius=self.sensor.reach
        )

    # -- helpers ------------------------------------------------------------------------

    def _ingest(self) -> ObservationIngest:
        assert self.link is not None and self.link.ingest is not None
        return self.link.ingest

    def _track(self, drone_id: int) -> Track:
        return self.tracks[drone_id]

    def _active(self) -> list[int]:
        return [t.id for t in self.tracks if t.state != "lost"]

    def _run_time(self, clock_s: float) -> float:
        """Run time of swarm clock time ``clock_s``."""
        return self.base if self.t0 is None else self.base + clock_s - self.t0

    def _now(self) -> float:
        clock = self._ingest().sim_time_s() if self.link is not None and self.link.ingest is not None else None
        return self.base if clock is None else self._run_time(clock)

    async def _each(self, call: Any, *, timeout_s: float, only: list[int] | None = None) -> dict[int, str | None]:
        """``call(vehicle)`` for every active drone side by side; per drone None or the error.

        A drone lost meanwhile is not waited for.
        """
        assert self.link is not None
        loop = asyncio.get_running_loop()
        ids = self._active() if only is None else only
        futures = {loop.run_in_executor(self._executor, call, self.link.vehicles[i]): i for i in ids}
        results: dict[int, str | None] = {}
        deadline = loop.time() + timeout_s
        pending = set(futures)
        while pending:
            done, pending = await asyncio.wait(pending, timeout=min(TICK_S, max(0.0, deadline - loop.time())))
            for future in done:
                exc = future.exception()
                results[futures[future]] = None if exc is None else (str(exc) or type(exc).__name__)
            if self.link.ingest is not None:
                lost = self.link.ingest.lost()
                pending = {f for f in pending if futures[f] not in lost}
            if loop.time() >= deadline:
                break
        for future in pending:
            results[futures[future]] = f"no answer within {timeout_s:g} s"
        return results

    def _progress(self) -> dict:
        stats = self.link.ingest.stats if self.link is not None and self.link.ingest is not None else None
        counts = {
            name: self.counts_base[name] + (getattr(stats, name) if stats is not None else 0)
            for name in INGEST_COUNTERS
        }
        return {
            "sim_time_s": self.sim_time,
            "step": self.binner.next - 1,
            "replans": self.replans,
            "failed_replans": self.failed_replans,
            "initial_uncertainty": self.initial,
            "totals": [list(t) for t in self.totals],
            "drones": [t.stored() for t in self.tracks],
            "targets": self.targets,
            "latency_s": self.latency_s,
            "replan_timings": self.timings,
            "observations": {
                "applied": self.applied,
                **counts,
                "measurements": self.measurements,
                "late": self.binner.late,
            },
            "swarm": {**self._swarm_info, "pids": self.link.pids if self.link is not None else {}},
        }

    async def _save(self) -> None:
        async with self._save_lock:
            progress = self._progress()
            belief = self.belief.copy() if self.belief is not None else None
            saved = await asyncio.to_thread(self.store.save, self.id, self.state, progress, self.error, belief=belief)
            self.updated_at = time.time()
        if not saved:
            raise RunError("the run or its scenario was deleted")
