"""The planner's windowed ergodic objective: value against the library metric, derivatives
against finite differences."""

import numpy as np
import pytest

from mission_service.planning._objective import WindowedMetric
from mission_service.planning.ergodic import Basis, ergodic_metric, unit_metric

ASPECT = (1.0, 0.6)


def _metric(rng, n, t, k, starts, weights, target=None):
    basis = Basis(extent=ASPECT, n_modes=k)
    target = rng.random((len(starts), k, k)) * 0.3 if target is None else target
    return WindowedMetric(
        ASPECT,
        target,
        basis.weights * basis.norms**-2 * ASPECT[0] * ASPECT[1],
        np.asarray(starts),
        np.asarray(weights, float),
        n,
        t,
    )


def test_one_window_value_is_the_unit_square_metric():
    rng = np.random.default_rng(0)
    phi = rng.random((30, 40))
    basis = Basis(extent=ASPECT, n_modes=5)
    metric = _metric(rng, 3, 10, 5, [0], [1.0], (basis.distribution_coefficients(phi) * basis.norms)[None])
    z = rng.random((3, 10, 2)) * ASPECT
    modes = np.ones((5, 5), dtype=bool)
    expected = unit_metric(ergodic_metric(z, phi, ASPECT, 5), ASPECT)
    assert metric.value(z, modes) == pytest.approx(expected, rel=1e-12)
    assert metric.derivatives(z, modes).value == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("starts, weights", [([0], [1.0]), ([0, 3, 7], [0.2, 0.5, 0.3])])
def test_gradient_and_hessian_match_finite_differences(starts, weights):
    rng = np.random.default_rng(1)
    metric = _metric(rng, 2, 9, 4, starts, weights)
    modes = rng.random((4, 4)) < 0.7
    z = rng.random((2, 9, 2)) * ASPECT
    d = metric.derivatives(z, modes)
    jac = d.jacobian()
    hessian = jac.T @ jac
    blocks = np.zeros((36, 36))
    for p in range(18):
        blocks[2 * p : 2 * p + 2, 2 * p : 2 * p + 2] = d.curvature.reshape(-1, 2, 2)[p]
    hessian += blocks
    eps = 1e-6
    for i in range(36):
        e = np.zeros(36)
        e[i] = eps
        e = e.reshape(z.shape)
        assert (metric.value(z + e, modes) - metric.value(z - e, modes)) / (2 * eps) == pytest.approx(
            d.gradient.ravel()[i], rel=1e-6, abs=1e-9
        )
        column = (metric.derivatives(z + e, modes).gradient - metric.derivatives(z - e, modes).gradient).ravel() / (
            2 * eps
        )
        np.testing.assert_allclose(column, hessian[:, i], rtol=1e-5, atol=1e-8)
