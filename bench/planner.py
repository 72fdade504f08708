"""Benchmark of the ergodic planner against its former IPOPT formulation, side by side in one
run: one re-plan cold and warm, growth with N, T and K, and the full closed loop. Prints
tables; run with ``python bench/planner.py``.

Maps are the scenarios' 100 x 100 cells with 8 peaks, here 10 m cells (1 km side, so the
default step bound is 100 m), the Shannon EID on the first smoke frame. Times are medians
over ``REPEATS`` solves of each map, the two formulations taking turns; a table's "s" is the
median over the maps of those, with their range over the maps. BLAS runs one thread unless
OPENBLAS_NUM_THREADS says otherwise: the planner's matrices are small, and on a shared
2-core machine a second BLAS thread only contends (the 10-agent re-plan measured 1.7 s
against 3.1 s with two threads under load).

The reference figures are the authors' published JAX planner measured on this 2-core
machine (horizon 40, 5x5 modes, RMSProp): 20-30 s per 5-agent re-plan at a unit-square
metric of about 0.003, 26-40 s for 10 agents, 80-143 s for the full 5-agent loop.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time
from collections.abc import Callable
from unittest import mock

import numpy as np
from _ipopt_reference import build, lifted, plan_ipopt
from _tables import print_table

from mission_service.planning import episode
from mission_service.planning.belief import UncertaintyMap
from mission_service.planning.eid import compute_eid, normalise
from mission_service.planning.episode import EpisodeConfig, run_episode
from mission_service.planning.optimizer import (
    ROUND_ITERATIONS,
    STAGE_ITERATIONS,
    Plan,
    PlannerConfig,
    plan_ergodic,
    shift_plan,
)
from mission_service.planning.windows import FORECAST_SCHEDULE, Schedule
from sim.forecast_error import ForecastError, forecast_ensemble, perturbed_smoke
from sim.world import generate_scenario, scenario_smoke

Planner = Callable[..., Plan]
FORMULATIONS: dict[str, Planner] = {"today (IPOPT)": plan_ipopt, "new (Newton)": plan_ergodic}
REPEATS = 3
HELD_OUT_SEED = 100


def _map(seed: int, drones: int) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """phi (100, 100), starts (N, 2) m and extent (1000, 1000) m of a seeded scenario."""
    scenario = generate_scenario(seed, n_drones=drones, cell_size=10.0)
    smoke = scenario_smoke(scenario, np.array([0.0]))
    v = UncertaintyMap.from_scenario(scenario).values
    return normalise(compute_eid("shannon", v, smoke.frame(0.0))), scenario.starts, scenario.extent


def _timed(planner: Planner, *args, **kwargs) -> tuple[float, Plan]:
    tic = time.perf_counter()
    plan = planner(*args, **kwargs)
    return time.perf_counter() - tic, plan


def _spread(values: list[float]) -> str:
    return f"{np.median(values):.3g} [{min(values):.3g}-{max(values):.3g}]"


def replan(drones: int, horizon: int, modes: int, seeds: range, repeats: int = REPEATS) -> list[dict]:
    """Per formulation: first call (IPOPT builds its solver), then cold and warm (from the
    plan 20 steps on) re-plans over ``seeds``; seconds, iterations and unit-square metrics."""
    config = PlannerConfig(horizon=horizon, n_modes=modes)
    phi, starts, extent = _map(HELD_OUT_SEED, drones)
    build.cache_clear()
    first = {name: _timed(planner, phi, starts, extent, config)[0] for name, planner in FORMULATIONS.items()}
    results: dict[str, dict[str, list[float]]] = {name: {} for name in FORMULATIONS}
    for seed in seeds:
        phi, starts, extent = _map(seed, drones)
        times: dict[str, dict[str, list[float]]] = {name: {"cold": [], "warm": []} for name in FORMULATIONS}
        plans: dict[str, dict[str, Plan]] = {name: {} for name in FORMULATIONS}
        for repeat in range(repeats):
            order = list(FORMULATIONS.items())[:: 1 if repeat % 2 == 0 else -1]
            for name, planner in order:
                seconds, cold = _timed(planner, phi, starts, extent, config)
                now = cold.trajectories[:, min(20, horizon - 1)]
                warm_seconds, warm = _timed(planner, phi, now, extent, config, initial_guess=shift_plan(cold, 20, now))
                times[name]["cold"].append(seconds)
                times[name]["warm"].append(warm_seconds)
                plans[name] = {"cold": cold, "warm": warm}
        for name in FORMULATIONS:
            row = results[name]
            for kind in ("cold", "warm"):
                row.setdefault(f"{kind} s", []).append(float(np.median(times[name][kind])))
                row.setdefault(f"{kind} it", []).append(plans[name][kind].iterations)
                row.setdefault(f"{kind} metric", []).append(plans[name][kind].ergodic_metric_unit)
    rows = []
    for name, row in results.items():
        rows.append(
            {
                "N": drones,
                "T": horizon,
                "K": modes,
                "formulation": name,
                "first call s": first[name],
                **{
                    key: _spread(values) if key.endswith(" s") else float(np.median(values))
                    for key, values in row.items()
                },
            }
        )
    new, old = results["new (Newton)"], results["today (IPOPT)"]
    rows[-1]["cold metric <= today"] = (
        f"{sum(a <= b for a, b in zip(new['cold metric'], old['cold metric'], strict=True))}/{len(seeds)}"
    )
    rows[0]["cold metric <= today"] = "-"
    return rows


def eid_timings(repeats: int = 50) -> list[dict]:
    """Wall milliseconds of each EID on a 100 x 100 map (mean of ``repeats``)."""
    rng = np.random.default_rng(0)
    v, density = rng.random((100, 100)), rng.random((100, 100))
    rows = []
    for method in ("baseline", "mask", "shannon"):
        tic = time.perf_counter()
        for _ in range(repeats):
            compute_eid(method, v, density)
        rows.append({"EID": method, "grid": "100x100", "ms": (time.perf_counter() - tic) / repeats * 1e3})
    return rows


def growth() -> list[dict]:
    """The new formulation's cold and warm re-plans as N, T and K grow (median of 2 maps)."""
    rows = []
    for n, t, k in [
        (2, 40, 5),
        (5, 40, 5),
        (10, 40, 5),
        (5, 20, 5),
        (5, 80, 5),
        (5, 40, 8),
        (5, 40, 10),
        (10, 100, 10),
    ]:
        config = PlannerConfig(horizon=t, n_modes=k)
        cold, warm = [], []
        for seed in range(2):
            phi, starts, extent = _map(seed, n)
            seconds, plan = _timed(plan_ergodic, phi, starts, extent, config)
            cold.append((seconds, plan.iterations))
            now = plan.trajectories[:, min(20, t - 1)]
            seconds, again = _timed(plan_ergodic, phi, now, extent, config, initial_guess=shift_plan(plan, 20, now))
            warm.append((seconds, again.iterations))
        rows.append(
            {
                "N": n,
                "T": t,
                "K": k,
                "cold s": float(np.median([c[0] for c in cold])),
                "cold it": float(np.median([c[1] for c in cold])),
                "warm s": float(np.median([w[0] for w in warm])),
                "warm it": float(np.median([w[1] for w in warm])),
            }
        )
    return rows


