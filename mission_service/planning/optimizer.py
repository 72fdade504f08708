"""Multi-agent ergodic trajectory optimisation (the paper's eq. for J) by projected Newton.

The team's states minimise the ergodic metric plus a control cost, subject to the dynamics,
a bound on each step, states inside the space and fixed starts.

The problem is posed in normalised coordinates z = x / L, L = max(Lx, Ly), so the space is
[0, Lx / L] x [0, Ly / L] and every variable is of order one. The variables are the states
after the start, one stage per (agent, step): positions for single-integrator dynamics,
positions and velocities for double-integrator ones. Positions keep to the space as simple
bounds; the step (or speed and acceleration) bounds and the double integrator's dynamics are
kept by an augmented Lagrangian, so the objective's Hessian is block tridiagonal over the
stages plus the low-rank term J^T J of the metric (J: r = W K^2 rows, one per Fourier mode
and window). Each Newton step solves that system exactly, in O(N T (b^3 + r^2) + r^3) with a
banded Cholesky factor and the Woodbury identity, or, when the rows are many and each window's
rows touch only its own states, with one dense Cholesky factor per window
(:mod:`mission_service.planning._newton` takes the cheaper);
there is nothing to build or compile per problem structure.

Measured on 100 x 100 maps of 8 peaks (``bench/planner.py``, 5 maps, 2-core machine) against
the IPOPT formulation it replaces (coefficients lifted into variables, exact Hessian; L-BFGS
past K = 6), in the same run: 5 agents, T = 40, K = 5, a cold re-plan in 0.08 s (0.05-0.12)
against 0.36 s (0.22-0.51), median unit-square metric 1.6e-4 against 3.2e-4; 10 agents,
T = 100, K = 10 in 0.55 s (0.34-0.60) against 2.5 s (1.8-4.4), after a first call of 3.2 s
that builds its solver, metric 6.6e-5 against 4.8e-4. Two choices make the metric lower, not
only the solve faster:

- Mode continuation: the metric is first fitted on the modes k_x, k_y < 2, then on more
  modes, stage by stage, each stage starting from the last one's plan. The coarse modes
  place the agents over the mass of the distribution before the fine ones shape the paths,
  which avoids the poor local minima that a straight-line start falls into.
- A loose step bound first: the early stages weigh a violated bound lightly, the last ones
  enforce it (multipliers and a growing penalty); the answer is then projected onto the
  bound exactly and checked.

The cost is E_unit + R sum_t |u_t / u_max|^2 / (N (T - 1)), with E_unit the metric on the
unit square (scale free) and R the weight of the mean squared relative control effort.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mission_service.planning import _newton
from mission_service.planning._objective import WindowedMetric
from mission_service.planning._validate import check_grid
from mission_service.planning.ergodic import Basis, check_windows, unit_metric, windowed_ergodic_metric

Dynamics = Literal["single", "double"]
StepBound = Literal["norm", "axis"]

LOOSE_PENALTY = 2e-3
"""Penalty weight of the constraints during mode continuation, on the mean over the steps of the
squared relative violation (a unit-square metric is of order 1e-2 .. 1e-5)."""
FINAL_PENALTY = 2.0
"""Penalty weight of the first round on all modes; later rounds multiply it by ten while the
violation falls less than fourfold in a round."""
STAGE_ITERATIONS = 10
"""Default most Newton iterations per continuation stage."""
ROUND_ITERATIONS = 15
"""Default most Newton iterations per augmented-Lagrangian round on all modes."""
MAX_ROUNDS = 6
"""Most augmented-Lagrangian rounds on all modes, unless the plan still violates its constraints
by more than MAX_VIOLATION: then rounds go on while iterations remain."""
FEASIBILITY_TOL = 1e-6
"""Default relative constraint violation below which the rounds on all modes stop."""
INITIAL_SHIFT = 1e-3
"""Starting Levenberg-Marquardt shift, relative to the Hessian's mean diagonal."""
MAX_VIOLATION = 1e-3
"""Largest relative constraint violation of the solver's answer accepted (then projected)."""


class PlanningError(RuntimeError):
    """The solver failed or returned an infeasible plan; the message says why."""


