"""The closed loop of a search (the paper's Algorithm 1), simulated in-process.

Time runs in steps of ``step_seconds`` from 0 to t_f. At each step every agent moves one
step along its plan and measures: V <- (1 - m w) V over its footprint w, with m the
visibility of the true smoke there and then. Moving targets move (once per t_u by default)
and their peak goes back to its initial height. Every t_u steps the EID is recomputed from V
and the smoke forecast of that time, and all agents re-plan from where they are. The
forecast the planner reads may differ from the truth the drones fly in
(:mod:`sim.forecast_error`); without one it is the truth itself.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal, get_args

import numpy as np

from mission_service.planning.baselines import Lawnmower, greedy_plan
from mission_service.planning.belief import UncertaintyMap, uncertainty_reduction_pct
from mission_service.planning.eid import EID_CUTOFF, ShannonOptions, compute_eid, normalise
from mission_service.planning.ergodic import (
    Basis,
    metric_from_coefficients,
    unit_metric,
)
from mission_service.planning.optimizer import (
    Plan,
    PlannerConfig,
    PlanningError,
    plan_ergodic,
    shift_plan,
)
from mission_service.planning.windows import (
    FORECAST_SCHEDULE,
    FORECAST_WINDOWS,
    Schedule,
    horizon_windows,
    window_targets,
)
from sim.forecast import SmokeForecast
from sim.sensor import Sensor
from sim.world import Scenario, move_targets, target_positions

Method = Literal["ergodic-baseline", "ergodic-mask", "ergodic-shannon", "ergodic-forecast", "lawnmower", "greedy"]
"""The search methods: the ergodic planner on each EID, on the forecast over its horizon, and the two baselines."""
METHODS: tuple[str, ...] = get_args(Method)
METHOD_LABELS: dict[str, str] = {
    "ergodic-baseline": "Ergodic, baseline EID",
    "ergodic-mask": "Ergodic, mask EID",
    "ergodic-shannon": "Ergodic, Shannon EID",
    "ergodic-forecast": "Ergodic on the smoke forecast",
    "lawnmower": "Lawnmower",
    "greedy": "Greedy",
}
"""What an operator reads for each method."""


def method_eid(method: str) -> str | None:
    """The EID ``method`` plans on: its own for the ergodic methods (Shannon, window by window, for
    ``ergodic-forecast``), Shannon for greedy, none for lawnmower."""
    if method in ("ergodic-forecast", "greedy"):
        return "shannon"
    if method.startswith("ergodic-"):
        return method.removeprefix("ergodic-")
    return None


@dataclass(frozen=True)
class EpisodeConfig:
    """Options of one search episode.

    Attributes
    ----------
    method : one of :data:`METHODS`.
    t_final : t_f, steps.
    t_update : t_u, steps between re-plans.
    step_seconds : sim seconds per step (the smoke forecast's clock).
    planner : ergodic planner options; its horizon and maximum step also bound the baselines.
    sensor : the drones' camera (footprint and measurement cutoff).
    eid_cutoff : cutoff density of the EIDs' sensor-performance map.
    greedy_eid : the EID greedy search climbs.
    shannon : options of :func:`mission_service.planning.eid.shannon_eid`.
    move_every : steps between the moving targets' chances to move; None: every ``t_update``
        (once per re-plan period, as the authors' code moves them); each chance moves a target
        with probability 0.5. No move follows the last step.
    forecast_windows : ``ergodic-forecast``: windows the horizon is cut into, each planned on
        the EID of the forecast of its own time.
    forecast_modes, forecast_control_weight : ``ergodic-forecast``'s K and R (its horizon and
        maximum step are ``planner``'s), chosen on the tuning maps (docs/experiments.md).
    forecast_schedule : ``ergodic-forecast``'s solve schedule (continuation stages and
        iterations), likewise.
    seed : seed of the targets' motion.
    """

    method: str = "ergodic-shannon"
    t_final: int = 100
    t_update: int = 20
    step_seconds: float = 1.0
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    sensor: Sensor = field(default_factory=Sensor)
    eid_cutoff: float = EID_CUTOFF
    greedy_eid: str = "shannon"
    shannon: ShannonOptions = field(default_factory=lambda: ShannonOptions())
    move_every: int | None = None
    forecast_windows: int = FORECAST_WINDOWS
    forecast_modes: int = 10
    forecast_control_weight: float = 1e-3
    forecast_schedule: Schedule = field(default_factory=lambda: Schedule(**FORECAST_SCHEDULE))
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.t_final < 1:
            raise ValueError(f"t_final must be at least 1 step, got {self.t_final}")
        if self.t_update < 1:
            raise ValueError(f"t_update must be at least 1 step, got {self.t_update}")
        if self.move_every is not None and self.move_every < 1:
            raise ValueError(f"move_every must be at least 1 step, got {self.move_every}")
        if self.step_seconds <= 0:
            raise ValueError(f"step_seconds must be positive, got {self.step_seconds}")

    @property
    def forecast_planner(self) -> PlannerConfig:
        """``ergodic-forecast``'s planner: ``planner`` with its own K, R and solve schedule."""
        return replace(
            self.planner,
            n_modes=self.forecast_modes,
            control_weight=self.forecast_control_weight,
            **self.forecast_schedule,
        )

    @property
    def eid_method(self) -> str:
        """The EID the method plans on (lawnmower's metric is measured against greedy's)."""
        if self.method == "ergodic-forecast":
            return "shannon"
        return self.method.removeprefix("ergodic-") if self.method.startswith("ergodic-") else self.greedy_eid


@dataclass
class EpisodeResult:
    """What an episode did, step by step.

    Attributes
    ----------
    method : the search method.
    times : (S + 1,) sim seconds of each record (step 0 is the start).
    total_uncertainty : (S + 1,) sum of V.
    ergodic_metric : (S + 1,) unit-square metric of the executed trajectories so far
        against the EID of the time.
    positions : (N, S + 1, 2) metres.
    final_map : (ny, nx) V at t_f.
    final_eid : (ny, nx) the last EID planned on (normalised).
    plans : per re-plan, (N, T, 2) the planned trajectories.
    iterations : per re-plan, solver iterations (ergodic methods; empty otherwise).
    replan_seconds : per re-plan, wall seconds.
    seconds : wall seconds of the whole episode.
    snapshots : (step, V (ny, nx), true smoke frame (ny, nx)) every ``snapshot_every`` steps,
        when asked for (for animations).
    failed_replans : (step, reason) of re-plans the solver failed; the team then flew on
        along the rest of its previous plan, as a real team would.
    detections : (P,) sim seconds at which each target was first found (its peak fallen
        below half the height it had when last drawn), NaN for a target never found.
    """

    method: str
    times: np.ndarray
    total_uncertainty: np.ndarray
    ergodic_metric: np.ndarray
    positions: np.ndarray
    final_map: np.ndarray
    final_eid: np.ndarray
    plans: list[np.ndarray]
    iterations: list[int]
    replan_seconds: list[float]
    seconds: float
    snapshots: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)
    failed_replans: list[tuple[int, str]] = field(default_factory=list)
    detections: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def uncertainty_reduction_pct(self) -> float:
        """(1 - sum V_final / sum V_initial) x 100."""
        return uncertainty_reduction_pct(float(self.total_uncertainty[0]), float(self.total_uncertainty[-1]))

    @property
    def mean_iterations(self) -> float | None:
        """Mean solver iterations per re-plan, or None for methods without a solver."""
        return float(np.mean(self.iterations)) if self.iterations else None


