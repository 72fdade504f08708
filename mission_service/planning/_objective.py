"""The windowed ergodic metric of a team's points and its derivatives, for the planner.

Points are z (N, T, 2) in normalised coordinates on [0, a_x] x [0, a_y] (x east, y north).
The T time steps are split into W consecutive windows; window w has target coefficients
psi^w and weight beta_w, and its coefficients c^w average the cosines over the states of
all agents in its steps. The metric is

    E = sum_w beta_w sum_k lam_k (c^w_k - psi^w_k)^2,   c^w_k = mean_{a, t in w} f_k(z_at),

with f_k(z) = cos(k_x pi z_x / a_x) cos(k_y pi z_y / a_y) (no normalisation: lam carries it).
Its Hessian is J^T J (J: rows sqrt(2 beta_w lam_k) dc^w_k / dz, one per window and mode) plus
a 2 x 2 block per point (the curvature of the cosines weighted by the residuals).
Coefficient arrays are indexed [w, k_y, k_x].
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Derivatives:
    """The metric at some points and its derivatives with respect to them.

    Attributes
    ----------
    value : E.
    gradient : (N, T, 2) dE / dz.
    curvature : (N, T, 2, 2) the per-point Hessian blocks (second derivatives of the cosines).
    jacobians : per window w, (m, L_w, N, 2) its m rows of J (one per mode in use) on the L_w
        states of the window (time-major), J being zero elsewhere; E's Hessian is J^T J + blockdiag(curvature).
    windows : (W,) the windows' time slices.
    """

    value: float
    gradient: np.ndarray
    curvature: np.ndarray
    jacobians: tuple[np.ndarray, ...]
    windows: tuple[slice, ...]

    def jacobian(self) -> np.ndarray:
        """J (W m, N T 2), dense."""
        n, t = self.gradient.shape[:2]
        out = np.zeros((len(self.windows), len(self.jacobians[0]), n, t, 2))
        for w, (rows, window) in enumerate(zip(self.jacobians, self.windows, strict=True)):
            out[w, :, :, window] = rows.transpose(0, 2, 1, 3)
        return out.reshape(-1, n * t * 2)


@dataclass(frozen=True)
class WindowedMetric:
    """The windowed ergodic metric on [0, a_x] x [0, a_y].

    Attributes
    ----------
    aspect : (a_x, a_y) the space in normalised units.
    target : (W, K, K) psi^w, coefficients of the unnormalised cosines.
    weights : (K, K) lam_k.
    window_starts : (W,) first time step of each window, starting at 0, increasing.
    window_weights : (W,) beta_w.
    n_agents : N.
    horizon : T.
    """

    aspect: tuple[float, float]
    target: np.ndarray
    weights: np.ndarray
    window_starts: np.ndarray
    window_weights: np.ndarray
    n_agents: int
    horizon: int

    @property
    def n_modes(self) -> int:
        """K, modes per axis."""
        return self.weights.shape[0]

    @cached_property
    def _lengths(self) -> np.ndarray:
        """States per window (W,)."""
        return np.diff(np.append(self.window_starts, self.horizon))

    @cached_property
    def _slices(self) -> tuple[slice, ...]:
        """The windows' time slices."""
        return tuple(slice(int(a), int(a + n)) for a, n in zip(self.window_starts, self._lengths, strict=True))

    def _cosines(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """cos and sin of k pi z_i / a_i, each (2, T, K, N), and the wavenumbers (2, K)."""
        k = self.n_modes
        base = np.pi / np.asarray(self.aspect, dtype=float)
        # e^{i k theta} as running products of e^{i theta}
        powers = np.empty((2, z.shape[1], k, z.shape[0]), dtype=complex)
        powers[:, :, 0] = 1.0
        powers[:, :, 1:] = np.exp(1j * base[:, None, None, None] * z.transpose(2, 1, 0)[:, :, None])
        np.cumprod(powers, axis=2, out=powers)
        return powers.real, powers.imag, base[:, None] * np.arange(k)

    def _residuals(self, cx: np.ndarray, cy: np.ndarray, modes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(c^w - psi^w) on the modes in use (W, K, K) from the cosines (T, K, N), and the
        windows' state counts (W,)."""
        counts = (self.n_agents * self._lengths).astype(float)
        per_state = np.matmul(cy, cx.swapaxes(1, 2))  # (T, K_y, K_x), summed over agents
        coeffs = np.add.reduceat(per_state, self.window_starts, axis=0)
        return (coeffs / counts[:, None, None] - self.target) * modes, counts

    def value(self, z: np.ndarray, modes: np.ndarray) -> float:
        """E at points z (N, T, 2) over the modes in use (bool (K, K))."""
        cos, _, _ = self._cosines(z)
        r, _ = self._residuals(cos[0], cos[1], modes)
        return float(np.sum(self.window_weights[:, None, None] * self.weights * r * r))

    def derivatives(self, z: np.ndarray, modes: np.ndarray) -> Derivatives:
        """E, its gradient, per-point curvature and J at points z (N, T, 2), modes in use (K, K)."""
        cos, sin, wavenumbers = self._cosines(z)
        cx, cy = cos  # (T, K, N)
        dcos = -sin * wavenumbers[:, None, :, None]
        dcx, dcy = dcos
        r, counts = self._residuals(cx, cy, modes)
        lam = self.window_weights[:, None, None] * self.weights
        value = float(np.sum(lam * r * r))
        window = np.repeat(np.arange(len(self._lengths)), self._lengths)  # (T,)
        grad_c = (2.0 * lam * r / counts[:, None, None])[window]  # (T, K_y, K_x)
        # per point, (T, K, N): G^T cy (summed over k_y), G cx (over k_x), G^T dcy
        cy_g = np.matmul(grad_c.swapaxes(1, 2), cy)
        cx_g = np.matmul(grad_c, cx)
        dcy_g = np.matmul(grad_c.swapaxes(1, 2), dcy)
        gradient = np.stack([np.sum(cy_g * dcx, 1), np.sum(cx_g * dcy, 1)], axis=-1).swapaxes(0, 1)
        curvature = np.empty((z.shape[1], z.shape[0], 2, 2))
        curvature[..., 0, 0] = -np.sum(cy_g * cx * wavenumbers[0, :, None] ** 2, 1)
        curvature[..., 1, 1] = -np.sum(cx_g * cy * wavenumbers[1, :, None] ** 2, 1)
        curvature[..., 0, 1] = curvature[..., 1, 0] = np.sum(dcy_g * dcx, 1)
        return Derivatives(value, gradient, curvature.swapaxes(0, 1), self._jacobians(cos, dcos, modes), self._slices)

    def _jacobians(self, cos: np.ndarray, dcos: np.ndarray, modes: np.ndarray) -> tuple[np.ndarray, ...]:
        """Per window, the rows of J (m, L_w, N, 2) from the cosines and their derivatives (2, T, K, N)."""
        ky, kx = np.nonzero(modes)
        t, n = cos.shape[1], cos.shape[3]
        if len(ky) == 0:
            return tuple(np.empty((0, length, n, 2)) for length in self._lengths)
        # every mode of the smallest box holding the modes in use, (k_y, k_x, T, N, 2): the
        # derivatives in x and y of cos(k_x ...) cos(k_y ...), each a k_y factor times a k_x one
        ny, nx = ky.max() + 1, kx.max() + 1
        lengths = self._lengths
        per_state = np.repeat(np.sqrt(2.0 * self.window_weights) / (self.n_agents * lengths), lengths)  # (T,)
        x_factor = np.stack([dcos[0, :, :nx], cos[0, :, :nx]], axis=-1)
        x_factor = (x_factor * per_state[:, None, None, None]).transpose(1, 0, 2, 3)
        y_factor = np.stack([cos[1, :, :ny], dcos[1, :, :ny]], axis=-1)
        box = y_factor.transpose(1, 0, 2, 3)[:, None] * x_factor[None]
        box *= np.sqrt(self.weights[:ny, :nx])[..., None, None, None]
        rows = box.reshape(ny * nx, t, n, 2) if modes[:ny, :nx].all() else box[ky, kx]
        return tuple(rows[:, s] for s in self._slices)
