"""The multi-agent ergodic planner: constraints, quality, windows, failures."""

import numpy as np
import pytest

from mission_service.planning import optimizer
from mission_service.planning.belief import gaussian_peak
from mission_service.planning.ergodic import ergodic_metric, windowed_ergodic_metric
from mission_service.planning.optimizer import (
    PlannerConfig,
    PlanningError,
    plan_ergodic,
    shift_plan,
)
from mission_service.planning.windows import FORECAST_SCHEDULE

EXTENT = (100.0, 80.0)
SHAPE = (40, 50)
A, B = (25.0, 20.0), (75.0, 60.0)


@pytest.fixture(scope="module")
def phi():
    return gaussian_peak(A, 1.0, 8.0, EXTENT, SHAPE) + gaussian_peak(B, 0.7, 8.0, EXTENT, SHAPE) + 0.01


@pytest.mark.parametrize("dynamics", ["single", "double"])
def test_plan_respects_constraints_and_beats_its_start(phi, dynamics):
    starts = np.array([[5.0, 5.0], [95.0, 5.0], [50.0, 75.0]])
    config = PlannerConfig(horizon=30, n_modes=5, dynamics=dynamics)
    plan = plan_ergodic(phi, starts, EXTENT, config)
    traj, bound = plan.trajectories, config.step_bound(EXTENT)
    assert traj.shape == (3, 30, 2)
    np.testing.assert_allclose(traj[:, 0], starts, atol=1e-6)
    steps = np.linalg.norm(np.diff(traj, axis=1), axis=2)
    assert steps.max() <= bound * (1 + 1e-9)
    assert traj.min() >= 0 and np.all(traj[..., 0] <= EXTENT[0]) and np.all(traj[..., 1] <= EXTENT[1])
    if dynamics == "double":
        assert np.linalg.norm(plan.velocities, axis=2).max() <= bound * (1 + 1e-9)
        assert np.linalg.norm(np.diff(plan.velocities, axis=1), axis=2).max() <= 0.5 * bound * (1 + 1e-9)
        inside = np.all((traj > 0) & (traj < EXTENT), axis=2)
        kept = inside[:, 1:] & inside[:, :-1]
        moves = 0.5 * (plan.velocities[:, 1:] + plan.velocities[:, :-1])
        np.testing.assert_allclose(np.diff(traj, axis=1)[kept], moves[kept], atol=1e-9)
    hover = np.repeat(starts[:, None], 30, axis=1)
    assert plan.ergodic_metric < 0.2 * ergodic_metric(hover, phi, EXTENT, 5)
    assert plan.ergodic_metric == pytest.approx(ergodic_metric(traj, phi, EXTENT, 5), rel=1e-12)
    assert plan.iterations > 0 and plan.seconds > 0 and plan.status in ("converged", "iteration_limit")


def test_an_axis_bound_holds_each_component_and_allows_diagonal_steps(phi):
    starts = np.array([[5.0, 5.0], [95.0, 75.0]])
    config = PlannerConfig(horizon=30, n_modes=5, max_step=6.0, bound="axis")
    plan = plan_ergodic(phi, starts, EXTENT, config)
    moves = np.diff(plan.trajectories, axis=1)
    assert np.abs(moves).max() <= 6.0 * (1 + 1e-9)
    assert np.linalg.norm(moves, axis=2).max() > 6.0 * 1.05  # a norm bound would forbid these


def test_a_plan_can_be_asked_to_return_to_its_start(phi):
    starts = np.array([[5.0, 5.0], [95.0, 75.0]])
    free = plan_ergodic(phi, starts, EXTENT, PlannerConfig(horizon=30, n_modes=5))
    back = plan_ergodic(phi, starts, EXTENT, PlannerConfig(horizon=30, n_modes=5, return_to_start=True))
    assert np.linalg.norm(free.trajectories[:, -1] - starts, axis=1).max() > 10.0
    np.testing.assert_allclose(back.trajectories[:, -1], starts, atol=1e-2)
    assert np.linalg.norm(back.trajectories[:, 15] - starts, axis=1).max() > 10.0  # it went somewhere


def test_team_visits_both_peaks(phi):
    starts = np.array([[50.0, 40.0], [52.0, 40.0]])
    plan = plan_ergodic(phi, starts, EXTENT, PlannerConfig(horizon=40, n_modes=6))
    pts = plan.trajectories.reshape(-1, 2)

    def near(c):
        return np.min(np.linalg.norm(pts - np.array(c), axis=1))

    assert near(A) < 10.0 and near(B) < 10.0


def test_warm_start_from_shifted_plan_improves_on_it_and_matches_a_cold_plan(phi):
    starts = np.array([[10.0, 10.0], [90.0, 70.0]])
    config = PlannerConfig(horizon=40, n_modes=5)
    first = plan_ergodic(phi, starts, EXTENT, config)
    now = first.trajectories[:, 10]
    guess = shift_plan(first, 10, now)
    warm = plan_ergodic(phi, now, EXTENT, config, initial_guess=guess)
    cold = plan_ergodic(phi, now, EXTENT, config)
    np.testing.assert_allclose(warm.trajectories[:, 0], now, atol=1e-6)
    assert warm.ergodic_metric < 0.1 * ergodic_metric(guess, phi, EXTENT, 5)
    assert warm.cost <= 2.0 * cold.cost


