"""The uncertainty map over HTTP: read, replace (JSON or .npy), apply observations."""

from __future__ import annotations

import io

import numpy as np
import pytest

from sim.sensor import Sensor

SPEC = {
    "extent": [20.0, 10.0],
    "shape": [10, 20],
    "starts": [[1.0, 1.0]],
    "background": 1.0,
    "sensor": {"radius": 1.5, "kind": "gaussian"},
}


@pytest.fixture
def flat(api) -> str:
    """A scenario whose map is 1 everywhere (no targets)."""
    return api.post("/scenarios", json=SPEC).json()["id"]


def test_observations_apply_the_papers_update(api, flat):
    observations = [
        {"x": 5.0, "y": 5.0, "visibility": 1.0},
        {"x": 6.0, "y": 5.0, "visibility": 0.5},
        {"x": 15.0, "y": 2.0, "visibility": 0.0},
    ]
    response = api.post(f"/scenarios/{flat}/map/observations", json={"observations": observations})
    assert response.status_code == 200, response.text
    summary = response.json()
    sensor = Sensor(radius=1.5)
    w = sensor.footprints(np.array([[5.0, 5.0], [6.0, 5.0], [15.0, 2.0]]), (20.0, 10.0), (10, 20))
    expected = np.prod(1.0 - np.array([1.0, 0.5, 0.0])[:, None, None] * w, axis=0)
    values = np.array(api.get(f"/scenarios/{flat}/map").json()["values"]).reshape(10, 20)
    np.testing.assert_allclose(values, expected, rtol=1e-12)
    assert summary["version"] == 2 and summary["total"] == pytest.approx(expected.sum())
    assert summary["reduction_pct"] == pytest.approx(100 * (1 - expected.sum() / 200.0))


def test_a_blind_measurement_changes_nothing(api, flat):
    api.post(f"/scenarios/{flat}/map/observations", json={"observations": [{"x": 5.0, "y": 5.0, "visibility": 0.0}]})
    assert set(api.get(f"/scenarios/{flat}/map").json()["values"]) == {1.0}


def test_replace_with_json_then_npy(api, flat):
    values = [float(i) for i in range(200)]
    summary = api.put(f"/scenarios/{flat}/map", json={"shape": [10, 20], "values": values}).json()
    assert summary["total"] == summary["initial_total"] == sum(values) and summary["peaks"] == 0
    grid = np.random.default_rng(0).uniform(0, 2, (10, 20))
    buffer = io.BytesIO()
    np.save(buffer, grid)
    response = api.put(f"/scenarios/{flat}/map/file", files={"file": ("v.npy", buffer.getvalue())})
    assert response.status_code == 200, response.text
    np.testing.assert_array_equal(np.array(api.get(f"/scenarios/{flat}/map").json()["values"]).reshape(10, 20), grid)


@pytest.mark.parametrize(
    ("payload", "field"),
    [
        (np.ones((5, 5)), "file"),
        (-np.ones((10, 20)), "file"),
        (np.full((10, 20), np.inf), "file"),
        (b"not numpy", "file"),
    ],
)
def test_bad_npy_uploads_get_422_and_keep_the_map(api, flat, payload, field):
    before = api.get(f"/scenarios/{flat}/map").json()
    if isinstance(payload, bytes):
        data = payload
    else:
        buffer = io.BytesIO()
        np.save(buffer, payload)
        data = buffer.getvalue()
    response = api.put(f"/scenarios/{flat}/map/file", files={"file": ("v.npy", data)})
    assert response.status_code == 422, response.text
    assert response.json()["errors"][0]["loc"] == ["body", field]
    assert api.get(f"/scenarios/{flat}/map").json() == before


@pytest.mark.parametrize(
    ("body", "fragment"),
    [
        ({"shape": [10, 10], "values": [1.0] * 100}, "shape"),
        ({"shape": [10, 20], "values": [-1.0] * 200}, "values"),
        ({"shape": [10, 20], "values": [1.0] * 199}, "values"),
    ],
)
def test_bad_json_grids_get_422(api, flat, body, fragment):
    response = api.put(f"/scenarios/{flat}/map", json=body)
    assert response.status_code == 422 and fragment in response.text
    assert api.get(f"/scenarios/{flat}/map").json()["version"] == 1


@pytest.mark.parametrize("observation", [{"x": 1.0, "y": 1.0, "visibility": 1.5}, {"x": 1.0, "y": 1.0}])
def test_bad_observations_get_422_and_change_nothing(api, flat, observation):
    response = api.post(f"/scenarios/{flat}/map/observations", json={"observations": [observation]})
    assert response.status_code == 422 and "visibility" in response.text
    assert api.get(f"/scenarios/{flat}/map").json()["version"] == 1


def test_concurrent_observation_batches_all_count(api, flat, server):
    import concurrent.futures

    def post(x: float) -> int:
        with server.client() as client:
            return client.post(
                f"/scenarios/{flat}/map/observations", json={"observations": [{"x": x, "y": 5.0, "visibility": 1.0}]}
            ).status_code

    xs = [2.0, 6.0, 10.0, 14.0, 18.0, 4.0, 8.0, 12.0]
    with concurrent.futures.ThreadPoolExecutor(8) as executor:
        assert list(executor.map(post, xs)) == [200] * len(xs)
    w = Sensor(radius=1.5).footprints(np.c_[xs, [5.0] * len(xs)], (20.0, 10.0), (10, 20))
    summary = api.get(f"/scenarios/{flat}/map").json()
    assert summary["version"] == 1 + len(xs)
    np.testing.assert_allclose(np.array(summary["values"]).reshape(10, 20), np.prod(1 - w, axis=0), rtol=1e-12)


def test_an_npz_is_not_an_npy(api, flat):
    buffer = io.BytesIO()
    np.savez(buffer, v=np.ones((10, 20)))
    response = api.put(f"/scenarios/{flat}/map/file", files={"file": ("v.npy", buffer.getvalue())})
    assert response.status_code == 422 and "npz" in response.text
