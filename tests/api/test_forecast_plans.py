"""ergodic-forecast through the service: a simulated forecast with perturbed members, a plan on
the forecast over its horizon (POST /plans with forecast_windows), and the storage's migration."""

from __future__ import annotations

import sqlite3
import time

import numpy as np
from service_helpers import wait_plan

from mission_service.planning.optimizer import MAX_ROUNDS
from mission_service.planning.windows import FORECAST_SCHEDULE
from mission_service.service.storage import SCHEMA_VERSION, Storage


def _simulated(api, scenario_id: str, **body) -> dict:
    started = api.post(f"/scenarios/{scenario_id}/forecast/simulate", json={"duration_s": 60, "n_frames": 7, **body})
    assert started.status_code == 202, started.text
    deadline = time.monotonic() + 120
    while (forecast := api.get(f"/scenarios/{scenario_id}/forecast").json())["status"] == "running":
        assert time.monotonic() < deadline
        time.sleep(0.1)
    assert forecast["status"] == "ready", forecast
    return forecast


def test_a_forecast_with_members_plans_each_window_on_their_smoke(api):
    created = api.post("/scenarios/generate", json={"seed": 21, "n_drones": 2, "side": 40, "n_targets": 2})
    scenario_id = created.json()["id"]
    forecast = _simulated(api, scenario_id, ensemble=2, grid=16)
    assert forecast["members"] == 2 and forecast["n_frames"] == 7
    body = {"scenario_id": scenario_id, "horizon": 20, "modes": 6, "t": 10.0}
    single = wait_plan(api, api.post("/plans", json=body).json()["id"])
    windowed = wait_plan(api, api.post("/plans", json={**body, "forecast_windows": 4}).json()["id"])
    assert single["status"] == windowed["status"] == "succeeded", (single, windowed)
    a, b = np.array(single["result"]["trajectories"]), np.array(windowed["result"]["trajectories"])
    assert a.shape == b.shape == (2, 20, 2)
    assert not np.allclose(a, b)  # four windows of the forecast are not its frame at t
    # solved on ergodic-forecast's short schedule: 3 continuation stages, then rounds of 5
    limit = 3 * FORECAST_SCHEDULE["stage_iterations"] + MAX_ROUNDS * FORECAST_SCHEDULE["round_iterations"]
    assert windowed["result"]["iterations"] <= limit
    bad = api.post("/plans", json={**body, "forecast_windows": 0})
    assert bad.status_code == 422 and "forecast_windows" in bad.text


def test_a_forecast_too_large_with_its_members_is_refused(api):
    created = api.post("/scenarios/generate", json={"seed": 22, "n_drones": 1, "side": 200, "n_targets": 1})
    response = api.post(f"/scenarios/{created.json()['id']}/forecast/simulate", json={"n_frames": 100, "ensemble": 8})
    assert response.status_code == 422 and "ensemble" in response.text


def test_a_version_1_database_gains_the_forecast_settings(tmp_path):
    path = tmp_path / "mission.sqlite3"
    with sqlite3.connect(path) as conn:
        conn.executescript(
            "CREATE TABLE forecasts (scenario_id TEXT PRIMARY KEY, status TEXT NOT NULL, source TEXT NOT NULL, "
            "job_id TEXT, created_at REAL NOT NULL, updated_at REAL NOT NULL, error TEXT, times TEXT NOT NULL, "
            "shape TEXT, extent TEXT NOT NULL); PRAGMA user_version = 1;"
        )
        conn.execute(
            "INSERT INTO forecasts VALUES ('s', 'ready', 'upload', NULL, 0, 0, NULL, '[0.0]', '[2, 2]', '[1, 1]')"
        )
    storage = Storage(path)
    try:
        with storage.session() as s:
            row = s.get_forecast("s")
        assert row is not None and row.simulation is None and row.members == 0
    finally:
        storage.close()
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 2