@dataclass(frozen=True)
class PlannerConfig:
    """Options of the ergodic planner.

    Attributes
    ----------
    horizon : T, states per agent including the start.
    n_modes : K, Fourier modes per axis.
    max_step : largest move of an agent per time step, metres; None means a tenth of the
        shorter side, as in the authors' code. With double-integrator dynamics it bounds the
        speed (metres per step) and ``max_step / 2`` bounds the change of speed per step.
    dynamics : "single" (x' = x + u) or "double" (x' = x + v + u / 2, v' = v + u).
    bound : "norm" (|u| <= u_max) or "axis" (|u_x|, |u_y| <= u_max each, as the authors'
        code bounds its controls; single-integrator dynamics only).
    return_to_start : end every agent's plan where it starts (x_T = x_0, within the solver's
        feasibility tolerance), as the authors' code asks.
    control_weight : R, weight of the mean squared relative control effort.
    max_iter : most Newton iterations in all.
    tol : a Newton stage stops when its predicted decrease falls below ``tol`` times the
        objective.
    continuation : mode-continuation stages; None for 2, 3, 4, then every second bound up to
        K (K = 10: 2, 3, 4, 6, 8, 10); s for s bounds from 2 to K evenly spaced in log K
        (s = 3, K = 10: 2, 4, 10). Each stage fits the modes max(k_x, k_y) < its bound.
    stage_iterations : most Newton iterations of a continuation stage.
    round_iterations : most Newton iterations of an augmented-Lagrangian round on all modes.
    feasibility_tol : relative constraint violation below which those rounds stop.
    """

    horizon: int = 40
    n_modes: int = 5
    max_step: float | None = None
    dynamics: Dynamics = "single"
    bound: StepBound = "norm"
    return_to_start: bool = False
    control_weight: float = 1e-4
    max_iter: int = 500
    tol: float = 1e-5
    continuation: int | None = None
    stage_iterations: int = STAGE_ITERATIONS
    round_iterations: int = ROUND_ITERATIONS
    feasibility_tol: float = FEASIBILITY_TOL

    def __post_init__(self) -> None:
        if self.horizon < 2:
            raise ValueError(f"horizon must be at least 2, got {self.horizon}")
        if self.n_modes < 1:
            raise ValueError(f"n_modes must be at least 1, got {self.n_modes}")
        if self.max_step is not None and not (np.isfinite(self.max_step) and self.max_step > 0):
            raise ValueError(f"max_step (u_max) must be positive, got {self.max_step}")
        if self.dynamics not in ("single", "double"):
            raise ValueError(f"dynamics must be 'single' or 'double', got {self.dynamics!r}")
        if self.bound not in ("norm", "axis"):
            raise ValueError(f"bound must be 'norm' or 'axis', got {self.bound!r}")
        if self.bound == "axis" and self.dynamics != "single":
            raise ValueError("bound 'axis' needs single-integrator dynamics")
        if not (np.isfinite(self.control_weight) and self.control_weight >= 0):
            raise ValueError(f"control_weight must be nonnegative, got {self.control_weight}")
        if self.max_iter < 1:
            raise ValueError(f"max_iter must be at least 1, got {self.max_iter}")
        if not (np.isfinite(self.tol) and self.tol > 0):
            raise ValueError(f"tol must be positive, got {self.tol}")
        if self.continuation is not None and self.continuation < 1:
            raise ValueError(f"continuation must be at least 1 stage, got {self.continuation}")
        if self.stage_iterations < 0 or self.round_iterations < 1:
            raise ValueError(
                f"stage_iterations must be >= 0 and round_iterations >= 1, got {self.stage_iterations}, "
                f"{self.round_iterations}"
            )
        if not (0 < self.feasibility_tol <= MAX_VIOLATION):
            raise ValueError(f"feasibility_tol must be in (0, {MAX_VIOLATION}], got {self.feasibility_tol}")

    def step_bound(self, extent: tuple[float, float]) -> float:
        """The maximum step in metres for a space of ``extent``."""
        return self.max_step if self.max_step is not None else 0.1 * min(extent)


