"""The planner's augmented objective over stages: structured derivatives against finite differences."""

import numpy as np
import pytest

from mission_service.planning import _newton, optimizer
from mission_service.planning._objective import WindowedMetric
from mission_service.planning.ergodic import Basis

N, T, K, ASPECT, U_MAX = 3, 8, 4, (1.0, 0.8), 0.1


def _formulation(rng, dynamics, windows):
    basis = Basis(extent=ASPECT, n_modes=K)
    starts = np.array(windows)
    metric = WindowedMetric(
        ASPECT,
        rng.random((len(starts), K, K)) * 0.3,
        basis.weights * basis.norms**-2 * 0.8,
        starts,
        rng.random(len(starts)) + 0.5,
        N,
        T,
    )
    b = 2 if dynamics == "single" else 4
    start = np.concatenate([rng.random((N, 2)) * 0.5, rng.random((N, b - 2)) * 0.05], axis=1)
    form = optimizer._Formulation(metric, start, dynamics, U_MAX, r_eff=1e-3)
    form.penalty = 0.3
    form.pair_mult = [rng.random(m.shape) * 0.01 for m in form.pair_mult]
    form.stage_mult = [rng.random(m.shape) * 0.01 for m in form.stage_mult]
    form.eq_mult = rng.standard_normal(form.eq_mult.shape) * 0.01
    form.modes = rng.random((K, K)) < 0.8
    # steps of about the bound, so that some bounds are active and some are not
    y = np.concatenate(
        [
            np.cumsum(rng.standard_normal((N, T - 1, 2)) * U_MAX, axis=1) * 0.8 + 0.4,
            rng.standard_normal((N, T - 1, b - 2)) * U_MAX,
        ],
        axis=-1,
    )
    return form, y.ravel()


def _dense(model):
    jac = model.jacobian()
    return _banded_dense(model.diag, model.off) + jac.T @ jac


def _banded_dense(diag, off):
    ab = _newton.banded_upper(diag, off)
    n, u = ab.shape[1], ab.shape[0] - 1
    h = np.zeros((n, n))
    for k in range(u + 1):
        lag = u - k
        idx = np.arange(lag, n)
        h[idx - lag, idx] = h[idx, idx - lag] = ab[k, lag:]
    return h


@pytest.mark.parametrize("dynamics, windows", [("single", [0]), ("double", [0]), ("single", [0, 3, 5])])
def test_structured_model_matches_finite_differences(monkeypatch, dynamics, windows):
    rng = np.random.default_rng(4)
    form, y = _formulation(rng, dynamics, windows)
    monkeypatch.setattr(optimizer, "_psd_2x2", lambda h: h)
    model = form.model(y)
    assert model.value == pytest.approx(form.value(y), rel=1e-12)
    hessian, eps = _dense(model), 1e-6
    for i in rng.choice(len(y), 12, replace=False):
        e = np.zeros_like(y)
        e[i] = eps
        assert (form.value(y + e) - form.value(y - e)) / (2 * eps) == pytest.approx(
            model.gradient[i], rel=1e-5, abs=1e-8
        )
        column = (form.model(y + e).gradient - form.model(y - e).gradient) / (2 * eps)
        np.testing.assert_allclose(column, hessian[:, i], rtol=1e-4, atol=1e-6)


def test_curvature_blocks_lose_only_their_negative_eigenvalues():
    rng = np.random.default_rng(5)
    h = rng.standard_normal((200, 2, 2))
    h = h + np.swapaxes(h, 1, 2)
    h[:10, 0, 1] = h[:10, 1, 0] = 0.0
    h[:3, 1, 1] = h[:3, 0, 0]
    values, vectors = np.linalg.eigh(h)
    expected = vectors @ (np.maximum(values, 0.0)[..., None] * np.swapaxes(vectors, 1, 2))
    np.testing.assert_allclose(optimizer._psd_2x2(h), expected, atol=1e-12)
