"""Projected Newton with block-tridiagonal plus low-rank Hessians, against dense linear algebra."""

import numpy as np
import pytest

from mission_service.planning import _newton


def _dense(model):
    """B + J^T J as a dense matrix from its blocks."""
    diag, off = model.diag, model.off
    m, b = diag.shape[:2]
    h = np.zeros((m * b, m * b))
    for s in range(m):
        h[s * b : (s + 1) * b, s * b : (s + 1) * b] = diag[s]
        if s + 1 < m:
            h[s * b : (s + 1) * b, (s + 1) * b : (s + 2) * b] = off[s]
            h[(s + 1) * b : (s + 2) * b, s * b : (s + 1) * b] = off[s].T
    jac = model.jacobian()
    return h + jac.T @ jac


def _random_model(rng, m, b, r, chains=1, windows=((0, None),)):
    """A model of ``chains`` chains of m stages; r rows of J per window (first stage, end)."""
    a = rng.standard_normal((chains * m, b, b))
    diag = a @ np.swapaxes(a, 1, 2) + 2.0 * b * np.eye(b)
    off = 0.3 * rng.standard_normal((chains * m - 1, b, b))
    off[m - 1 :: m] = 0.0
    blocks = tuple(
        _newton.RowBlock(first, rng.standard_normal((r, (end or m) - first, chains, b))) for first, end in windows
    )
    return _newton.Model(0.0, rng.standard_normal(chains * m * b), diag, off, blocks, chains)


@pytest.mark.parametrize("b", [2, 4])
def test_banded_storage_holds_the_upper_band(b):
    model = _random_model(np.random.default_rng(0), 5, b, 0)
    ab = _newton.banded_upper(model.diag, model.off)
    dense = _dense(model)
    u = 2 * b - 1
    for i, j in zip(*np.triu_indices(len(dense)), strict=True):
        if j - i <= u:
            assert ab[u + i - j, j] == dense[i, j]
        else:
            assert dense[i, j] == 0.0


def test_row_blocks_make_a_dense_jacobian_zero_outside_their_stages():
    model = _random_model(np.random.default_rng(6), 6, 2, 3, chains=2, windows=((1, 3), (3, 6)))
    jac = model.jacobian().reshape(6, 2, 6, 2)
    np.testing.assert_array_equal(jac[:3, :, 1:3], model.lowrank[0].rows.transpose(0, 2, 1, 3))
    np.testing.assert_array_equal(jac[3:, :, 3:], model.lowrank[1].rows.transpose(0, 2, 1, 3))
    assert not jac[:3, :, [0, 3, 4, 5]].any() and not jac[3:, :, :3].any()


@pytest.mark.parametrize("method", ["woodbury", "segments"])
@pytest.mark.parametrize(
    "b, r, chains, windows",
    [
        (2, 3, 1, ((0, None),)),
        (4, 5, 1, ((0, None),)),
        (2, 0, 1, ((0, None),)),
        (2, 4, 3, ((0, 2), (2, 5), (5, 6))),
        (4, 3, 2, ((1, 3), (2, 4))),
        (2, 2, 3, ((3, 5),)),
    ],
)
def test_direction_solves_the_newton_system_on_the_free_variables(method, b, r, chains, windows):
    rng = np.random.default_rng(1)
    model = _random_model(rng, 6, b, r, chains, windows)
    n = chains * 6 * b
    free = np.ones(n, dtype=bool)
    free[[1, 7]] = False
    step = _newton.newton_direction(model, free, shift=0.5, method=method)
    h = _dense(model) + 0.5 * np.eye(n)
    f = np.flatnonzero(free)
    expected = np.zeros(n)
    expected[f] = -np.linalg.solve(h[np.ix_(f, f)], model.gradient[f])
    np.testing.assert_allclose(step, expected, atol=1e-12)


def test_many_rows_over_short_windows_take_the_segment_solve_and_few_rows_woodbury():
    rng = np.random.default_rng(7)
    windowed = _random_model(rng, 40, 2, 100, chains=5, windows=((0, 9), (9, 19), (19, 29), (29, 40)))
    single = _random_model(rng, 40, 2, 25, chains=5)
    assert _newton._prefers_segments(windowed)
    assert not _newton._prefers_segments(single)
    with pytest.raises(ValueError, match="method"):
        _newton.newton_direction(single, np.ones(400, dtype=bool), 0.0, method="dense")


def test_segments_cover_every_stage_and_hold_each_block_of_rows():
    model = _random_model(np.random.default_rng(8), 8, 2, 1, chains=2, windows=((1, 3), (2, 4), (5, 7)))
    assert _newton._segments(model) == [(0, 1), (1, 4), (4, 5), (5, 7), (7, 8)]


@pytest.mark.parametrize("method", ["woodbury", "segments"])
def test_indefinite_hessian_is_refused(method):
    model = _random_model(np.random.default_rng(2), 4, 2, 1)
    bad = _newton.Model(0.0, model.gradient, -model.diag, model.off, model.lowrank)
    with pytest.raises(np.linalg.LinAlgError):
        _newton.newton_direction(bad, np.ones(8, dtype=bool), shift=0.0, method=method)


def test_minimises_a_bounded_quadratic_to_its_kkt_point():
    rng = np.random.default_rng(3)
    model = _random_model(rng, 8, 2, 2)
    h, c = _dense(model), 3.0 * rng.standard_normal(16)
    lower, upper = np.full(16, -0.2), np.full(16, 0.3)

    def value(y):
        return 0.5 * y @ h @ y + c @ y

    def quadratic(y):
        return _newton.Model(value(y), h @ y + c, model.diag, model.off, model.lowrank)

    result = _newton.minimise(value, quadratic, np.zeros(16), lower, upper, max_iter=50, tol=1e-14)
    y, g = result.y, h @ result.y + c
    assert result.converged
    assert np.all((y >= lower) & (y <= upper))
    # KKT: zero gradient inside, gradient pointing out of the box at active bounds
    inside = (y > lower + 1e-9) & (y < upper - 1e-9)
    assert np.abs(g[inside]).max(initial=0.0) < 1e-8
    assert np.all(g[y <= lower + 1e-9] >= -1e-8) and np.all(g[y >= upper - 1e-9] <= 1e-8)
    assert (~inside).any()
