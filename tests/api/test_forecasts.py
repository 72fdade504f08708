"""Smoke forecasts over HTTP: .npz upload, simulation as a job, frames by time (JSON and PNG)."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

from sim.forecast import SmokeForecast

SPEC = {
    "extent": [100.0, 100.0],
    "shape": [16, 16],
    "starts": [[5.0, 5.0]],
    "fires": [{"x": 50.0, "y": 15.0, "radius": 8.0, "heat_rate": 3.0}],
}


def _npz(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


@pytest.fixture
def space(api) -> str:
    return api.post("/scenarios", json=SPEC).json()["id"]


def test_upload_then_read_frames_by_time(api, space):
    density = np.random.default_rng(1).uniform(0, 1, (3, 8, 12)).astype(np.float32)
    response = api.put(
        f"/scenarios/{space}/forecast",
        files={"file": ("f.npz", _npz(density=density, times=[0.0, 10.0, 20.0], extent=[100.0, 100.0]))},
    )
    assert response.status_code == 200, response.text
    meta = response.json()
    assert (meta["status"], meta["source"], meta["n_frames"], meta["shape"]) == ("ready", "upload", 3, [8, 12])
    for t, index in ((0.0, 0), (4.9, 0), (5.0, 0), (5.1, 1), (14.0, 1), (100.0, 2), (-3.0, 0)):
        frame = api.get(f"/scenarios/{space}/forecast/frame", params={"t": t}).json()
        assert frame["index"] == index
        np.testing.assert_array_equal(np.array(frame["values"], dtype=np.float32).reshape(8, 12), density[index])
    png = api.get(f"/scenarios/{space}/forecast/frame", params={"t": 10}, headers={"Accept": "image/png"})
    assert png.headers["content-type"] == "image/png" and png.content.startswith(b"\x89PNG")


@pytest.mark.parametrize(
    ("arrays", "fragment"),
    [
        ({"density": np.ones((2, 8, 8))}, "lacks times"),
        ({"density": np.ones((2, 8, 8)), "times": [1.0, 0.0]}, "increasing"),
        ({"density": -np.ones((2, 8, 8)), "times": [0.0, 1.0]}, ">= 0"),
        ({"density": np.full((2, 8, 8), np.nan), "times": [0.0, 1.0]}, "finite"),
        ({"density": np.ones((8, 8)), "times": [0.0]}, "(T, ny, nx)"),
        ({"density": np.ones((1, 8, 8)), "times": [0.0], "extent": [50.0, 100.0]}, "extent"),
    ],
)
def test_bad_forecasts_get_422_naming_the_file_and_keep_the_old_one(api, space, arrays, fragment):
    good = _npz(density=np.ones((1, 8, 8)), times=[0.0])
    assert api.put(f"/scenarios/{space}/forecast", files={"file": ("f.npz", good)}).status_code == 200
    response = api.put(f"/scenarios/{space}/forecast", files={"file": ("f.npz", _npz(**arrays))})
    assert response.status_code == 422, response.text
    assert response.json()["errors"][0]["loc"] == ["body", "file"] and fragment in response.text
    assert api.get(f"/scenarios/{space}/forecast").json()["times"] == [0.0]


def test_not_an_npz(api, space):
    response = api.put(f"/scenarios/{space}/forecast", files={"file": ("f.npz", b"PK\x03\x04 broken")})
    assert response.status_code == 422 and "npz" in response.text


def test_a_simulated_forecast_is_a_job_that_ends_ready(api, space):
    response = api.post(f"/scenarios/{space}/forecast/simulate", json={"duration_s": 20.0, "n_frames": 3, "grid": 16})
    assert response.status_code == 202, response.text
    assert response.json()["status"] == "running"
    assert response.headers["location"] == f"/scenarios/{space}/forecast"
    deadline = time.monotonic() + 60
    while (meta := api.get(f"/scenarios/{space}/forecast").json())["status"] == "running":
        assert time.monotonic() < deadline
        time.sleep(0.1)
    assert (meta["status"], meta["source"], meta["shape"], meta["times"]) == (
        "ready",
        "simulated",
        [16, 16],
        [0.0, 10.0, 20.0],
    )
    last = np.array(api.get(f"/scenarios/{space}/forecast/frame", params={"t": 20}).json()["values"])
    assert last.max() > 0  # the fire has put smoke on the map


def test_frames_apart_less_than_a_solver_step_are_refused(api, space):
    response = api.post(f"/scenarios/{space}/forecast/simulate", json={"duration_s": 1.0, "n_frames": 10})
    assert response.status_code == 422 and "n_frames" in response.text


def test_no_forecast_is_404(api, space):
    assert api.get(f"/scenarios/{space}/forecast").status_code == 404
    assert api.get(f"/scenarios/{space}/forecast/frame").status_code == 404


def test_the_upload_matches_the_library_forecast(api, space, tmp_path):
    forecast = SmokeForecast(
        density=np.random.default_rng(2).uniform(0, 1, (4, 16, 16)), times=np.arange(4.0) * 5, extent=(100.0, 100.0)
    )
    path = tmp_path / "f.npz"
    forecast.save(path)
    api.put(f"/scenarios/{space}/forecast", files={"file": ("f.npz", path.read_bytes())})
    frame = api.get(f"/scenarios/{space}/forecast/frame", params={"t": 12.6}).json()
    np.testing.assert_array_equal(np.array(frame["values"]).reshape(16, 16), forecast.frame(12.6))
    assert frame["time_s"] == 15.0
