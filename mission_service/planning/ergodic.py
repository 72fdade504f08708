"""The ergodic metric on a rectangle, with the cosine Fourier basis of the paper.

On S = [0, Lx] x [0, Ly] (metres) the basis functions are
F_k(x) = cos(k_x pi x / Lx) cos(k_y pi y / Ly) / h_k, with
h_k = sqrt(prod_i (L_i if k_i = 0 else L_i / 2)) so that each F_k has unit L2 norm, and the
weights are Lambda_k = (1 + |k|^2)^(-(v + 1) / 2) with v = 2 the space's dimension.
Coefficients are arrays (K, K) indexed [k_y, k_x], like the grids they come from.

The metric of a team is E = sum_k Lambda_k (c_k - phi_k)^2, where c_k is the time average of
F_k over all agents' states (the union of the team's trajectories) and phi_k the
coefficients of the information distribution. E scales as 1 / (Lx Ly); the value on the
unit square, E Lx Ly, is the scale-free figure (:func:`unit_metric`).

A target that changes in time is a sequence of W distributions, one per window of
consecutive time steps (:func:`check_windows`); the windowed metric is
sum_w beta_w sum_k Lambda_k (c^w_k - phi^w_k)^2, with c^w_k the average of F_k over the
states of all agents in the steps of window w (:func:`windowed_ergodic_metric`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from mission_service.planning._validate import check_grid

SPACE_DIM = 2


@dataclass(frozen=True)
class Basis:
    """The first K x K cosine modes on a rectangle.

    Attributes
    ----------
    extent : (Lx, Ly) metres.
    n_modes : K, modes per axis (k_i = 0 .. K - 1).
    """

    extent: tuple[float, float]
    n_modes: int

    def __post_init__(self) -> None:
        if int(self.n_modes) != self.n_modes or self.n_modes < 1:
            raise ValueError(f"n_modes must be an integer >= 1, got {self.n_modes}")
        if len(self.extent) != 2 or not all(np.isfinite(self.extent)) or min(self.extent) <= 0:
            raise ValueError(f"extent must be two positive lengths (Lx, Ly), got {self.extent}")

    @property
    def k(self) -> tuple[np.ndarray, np.ndarray]:
        """(ky, kx), each (K, K) integer mode numbers indexed [k_y, k_x]."""
        r = np.arange(self.n_modes)
        return np.meshgrid(r, r, indexing="ij")

    @property
    def norms(self) -> np.ndarray:
        """h_k (K, K)."""
        ky, kx = self.k
        lx, ly = self.extent
        return np.sqrt(np.where(kx == 0, lx, lx / 2) * np.where(ky == 0, ly, ly / 2))

    @property
    def weights(self) -> np.ndarray:
        """Lambda_k = (1 + |k|^2)^(-(v + 1) / 2), (K, K)."""
        ky, kx = self.k
        return (1.0 + kx**2 + ky**2) ** (-(SPACE_DIM + 1) / 2)

    def evaluate(self, points: np.ndarray) -> np.ndarray:
        """F_k at points (..., 2) metres: (..., K, K)."""
        p = np.asarray(points, dtype=float)
        r = np.arange(self.n_modes)
        cx = np.cos(np.pi * p[..., 0, None] * r / self.extent[0])
        cy = np.cos(np.pi * p[..., 1, None] * r / self.extent[1])
        return cy[..., :, None] * cx[..., None, :] / self.norms

    def coefficients(self, points: np.ndarray) -> np.ndarray:
        """c_k (K, K): the average of F_k over all points (..., 2), e.g. trajectories (N, T, 2)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(p) == 0:
            raise ValueError("trajectories must hold at least one state")
        r = np.arange(self.n_modes)
        cx = np.cos(np.pi * p[:, 0, None] * r / self.extent[0])
        cy = np.cos(np.pi * p[:, 1, None] * r / self.extent[1])
        return (cy.T @ cx) / len(p) / self.norms

    def distribution_coefficients(self, phi: np.ndarray) -> np.ndarray:
        """phi_k (K, K) of a gridded distribution phi (ny, nx), indexed [y, x].

        phi is normalised to a probability over the cells, sampled at cell centres, so
        phi_k = sum_cells p F_k(cell centre): a type-II DCT of p.
        """
        p = check_grid("phi", phi, positive_sum=True)
        ny, nx = p.shape
        if ny < self.n_modes or nx < self.n_modes:
            raise ValueError(f"phi of shape {p.shape} cannot resolve {self.n_modes} modes per axis")
        # the first K x K terms of the type-II DCT, as products with its cosines
        d = _cell_cosines(ny, self.n_modes) @ (p / p.sum()) @ _cell_cosines(nx, self.n_modes).T
        return d / self.norms


@lru_cache(maxsize=32)
def _cell_cosines(cells: int, n_modes: int) -> np.ndarray:
    """cos(pi k (i + 1/2) / n) (K, n): the modes at the centres of n cells along one axis."""
    out = np.cos(np.pi * np.arange(n_modes)[:, None] * (np.arange(cells) + 0.5) / cells)
    out.flags.writeable = False
    return out


