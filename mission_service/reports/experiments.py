"""The paper's experiments under two protocols, every method on seeded random maps.

- ``paper``: the authors' code rule by rule (:mod:`mission_service.planning.paper`): its maps,
  moves, subtractive measurement, whole-peak blackout, EIDs, greedy and lawnmower.
- ``fair``: our own rules, the same for every method (:mod:`mission_service.planning.episode`):
  one sensor footprint and measurement model V <- (1 - m w) V for all, greedy on the same
  Shannon EID as the ergodic planner, targets moving once per t_u, our scenario generator
  (noise floor included), and, by default, a forecast error: the drones fly in a truth the
  planner's forecast does not know (:mod:`sim.forecast_error`).

One job is one (map, team size): its map and smoke are made once and every method runs one
episode on them. Jobs run in parallel over the cores. Results are written as ``summary.json``,
``table.md`` (means with 95 % confidence intervals, the paper's figure beside each
comparison and an agreement column) and box plots like the paper's Fig. 3 and Fig. 5.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy import stats
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from mission_service.planning.episode import METHODS, EpisodeConfig, run_episode
from mission_service.planning.optimizer import PlannerConfig
from mission_service.planning.paper import PAPER_METHODS, jet_units, map_side, paper_map, run_paper_episode
from mission_service.planning.windows import ENSEMBLE_SIZE
from mission_service.reports.plotting import box_plots
from sim.forecast_error import ENSEMBLE_SEED, ForecastError, forecast_ensemble, perturbed_smoke, visibility_mismatch
from sim.world import generate_scenario, map_side_for_team, scenario_smoke

PROTOCOLS = ("paper", "fair")
TARGETS = ("static", "moving")

PAPER = {
    "static": {
        "shannon_fewer_iterations_vs_baseline": 11.7,
        "shannon_fewer_iterations_vs_mask": 5.42,
        "shannon_more_reduction_vs_baseline": 93.8,
        "shannon_more_reduction_vs_mask": 38.1,
        "ergodic_more_reduction_vs_lawnmower": 443.0,
        "ergodic_more_reduction_vs_greedy": 40.7,
    },
    "moving": {
        "shannon_fewer_iterations_vs_baseline": 21.7,
        "shannon_fewer_iterations_vs_mask": 16.9,
        "shannon_more_reduction_vs_baseline": 235.0,
        "shannon_more_reduction_vs_mask": 97.1,
        "ergodic_more_reduction_vs_lawnmower": 275.0,
        "ergodic_more_reduction_vs_greedy": 51.9,
    },
}
"""The paper's relative differences (section V), percent."""

NOT_COMPARABLE = (
    "not comparable: the paper counts its solver's gradient steps to a plateau of the augmented "
    "Lagrangian, we count our planner's Newton iterations"
)

