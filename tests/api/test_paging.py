"""Every list endpoint pages alike: ``?offset=&limit=``, answered as ``data``, ``count`` (the
whole list's), ``offset`` and ``limit``; over a real server, and in process for runs."""

from __future__ import annotations

import uuid

import pytest
from fastapi.testclient import TestClient
from service_helpers import AUTH, TOKEN, wait_plan

from mission_service import schemas
from mission_service.api.main import create_app
from mission_service.core.config import Settings
from mission_service.runs.progress import initial_progress
from mission_service.runs.store import RunStore
from mission_service.schemas.runs import RunCreate
from mission_service.service import MissionService


def _pages_alike(client, path: str, at_least: int) -> list:
    """Check ``path``'s paging against its whole list; returns the whole list."""
    whole = client.get(path, params={"limit": 1000}).json()
    assert set(whole) >= {"data", "count", "offset", "limit"}, whole
    assert whole["count"] == len(whole["data"]) >= at_least and (whole["offset"], whole["limit"]) == (0, 1000)
    page = client.get(path, params={"offset": 1, "limit": 2}).json()
    assert (page["offset"], page["limit"], page["count"]) == (1, 2, whole["count"])
    assert page["data"] == whole["data"][1:3]
    beyond = client.get(path, params={"offset": whole["count"] + 5}).json()
    assert beyond["data"] == [] and beyond["count"] == whole["count"]
    for bad in ({"offset": -1}, {"limit": 0}, {"limit": 1001}):
        response = client.get(path, params=bad)
        assert response.status_code == 422 and response.json()["errors"][0]["loc"] == ["query", *bad]
    return whole["data"]


@pytest.fixture
def vehicles(api):
    """Three registered vehicles, forgotten afterwards."""
    ids = [231, 232, 233]
    for system_id in ids:
        body = {"system_id": system_id, "address": f"udp:127.0.0.1:{15000 + system_id}"}
        assert api.post("/vehicles", json=body).status_code == 201
    yield ids
    for system_id in ids:
        api.delete(f"/vehicles/{system_id}")


def test_scenarios_plans_and_methods_page_alike(api, plan):
    for _ in range(3):
        api.post("/scenarios/generate", json={"seed": 3, "n_drones": 1, "side": 20, "n_targets": 1})
    _pages_alike(api, "/scenarios", 3)
    _pages_alike(api, "/methods", 3)
    for _ in range(2):
        accepted = api.post("/plans", json={"scenario_id": plan["scenario_id"], "horizon": 5})
        assert wait_plan(api, accepted.json()["id"])["status"] == "succeeded"
    _pages_alike(api, "/plans", 3)


def test_vehicles_page_alike(api, vehicles):
    listed = _pages_alike(api, "/vehicles", 3)
    assert {v["system_id"] for v in listed} >= set(vehicles)


def test_a_plans_missions_page_alike(api, plan):
    missions = _pages_alike(api, f"/plans/{plan['id']}/missions", 3)
    assert [m["drone"] for m in missions] == [0, 1, 2]


def test_runs_page_alike(tmp_path):
    """Three ended runs stored, then listed by a service that starts on them."""
    config = Settings(data_dir=tmp_path, token=TOKEN, workers=1)
    seeder = MissionService(config)
    scenario = seeder.scenarios.generate(schemas.ScenarioGenerate(seed=2, n_drones=2, side=20, n_targets=1))
    spec = seeder.scenarios.spec(scenario.id)
    store = RunStore(seeder.ctx.storage)
    request = RunCreate(scenario_id=uuid.UUID(scenario.id)).model_dump(mode="json")
    ids = []
    for _ in range(3):
        row = store.insert(str(uuid.uuid4()), scenario.id, {**request, "drones": 2}, initial_progress(spec, 2))
        assert store.save(row.id, "stopped", row.progress)
        ids.append(row.id)
    seeder.close()
    with TestClient(create_app(config), headers=AUTH) as client:
        runs = _pages_alike(client, "/runs", 3)
    assert [r["id"] for r in runs] == ids and {r["state"] for r in runs} == {"stopped"}
