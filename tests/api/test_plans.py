"""Plans over HTTP: 202 and a job, results against the library, the event stream, failures."""

from __future__ import annotations

import uuid

import numpy as np
import pytest
from service_helpers import read_events, wait_plan

from mission_service.planning.belief import UncertaintyMap
from mission_service.planning.eid import compute_eid, normalise
from mission_service.planning.ergodic import ergodic_metric
from mission_service.planning.optimizer import PlannerConfig, plan_ergodic
from sim.world import generate_scenario


def test_a_plan_is_a_job_with_a_location(api, scenario):
    response = api.post("/plans", json={"scenario_id": scenario["id"], "eid": "baseline", "horizon": 15, "modes": 4})
    assert response.status_code == 202, response.text
    accepted = response.json()
    assert response.headers["location"] == accepted["location"] == f"/plans/{accepted['id']}"
    assert accepted["status"] == "queued"
    plan = wait_plan(api, accepted["id"])
    assert plan["status"] == "succeeded" and plan["error"] is None
    assert plan["started_at"] is not None and plan["finished_at"] >= plan["started_at"] >= plan["created_at"]
    result = plan["result"]
    trajectories = np.array(result["trajectories"])
    assert trajectories.shape == (3, 15, 2)
    np.testing.assert_allclose(trajectories[:, 0], scenario["starts"], atol=1e-6)
    assert result["solver_status"] in ("converged", "iteration_limit") and result["iterations"] > 0
    world = generate_scenario(11, n_drones=3)
    phi = normalise(compute_eid("baseline", UncertaintyMap.from_scenario(world).values, None))
    assert result["ergodic_metric"] == pytest.approx(ergodic_metric(trajectories, phi, world.extent, 4), rel=1e-9)
    direct = plan_ergodic(phi, world.starts, world.extent, PlannerConfig(horizon=15, n_modes=4))
    np.testing.assert_allclose(trajectories, direct.trajectories, atol=1e-6)


def test_planning_from_given_positions(api, scenario):
    starts = [[10.0, 10.0], [90.0, 90.0]]
    accepted = api.post("/plans", json={"scenario_id": scenario["id"], "starts": starts, "horizon": 10}).json()
    plan = wait_plan(api, accepted["id"])
    trajectories = np.array(plan["result"]["trajectories"])
    assert trajectories.shape == (2, 10, 2)
    np.testing.assert_allclose(trajectories[:, 0], starts, atol=1e-6)
    assert plan["request"]["starts"] == starts


def test_the_event_stream_reports_progress_until_done(api, scenario):
    accepted = api.post("/plans", json={"scenario_id": scenario["id"], "horizon": 30}).json()
    events = read_events(api, accepted["events"])
    names = [name for name, _ in events]
    assert names[-1] == "succeeded" and set(names) <= {"queued", "running", "succeeded"}
    assert all(data["plan_id"] == accepted["id"] for _, data in events)
    assert events[-1][1]["iterations"] > 0
    # a finished plan's stream is its final state, at once
    assert [name for name, _ in read_events(api, accepted["events"])] == ["succeeded"]


def test_a_failed_solve_is_a_failed_job_with_its_reason(api, scenario):
    accepted = api.post("/plans", json={"scenario_id": scenario["id"], "max_iter": 1}).json()
    events = read_events(api, accepted["events"])
    assert events[-1][0] == "failed" and "violates its constraints" in events[-1][1]["error"]
    plan = api.get(f"/plans/{accepted['id']}").json()
    assert plan["status"] == "failed" and "after 1 iterations" in plan["error"] and plan["result"] is None
    assert api.get(f"/plans/{accepted['id']}/missions").status_code == 409


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"horizon": 1}, "horizon"),
        ({"horizon": 201}, "horizon"),
        ({"modes": 0}, "modes"),
        ({"starts": [[1.0, 1.0]] * 21}, "starts"),
        ({"starts": [[500.0, 1.0]]}, "starts"),
        ({"eid": "entropy"}, "eid"),
        ({"max_step_m": 0}, "max_step_m"),
        ({"t": -1.0}, "t"),
    ],
)
def test_bad_plans_get_422_naming_the_field_and_queue_nothing(api, scenario, change, field):
    before = api.get("/plans", params={"limit": 1}).json()["count"]
    response = api.post("/plans", json={"scenario_id": scenario["id"], **change})
    assert response.status_code == 422, response.text
    assert field in str(response.json()["errors"][0]["loc"])
    assert api.get("/plans", params={"limit": 1}).json()["count"] == before


def test_a_plan_of_an_unknown_scenario_is_404(api):
    response = api.post("/plans", json={"scenario_id": str(uuid.uuid4())})
    assert response.status_code == 404 and "scenario_id" in response.text


def test_list_by_scenario_and_delete(api, scenario, plan):
    listed = api.get("/plans", params={"scenario_id": scenario["id"], "limit": 1000}).json()
    assert plan["id"] in [p["id"] for p in listed["data"]]
    assert all(p["scenario_id"] == scenario["id"] for p in listed["data"])
    other = api.post("/plans", json={"scenario_id": scenario["id"], "horizon": 120, "modes": 8}).json()
    assert api.delete(f"/plans/{other['id']}").status_code == 204
    assert api.get(f"/plans/{other['id']}").status_code == 404
    assert api.get(f"/plans/{other['id']}/events").status_code == 404