RULES = {
    "paper": [
        "maps: amplitude-1 peaks of FWHM 10 cells at floor(U(0, S)), 6 to 8 a map, no noise floor; "
        "S = 100, 150, 200 cells for 2, 5, 10 drones (the authors' smoke grids); starts U(0, S)",
        "moving targets: FWHM 5 at floor(U(5, S - 5)), velocity uniform(U(0, 20), 1) cells per period, a "
        "move with probability 0.5 once per t_u after the period's totals (not after the last), clipped "
        "to [2, S - 2] with the component flipped at the bound; a moved target gets a fresh peak, the "
        "others keep their values over their > 0.1 footprint and everything else goes to 0",
        "measurement: V <- max(V - vis G, 1e-10) per agent per period, G amplitude 1 of FWHM 0.03 S at "
        "the floored position of each of the t_u states flown; vis the whole-peak blackout (mean raw "
        "density over a peak's footprint, cutoff 0.3; per cell elsewhere), smoke in Jet units (max 1)",
        "EIDs: V; V max(1 - rho_n / 0.25, 0); the authors' calc_entropy; the smoke frame of the period's start",
        "planner: horizon 40, K = 5, |u_i| <= 10 cells per step per axis, x_T = x_0, cost weights "
        "100 N E + 0.1 mean(u^2), cold start from the floored positions; the first t_u states are flown",
        "greedy: raw V, agent i to the i-th best cell of the map its predecessors left, straight at 10 "
        "cells a step (last leg 10-20 cells), then hovering; lawnmower: raster by flat index, stride 10",
        "reported: (1 - last / first recorded total) x 100, totals recorded before each agent and after all",
    ],
    "fair": [
        "maps: our scenario generator (8 peaks of FWHM 10 m, heights U(0.5, 1), noise floor U(1e-3, 1e-2)), "
        "sides 100, 158, 224 m for 2, 5, 10 drones (area in proportion to the team)",
        "one sensor for every method: a Gaussian footprint of 1 m, V <- (1 - m w) V at every step, m the "
        "visibility of the true smoke at that step's time (cutoff 0.45 of the normalised density)",
        "the same information for every method: greedy climbs the same Shannon EID the ergodic planner "
        "plans on; every method plans on the forecast, none sees the truth",
        "forecast error (default on): the truth adds a wind error of 0.3 m/s per component and log-normal "
        "emission (0.4) and heat (0.25) factors per fire to the forecast's simulation",
        "moving targets: a move chance once per t_u (--move-every), probability 0.5, U(0, 10) cells, none "
        "after the last step",
        "the same horizon, maximum step (a tenth of the side) and re-plan period for every method",
        "ergodic-forecast: the horizon in 4 windows, each planned on the Shannon EID of V and the mean "
        "visibility of the forecast and 4 perturbed forecasts (the known error drawn again, never the "
        "truth's draw) at the window's time; K = 10, R = 1e-3, a solve of 3 continuation stages of 3 Newton "
        "iterations and rounds of 5 (chosen on tuning maps, base seed 500)",
    ],
}
"""Each protocol's rules, as table.md lists them."""


@dataclass(frozen=True)
class Job:
    """One map of an experiment: its protocol, index, team size, seed, target kind and options."""

    protocol: str
    map_index: int
    drones: int
    seed: int
    moving: bool
    methods: tuple[str, ...]
    t_final: int
    t_update: int
    horizon: int
    n_modes: int
    move_every: int | None
    forecast_error: bool


def run_job(job: Job) -> list[dict]:
    """Run every method of ``job`` on its map; one result row per method."""
    return _paper_rows(job) if job.protocol == "paper" else _fair_rows(job)


def _paper_rows(job: Job) -> list[dict]:
    size = map_side(job.drones)
    rng = np.random.default_rng(job.seed)
    v0, targets = paper_map(rng, size, moving=job.moving)
    starts = rng.uniform(0.0, size, (job.drones, 2))
    fires = generate_scenario(job.seed, n_drones=job.drones, shape=(size, size), n_targets=0)
    frames = jet_units(scenario_smoke(fires, np.arange(0, job.t_final, job.t_update, dtype=float)).density)
    rows = []
    for method in job.methods:
        began = time.perf_counter()
        result = run_paper_episode(
            v0,
            targets,
            frames,
            starts,
            method,
            t_final=job.t_final,
            t_update=job.t_update,
            moving=job.moving,
            seed=job.seed,
        )
        rows.append(
            {
                "map": job.map_index,
                "drones": job.drones,
                "method": method,
                "uncertainty_reduction_pct": result.uncertainty_reduction_pct,
                "iterations_to_converge": float(np.mean(result.iterations)) if result.iterations else None,
                "seconds": time.perf_counter() - began,
                "failed_replans": len(result.failed_replans),
            }
        )
    return rows


FRAME_SPACING_S = 2.0
"""Seconds between the frames of a fair job's truth and forecast."""
MISMATCH_TIMES_S = (20.0, 50.0, 100.0)
"""Times at which the truth's and the forecast's visibility classes are compared."""