def loops(seeds: range) -> list[dict]:
    """The full 5-agent closed loop with each formulation planning (IPOPT's solver built first)."""
    rows = []
    config = EpisodeConfig(method="ergodic-shannon")
    for name, planner in FORMULATIONS.items():
        for seed in seeds:
            scenario = generate_scenario(seed, n_drones=5)
            smoke = scenario_smoke(scenario, np.arange(0, 101, 20, dtype=float))
            if planner is plan_ipopt:
                plan_ipopt(np.ones((100, 100)), scenario.starts, scenario.extent, config.planner)
            with mock.patch.object(episode, "plan_ergodic", planner):
                result = run_episode(scenario, smoke, config)
            rows.append(
                {
                    "formulation": name,
                    "seed": seed,
                    "loop s": result.seconds,
                    "re-plans": len(result.plans),
                    "re-plan s (sum)": float(np.sum(result.replan_seconds)),
                    "iterations (sum)": int(np.sum(result.iterations)),
                    "reduction %": result.uncertainty_reduction_pct,
                }
            )
    return rows


FULL_SCHEDULE = Schedule(continuation=None, stage_iterations=STAGE_ITERATIONS, round_iterations=ROUND_ITERATIONS)
"""The one-window planner's solve schedule, as ergodic-forecast ran before it had its own."""


def _fair_map(seed: int) -> tuple:
    """A 5-drone map of 158 x 158 1 m cells with 20 targets (the fair protocol's density of
    targets, on a larger map than its 100 cells a side): scenario, forecast, 4 perturbed
    forecasts, the truth (another draw of the error) and V."""
    times = np.arange(0.0, 102.0, 2.0)
    scenario = generate_scenario(seed, n_drones=5, shape=(158, 158), n_targets=20)
    forecast = scenario_smoke(scenario, times)
    members = forecast_ensemble(scenario, times, ForecastError(), 4, seed)
    truth = perturbed_smoke(scenario, times, ForecastError().draw(scenario.fires, seed + 1))
    return scenario, forecast, members, truth, UncertaintyMap.from_scenario(scenario).values