@dataclass(frozen=True)
class Plan:
    """A team plan and how it was found.

    Attributes
    ----------
    trajectories : (N, T, 2) positions, metres; [:, 0] are the starts.
    controls : (N, T - 1, 2) per-step moves (single) or speed changes (double), metres/step.
    ergodic_metric : the (windowed) metric of ``trajectories`` against the distribution, 1 / m^2.
    ergodic_metric_unit : the same on the unit square (scale free).
    cost : the cost of the plan (metric on the unit square plus control cost).
    iterations : Newton iterations.
    seconds : wall time of the solve.
    status : "converged", or "iteration_limit" when the iterations ran out first.
    velocities : (N, T, 2) metres/step for double-integrator plans, else None.
    """

    trajectories: np.ndarray
    controls: np.ndarray
    ergodic_metric: float
    ergodic_metric_unit: float
    cost: float
    iterations: int
    seconds: float
    status: str
    velocities: np.ndarray | None = None

    def to_dict(self, extent: tuple[float, float]) -> dict:
        """A JSON-ready summary: lists and plain numbers."""
        return {
            "trajectories": self.trajectories.tolist(),
            "extent": [float(extent[0]), float(extent[1])],
            "ergodic_metric": self.ergodic_metric,
            "ergodic_metric_unit": self.ergodic_metric_unit,
            "cost": self.cost,
            "iterations": self.iterations,
            "seconds": self.seconds,
            "status": self.status,
        }


def _psd_2x2(h: np.ndarray) -> np.ndarray:
    """Symmetric 2 x 2 blocks (..., 2, 2) with their negative eigenvalues set to zero.

    (A + |A|) / 2 with |A| = sqrt(A^2) = (A^2 + |det A| I) / sqrt(tr A^2 + 2 |det A|).
    """
    a, b, c = h[..., 0, 0], h[..., 0, 1], h[..., 1, 1]
    det = np.abs(a * c - b * b)
    scale = 0.5 / np.maximum(np.sqrt(a * a + 2.0 * b * b + c * c + 2.0 * det), 1e-300)
    out = np.empty_like(h)
    out[..., 0, 0] = 0.5 * a + (a * a + b * b + det) * scale
    out[..., 1, 1] = 0.5 * c + (b * b + c * c + det) * scale
    out[..., 0, 1] = out[..., 1, 0] = b * (0.5 + (a + c) * scale)
    return out


@dataclass(frozen=True)
class _Bound:
    """A norm bound |A y_pair| <= limit on each pair of consecutive stages (or each stage);
    a one-row A bounds one component."""

    matrix: np.ndarray  # (d, 2 b) on [y_t, y_{t+1}], or (d, b) on y_t, d = 1 or 2
    limit: float