def _fair_rows(job: Job) -> list[dict]:
    side = map_side_for_team(job.drones)
    n_targets = round(8 * (side / 100) ** 2)
    scenario = generate_scenario(
        job.seed, n_drones=job.drones, shape=(side, side), n_targets=n_targets, moving=job.moving
    )
    times = np.arange(0.0, job.t_final + FRAME_SPACING_S, FRAME_SPACING_S)
    forecast = scenario_smoke(scenario, times)
    error = ForecastError()
    truth = (
        perturbed_smoke(scenario, times, error.draw(scenario.fires, job.seed + 1)) if job.forecast_error else forecast
    )
    members = (
        forecast_ensemble(scenario, times, error, ENSEMBLE_SIZE, ENSEMBLE_SEED + 97 * job.seed)
        if job.forecast_error and "ergodic-forecast" in job.methods
        else []
    )
    planner = PlannerConfig(horizon=job.horizon, n_modes=job.n_modes)
    rows = []
    for method in job.methods:
        config = EpisodeConfig(
            method=method,
            t_final=job.t_final,
            t_update=job.t_update,
            planner=planner,
            move_every=job.move_every,
            seed=job.seed,
        )
        ensemble = members if method == "ergodic-forecast" else ()
        result = run_episode(scenario, truth, config, forecast=forecast, ensemble=ensemble)
        found = result.detections[~np.isnan(result.detections)]
        rows.append(
            {
                "map": job.map_index,
                "drones": job.drones,
                "method": method,
                "uncertainty_reduction_pct": result.uncertainty_reduction_pct,
                "iterations_to_converge": result.mean_iterations,
                "seconds": result.seconds,
                "failed_replans": len(result.failed_replans),
                "targets_found_pct": 100.0 * len(found) / max(len(result.detections), 1),
                "first_detection_s": float(found.mean()) if len(found) else None,
            }
        )
    if job.forecast_error:
        mismatch = visibility_mismatch(truth, forecast, np.array(MISMATCH_TIMES_S), EpisodeConfig().sensor)
        for row in rows:
            row["forecast_mismatch_pct"] = [float(100.0 * m) for m in mismatch]
    return rows


def run_experiment(
    targets: str,
    *,
    protocol: str = "fair",
    maps: int = 10,
    drones: Sequence[int] = (2, 5, 10),
    seed: int = 0,
    methods: Sequence[str] | None = None,
    t_final: int = 100,
    t_update: int = 20,
    horizon: int = 40,
    n_modes: int = 5,
    move_every: int | None = None,
    forecast_error: bool | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> dict:
    """Run the experiment and return ``{"protocol", "targets", "settings", "results": [row, ...]}``.

    Map i of team size n has the seed ``seed + 1000 n + i``, so runs can be repeated and a
    larger ``maps`` extends a smaller run. ``forecast_error`` defaults to on under ``fair``;
    the ``paper`` protocol has none (its horizon, modes and moves are the authors').
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
    if targets not in TARGETS:
        raise ValueError(f"targets must be 'static' or 'moving', got {targets!r}")
    if maps < 1:
        raise ValueError(f"maps must be at least 1, got {maps}")
    if not drones or min(drones) < 1:
        raise ValueError(f"drones must be team sizes >= 1, got {list(drones)}")
    offered = PAPER_METHODS if protocol == "paper" else METHODS
    methods = offered if methods is None else tuple(methods)
    unknown = set(methods) - set(offered)
    if unknown:
        raise ValueError(f"methods: unknown {sorted(unknown)}; choose from {', '.join(offered)}")
    if protocol == "paper" and forecast_error:
        raise ValueError("forecast_error: the paper protocol has none")
    error = protocol == "fair" if forecast_error is None else forecast_error
    jobs = [
        Job(
            protocol,
            i,
            n,
            seed + 1000 * n + i,
            targets == "moving",
            tuple(methods),
            t_final,
            t_update,
            horizon,
            n_modes,
            move_every,
            error,
        )
        for n in drones
        for i in range(maps)
    ]
    rows: list[dict] = []
    began = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1, initializer=_one_blas_thread) as pool:
        futures = [pool.submit(run_job, job) for job in jobs]
        bar = tqdm(
            as_completed(futures), total=len(futures), disable=not progress, desc=f"{protocol} {targets}", unit="map"
        )
        for future in bar:
            rows.extend(future.result())
    rows.sort(key=lambda r: (r["drones"], r["map"], METHODS.index(r["method"])))
    settings = {"maps": maps, "drones": list(drones), "seed": seed, "t_final": t_final, "t_update": t_update}
    if protocol == "fair":
        settings |= {
            "horizon": horizon,
            "n_modes": n_modes,
            "move_every": move_every or t_update,
            "forecast_error": asdict(ForecastError()) if error else None,
        }
    return {
        "protocol": protocol,
        "targets": targets,
        "settings": settings,
        "results": rows,
        "seconds": time.perf_counter() - began,
    }


def _one_blas_thread() -> None:
    """A job process's BLAS on one thread: the pool already runs a process a core."""
    threadpool_limits(1)


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (Student t)."""
    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return float(x.mean()), float("nan")
    return float(x.mean()), float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)))


def _column(rows: list[dict], method: str, key: str) -> list[float]:
    return [r[key] for r in rows if r["method"] == method and r.get(key) is not None]


def _present(rows: list[dict]) -> list[str]:
    seen = {r["method"] for r in rows}
    return [m for m in METHODS if m in seen]


def relative_differences(rows: list[dict]) -> dict[str, float]:
    """The paper's comparisons from the means of all maps and team sizes, in percent."""

    def mean(method: str, key: str) -> float:
        values = _column(rows, method, key)
        return float(np.mean(values)) if values else float("nan")

    red = {m: mean(m, "uncertainty_reduction_pct") for m in METHODS}
    its = {m: mean(m, "iterations_to_converge") for m in METHODS if m.startswith("ergodic-")}

    def fewer(other: str) -> float:
        return (its[other] - its["ergodic-shannon"]) / its[other] * 100.0

    def more(other: str) -> float:
        return (red["ergodic-shannon"] - red[other]) / red[other] * 100.0

    return {
        "shannon_fewer_iterations_vs_baseline": fewer("ergodic-baseline"),
        "shannon_fewer_iterations_vs_mask": fewer("ergodic-mask"),
        "shannon_more_reduction_vs_baseline": more("ergodic-baseline"),
        "shannon_more_reduction_vs_mask": more("ergodic-mask"),
        "ergodic_more_reduction_vs_lawnmower": more("lawnmower"),
        "ergodic_more_reduction_vs_greedy": more("greedy"),
    }


def paired_gain(rows: list[dict], method: str, others: Sequence[str], *, seed: int = 0) -> tuple[float, float, float]:
    """Relative gain of ``method``'s mean reduction over the best of ``others``, percent, with a 95 % interval.

    The best other method is chosen on the means; the interval is a paired bootstrap over the
    (map, team) cases (10,000 resamples, seeded), so it keeps each case's own difficulty.
    """
    cases = sorted({(r["drones"], r["map"]) for r in rows})
    table = {(r["drones"], r["map"], r["method"]): r["uncertainty_reduction_pct"] for r in rows}
    ours = np.array([table[(*c, method)] for c in cases])
    theirs = {o: np.array([table[(*c, o)] for c in cases]) for o in others}
    best = max(theirs, key=lambda o: theirs[o].mean())
    gain = (ours.mean() - theirs[best].mean()) / theirs[best].mean() * 100.0
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(cases), (10_000, len(cases)))
    resampled = (ours[picks].mean(axis=1) / theirs[best][picks].mean(axis=1) - 1.0) * 100.0
    low, high = np.percentile(resampled, [2.5, 97.5])
    return float(gain), float(low), float(high)