def forecast_replans(seeds: range, repeats: int = 2) -> list[dict]:
    """A 5-agent cold re-plan of ergodic-forecast (4 windows, K = 10, the forecast and 4 perturbed
    forecasts) with its own solve schedule and with the one-window planner's, beside
    ergodic-shannon's (one window, K = 5): seconds computing the EIDs and solving, iterations
    and unit-square metric (medians over the maps)."""
    cases = {
        "ergodic-shannon": None,
        "ergodic-forecast": FORECAST_SCHEDULE,
        "ergodic-forecast, one-window schedule": FULL_SCHEDULE,
    }
    results: dict[str, dict[str, list[float]]] = {name: {} for name in cases}
    for seed in seeds:
        scenario, forecast, members, _, v = _fair_map(seed)
        for name, schedule in cases.items():
            row = results[name]
            eid_s, solve_s = [], []
            for _ in range(repeats):
                tic = time.perf_counter()
                if schedule is None:
                    config = EpisodeConfig(method="ergodic-shannon")
                    phi, windows, planner = (
                        normalise(compute_eid("shannon", v, forecast.frame(20.0))),
                        None,
                        config.planner,
                    )
                else:
                    config = EpisodeConfig(method="ergodic-forecast", forecast_schedule=schedule)
                    windows, phi = episode._forecast_windows(v, [forecast, *members], 20, config)
                    planner = config.forecast_planner
                eid_s.append(time.perf_counter() - tic)
                plan = plan_ergodic(phi, scenario.starts, scenario.extent, planner, window_starts=windows)
                solve_s.append(plan.seconds)
            row.setdefault("EIDs s", []).append(float(np.median(eid_s)))
            row.setdefault("solve s", []).append(float(np.median(solve_s)))
            row.setdefault("iterations", []).append(plan.iterations)
            row.setdefault("metric", []).append(plan.ergodic_metric_unit)
    return [
        {
            "method": name,
            "EIDs s": _spread(row["EIDs s"]),
            "solve s": _spread(row["solve s"]),
            "iterations": float(np.median(row["iterations"])),
            "metric": f"{np.median(row['metric']):.2e}",
        }
        for name, row in results.items()
    ]


def forecast_loops(seeds: range) -> list[dict]:
    """The full 5-agent closed loop (t_f = 100, t_u = 20, warm starts) on fair-protocol maps with
    forecast error: ergodic-forecast with each schedule beside ergodic-shannon; planning
    seconds per re-plan (solve and EIDs) and per loop."""
    rows = []
    for seed in seeds:
        scenario, forecast, members, truth, _ = _fair_map(seed)
        for name, config in (
            ("ergodic-shannon", EpisodeConfig(method="ergodic-shannon")),
            ("ergodic-forecast", EpisodeConfig(method="ergodic-forecast")),
            (
                "ergodic-forecast, one-window schedule",
                EpisodeConfig(method="ergodic-forecast", forecast_schedule=FULL_SCHEDULE),
            ),
        ):
            result = run_episode(scenario, truth, config, forecast=forecast, ensemble=members)
            rows.append(
                {
                    "method": name,
                    "seed": seed,
                    "re-plans": len(result.plans),
                    "re-plan s (max)": float(np.max(result.replan_seconds)),
                    "re-plan s (sum)": float(np.sum(result.replan_seconds)),
                    "iterations (mean)": float(np.mean(result.iterations)),
                    "reduction %": result.uncertainty_reduction_pct,
                }
            )
    return rows


def main() -> None:
    print(
        f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, IPOPT with the exact Hessian where "
        f"5 agents, T 40, K 5: {lifted(5, 40, 5)}; 10 agents, T 100, K 10: {lifted(10, 100, 10)}"
    )
    print_table(eid_timings(), "Expected information, one evaluation")
    print_table(
        replan(5, 40, 5, range(5)) + replan(10, 100, 10, range(5), repeats=2),
        "One re-plan, side by side (median [range] over 5 maps; metric on the unit square, medians)",
    )
    print_table(growth(), "Growth with N, T and K (new formulation)")
    print_table(loops(range(3)), "Full loop, 5 agents, t_f = 100, t_u = 20, horizon 40, K = 5")
    print_table(
        forecast_replans(range(HELD_OUT_SEED, HELD_OUT_SEED + 5)),
        "One cold re-plan of ergodic-forecast (W = 4, K = 10, 5 forecasts) and ergodic-shannon, 5 agents "
        "(median [range] over 5 maps)",
    )
    print_table(
        forecast_loops(range(HELD_OUT_SEED, HELD_OUT_SEED + 3)),
        "Full loop with forecast error, 5 agents, t_f = 100, t_u = 20 (re-plan s: EIDs and solve)",
    )


if __name__ == "__main__":
    main()