def _check_trajectories(trajectories: np.ndarray) -> np.ndarray:
    t = np.asarray(trajectories, dtype=float)
    if t.ndim != 3 or t.shape[2] != 2 or t.shape[0] < 1 or t.shape[1] < 1:
        raise ValueError(f"trajectories must have shape (N, T, 2), got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("trajectories must contain only finite values")
    return t


def metric_from_coefficients(ck: np.ndarray, phik: np.ndarray, weights: np.ndarray) -> float:
    """sum_k Lambda_k (c_k - phi_k)^2 for coefficient arrays (K, K)."""
    return float(np.sum(weights * (ck - phik) ** 2))


def ergodic_metric(
    trajectories: np.ndarray,
    phi: np.ndarray,
    extent: tuple[float, float],
    n_modes: int = 10,
) -> float:
    """The ergodic metric of a team's trajectories against a distribution.

    Parameters
    ----------
    trajectories : (N, T, 2) positions (x east, y north) in metres.
    phi : (ny, nx) nonnegative distribution over the space, indexed [y, x]; normalised here.
    extent : (Lx, Ly) metres.
    n_modes : K modes per axis.

    Returns
    -------
    E, in 1 / m^2 (multiply by Lx Ly for the unit-square value).

    Examples
    --------
    >>> phi = np.ones((50, 50))
    >>> g = (np.arange(50) + 0.5) / 50
    >>> xs, ys = np.meshgrid(g, g)
    >>> traj = np.stack([xs.ravel(), ys.ravel()], axis=-1)[None]
    >>> ergodic_metric(traj, phi, (1.0, 1.0), 5) < 1e-20
    True
    """
    t = _check_trajectories(trajectories)
    basis = Basis(extent=(float(extent[0]), float(extent[1])), n_modes=n_modes)
    return metric_from_coefficients(basis.coefficients(t), basis.distribution_coefficients(phi), basis.weights)


def unit_metric(metric: float, extent: tuple[float, float]) -> float:
    """The metric rescaled to the unit square: E Lx Ly (scale free)."""
    return float(metric * extent[0] * extent[1])


def check_windows(
    horizon: int, n_windows: int, window_starts: np.ndarray | None = None, window_weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Validated windows of a horizon of T steps: their first steps and weights.

    Parameters
    ----------
    horizon : T, time steps.
    n_windows : W.
    window_starts : (W,) first time step of each window: 0 first, strictly increasing, below T;
        None splits the horizon into W nearly equal windows.
    window_weights : (W,) nonnegative beta_w with a positive sum; None weighs each window by
        its share of the steps (beta_w = steps in w / T).

    Returns
    -------
    (W,) int starts and (W,) float weights.
    """
    if n_windows < 1 or n_windows > horizon:
        raise ValueError(f"windows: need between 1 and T = {horizon} windows, got {n_windows}")
    if window_starts is None:
        starts = np.floor(np.arange(n_windows) * horizon / n_windows).astype(int)
    else:
        starts = np.asarray(window_starts)
        if starts.shape != (n_windows,) or not np.issubdtype(starts.dtype, np.integer):
            raise ValueError(f"window_starts must be {n_windows} integers, got {starts!r}")
        if starts[0] != 0 or np.any(np.diff(starts) <= 0) or starts[-1] >= horizon:
            raise ValueError(
                f"window_starts must start at 0 and increase strictly below T = {horizon}, got {starts.tolist()}"
            )
    if window_weights is None:
        weights = np.diff(np.append(starts, horizon)) / horizon
    else:
        weights = np.asarray(window_weights, dtype=float)
        if (
            weights.shape != (n_windows,)
            or not np.all(np.isfinite(weights))
            or np.any(weights < 0)
            or weights.sum() <= 0
        ):
            raise ValueError(
                f"window_weights must be {n_windows} nonnegative numbers with a positive sum, got {weights!r}"
            )
    return starts.astype(int), weights


def windowed_ergodic_metric(
    trajectories: np.ndarray,
    phi: np.ndarray,
    extent: tuple[float, float],
    n_modes: int = 10,
    *,
    window_starts: np.ndarray | None = None,
    window_weights: np.ndarray | None = None,
) -> float:
    """The ergodic metric of a team's trajectories against a distribution that changes in time.

    Parameters
    ----------
    trajectories : (N, T, 2) positions (x east, y north) in metres.
    phi : (W, ny, nx) nonnegative distributions, one per window, each indexed [y, x].
    extent : (Lx, Ly) metres.
    n_modes : K modes per axis.
    window_starts, window_weights : see :func:`check_windows`.

    Returns
    -------
    sum_w beta_w E_w in 1 / m^2, E_w the metric of the states in window w against phi[w];
    with W = 1 and the default weight, :func:`ergodic_metric`.
    """
    t = _check_trajectories(trajectories)
    phi = np.asarray(phi, dtype=float)
    if phi.ndim != 3:
        raise ValueError(f"phi must have shape (W, ny, nx), got {phi.shape}")
    starts, weights = check_windows(t.shape[1], len(phi), window_starts, window_weights)
    basis = Basis(extent=(float(extent[0]), float(extent[1])), n_modes=n_modes)
    ends = np.append(starts[1:], t.shape[1])
    return float(
        sum(
            w
            * metric_from_coefficients(basis.coefficients(t[:, a:b]), basis.distribution_coefficients(p), basis.weights)
            for p, a, b, w in zip(phi, starts, ends, weights, strict=True)
        )
    )