def markdown_table(summary: dict) -> str:
    """``table.md``: per team size and method, means with 95 % CIs; then the comparisons with the paper."""
    rows, targets, protocol = summary["results"], summary["targets"], summary.get("protocol", "fair")
    settings = ", ".join(f"{k} = {v}" for k, v in summary.get("settings", {}).items())
    fair = protocol == "fair"
    head = "| drones | method | maps | uncertainty reduction % (mean +/- 95% CI) | iterations per re-plan |"
    rule = "|---:|---|---:|---|---|"
    if fair:
        head += " targets found % | first detection s |"
        rule += "---:|---:|"
    lines = [
        f"# Experiment: {protocol} protocol, {targets} targets",
        "",
        f"Settings: {settings}." if settings else "",
        "",
        "Rules of the protocol:",
        "",
        *[f"- {rule_text}" for rule_text in RULES[protocol]],
        "",
        head + " seconds per episode |",
        rule + "---:|",
    ]
    for n in sorted({r["drones"] for r in rows}):
        team = [r for r in rows if r["drones"] == n]
        for method in _present(team):
            m, h = mean_ci(_column(team, method, "uncertainty_reduction_pct"))
            its = _column(team, method, "iterations_to_converge")
            line = (
                f"| {n} | {method} | {len(_column(team, method, 'uncertainty_reduction_pct'))} | {m:.2f} +/- {h:.2f} | "
            )
            line += ("{:.1f} +/- {:.1f}".format(*mean_ci(its)) if its else "n/a") + " |"
            if fair:
                found = np.mean(_column(team, method, "targets_found_pct"))
                first = _column(team, method, "first_detection_s")
                line += f" {found:.0f} | " + (f"{np.mean(first):.1f}" if first else "n/a") + " |"
            lines.append(line + f" {np.mean(_column(team, method, 'seconds')):.2f} |")
    if all(m in _present(rows) for m in PAPER_METHODS):
        lines += [
            "",
            "## Relative differences (means over all maps and team sizes)",
            "",
            "| comparison | ours % | paper % | agreement |",
            "|---|---:|---:|---|",
        ]
        for key, value in relative_differences(rows).items():
            paper = PAPER[targets][key]
            agreement = NOT_COMPARABLE if "iterations" in key else _agreement(value, paper)
            lines.append(f"| {key.replace('_', ' ')} | {value:.1f} | {paper:.1f} | {agreement} |")
    if fair and "ergodic-forecast" in _present(rows) and {"greedy", "ergodic-shannon"} <= set(_present(rows)):
        lines += [
            "",
            "## ergodic-forecast against the better of greedy and ergodic-shannon",
            "",
            "| drones | better of the two | gain in reduction, % relative (95 % CI, paired bootstrap) |",
            "|---:|---|---|",
        ]
        for n in [*sorted({r["drones"] for r in rows}), None]:
            team = [r for r in rows if n is None or r["drones"] == n]
            best = max(
                ("greedy", "ergodic-shannon"), key=lambda m: np.mean(_column(team, m, "uncertainty_reduction_pct"))
            )
            gain, low, high = paired_gain(team, "ergodic-forecast", ("greedy", "ergodic-shannon"))
            label = "all" if n is None else str(n)
            lines.append(f"| {label} | {best} | {gain:+.1f} ({low:+.1f} .. {high:+.1f}) |")
    if fair and rows and "forecast_mismatch_pct" in rows[0]:
        per_map = {(r["drones"], r["map"]): r["forecast_mismatch_pct"] for r in rows}
        mism = np.array(list(per_map.values()))
        lines += [
            "",
            "Truth against forecast, cells whose visibility class (blind / degraded / clear) differs: "
            + ", ".join(f"{mism[:, i].mean():.0f} % at {t:g} s" for i, t in enumerate(MISMATCH_TIMES_S))
            + " (mean over maps).",
        ]
    failed = sum(r.get("failed_replans", 0) for r in rows)
    lines += ["", f"Failed re-plans: {failed}."]
    if "seconds" in summary:
        lines += ["", f"Wall time of the experiment: {summary['seconds']:.0f} s."]
    return "\n".join(lines) + "\n"


