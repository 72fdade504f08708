"""REFERENCE ONLY: the planner's former CasADi/IPOPT formulation, kept for ``bench/planner.py``'s
"today" column. Not used by the service.

Single-integrator dynamics. Decision vector w = [states (N, T, 2), controls (N, T - 1, 2), c],
flattened in that order; with the exact Hessian the K^2 Fourier coefficients c are lifted into
variables tied to the states by c = mean F_k(z) (K <= 6 and N T K^2 <= 25,000), otherwise
IPOPT's limited-memory Hessian works on the unlifted metric. Normalised coordinates z = x / L.
"""

from __future__ import annotations

import time
from functools import lru_cache

import casadi as ca
import numpy as np

from mission_service.planning.ergodic import Basis, ergodic_metric, unit_metric
from mission_service.planning.optimizer import (
    Plan,
    PlannerConfig,
    PlanningError,
    _clip_norm,
    _cold_guess,
    _integrate_single,
)

SUCCESS = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})


def lifted(n_agents: int, horizon: int, n_modes: int) -> bool:
    """Whether the former ``hessian="auto"`` chose the exact, lifted formulation."""
    return n_modes <= 6 and n_agents * horizon * n_modes**2 <= 25_000


@lru_cache(maxsize=8)
def build(n: int, t: int, k: int, aspect: tuple[float, float], exact: bool) -> ca.Function:
    """The IPOPT solver of one structure; parameters p = [psi (K^2), weights (K^2), r_eff]."""
    states, controls = ca.SX.sym("x", 2, n * t), ca.SX.sym("u", 2, n * (t - 1))
    coeffs = ca.SX.sym("c", k * k if exact else 0)
    psi, lam, r_eff = ca.SX.sym("psi", k * k), ca.SX.sym("lam", k * k), ca.SX.sym("r")
    modes = ca.DM(np.arange(k, dtype=float))
    cx = ca.cos(np.pi / aspect[0] * ca.mtimes(modes, states[0, :]))
    cy = ca.cos(np.pi / aspect[1] * ca.mtimes(modes, states[1, :]))
    ky, kx = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    averages = ca.sum2(cx[kx.ravel().tolist(), :] * cy[ky.ravel().tolist(), :]) / (n * t)
    dyn = [
        states[:, a * t + 1 : (a + 1) * t]
        - states[:, a * t : (a + 1) * t - 1]
        - controls[:, a * (t - 1) : (a + 1) * (t - 1)]
        for a in range(n)
    ]
    g = [ca.vec(ca.horzcat(*dyn)), ca.sum1(controls**2).T]
    if exact:
        g.insert(0, coeffs - averages)
    nlp = {
        "x": ca.vertcat(ca.vec(states), ca.vec(controls), coeffs),
        "p": ca.vertcat(psi, lam, r_eff),
        "f": ca.sum1(lam * ((coeffs if exact else averages) - psi) ** 2) + r_eff * ca.sumsqr(controls),
        "g": ca.vertcat(*g),
    }
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.max_iter": 500,
        "ipopt.tol": 1e-5,
        "ipopt.acceptable_tol": 1e-3,
        "ipopt.constr_viol_tol": 1e-6,
        "ipopt.acceptable_constr_viol_tol": 1e-5,
        "ipopt.mu_strategy": "adaptive",
        "ipopt.warm_start_init_point": "yes",
        "ipopt.warm_start_bound_push": 1e-9,
        "ipopt.warm_start_mult_bound_push": 1e-9,
        "error_on_fail": False,
    }
    if not exact:
        opts["ipopt.hessian_approximation"] = "limited-memory"
    return ca.nlpsol("ergodic", "ipopt", nlp, opts)


def plan_ipopt(
    phi: np.ndarray,
    starts: np.ndarray,
    extent: tuple[float, float],
    config: PlannerConfig,
    *,
    initial_guess: np.ndarray | None = None,
    window_starts: np.ndarray | None = None,
) -> Plan:
    """The former ``plan_ergodic`` (single integrator, default options, one window), as a :class:`Plan`."""
    if window_starts is not None:
        raise ValueError("the IPOPT reference plans on one distribution: window_starts must be None")
    n, t, k = len(starts), config.horizon, config.n_modes
    scale = float(max(extent))
    aspect = (extent[0] / scale, extent[1] / scale)
    step = config.step_bound(extent)
    u_max = step / scale
    exact = lifted(n, t, k)
    solver = build(n, t, k, aspect, exact)
    basis = Basis(extent=aspect, n_modes=k)
    psi = basis.distribution_coefficients(phi) * basis.norms
    lam = basis.weights * basis.norms**-2 * aspect[0] * aspect[1]
    p = np.concatenate([psi.ravel(), lam.ravel(), [config.control_weight / (n * (t - 1) * u_max**2)]])

    guess = _cold_guess(starts, t, step, extent) if initial_guess is None else np.asarray(initial_guess, float)
    guess = np.clip(guess, 0.0, extent) / scale
    guess[:, 0] = starts / scale
    guess = _integrate_single(guess[:, 0], _clip_norm(np.diff(guess, axis=1), 0.999 * u_max), aspect)
    c0 = (basis.coefficients(guess) * basis.norms).ravel() if exact else np.zeros(0)
    w0 = np.concatenate([guess.ravel(), np.diff(guess, axis=1).ravel(), c0])
    lb, ub = np.zeros((2, n * t)), np.array(aspect)[:, None] * np.ones((1, n * t))
    first = np.arange(n) * t
    lb[:, first] = ub[:, first] = starts.T / scale
    free = np.full(2 * n * (t - 1) + len(c0), np.inf)
    n_eq, n_ctrl = len(c0) + 2 * n * (t - 1), n * (t - 1)

    began = time.perf_counter()
    sol = solver(
        x0=w0,
        p=p,
        lbx=np.concatenate([lb.ravel(order="F"), -free]),
        ubx=np.concatenate([ub.ravel(order="F"), free]),
        lbg=np.zeros(n_eq + n_ctrl),
        ubg=np.concatenate([np.zeros(n_eq), np.full(n_ctrl, u_max**2)]),
    )
    seconds = time.perf_counter() - began
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    if status not in SUCCESS:
        raise PlanningError(f"IPOPT failed: {status}")
    w = np.asarray(sol["x"]).ravel()
    u = w[2 * n * t : 2 * n * t + 2 * n * (t - 1)].reshape(n, t - 1, 2)
    controls = _clip_norm(u, u_max) * scale
    traj = _integrate_single(starts, controls, extent)
    metric = ergodic_metric(traj, phi, extent, k)
    return Plan(
        trajectories=traj,
        controls=controls,
        ergodic_metric=metric,
        ergodic_metric_unit=unit_metric(metric, extent),
        cost=float(sol["f"]),
        iterations=int(stats.get("iter_count", 0)),
        seconds=seconds,
        status=status,
    )
