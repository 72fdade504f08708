"""Projected Newton minimisation over boxes, for Hessians that are block tridiagonal plus low rank.

The variables are C chains of S stages of b numbers each, y (C, S, b), flattened chain-major
(stage index c S + s). A model of the objective at y gives its value, its gradient and a
positive semidefinite Hessian H = B + J^T J, where B is block tridiagonal (blocks (C S, b, b) on
the diagonal and (C S - 1, b, b) coupling stage s of a chain to s + 1 of the same chain) and J
comes in blocks of rows, each touching one run of consecutive stages in every chain (a window
of time across a team).

The Newton system is solved one of two ways, whichever costs fewer flops:

- Woodbury, for few rows r: with the banded Cholesky factor U of B (B = U^T U),
  (B + J^T J)^-1 = B^-1 - B^-1 J^T (I + J B^-1 J^T)^-1 J B^-1; one forward substitution with
  r + 1 right-hand sides, X = U^-T J^T and w = U^-T g, gives J B^-1 J^T = X^T X and
  J B^-1 g = X^T w, so a step costs O(C S b r^2 + r^3).
- By segments, for many rows that each touch a short run: ordered stage-major (index s C + c),
  H is block tridiagonal over segments of stages that hold each block of rows, and consecutive
  segments touch only through B's coupling of one stage to the next (C b x C b), so a block
  Cholesky factorisation costs one dense factorisation per segment, O(sum (C b L)^3).

Bounds are handled as in the projected Newton method of Bertsekas (1982): variables at a bound
whose gradient points outwards are held there, the rest take a Newton step, projected back onto
the box. Steps are damped Levenberg-Marquardt fashion: a diagonal shift of the Hessian grows
tenfold whenever the factorisation fails or the step does not decrease the objective enough
(Armijo), and shrinks after a step accepted at once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import LinAlgError, cholesky_banded
from scipy.linalg.lapack import dpotrf, dtbtrs, dtrtrs

ARMIJO = 1e-4
SHRINK = 0.3
GROW = 10.0
MIN_SHIFT = 1e-12
MAX_TRIES = 12


@dataclass(frozen=True)
class RowBlock:
    """Rows of J that touch stages ``first`` .. ``first + L - 1`` of every chain and no others.

    Attributes
    ----------
    first : the first stage touched.
    rows : (r, L, C, b) the rows' entries on those stages, stage-major.
    """

    first: int
    rows: np.ndarray


@dataclass(frozen=True)
class Model:
    """A quadratic model of the objective at a point.

    Attributes
    ----------
    value : the objective.
    gradient : (C S b,) its gradient.
    diag : (C S, b, b) symmetric diagonal blocks of B.
    off : (C S - 1, b, b) blocks B[i, i + 1] (stage i to i + 1), zero between chains.
    lowrank : the blocks of rows of J, the Hessian being B + J^T J.
    chains : C.
    """

    value: float
    gradient: np.ndarray
    diag: np.ndarray
    off: np.ndarray
    lowrank: tuple[RowBlock, ...]
    chains: int = 1

    @property
    def stages(self) -> int:
        """S, stages per chain."""
        return len(self.diag) // self.chains

    def jacobian(self) -> np.ndarray:
        """J (r, C S b), dense."""
        c, s, b = self.chains, self.stages, self.diag.shape[1]
        out = np.zeros((sum(len(block.rows) for block in self.lowrank), c, s, b))
        row = 0
        for block in self.lowrank:
            r, length = len(block.rows), block.rows.shape[1]
            out[row : row + r, :, block.first : block.first + length] = block.rows.transpose(0, 2, 1, 3)
            row += r
        return out.reshape(len(out), c * s * b)


@dataclass(frozen=True)
class Result:
    """The end point of a minimisation and how it got there."""

    y: np.ndarray
    value: float
    iterations: int
    converged: bool
    shift: float


@lru_cache(maxsize=16)
def _band_index(m: int, b: int) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Where the upper triangles of the diagonal blocks and the off blocks go in banded storage,
    and the upper triangle of a block."""
    u = 2 * b - 1
    first = (np.arange(m) * b)[:, None]
    i, j = np.triu_indices(b)
    on = (np.broadcast_to(u + i - j, (m, len(i))).ravel(), (first + j).ravel())
    upper = (i, j)
    i, j = (index.ravel() for index in np.indices((b, b)))
    off = (np.broadcast_to(u + i - j - b, (m - 1, len(i))).ravel(), (first[1:] + j).ravel())
    return on, off, upper


def banded_upper(diag: np.ndarray, off: np.ndarray) -> np.ndarray:
    """B in LAPACK's upper banded storage, (2 b, M b): ab[u + i - j, j] = B[i, j], u = 2 b - 1."""
    m, b = diag.shape[0], diag.shape[1]
    ab = np.zeros((2 * b, m * b))
    on, across, (i, j) = _band_index(m, b)
    ab[on] = diag[:, i, j].ravel()
    ab[across] = off.reshape(m - 1, b * b).ravel()
    return ab


