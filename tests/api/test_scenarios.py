"""Scenarios over HTTP: create from a description or a seed, read, list, delete; bad input."""

from __future__ import annotations

import uuid

import pytest

SPEC = {
    "name": "ridge",
    "extent": [200.0, 100.0],
    "shape": [20, 40],
    "home": {"latitude_deg": 38.3, "longitude_deg": -122.5, "altitude_m": 40.0},
    "targets": [
        {"x": 50.0, "y": 50.0, "peak": 1.0, "sigma": 8.0},
        {"x": 150.0, "y": 30.0, "peak": 0.5, "sigma": 5.0, "moving": True},
    ],
    "fires": [{"x": 100.0, "y": 10.0, "radius": 6.0}],
    "starts": [[0.0, 0.0], [200.0, 100.0]],
}


def test_create_read_list_delete(api):
    created = api.post("/scenarios", json=SPEC)
    assert created.status_code == 201, created.text
    body = created.json()
    assert created.headers["location"] == f"/scenarios/{body['id']}"
    assert body["cell_size"] == [5.0, 5.0] and body["n_drones"] == 2 and body["seed"] is None
    assert body["targets"][1]["moving"] is True
    assert api.get(f"/scenarios/{body['id']}").json() == body
    listed = api.get("/scenarios", params={"limit": 1000}).json()
    assert body["id"] in [s["id"] for s in listed["data"]] and listed["count"] >= 1
    assert api.delete(f"/scenarios/{body['id']}").status_code == 204
    assert api.get(f"/scenarios/{body['id']}").status_code == 404
    assert api.delete(f"/scenarios/{body['id']}").status_code == 404


def test_the_map_starts_as_peaks_over_the_background(api):
    body = api.post("/scenarios", json={**SPEC, "background": 0.01}).json()
    grid = api.get(f"/scenarios/{body['id']}/map").json()
    assert grid["shape"] == [20, 40] and grid["peaks"] == 2
    values = grid["values"]
    # the peak of target 0 sits at cell (row 10, column 10), the background far from it
    assert values[10 * 40 + 9] > 0.9 and min(values) == pytest.approx(0.01, abs=1e-6)


def test_an_uploaded_uncertainty_grid_is_the_background(api):
    values = [float(i % 7) for i in range(20 * 40)]
    body = api.post(
        "/scenarios", json={**SPEC, "targets": [], "uncertainty": {"shape": [20, 40], "values": values}}
    ).json()
    assert api.get(f"/scenarios/{body['id']}/map").json()["values"] == values


def test_generated_scenarios_follow_their_seed(api):
    first = api.post("/scenarios/generate", json={"seed": 5, "n_drones": 2, "side": 40}).json()
    again = api.post("/scenarios/generate", json={"seed": 5, "n_drones": 2, "side": 40}).json()
    assert first["id"] != again["id"]
    assert first["targets"] == again["targets"] and first["starts"] == again["starts"] and first["seed"] == 5
    assert (
        api.get(f"/scenarios/{first['id']}/map").json()["values"]
        == api.get(f"/scenarios/{again['id']}/map").json()["values"]
    )


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"starts": [[250.0, 0.0]]}, "starts[0]"),
        ({"targets": [{"x": 5.0, "y": -1.0, "peak": 1.0, "sigma": 1.0}]}, "targets[0]"),
        ({"shape": [4, 40]}, "shape"),
        ({"shape": [20, 5000]}, "shape"),
        ({"starts": [[1.0, 1.0]] * 21}, "starts"),
        ({"extent": [0.0, 100.0]}, "extent"),
        ({"uncertainty": {"shape": [20, 40], "values": [1.0]}}, "values"),
        ({"uncertainty": {"shape": [10, 10], "values": [1.0] * 100}}, "uncertainty"),
        ({"home": {"latitude_deg": 95.0, "longitude_deg": 0.0}}, "latitude_deg"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_scenarios_get_422_naming_the_field_and_store_nothing(api, change, field):
    before = api.get("/scenarios", params={"limit": 1}).json()["count"]
    response = api.post("/scenarios", json={**SPEC, **change})
    assert response.status_code == 422, response.text
    assert field in response.text
    assert api.get("/scenarios", params={"limit": 1}).json()["count"] == before


def test_non_finite_numbers_are_refused(api):
    text = '{"extent": [NaN, 100.0], "shape": [20, 40], "starts": [[0.0, 0.0]]}'
    response = api.post("/scenarios", content=text, headers={"content-type": "application/json"})
    assert response.status_code == 422 and "extent" in response.text


def test_a_seed_that_cannot_fit_its_targets_names_the_side(api):
    response = api.post("/scenarios/generate", json={"seed": 1, "side": 12})
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "side"]


def test_unknown_and_malformed_ids(api):
    assert api.get(f"/scenarios/{uuid.uuid4()}").status_code == 404
    assert api.get("/scenarios/not-a-uuid").status_code == 422