class _Formulation:
    """The planning problem over the free stages y (N, T - 1, b), normalised units.

    Pair terms act on consecutive stages [y_t, y_{t+1}] of an agent, t = 0 .. T - 2, with
    y_0 the fixed start: the control cost, the step (single) or acceleration (double) bound
    and the double integrator's dynamics. Stage terms act on each free stage: the speed bound.
    """

    def __init__(
        self,
        metric: WindowedMetric,
        start: np.ndarray,
        dynamics: str,
        u_max: float,
        r_eff: float,
        *,
        bound: str = "norm",
        return_to_start: bool = False,
    ):
        self.metric = metric
        self.start = start  # (N, b)
        self.n, self.t = metric.n_agents, metric.horizon
        self.b = start.shape[1]
        eye = np.eye(2)
        zero = np.zeros((2, 2))
        if dynamics == "single":
            self.control = np.hstack([-eye, eye])  # u_t = x_{t+1} - x_t
            rows = [self.control] if bound == "norm" else [self.control[:1], self.control[1:]]
            self.pair_bounds = [_Bound(m, u_max) for m in rows]
            self.equalities = np.zeros((0, 4))
            self.stage_bounds: list[_Bound] = []
        else:
            self.control = np.hstack([zero, -eye, zero, eye])  # u_t = v_{t+1} - v_t
            self.pair_bounds = [_Bound(self.control, 0.5 * u_max)]
            # (x' - x - (v + v') / 2) / u_max, relative like the bounds
            self.equalities = np.hstack([-eye, -0.5 * eye, eye, -0.5 * eye]) / u_max
            self.stage_bounds = [_Bound(np.hstack([zero, eye]), u_max)]
        self.r_eff = r_eff
        self.u_max = u_max
        self.return_to_start = return_to_start
        self.end_mult = np.zeros((self.n, 2))
        shape = (self.n, self.t - 1)
        self.pair_mult = [np.zeros(shape) for _ in self.pair_bounds]
        self.stage_mult = [np.zeros(shape) for _ in self.stage_bounds]
        self.eq_mult = np.zeros((*shape, len(self.equalities)))
        self.lower = np.full((*shape, self.b), -np.inf)
        self.upper = np.full((*shape, self.b), np.inf)
        self.lower[..., :2] = 0.0
        self.upper[..., :2] = metric.aspect
        self.modes = np.ones((metric.n_modes, metric.n_modes), dtype=bool)
        self.penalty = LOOSE_PENALTY

    def _end(self, stages: np.ndarray) -> np.ndarray:
        """(x_T - x_0) / u_max (N, 2): the residual of the return to the start."""
        return (stages[:, -1, :2] - stages[:, 0, :2]) / self.u_max

    @property
    def end_penalty(self) -> float:
        """The return's penalty: the steps' penalty times T - 1, as it is one residual an agent, not one a step."""
        return self.penalty * (self.t - 1)

    def stages(self, y: np.ndarray) -> np.ndarray:
        """All stages (N, T, b), the start first."""
        return np.concatenate([self.start[:, None], y.reshape(self.n, self.t - 1, self.b)], axis=1)

    def pairs(self, stages: np.ndarray) -> np.ndarray:
        """[y_t, y_{t+1}] (N, T - 1, 2 b)."""
        return np.concatenate([stages[:, :-1], stages[:, 1:]], axis=-1)

    def _bound_terms(self, vectors: np.ndarray, bound: _Bound, mult: np.ndarray):
        """PHR augmented-Lagrangian term of |v| <= limit: value, multiplier estimate, q."""
        q = np.sum(vectors**2, axis=-1) / bound.limit**2 - 1.0
        active = np.maximum(mult + self.penalty * q, 0.0)
        value = float(np.sum(active**2 - mult**2)) / (2.0 * self.penalty)
        return value, active, q

    def value(self, y: np.ndarray) -> float:
        """The augmented objective at y (flat)."""
        stages = self.stages(y)
        pairs = self.pairs(stages)
        total = self.metric.value(stages[..., :2], self.modes)
        total += self.r_eff * float(np.sum((pairs @ self.control.T) ** 2))
        for bound, mult in zip(self.pair_bounds, self.pair_mult, strict=True):
            total += self._bound_terms(pairs @ bound.matrix.T, bound, mult)[0]
        for bound, mult in zip(self.stage_bounds, self.stage_mult, strict=True):
            total += self._bound_terms(stages[:, 1:] @ bound.matrix.T, bound, mult)[0]
        if len(self.equalities):
            e = pairs @ self.equalities.T
            total += float(np.sum(self.eq_mult * e) + 0.5 * self.penalty * np.sum(e * e))
        if self.return_to_start:
            e = self._end(stages)
            total += float(np.sum(self.end_mult * e) + 0.5 * self.end_penalty * np.sum(e * e))
        return total

    def model(self, y: np.ndarray) -> _newton.Model:
        """Value, gradient and structured Hessian of the augmented objective at y (flat)."""
        n, t, b = self.n, self.t, self.b
        stages = self.stages(y)
        pairs = self.pairs(stages)
        d = self.metric.derivatives(stages[..., :2], self.modes)
        value = d.value
        grad = np.zeros((n, t - 1, b))
        diag = np.zeros((n, t - 1, b, b))
        grad[..., :2] = d.gradient[:, 1:]
        diag[..., :2, :2] = _psd_2x2(d.curvature[:, 1:])
        # pair terms: gradient (N, T-1, 2b) and Hessian (N, T-1, 2b, 2b) in [y_t, y_{t+1}]
        u = pairs @ self.control.T
        value += self.r_eff * float(np.sum(u * u))
        pair_grad = 2.0 * self.r_eff * u @ self.control
        pair_hess = np.broadcast_to(2.0 * self.r_eff * self.control.T @ self.control, (n, t - 1, 2 * b, 2 * b)).copy()
        for bound, mult in zip(self.pair_bounds, self.pair_mult, strict=True):
            part, active, _ = self._bound_terms(pairs @ bound.matrix.T, bound, mult)
            value += part
            g, h = self._bound_derivatives(pairs @ bound.matrix.T, bound, active)
            pair_grad += g @ bound.matrix
            pair_hess += bound.matrix.T @ h @ bound.matrix
        if len(self.equalities):
            e = pairs @ self.equalities.T
            value += float(np.sum(self.eq_mult * e) + 0.5 * self.penalty * np.sum(e * e))
            pair_grad += (self.eq_mult + self.penalty * e) @ self.equalities
            pair_hess += self.penalty * self.equalities.T @ self.equalities
        for bound, mult in zip(self.stage_bounds, self.stage_mult, strict=True):
            part, active, _ = self._bound_terms(stages[:, 1:] @ bound.matrix.T, bound, mult)
            value += part
            g, h = self._bound_derivatives(stages[:, 1:] @ bound.matrix.T, bound, active)
            grad += g @ bound.matrix
            diag += bound.matrix.T @ h @ bound.matrix
        if self.return_to_start:
            e = self._end(stages)
            value += float(np.sum(self.end_mult * e) + 0.5 * self.end_penalty * np.sum(e * e))
            grad[:, -1, :2] += (self.end_mult + self.end_penalty * e) / self.u_max
            diag[:, -1, :2, :2] += (self.end_penalty / self.u_max**2) * np.eye(2)
        # pair t joins stage t (the start when t = 0) to free stage t + 1, index t
        grad += pair_grad[..., b:]
        grad[:, :-1] += pair_grad[:, 1:, :b]
        diag += pair_hess[..., b:, b:]
        diag[:, :-1] += pair_hess[:, 1:, :b, :b]
        off = np.zeros((n, t - 1, b, b))
        off[:, :-1] = pair_hess[:, 1:, :b, b:]
        # a window's rows on its free stages: state i is free stage i - 1, the start is fixed
        blocks = []
        for rows, window in zip(d.jacobians, d.windows, strict=True):
            skip = 1 if window.start == 0 else 0
            if window.stop - window.start <= skip:
                continue
            block = rows[:, skip:]
            if b > 2:
                block = np.concatenate([block, np.zeros((*block.shape[:-1], b - 2))], axis=-1)
            blocks.append(_newton.RowBlock(window.start + skip - 1, block))
        return _newton.Model(
            value=value,
            gradient=grad.ravel(),
            diag=diag.reshape(-1, b, b),
            off=off.reshape(-1, b, b)[:-1],
            lowrank=tuple(blocks),
            chains=n,
        )

    def _bound_derivatives(self, vectors: np.ndarray, bound: _Bound, active: np.ndarray):
        """Gradient (..., 2) and Hessian (..., 2, 2) of the bound's term in the bounded vector."""
        scale = 2.0 / bound.limit**2
        grad = (active * scale)[..., None] * vectors
        hess = (active * scale)[..., None, None] * np.eye(vectors.shape[-1])
        hess = (
            hess
            + ((active > 0) * self.penalty * scale**2)[..., None, None] * vectors[..., :, None] * vectors[..., None, :]
        )
        return grad, hess

    def violation(self, y: np.ndarray) -> float:
        """The largest relative violation of the bounds and dynamics at y."""
        stages = self.stages(y)
        pairs = self.pairs(stages)
        worst = 0.0
        for bound in self.pair_bounds:
            worst = max(worst, float(np.max(np.linalg.norm(pairs @ bound.matrix.T, axis=-1))) / bound.limit - 1.0)
        for bound in self.stage_bounds:
            worst = max(
                worst, float(np.max(np.linalg.norm(stages[:, 1:] @ bound.matrix.T, axis=-1))) / bound.limit - 1.0
            )
        if len(self.equalities):
            worst = max(worst, float(np.max(np.abs(pairs @ self.equalities.T))))
        if self.return_to_start:
            worst = max(worst, float(np.max(np.abs(self._end(stages)))))
        return worst

    def update_multipliers(self, y: np.ndarray) -> None:
        """The augmented Lagrangian's first-order multiplier update at y."""
        stages = self.stages(y)
        pairs = self.pairs(stages)
        for i, bound in enumerate(self.pair_bounds):
            self.pair_mult[i] = self._bound_terms(pairs @ bound.matrix.T, bound, self.pair_mult[i])[1]
        for i, bound in enumerate(self.stage_bounds):
            self.stage_mult[i] = self._bound_terms(stages[:, 1:] @ bound.matrix.T, bound, self.stage_mult[i])[1]
        if len(self.equalities):
            self.eq_mult = self.eq_mult + self.penalty * (pairs @ self.equalities.T)
        if self.return_to_start:
            self.end_mult = self.end_mult + self.end_penalty * self._end(stages)