SEGMENT_OVERHEAD = 5e4
"""Flops a dense factorisation of one segment is taken to cost on top of its arithmetic (the
Python and LAPACK call overhead), when choosing between the two solves."""


def _segments(model: Model) -> list[tuple[int, int]]:
    """Stage ranges [a, e), in order, covering every stage, with each block of rows inside one:
    the blocks' ranges (merged where they overlap), and each stage no block touches on its own.
    Stage-major, H is block tridiagonal over them."""
    spans = sorted((block.first, block.first + block.rows.shape[1]) for block in model.lowrank)
    merged: list[tuple[int, int]] = []
    for a, e in spans:
        if merged and a < merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], e))
        elif e > a:
            merged.append((a, e))
    out: list[tuple[int, int]] = []
    stage = 0
    for a, e in merged:
        out.extend((t, t + 1) for t in range(stage, a))
        out.append((a, e))
        stage = e
    out.extend((t, t + 1) for t in range(stage, model.stages))
    return out


def _prefers_segments(model: Model) -> bool:
    """Whether factorising H segment by segment costs fewer flops than Woodbury's solve."""
    n, b = len(model.gradient), model.diag.shape[1]
    r = sum(len(block.rows) for block in model.lowrank)
    woodbury = n * (2 * b * (r + 1) + r * r) + r**3 / 3 + SEGMENT_OVERHEAD
    width = model.chains * b
    segments = sum(((e - a) * width) ** 3 / 3 + SEGMENT_OVERHEAD for a, e in _segments(model))
    return segments < woodbury


@lru_cache(maxsize=64)
def _stage_chain(length: int, chains: int) -> tuple[np.ndarray, np.ndarray]:
    """Stage and chain index (length C,) of each (stage, chain) pair, stage-major."""
    at, ch = np.indices((length, chains))
    return at.ravel(), ch.ravel()


def _segment_direction(model: Model, free: np.ndarray, shift: float) -> np.ndarray:
    """The Newton step by a block Cholesky factorisation of H, stage-major, over :func:`_segments`.

    Consecutive segments are coupled only through B's blocks between the last stage of one and
    the first stage of the next, so the factor's off-diagonal blocks are w x w (w = C b) and
    each segment costs one dense factorisation of its own size.
    """
    c, s, b = model.chains, model.stages, model.diag.shape[1]
    w = c * b
    diag = model.diag.reshape(c, s, b, b)
    off = np.zeros((c, s, b, b))
    off.reshape(-1, b, b)[:-1] = model.off  # off[k, t] joins stage t of chain k to t + 1
    free3, grad3 = free.reshape(c, s, b), np.where(free, model.gradient, 0.0).reshape(c, s, b)
    chain = np.arange(c)
    factors: list[np.ndarray] = []
    corners: list[np.ndarray] = []  # M^T of each segment but the first, coupling it to the one before
    rhs: list[np.ndarray] = []
    segments = _segments(model)
    # dpotrf reads the lower triangle of a segment's block only, so B's upper blocks are left out
    for k, (a, e) in enumerate(segments):
        length = e - a
        local = np.zeros((length, c, b, length, c, b))
        at, ch = _stage_chain(length, c)
        local[at, ch, :, at, ch, :] = diag[ch, a + at]
        if length > 1:
            at, ch = _stage_chain(length - 1, c)
            local[at + 1, ch, :, at, ch, :] = np.swapaxes(off[ch, a + at], -1, -2)
        h = local.reshape(length * w, length * w)
        for block in model.lowrank:
            if a <= block.first < e:
                width = block.rows.shape[1] * w
                jac = block.rows.reshape(len(block.rows), width)
                first = (block.first - a) * w
                h[first : first + width, first : first + width] += jac.T @ jac
        held = ~free3[:, a:e].transpose(1, 0, 2).ravel()
        h[held] = 0.0
        h[:, held] = 0.0
        diagonal = np.einsum("ii->i", h)
        diagonal += shift * ~held
        diagonal[held] = 1.0
        corner = np.zeros((w, w))
        if k > 0:
            # B between the last stage of the previous segment and the first of this one
            blocks = np.zeros((c, b, c, b))
            blocks[chain, :, chain, :] = off[:, a - 1]
            coupling = blocks.reshape(w, w)
            coupling[~free3[:, a - 1].ravel()] = 0.0
            coupling[:, ~free3[:, a].ravel()] = 0.0
            corner, info = dtrtrs(factors[-1][-w:, -w:], coupling, lower=1)  # M^T = Lambda^-1 D
            if info != 0:
                raise LinAlgError(f"triangular solve failed (info {info})")
            h[:w, :w] -= corner.T @ corner
        factor, info = dpotrf(h, lower=1, clean=1, overwrite_a=1)
        if info != 0:
            raise LinAlgError(f"segment {k} of the Hessian is not positive definite (info {info})")
        factors.append(factor)
        corners.append(corner)
        rhs.append(grad3[:, a:e].transpose(1, 0, 2).ravel())
    # L y = g, then L^T x = y, segment by segment
    for k in range(len(factors)):
        if k > 0:
            rhs[k][:w] -= corners[k].T @ rhs[k - 1][-w:]
        rhs[k], _ = dtrtrs(factors[k], rhs[k], lower=1)
    for k in reversed(range(len(factors))):
        if k + 1 < len(factors):
            rhs[k][-w:] -= corners[k + 1] @ rhs[k + 1][:w]
        rhs[k], _ = dtrtrs(factors[k], rhs[k], lower=1, trans=1)
    step = np.empty((c, s, b))
    for (a, e), x in zip(segments, rhs, strict=True):
        step[:, a:e] = x.reshape(e - a, c, b).transpose(1, 0, 2)
    return np.where(free, -step.ravel(), 0.0)