def run_episode(
    scenario: Scenario,
    smoke: SmokeForecast,
    config: EpisodeConfig = EpisodeConfig(),
    *,
    forecast: SmokeForecast | None = None,
    ensemble: Sequence[SmokeForecast] = (),
    on_step: Callable[[int], None] | None = None,
    snapshot_every: int = 0,
) -> EpisodeResult:
    """Run one search episode and record it.

    Parameters
    ----------
    scenario : the world: targets, drones' starts, the map grid.
    smoke : the true smoke on the scenario's grid (frames (T, ny, nx)); each measurement
        sees the frame of its own time (nearest frame).
    forecast : the smoke the planner reads at each re-plan (default: ``smoke``, a perfect
        forecast).
    ensemble : ``ergodic-forecast``: perturbed forecasts (the forecast's known error drawn
        again); the visibility it plans on is the mean over the forecast and these.
    config : method and loop options.
    on_step : called with each step number once it is done (for a progress bar).
    snapshot_every : keep V and the smoke frame every this many steps (0: never).
    """
    if smoke.shape != scenario.shape:
        smoke = smoke.resampled(scenario.shape)
    forecast = smoke if forecast is None else forecast
    members = [f if f.shape == scenario.shape else f.resampled(scenario.shape) for f in (forecast, *ensemble)]
    forecast = members[0]
    began = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    belief = UncertaintyMap.from_scenario(scenario)
    extent = scenario.extent
    planner = config.planner
    horizon = planner.horizon
    step = planner.step_bound(extent)
    basis = Basis(extent=extent, n_modes=planner.n_modes)
    moving = np.array([t.moving for t in scenario.targets], dtype=bool)
    targets = target_positions(scenario.targets)
    cell = min(scenario.cell_size)
    lawnmower = (
        Lawnmower.build(scenario.starts, extent, step, lane_spacing=2.0 * config.sensor.radius)
        if config.method == "lawnmower"
        else None
    )

    positions = scenario.starts.copy()
    n_steps = config.t_final
    move_every = config.move_every or config.t_update
    trail = np.empty((len(positions), n_steps + 1, 2))
    trail[:, 0] = positions
    totals = np.empty(n_steps + 1)
    metrics = np.empty(n_steps + 1)
    totals[0] = belief.total()
    drawn = belief.peak_heights()
    detections = np.full(len(drawn), np.nan)
    sums = np.zeros((planner.n_modes, planner.n_modes))
    plans: list[np.ndarray] = []
    iterations: list[int] = []
    replan_seconds: list[float] = []
    failures: list[tuple[int, str]] = []
    previous: Plan | None = None
    plan_start = 0
    route_step = 0  # lawnmower: how far along their routes (in steps) the agents are
    current: np.ndarray = np.empty(0)
    frame = forecast.frame(0.0)
    phi = np.empty(0)
    phik = np.empty(0)

    def replan(t: int) -> None:
        nonlocal previous, plan_start, route_step, current, frame, phi, phik
        frame = forecast.frame(t * config.step_seconds)
        eid = compute_eid(config.eid_method, belief.values, frame, cutoff=config.eid_cutoff, **config.shannon)
        phi = normalise(eid)
        phik = basis.distribution_coefficients(phi)
        tic = time.perf_counter()
        if config.method.startswith("ergodic-"):
            guess = None if previous is None else shift_plan(previous, t - plan_start, positions)
            target, windows, options = phi, None, planner
            if config.method == "ergodic-forecast":
                windows, target = _forecast_windows(belief.values, members, t, config)
                options = config.forecast_planner
            try:
                previous = plan_ergodic(target, positions, extent, options, initial_guess=guess, window_starts=windows)
            except PlanningError as exc:
                if guess is None:
                    raise
                assert previous is not None  # the guess was shifted from it
                failures.append((t, str(exc)))
                previous = replace(previous, trajectories=guess)
                current = guess
            else:
                current = previous.trajectories
                iterations.append(previous.iterations)
        elif lawnmower is not None:
            # agents stop at the end of a plan shorter than t_u, so continue from where
            # they are on their routes, not from step t (which would make them jump)
            route_step += min(t - plan_start, horizon - 1)
            current = lawnmower.plan(route_step, horizon)
        else:
            current = greedy_plan(phi, positions, extent, horizon, step, claim_radius=config.sensor.reach)
        replan_seconds.append(time.perf_counter() - tic)
        plans.append(current)
        plan_start = t

    replan(0)
    snapshots: list[tuple[int, np.ndarray, np.ndarray]] = []
    if snapshot_every:
        snapshots.append((0, belief.values, smoke.frame(0.0)))
    sums += basis.coefficients(positions) * len(positions)
    metrics[0] = unit_metric(metric_from_coefficients(sums / len(positions), phik, basis.weights), extent)

    for t in range(1, n_steps + 1):
        index = min(t - plan_start, current.shape[1] - 1)
        positions = current[:, index].copy()
        trail[:, t] = positions
        seen = smoke.frame(t * config.step_seconds)
        belief.apply_factor(config.sensor.observation_factor(positions, seen, extent))
        found = np.isnan(detections) & (belief.peak_heights() < 0.5 * drawn)
        detections[found] = t * config.step_seconds
        if moving.any() and t % move_every == 0 and t < n_steps:
            targets, moved = move_targets(targets, moving, extent, cell, rng)
            for i in np.flatnonzero(moved):
                belief.reset_peak(int(i), targets[i])
                drawn[i] = belief.layers[i].max()
        totals[t] = belief.total()
        if t % config.t_update == 0 and t < n_steps:
            replan(t)
        sums += basis.coefficients(positions) * len(positions)
        count = len(positions) * (t + 1)
        metrics[t] = unit_metric(metric_from_coefficients(sums / count, phik, basis.weights), extent)
        if snapshot_every and t % snapshot_every == 0:
            snapshots.append((t, belief.values, seen))
        if on_step is not None:
            on_step(t)

    return EpisodeResult(
        method=config.method,
        times=np.arange(n_steps + 1) * config.step_seconds,
        total_uncertainty=totals,
        ergodic_metric=metrics,
        positions=trail,
        final_map=belief.values,
        final_eid=phi,
        plans=plans,
        iterations=iterations,
        replan_seconds=replan_seconds,
        seconds=time.perf_counter() - began,
        snapshots=snapshots,
        failed_replans=failures,
        detections=detections,
    )


def _forecast_windows(
    v: np.ndarray,
    members: Sequence[SmokeForecast],
    t: int,
    config: EpisodeConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """``ergodic-forecast``'s targets at step ``t``: window starts (W,) and EIDs (W, ny, nx), each
    window's from the members' smoke at its middle (:func:`~mission_service.planning.windows.window_targets`)."""
    starts, mids = horizon_windows(config.planner.horizon, config.forecast_windows)
    densities = np.array([[f.frame((t + mid) * config.step_seconds) for f in members] for mid in mids])
    return starts, window_targets(v, densities, cutoff=config.eid_cutoff, shannon=config.shannon)