def _agreement(ours: float, paper: float) -> str:
    """'agrees' when the sign matches and the size is within a factor of 2, else why not."""
    if not np.isfinite(ours):
        return "not measured"
    if np.sign(ours) != np.sign(paper):
        return "disagrees: opposite sign"
    ratio = abs(ours) / abs(paper)
    return "agrees" if 0.5 <= ratio <= 2.0 else f"disagrees: {ratio:.2f} x the paper's"


def write_report(summary: dict, out: Path, *, notes: str = "") -> list[Path]:
    """Write summary.json, table.md (with ``notes`` appended) and the box plots into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    rows = summary["results"]
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "table.md").write_text(markdown_table(summary) + (f"\n{notes}\n" if notes else ""))
    present = _present(rows)
    ergodic = [m for m in present if m.startswith("ergodic-")]
    fig3 = box_plots(
        out / "fig3_eid_comparison.png",
        [
            (
                "iterations to converge",
                "mean Newton iterations per re-plan",
                {m: _column(rows, m, "iterations_to_converge") for m in ergodic},
            ),
            ("uncertainty reduction", "%", {m: _column(rows, m, "uncertainty_reduction_pct") for m in ergodic}),
        ],
    )
    compared = [m for m in present if m not in ("ergodic-baseline", "ergodic-mask")]
    fig5 = box_plots(
        out / "fig5_method_comparison.png",
        [("uncertainty reduction", "%", {m: _column(rows, m, "uncertainty_reduction_pct") for m in compared})],
    )
    return [out / "summary.json", out / "table.md", fig3, fig5]