def _woodbury_direction(model: Model, free: np.ndarray, shift: float) -> np.ndarray:
    ab = banded_upper(model.diag, model.off)
    held = ~free
    u = ab.shape[0] - 1
    grad, jac = model.gradient, model.jacobian()
    if held.any():
        for k in range(u):
            lag = u - k
            ab[k, lag:][held[lag:] | held[:-lag]] = 0.0
        ab[u, held] = 1.0
        grad, jac = np.where(free, grad, 0.0), jac * free
    ab[u] += shift * free
    # B = U^T U; with X = U^-T J^T and w = U^-T g: J B^-1 J^T = X^T X and J B^-1 g = X^T w
    upper = cholesky_banded(ab, check_finite=False)
    rhs = np.empty((len(free), len(jac) + 1), order="F")
    rhs[:, 0] = grad
    rhs[:, 1:] = jac.T
    forward, info = dtbtrs(upper, rhs, uplo="U", trans="T")
    if info != 0:
        raise LinAlgError(f"banded triangular solve failed (info {info})")
    w, x = forward[:, 0], forward[:, 1:]
    capacitance = np.eye(x.shape[1]) + x.T @ x
    s = np.linalg.solve(capacitance, x.T @ w)
    step, info = dtbtrs(upper, w - x @ s, uplo="U", trans="N")
    if info != 0:
        raise LinAlgError(f"banded triangular solve failed (info {info})")
    return np.where(free, -step, 0.0)


def newton_direction(model: Model, free: np.ndarray, shift: float, *, method: str | None = None) -> np.ndarray:
    """-(H_FF)^-1 g_F on the free variables (bool (C S b,)), zero on the others.

    ``method`` ("woodbury" or "segments") forces a way of solving; by default the cheaper one.
    Raises LinAlgError when H_FF + shift I (Woodbury: B_FF + shift I) is not positive definite.
    """
    if method is None:
        method = "segments" if _prefers_segments(model) else "woodbury"
    if method == "segments":
        return _segment_direction(model, free, shift)
    if method == "woodbury":
        return _woodbury_direction(model, free, shift)
    raise ValueError(f"method must be 'woodbury' or 'segments', got {method!r}")


def minimise(
    value: Callable[[np.ndarray], float],
    model: Callable[[np.ndarray], Model],
    y0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    max_iter: int,
    tol: float,
    shift: float = 1e-3,
) -> Result:
    """Minimise a smooth function over the box lower <= y <= upper by projected Newton.

    Parameters
    ----------
    value : y (n,) -> the objective.
    model : y (n,) -> its :class:`Model` (value, gradient, Hessian in structured form).
    y0 : (n,) the start, projected onto the box.
    lower, upper : (n,) bounds (infinite for free variables).
    max_iter : most Newton iterations.
    tol : stop when the predicted decrease -g^T d falls below tol.
    shift : starting diagonal shift of the Hessian, relative to its mean diagonal (e.g. the
        last shift of a previous, related minimisation).

    Returns
    -------
    The last point, its value, the iterations taken, whether the decrease fell below tol, and
    the last shift.
    """
    y = np.clip(y0, lower, upper)
    current = model(y)
    for iteration in range(1, max_iter + 1):
        g = current.gradient
        gap = float(np.linalg.norm(y - np.clip(y - g, lower, upper)))
        eps = min(1e-6, gap)
        held = ((y <= lower + eps) & (g > 0)) | ((y >= upper - eps) & (g < 0))
        free = ~held
        scale = max(float(np.mean(np.abs(np.einsum("sii->si", current.diag)))), 1e-300)
        for attempt in range(MAX_TRIES):
            try:
                step = newton_direction(current, free, shift * scale)
            except LinAlgError:
                shift = max(GROW * shift, MIN_SHIFT)
                continue
            decrease = -float(g @ step)
            if decrease <= tol:
                return Result(y, current.value, iteration - 1, attempt == 0, shift)
            trial = np.clip(y + step, lower, upper)
            if value(trial) <= current.value + ARMIJO * float(g @ (trial - y)):
                break
            shift = max(GROW * shift, MIN_SHIFT)
        else:
            return Result(y, current.value, iteration, False, shift)
        if attempt == 0:
            shift = max(SHRINK * shift, MIN_SHIFT)
        y = trial
        current = model(y)
    return Result(y, current.value, max_iter, False, shift)