def test_same_input_gives_the_same_plan(phi):
    starts = np.array([[10.0, 10.0]])
    a = plan_ergodic(phi, starts, EXTENT, PlannerConfig(horizon=20))
    b = plan_ergodic(phi, starts, EXTENT, PlannerConfig(horizon=20))
    np.testing.assert_array_equal(a.trajectories, b.trajectories)


def test_iteration_limit_that_leaves_plan_infeasible_is_an_error(phi):
    starts = np.array([[10.0, 10.0], [90.0, 70.0]])
    with pytest.raises(PlanningError, match=r"violates its constraints by .* after 1 iterations"):
        plan_ergodic(phi, starts, EXTENT, PlannerConfig(horizon=30, max_iter=1))


def test_one_window_given_as_a_stack_is_the_plain_problem(phi):
    starts = np.array([[10.0, 10.0], [90.0, 70.0]])
    config = PlannerConfig(horizon=25, n_modes=4)
    plain = plan_ergodic(phi, starts, EXTENT, config)
    stacked = plan_ergodic(phi[None], starts, EXTENT, config, window_starts=np.array([0]))
    np.testing.assert_array_equal(plain.trajectories, stacked.trajectories)
    assert stacked.ergodic_metric == plain.ergodic_metric


def _mode(kx, ky, extent, x, y):
    """F_k at (x, y) metres, by its definition."""
    lx, ly = extent
    h = np.sqrt((lx if kx == 0 else lx / 2) * (ly if ky == 0 else ly / 2))
    return np.cos(kx * np.pi * x / lx) * np.cos(ky * np.pi * y / ly) / h


def _brute_force_windowed_metric(traj, frames, extent, k, starts, weights):
    """sum_w beta_w sum_k Lambda_k (c^w_k - phi^w_k)^2 with explicit loops over windows, modes and states."""
    lx, ly = extent
    ny, nx = frames.shape[1:]
    xs, ys = (np.arange(nx) + 0.5) * lx / nx, (np.arange(ny) + 0.5) * ly / ny
    ends = [*list(starts[1:]), traj.shape[1]]
    total = 0.0
    for frame, a, b, beta in zip(frames, starts, ends, weights, strict=True):
        p = frame / frame.sum()
        states = traj[:, a:b].reshape(-1, 2)
        for ky in range(k):
            for kx in range(k):
                c = np.mean([_mode(kx, ky, extent, x, y) for x, y in states])
                target = np.sum(p * _mode(kx, ky, extent, xs[None, :], ys[:, None]))
                total += beta * (1.0 + kx**2 + ky**2) ** -1.5 * (c - target) ** 2
    return total


def test_windowed_plan_reports_the_windowed_metric_and_follows_each_window(phi):
    first = gaussian_peak(A, 1.0, 8.0, EXTENT, SHAPE) + 0.01
    second = gaussian_peak(B, 1.0, 8.0, EXTENT, SHAPE) + 0.01
    frames = np.stack([first, second])
    starts = np.array([[50.0, 40.0], [52.0, 40.0]])
    windows, weights = np.array([0, 20]), np.array([0.4, 0.6])
    plan = plan_ergodic(
        frames, starts, EXTENT, PlannerConfig(horizon=40, n_modes=5), window_starts=windows, window_weights=weights
    )
    expected = _brute_force_windowed_metric(plan.trajectories, frames, EXTENT, 5, windows, weights)
    assert plan.ergodic_metric == pytest.approx(expected, rel=1e-10)
    late = plan.trajectories[:, 30:].reshape(-1, 2)
    early = plan.trajectories[:, 5:20].reshape(-1, 2)

    def mean_distance(pts, c):
        return np.mean(np.linalg.norm(pts - np.array(c), axis=1))

    assert mean_distance(early, A) < mean_distance(early, B)
    assert mean_distance(late, B) < mean_distance(late, A)


def test_default_windows_split_the_horizon_evenly(phi):
    frames = np.stack([phi, phi[::-1], phi[:, ::-1]])
    starts = np.array([[10.0, 10.0]])
    config = PlannerConfig(horizon=30, n_modes=4)
    implicit = plan_ergodic(frames, starts, EXTENT, config)
    explicit = plan_ergodic(
        frames, starts, EXTENT, config, window_starts=np.array([0, 10, 20]), window_weights=np.full(3, 1 / 3)
    )
    np.testing.assert_array_equal(implicit.trajectories, explicit.trajectories)