def _mode_schedule(n_modes: int, stages: int | None = None) -> list[int]:
    """Continuation stages, each the bound on max(k_x, k_y) + 1 of the modes fitted, ending with
    K: 2, 3, 4, then every second one (K = 10: 2, 3, 4, 6, 8, 10); or ``stages`` bounds from 2
    to K evenly spaced in log K (3 stages, K = 10: 2, 4, 10)."""
    if stages is None:
        return sorted({*range(2, min(n_modes, 5)), *range(6, n_modes, 2), n_modes})
    if n_modes <= 2 or stages == 1:
        return [n_modes]
    return sorted({*np.floor(np.geomspace(2, n_modes, stages)).astype(int).tolist(), n_modes})


def _solve(form: _Formulation, y0: np.ndarray, config: PlannerConfig) -> tuple[np.ndarray, int, bool]:
    """Mode continuation, then augmented-Lagrangian rounds on all modes; (y, iterations, converged)."""
    k = form.metric.n_modes
    ky, kx = np.indices((k, k))
    y, used, lower, upper = y0.ravel(), 0, form.lower.ravel(), form.upper.ravel()
    shift = INITIAL_SHIFT

    def run(max_iter: int) -> bool:
        nonlocal y, used, shift
        budget = min(max_iter, config.max_iter - used)
        if budget <= 0:
            return False
        tol = config.tol * max(form.value(y), 1e-12)
        result = _newton.minimise(form.value, form.model, y, lower, upper, max_iter=budget, tol=tol, shift=shift)
        y, used, shift = result.y, used + result.iterations, result.shift
        form.update_multipliers(y)
        return result.converged

    # penalties weigh the mean squared violation over the N (T - 1) steps, like the metric's mean
    per_step = 1.0 / (form.n * (form.t - 1))
    form.penalty = LOOSE_PENALTY * per_step
    for top in _mode_schedule(k, config.continuation):
        form.modes = np.maximum(kx, ky) < top
        run(config.stage_iterations)
    form.penalty = FINAL_PENALTY * per_step
    converged, last, rounds = False, np.inf, 0
    while True:
        converged = run(config.round_iterations)
        rounds += 1
        violation = form.violation(y)
        if violation <= config.feasibility_tol:
            break
        # past MAX_ROUNDS, go on only while the plan would be refused and iterations remain
        if rounds >= MAX_ROUNDS and (violation <= MAX_VIOLATION or used >= config.max_iter):
            break
        if violation > 0.25 * last:
            form.penalty *= 10.0
        last = violation
    converged = converged and form.violation(y) <= config.feasibility_tol
    return y.reshape(form.n, form.t - 1, form.b), used, converged


