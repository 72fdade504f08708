"""Bounds the schema alone cannot say: cells of at least 0.1 m, observations inside the map;
each refused with a 422 naming the field, and nothing stored or changed."""

from __future__ import annotations

import pytest

SPEC = {"extent": [20.0, 10.0], "shape": [10, 20], "starts": [[1.0, 1.0]], "background": 1.0}


@pytest.fixture
def flat(api) -> str:
    return api.post("/scenarios", json=SPEC).json()["id"]


@pytest.mark.parametrize("cell_size_m", [1e-300, 0.0, 0.0999])
def test_a_generated_scenario_with_cells_below_a_decimetre_is_refused(api, cell_size_m):
    before = api.get("/scenarios", params={"limit": 1}).json()["count"]
    response = api.post("/scenarios/generate", json={"seed": 1, "side": 20, "cell_size_m": cell_size_m})
    assert response.status_code == 422, response.text
    assert response.json()["errors"][0]["loc"] == ["body", "cell_size_m"] and "0.1" in response.text
    assert api.get("/scenarios", params={"limit": 1}).json()["count"] == before


def test_a_generated_scenario_of_decimetre_cells_is_taken(api):
    response = api.post("/scenarios/generate", json={"seed": 1, "side": 40, "cell_size_m": 0.1, "n_targets": 1})
    assert response.status_code == 201, response.text
    assert response.json()["cell_size"] == pytest.approx([0.1, 0.1])


@pytest.mark.parametrize(("extent", "shape"), [([1e-298, 10.0], [10, 20]), ([20.0, 0.5], [10, 20])])
def test_a_described_scenario_with_cells_below_a_decimetre_is_refused(api, extent, shape):
    before = api.get("/scenarios", params={"limit": 1}).json()["count"]
    response = api.post("/scenarios", json={**SPEC, "extent": extent, "shape": shape, "starts": [[0.0, 0.0]]})
    assert response.status_code == 422, response.text
    assert "extent" in response.json()["detail"] and "0.1 m minimum" in response.json()["detail"]
    assert api.get("/scenarios", params={"limit": 1}).json()["count"] == before


@pytest.mark.parametrize(
    ("x", "y", "index"), [(20.5, 5.0, 1), (-0.1, 5.0, 1), (5.0, 10.01, 1), (5.0, -3.0, 1), (1e5, 1e5, 1)]
)
def test_observations_outside_the_map_are_refused_and_change_nothing(api, flat, x, y, index):
    before = api.get(f"/scenarios/{flat}/map").json()
    batch = [{"x": 5.0, "y": 5.0, "visibility": 1.0}, {"x": x, "y": y, "visibility": 1.0}]
    response = api.post(f"/scenarios/{flat}/map/observations", json={"observations": batch})
    assert response.status_code == 422, response.text
    error = response.json()["errors"][0]
    assert error["loc"] == ["body", "observations", index] and "outside the map" in error["msg"]
    assert api.get(f"/scenarios/{flat}/map").json() == before


def test_observations_on_the_maps_edge_are_taken(api, flat):
    batch = [{"x": x, "y": y, "visibility": 1.0} for x, y in ((0.0, 0.0), (20.0, 10.0), (20.0, 0.0))]
    response = api.post(f"/scenarios/{flat}/map/observations", json={"observations": batch})
    assert response.status_code == 200 and response.json()["version"] == 2