def test_brute_force_metric_of_one_window_is_the_library_metric(phi):
    traj = np.random.default_rng(2).random((2, 12, 2)) * EXTENT
    one = _brute_force_windowed_metric(traj, phi[None], EXTENT, 4, [0], [1.0])
    assert one == pytest.approx(ergodic_metric(traj, phi, EXTENT, 4), rel=1e-10)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"phi": np.full((10, 10), np.nan)}, "phi"),
        ({"phi": -np.ones((10, 10))}, "phi"),
        ({"phi": np.ones(10)}, "phi"),
        ({"phi": np.ones((2, 2, 10, 10))}, "phi"),
        ({"starts": np.array([[200.0, 10.0]])}, "starts"),
        ({"starts": np.ones((2, 3))}, "starts"),
        ({"phi": np.ones((2, 10, 10)), "window_starts": np.array([0])}, "window_starts"),
        ({"phi": np.ones((2, 10, 10)), "window_starts": np.array([0, 40])}, "window_starts"),
        ({"phi": np.ones((2, 10, 10)), "window_starts": np.array([5, 10])}, "window_starts"),
        ({"phi": np.ones((2, 10, 10)), "window_weights": np.array([1.0, -1.0])}, "window_weights"),
        ({"phi": np.ones((41, 10, 10))}, "windows"),
    ],
)
def test_bad_input_is_refused(phi, kwargs, match):
    args = {"phi": phi, "starts": np.array([[10.0, 10.0]]), "extent": EXTENT}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        plan_ergodic(**args)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"max_step": 0.0}, "u_max"),
        ({"n_modes": 0}, "n_modes"),
        ({"horizon": 1}, "horizon"),
        ({"dynamics": "x"}, "dynamics"),
        ({"tol": 0.0}, "tol"),
        ({"max_iter": 0}, "max_iter"),
        ({"bound": "box"}, "bound"),
        ({"bound": "axis", "dynamics": "double"}, "single-integrator"),
        ({"continuation": 0}, "continuation"),
        ({"stage_iterations": -1}, "stage_iterations"),
        ({"round_iterations": 0}, "round_iterations"),
        ({"feasibility_tol": 0.0}, "feasibility_tol"),
        ({"feasibility_tol": 0.1}, "feasibility_tol"),
    ],
)
def test_bad_config_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PlannerConfig(**kwargs)


@pytest.mark.parametrize(
    "n_modes, stages, expected",
    [
        (10, None, [2, 3, 4, 6, 8, 10]),
        (5, None, [2, 3, 4, 5]),
        (10, 3, [2, 4, 10]),
        (10, 2, [2, 10]),
        (10, 1, [10]),
        (12, 4, [2, 3, 6, 12]),
        (2, 3, [2]),
        (1, None, [1]),
    ],
)
def test_continuation_stages_end_with_every_mode(n_modes, stages, expected):
    assert optimizer._mode_schedule(n_modes, stages) == expected


def test_the_forecast_schedule_keeps_every_constraint_of_a_windowed_plan(phi):
    frames = np.stack([phi, phi[::-1], phi[:, ::-1], phi[::-1, ::-1]])
    starts = np.array([[5.0, 5.0], [95.0, 5.0], [50.0, 75.0], [5.0, 75.0], [95.0, 75.0]])
    full = PlannerConfig(horizon=40, n_modes=10)
    fast = PlannerConfig(horizon=40, n_modes=10, **FORECAST_SCHEDULE)
    slow, quick = plan_ergodic(frames, starts, EXTENT, full), plan_ergodic(frames, starts, EXTENT, fast)
    assert quick.iterations < slow.iterations
    steps = np.linalg.norm(np.diff(quick.trajectories, axis=1), axis=2)
    assert steps.max() <= full.step_bound(EXTENT) * (1 + 1e-9)
    np.testing.assert_allclose(quick.trajectories[:, 0], starts, atol=1e-6)
    cold = _cold_metric(frames, starts)
    assert quick.ergodic_metric < 0.5 * cold and slow.ergodic_metric < 0.5 * cold


def _cold_metric(frames, starts):
    """The windowed metric of the planner's straight-line start."""
    guess = optimizer._cold_guess(starts, 40, PlannerConfig().step_bound(EXTENT), EXTENT)
    return windowed_ergodic_metric(guess, frames, EXTENT, 10)


def test_rounds_go_on_past_their_number_while_the_plan_would_be_refused(phi, monkeypatch):
    # the loose continuation stages overstep the bound; one round of one iteration cannot repair it
    monkeypatch.setattr(optimizer, "MAX_ROUNDS", 1)
    starts = np.array([[5.0, 5.0], [95.0, 75.0]])
    config = PlannerConfig(horizon=20, n_modes=5, continuation=2, stage_iterations=10, round_iterations=1)
    violations = []
    original = optimizer._Formulation.update_multipliers

    def spy(form, y):
        violations.append(form.violation(y))
        original(form, y)

    monkeypatch.setattr(optimizer._Formulation, "update_multipliers", spy)
    plan = plan_ergodic(phi, starts, EXTENT, config)
    rounds = violations[2:]  # after the two continuation stages
    assert rounds[0] > optimizer.MAX_VIOLATION and len(rounds) > 1
    assert rounds[-1] <= optimizer.MAX_VIOLATION
    steps = np.linalg.norm(np.diff(plan.trajectories, axis=1), axis=2)
    assert steps.max() <= config.step_bound(EXTENT) * (1 + 1e-9)
