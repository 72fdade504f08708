"""A service killed in the middle of a run resumes it from storage when it starts again:
the stored step, the map of that step, the team relaunched where it was; the run then
finishes with one uncertainty record per step from 0 to t_f. The run folders the killed
service left are removed; the resumed run's own goes when it finishes."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from service_helpers import Server, alive, child_pids

from mission_service.runs.swarm_link import RUN_FILES, run_folder


def test_a_killed_service_resumes_its_run(tmp_path: Path) -> None:
    srv = Server(tmp_path).start()
    try:
        with srv.client() as api:
            scenario = api.post("/scenarios/generate", json={"seed": 2, "n_drones": 2}).json()
            run_id = api.post(
                "/runs", json={"scenario_id": scenario["id"], "t_final_s": 70, "t_update_s": 15, "speedup": 10}
            ).json()["id"]
            deadline = time.monotonic() + 60
            while (before := api.get(f"/runs/{run_id}").json())["sim_time_s"] < 25:
                assert before["state"] in ("starting", "running") and time.monotonic() < deadline
                time.sleep(0.1)
            time.sleep(1.2)  # a stored snapshot at least this recent
            stored_map = api.get(f"/scenarios/{scenario['id']}/map").json()["total"]
        folder = run_folder(tmp_path, run_id)
        old_key = (folder / "world.key").read_text()
        children = child_pids(srv.process.pid)
        srv.kill()  # SIGKILL: no goodbye, then its workers and drones, by pid
        deadline = time.monotonic() + 5
        while any(alive(pid) for pid in children):
            assert time.monotonic() < deadline, "a child of the killed service lives on"
            time.sleep(0.05)

        assert folder.is_dir()  # what the killed service left
        (tmp_path / RUN_FILES / "stale-run").mkdir()
        srv.start()
        with srv.client() as api:
            resumed = api.get(f"/runs/{run_id}").json()
            assert sorted(p.name for p in (tmp_path / RUN_FILES).iterdir()) == [run_id]  # the rest swept
            assert (folder / "world.key").read_text() != old_key  # the resumed run's own, anew
            # starting again until its plans are back on board
            assert resumed["state"] in ("starting", "running") and 25 <= resumed["sim_time_s"] < 70
            step = resumed["total_uncertainty"][-1]
            assert step[0] >= 25 and step[1] == stored_map  # the stored map is the stored step's
            deadline = time.monotonic() + 90
            while (run := api.get(f"/runs/{run_id}").json())["state"] in ("starting", "running"):
                assert time.monotonic() < deadline
                time.sleep(0.2)
    finally:
        srv.stop()
    assert (run["state"], run["error"], run["sim_time_s"]) == ("finished", None, 70.0)
    assert not folder.exists()  # gone with the finished run
    times, totals = np.array(run["total_uncertainty"]).T
    assert times.tolist() == list(range(71)) and np.all(np.diff(totals) <= 1e-9)
    assert run["initial_uncertainty"] == before["initial_uncertainty"] and totals[-1] < step[1]
    reasons = [t["reason"] for t in run["replan_timings"]]
    assert reasons.count("start") == 2 and "period" in reasons[reasons.index("start", 1) :]  # it went on re-planning
    assert [len(d["trail"]) for d in run["drones"]] == [70, 70]
    assert set(run["swarm"]["pids"].values()).isdisjoint(before["swarm"]["pids"].values())  # a relaunched team