def _check_inputs(phi: np.ndarray, starts: np.ndarray, extent: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    phi = np.asarray(phi, dtype=float)
    frames = phi[None] if phi.ndim == 2 else phi
    if frames.ndim != 3 or len(frames) < 1:
        raise ValueError(f"phi must be a grid (ny, nx) or one per window (W, ny, nx), got shape {phi.shape}")
    frames = np.stack([check_grid("phi", frame, positive_sum=True) for frame in frames])
    if len(extent) != 2 or min(extent) <= 0 or not np.all(np.isfinite(extent)):
        raise ValueError(f"extent must be two positive lengths, got {extent}")
    starts = np.asarray(starts, dtype=float)
    if starts.ndim != 2 or starts.shape[1] != 2 or len(starts) < 1:
        raise ValueError(f"starts must have shape (N, 2), got {starts.shape}")
    if not np.all(np.isfinite(starts)):
        raise ValueError("starts must be finite")
    eps = 1e-9 * max(extent)
    if np.any(starts < -eps) or np.any(starts[:, 0] > extent[0] + eps) or np.any(starts[:, 1] > extent[1] + eps):
        raise ValueError("starts: every start must lie inside the exploration space")
    return frames, np.clip(starts, 0.0, extent)


def _cold_guess(starts: np.ndarray, horizon: int, step: float, extent: tuple[float, float]) -> np.ndarray:
    """Straight runs at 0.7 of the step bound, agents fanned out in direction, mirrored at walls: (N, T, 2)."""
    n = len(starts)
    angle = 2.0 * np.pi * np.arange(n) / n + np.pi / 4.0
    direction = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    travel = starts[:, None, :] + 0.7 * step * np.arange(horizon)[None, :, None] * direction[:, None, :]
    size = np.asarray(extent, dtype=float)
    folded = np.mod(travel, 2.0 * size)
    return np.where(folded > size, 2.0 * size - folded, folded)


def _clip_norm(vectors: np.ndarray, bound: float) -> np.ndarray:
    """Vectors (..., 2) shortened where longer than ``bound``."""
    length = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return vectors * np.minimum(1.0, bound / np.maximum(length, 1e-300))


def _integrate_single(starts: np.ndarray, moves: np.ndarray, extent: tuple[float, float]) -> np.ndarray:
    """Positions (N, T, 2) from starts (N, 2) and moves (N, T - 1, 2), metres, kept in the space.

    Projection onto the box is non-expansive, so no step grows longer than its move.
    """
    path = np.concatenate([starts[:, None], starts[:, None] + np.cumsum(moves, axis=1)], axis=1)
    return np.clip(path, 0.0, extent)


def _integrate_double(
    starts: np.ndarray, v0: np.ndarray, accel: np.ndarray, v_max: float, extent: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (N, T, 2) of x' = x + (v + v') / 2, v' = v + u with |v| <= v_max."""
    n, steps = accel.shape[0], accel.shape[1]
    vel = np.empty((n, steps + 1, 2))
    vel[:, 0] = v0
    for k in range(steps):
        vel[:, k + 1] = _clip_norm(vel[:, k] + accel[:, k], v_max)
    moves = 0.5 * (vel[:, 1:] + vel[:, :-1])
    return _integrate_single(starts, moves, extent), vel


def shift_plan(plan: Plan, steps: int, starts: np.ndarray) -> np.ndarray:
    """A warm start from the tail of ``plan``: its states after ``steps`` steps, padded with
    the last state, and with the first state replaced by the agents' current ``starts``: (N, T, 2)."""
    traj = plan.trajectories
    tail = traj[:, min(steps, traj.shape[1] - 1) :]
    pad = np.repeat(tail[:, -1:], traj.shape[1] - tail.shape[1], axis=1)
    guess = np.concatenate([tail, pad], axis=1)
    guess[:, 0] = starts
    return guess


def plan_ergodic(
    phi: np.ndarray,
    starts: np.ndarray,
    extent: tuple[float, float],
    config: PlannerConfig = PlannerConfig(),
    *,
    initial_guess: np.ndarray | None = None,
    start_velocities: np.ndarray | None = None,
    window_starts: np.ndarray | None = None,
    window_weights: np.ndarray | None = None,
) -> Plan:
    """Plan ergodic trajectories for a team over a distribution, fixed or changing in time.

    Parameters
    ----------
    phi : (ny, nx) nonnegative information distribution, indexed [y, x]; or (W, ny, nx), one
        per window of consecutive time steps, the metric then being the weighted sum over
        windows of the metric of the states in each window (all agents) against its phi.
    starts : (N, 2) the agents' current positions, metres.
    extent : (Lx, Ly) metres.
    config : planner options.
    initial_guess : (N, T, 2) positions to start from (e.g. :func:`shift_plan`).
    start_velocities : (N, 2) metres/step, double-integrator dynamics only; default zero.
    window_starts : (W,) first time step (state index, 0 .. T - 1) of each window, 0 first;
        default: W nearly equal windows.
    window_weights : (W,) weights of the windows; default: each window's share of the steps.

    Returns
    -------
    The plan; raises :class:`PlanningError` when the solver fails or its answer is infeasible.

    Examples
    --------
    >>> phi = np.ones((20, 20))
    >>> plan = plan_ergodic(phi, np.array([[5.0, 5.0]]), (100.0, 100.0), PlannerConfig(horizon=10, n_modes=3))
    >>> plan.trajectories.shape
    (1, 10, 2)
    """
    frames, starts = _check_inputs(phi, starts, extent)
    n, t, k = len(starts), config.horizon, config.n_modes
    win_starts, win_weights = check_windows(t, len(frames), window_starts, window_weights)
    scale = float(max(extent))
    aspect = (extent[0] / scale, extent[1] / scale)
    step = config.step_bound(extent)
    u_max = step / scale

    basis = Basis(extent=aspect, n_modes=k)
    metric = WindowedMetric(
        aspect=aspect,
        target=np.stack([basis.distribution_coefficients(f) * basis.norms for f in frames]),
        weights=basis.weights * basis.norms**-2 * aspect[0] * aspect[1],
        window_starts=win_starts,
        window_weights=win_weights,
        n_agents=n,
        horizon=t,
    )
    r_eff = config.control_weight / (n * (t - 1) * u_max**2)

    guess = _cold_guess(starts, t, step, extent) if initial_guess is None else np.asarray(initial_guess, float)
    if guess.shape != (n, t, 2):
        raise ValueError(f"initial_guess must have shape {(n, t, 2)}, got {guess.shape}")
    guess = np.clip(guess, 0.0, extent) / scale
    guess[:, 0] = starts / scale
    guess = _integrate_single(guess[:, 0], _clip_norm(np.diff(guess, axis=1), 0.999 * u_max), aspect)

    v0 = np.zeros((n, 2)) if start_velocities is None else np.asarray(start_velocities, float) / scale
    if config.dynamics == "single":
        start, y0 = starts / scale, guess[:, 1:]
    else:
        start = np.concatenate([starts / scale, v0], axis=1)
        y0 = np.concatenate([guess[:, 1:], np.diff(guess, axis=1)], axis=2)
    form = _Formulation(
        metric, start, config.dynamics, u_max, r_eff, bound=config.bound, return_to_start=config.return_to_start
    )

    began = time.perf_counter()
    y, iterations, converged = _solve(form, y0, config)
    seconds = time.perf_counter() - began
    if not np.all(np.isfinite(y)):
        raise PlanningError(f"the solver returned non-finite values after {iterations} iterations")
    violation = form.violation(y.ravel())
    if violation > MAX_VIOLATION:
        raise PlanningError(
            f"the solver's plan violates its constraints by {violation:.2e} after {iterations} iterations"
        )

    stages = form.stages(y.ravel())
    if config.dynamics == "single":
        moves = np.diff(stages[..., :2], axis=1)
        moves = (_clip_norm(moves, u_max) if config.bound == "norm" else np.clip(moves, -u_max, u_max)) * scale
        traj, velocities, controls = _integrate_single(starts, moves, extent), None, moves
    else:
        controls = _clip_norm(np.diff(stages[..., 2:], axis=1), 0.5 * u_max) * scale
        traj, velocities = _integrate_double(starts, v0 * scale, controls, step, extent)
    metric_m = windowed_ergodic_metric(traj, frames, extent, k, window_starts=win_starts, window_weights=win_weights)
    metric_unit = unit_metric(metric_m, extent)
    effort = config.control_weight * float(np.mean(np.sum((controls / step) ** 2, axis=-1)))
    return Plan(
        trajectories=traj,
        controls=controls,
        ergodic_metric=metric_m,
        ergodic_metric_unit=metric_unit,
        cost=metric_unit + effort,
        iterations=iterations,
        seconds=seconds,
        status="converged" if converged else "iteration_limit",
        velocities=velocities,
    )
