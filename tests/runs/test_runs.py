"""Closed-loop runs through a real ``mission-service serve``: its own simulated swarm (real
drone processes, real Zenoh and MAVLink on 127.0.0.1) or an external ``mission-service
swarm``; the HTTP contract, the event stream, a drone killed by pid mid-run, malformed and
out-of-order observations, exactly-once intake. Every process is ended by its pid."""

from __future__ import annotations

import json
import os
import signal
import socket
import threading
import time
from collections.abc import Iterator

import httpx
import numpy as np
import pytest
import service_helpers
from service_helpers import Server, alive

from mission_service.runs.ingest import ObservationIngest
from mission_service.runs.swarm_link import free_udp_base, run_folder
from protocols.mavlink._dialect import mavlink, new_codec
from protocols.zenoh import keys
from protocols.zenoh.messages import Observation, encode
from protocols.zenoh.session import free_tcp_endpoint, open_client

TERMINAL = ("finished", "failed", "stopped")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A service of this module's own (runs hold their scenarios); conftest's ``api`` uses it.

    A run with every drone lost waits 5 s wall for one to come back (30 s by default)."""
    srv = Server(tmp_path_factory.mktemp("runs"), env={"MISSION_SERVICE_REJOIN_GRACE_S": "5"}).start()
    yield srv
    srv.stop()


def scenario(api: httpx.Client, **options) -> dict:
    response = api.post("/scenarios/generate", json={"n_drones": 3, **options})
    assert response.status_code == 201, response.text
    return response.json()


def wait_run(api: httpx.Client, run_id: str, until, timeout_s: float = 90.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while not until(run := api.get(f"/runs/{run_id}").json()):
        assert run["state"] not in TERMINAL or until(run), run["error"]
        assert time.monotonic() < deadline, f"run {run_id}: still {run['state']} at {run['sim_time_s']:.1f} s"
        time.sleep(0.05)
    return run


class Events:
    """A run's event stream read in a thread: (wall time, event, data) as they arrive."""

    def __init__(self, server: Server, run_id: str) -> None:
        self.items: list[tuple[float, str, dict]] = []
        self._thread = threading.Thread(target=self._read, args=(server, run_id), daemon=True)
        self._thread.start()

    def _read(self, server: Server, run_id: str) -> None:
        name = None
        with server.client() as client, client.stream("GET", f"/runs/{run_id}/events", timeout=120) as response:
            assert response.headers["content-type"].startswith("text/event-stream")
            for line in response.iter_lines():
                if line.startswith("event: "):
                    name = line.removeprefix("event: ")
                elif line.startswith("data: "):
                    self.items.append((time.monotonic(), name, json.loads(line.removeprefix("data: "))))

    def of(self, name: str) -> list[dict]:
        return [data for _, event, data in self.items if event == name]

    def wait(self, predicate, timeout_s: float = 30.0) -> tuple[float, str, dict]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for item in list(self.items):
                if predicate(item):
                    return item
            time.sleep(0.02)
        raise AssertionError(f"no such event in {[(e, d) for _, e, d in self.items if e != 'progress']}")

    def join(self, timeout_s: float = 30.0) -> None:
        self._thread.join(timeout_s)
        assert not self._thread.is_alive(), "the event stream did not end"


def test_a_run_flies_the_loop_and_streams_each_replan(server: Server, api: httpx.Client) -> None:
    moving = scenario(api, seed=4, moving=True, name="moving")
    response = api.post(
        "/runs", json={"scenario_id": moving["id"], "t_final_s": 40, "t_update_s": 10, "horizon": 20, "speedup": 10}
    )
    assert response.status_code == 202, response.text
    created = response.json()
    assert response.headers["location"] == f"/runs/{created['id']}"
    assert (created["state"], created["method"], created["t_final_s"], created["t_update_s"]) == (
        "starting",
        "ergodic-shannon",
        40.0,
        10.0,
    )
    assert [d["id"] for d in created["drones"]] == [0, 1, 2] and created["extent"] == [100.0, 100.0]
    events = Events(server, created["id"])
    events.join(90)

    names = [name for _, name, _ in events.items]
    assert names[-1] == "finished" and events.of("finished") == [{"state": "finished", "error": None}]
    replans = events.of("replan")
    assert [r["reason"] for r in replans] == ["start", "period", "period", "period"]  # at 0, then after 10, 20, 30
    assert all(set(r["plans"]) == {"0", "1", "2"} and all(len(p) == 20 for p in r["plans"].values()) for r in replans)
    assert next(r["sim_time_s"] for r in replans) == 0.0
    assert all(k * 10 < r["sim_time_s"] < k * 10 + 20 for k, r in enumerate(replans[1:], 1))  # ahead, in the horizon
    progress = events.of("progress")
    assert len(progress) >= 5 and {d["id"] for d in progress[-1]["drones"]} == {0, 1, 2}
    assert all(p["drones"][0]["state"] in ("starting", "flying") for p in progress)

    run = api.get(f"/runs/{created['id']}").json()
    assert (run["state"], run["sim_time_s"], run["replans"], run["error"]) == ("finished", 40.0, 4, None)
    times, totals = np.array(run["total_uncertainty"]).T
    assert times.tolist() == list(range(41))
    assert totals[0] == pytest.approx(run["initial_uncertainty"]) and totals[-1] < 0.95 * totals[0]
    assert np.any(np.diff(totals) > 0)  # a moved target's peak was put back
    assert run["uncertainty_reduction_pct"] == pytest.approx(100 * (1 - totals[-1] / totals[0]))
    home = moving["home"]
    assert run["home"] == {"lat": home["latitude_deg"], "lon": home["longitude_deg"], "alt": home["altitude_m"]}
    for drone in run["drones"]:
        assert drone["system_id"] == drone["id"] + 1 and drone["state"] == "flying"
        assert len(drone["trail"]) == 40 and len(drone["plan"]) >= 20
        assert 0 < drone["battery_pct"] <= 100
        assert (
            drone["observations"]["count"] == drone["observations"]["last_seq"] - drone["observations"]["first_seq"] + 1
        )
    observations = run["observations"]
    assert observations["malformed"] == observations["duplicates"] == observations["missing"] == 0
    assert observations["measurements"] >= 0.95 * 3 * 40 and observations["applied"] > observations["measurements"]
    assert {t["reason"] for t in run["replan_timings"]} == {"start", "period"}
    assert [r["id"] for r in api.get("/runs").json()["data"]].count(run["id"]) == 1
    assert run["swarm"]["mode"] == "own" and set(run["swarm"]["pids"]) == {"world", "drone/0", "drone/1", "drone/2"}
    assert not any(alive(pid) for pid in run["swarm"]["pids"].values())  # stopped at the end, by pid
    assert not run_folder(server.data_dir, run["id"]).exists()  # its truth and keys went with it
    assert api.post(f"/runs/{run['id']}/stop").status_code == 409


def test_a_killed_drone_is_lost_within_3_s_and_the_rest_replan_at_once(server: Server, api: httpx.Client) -> None:
    team = scenario(api, seed=6, name="losing")
    run_id = api.post(
        "/runs", json={"scenario_id": team["id"], "t_final_s": 300, "t_update_s": 20, "speedup": 10}
    ).json()["id"]
    events = Events(server, run_id)
    run = wait_run(api, run_id, lambda r: r["state"] == "running" and r["sim_time_s"] > 5)
    pid = run["swarm"]["pids"]["drone/1"]
    killed = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    lost = wait_run(api, run_id, lambda r: r["drones"][1]["state"] == "lost", timeout_s=3.0)
    assert time.monotonic() - killed < 3.0
    assert [d["state"] for d in lost["drones"]] == ["flying", "lost", "flying"]
    at, _, data = events.wait(lambda e: e[1] == "drone_lost")
    assert data["id"] == 1 and at - killed < 3.0
    at, _, replan = events.wait(lambda e: e[1] == "replan" and e[2]["reason"] == "drone_lost", timeout_s=10.0)
    assert set(replan["plans"]) == {"0", "2"} and at - killed < 5.0
    assert replan["sim_time_s"] > data["sim_time_s"]

    stopped = api.post(f"/runs/{run_id}/stop")
    assert stopped.status_code == 200 and stopped.json()["state"] == "stopped"
    events.join()
    assert events.items[-1][1:] == ("stopped", {"state": "stopped", "error": None})
    assert not any(alive(p) for p in stopped.json()["swarm"]["pids"].values())
    assert api.get(f"/runs/{run_id}").json()["state"] == "stopped"


def test_a_run_whose_every_drone_is_lost_at_its_end_fails_instead_of_finishing(
    server: Server, api: httpx.Client
) -> None:
    """The one drone killed 3 s (wall) before t_final: the run reaches t_final with no drone,
    waits the grace (5 s) for one to come back, and fails saying so."""
    team = scenario(api, seed=7, name="all-lost")
    run_id = api.post(
        "/runs", json={"scenario_id": team["id"], "drones": 1, "t_final_s": 60, "t_update_s": 30, "speedup": 10}
    ).json()["id"]
    events = Events(server, run_id)
    run = wait_run(api, run_id, lambda r: r["state"] == "running" and r["sim_time_s"] > 30)
    os.kill(run["swarm"]["pids"]["drone/0"], signal.SIGKILL)
    wait_run(api, run_id, lambda r: r["drones"][0]["state"] == "lost", timeout_s=3.0)
    events.join(60)
    run = api.get(f"/runs/{run_id}").json()
    assert (run["state"], run["sim_time_s"]) == ("failed", 60.0)
    assert run["error"] == "every drone of the run was lost, and none came back within 5 s"
    assert events.items[-1][1:] == ("failed", {"state": "failed", "error": run["error"]})
    assert not any(alive(pid) for pid in run["swarm"]["pids"].values())


def test_a_runs_autopilots_ignore_partners_without_its_signing_key(server: Server, api: httpx.Client) -> None:
    """The run signs its MAVLink with a key of its own: a clear-all, a return-to-launch and a
    mission count from an unsigned partner, or one signed with another key, get no answer at
    all, and drone 0 flies on."""
    team = scenario(api, seed=8, name="signed")
    run_id = api.post(
        "/runs", json={"scenario_id": team["id"], "t_final_s": 300, "t_update_s": 20, "speedup": 10}
    ).json()["id"]
    run = wait_run(api, run_id, lambda r: r["state"] == "running" and r["sim_time_s"] > 3)
    address = (run["swarm"]["mavlink_host"], run["swarm"]["mavlink_base_port"])
    for key in (None, bytes(range(32))):
        codec = new_codec(250, 190, signing_key=key)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            for msg in (
                mavlink.MAVLink_mission_clear_all_message(1, 1, 0),
                mavlink.MAVLink_command_long_message(
                    1, 1, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0
                ),
                mavlink.MAVLink_mission_count_message(1, 1, 3, 0),
            ):
                sock.sendto(msg.pack(codec), address)
            sock.settimeout(1.0)
            with pytest.raises(TimeoutError):
                sock.recvfrom(65536)  # not even a heartbeat for a partner it does not know
    before = api.get(f"/runs/{run_id}").json()
    after = wait_run(api, run_id, lambda r: r["sim_time_s"] > before["sim_time_s"] + 5)
    assert after["drones"][0]["state"] == "flying" and len(after["drones"][0]["trail"]) > len(
        before["drones"][0]["trail"]
    )
    assert after["drones"][0]["trail"][-1] != before["drones"][0]["trail"][-1]  # still flying its plan
    assert api.post(f"/runs/{run_id}/stop").status_code == 200


@pytest.fixture
def external_swarm() -> Iterator[tuple[str, int, dict]]:
    """``mission-service swarm --listen`` (2 drones, seed 5, scenario key "ext"): (endpoint, base port, its JSON)."""
    endpoint, base = free_tcp_endpoint(), free_udp_base(2)
    with service_helpers.external_swarm(endpoint, base, "ext") as info:
        yield endpoint, base, info


def test_an_external_swarm_bad_samples_are_counted_and_dropped_and_each_observation_taken_once(
    api: httpx.Client, external_swarm: tuple[str, int, dict]
) -> None:
    endpoint, base, _ = external_swarm
    team = scenario(api, seed=5, n_drones=2, name="external")
    session = open_client(endpoint)
    wire: dict[int, list[tuple[int, int]]] = {0: [], 1: []}
    raw: list[bytes] = []
    try:
        with ObservationIngest(session, "ext") as witness:  # an independent subscriber on the same hub
            response = api.post(
                "/runs",
                json={
                    "scenario_id": team["id"],
                    "t_final_s": 40,
                    "t_update_s": 20,
                    "swarm": "external",
                    "zenoh": endpoint,
                    "mavlink_base_port": base,
                    "zenoh_scenario": "ext",
                },
            )
            assert response.status_code == 202, response.text
            run_id = response.json()["id"]
            key = keys.observation_key("ext", 0)
            grab = session.declare_subscriber(key, lambda s: raw.append(s.payload.to_bytes()))
            run = wait_run(api, run_id, lambda r: r["state"] == "running" and r["sim_time_s"] > 10)
            assert raw, "drone 0 publishes observations"
            real = [o for o in witness.drain() if isinstance(o, Observation)]
            boot = next(o.boot for o in real if o.drone_id == 0)
            stale = Observation(0, boot - 1, 0, 1.0, 10.0, 10.0, 3.0, 1.0, 1.0, ())
            foreign = Observation(1, boot, 0, 1.0, 10.0, 10.0, 3.0, 1.0, 1.0, ())
            for payload in (b"\x00garbage", encode(foreign), b"\x93\x01\x02"):  # 3 malformed
                session.put(key, payload)
            for payload in (raw[0], raw[1]):  # 2 duplicates
                session.put(key, payload)
            session.put(key, encode(stale))  # 1 from an older boot
            grab.undeclare()
            run = wait_run(api, run_id, lambda r: r["state"] in TERMINAL)
            last = {d["id"]: d["observations"]["last_seq"] for d in run["drones"]}
            seen = [o for o in real if isinstance(o, Observation)]
            deadline = time.monotonic() + 10
            while any(max((o.seq for o in seen if o.drone_id == i), default=-1) < last[i] for i in last):
                assert time.monotonic() < deadline, "the witness saw less than the service took in"
                seen += [o for o in witness.drain() if isinstance(o, Observation)]
                time.sleep(0.05)
        for o in seen:
            wire[o.drone_id].append((o.boot, o.seq))
    finally:
        session.close()
    assert (run["state"], run["error"], run["sim_time_s"]) == ("finished", None, 40.0)
    counts = run["observations"]
    assert (counts["malformed"], counts["duplicates"], counts["out_of_order"], counts["missing"]) == (3, 2, 1, 0)
    for drone in run["drones"]:
        taken = drone["observations"]
        span = set(range(taken["first_seq"], taken["last_seq"] + 1))
        assert taken["count"] == len(span) > 50  # each sequence number of its window once
        assert span <= {seq for b, seq in wire[drone["id"]] if b == taken["boot"]}  # all were on the wire
    assert counts["applied"] == sum(d["observations"]["count"] for d in run["drones"])
    assert counts["measurements"] >= 0.95 * 2 * 40
    assert run["swarm"] == {
        "mode": "external",
        "zenoh": endpoint,
        "zenoh_scenario": "ext",
        "mavlink_host": "127.0.0.1",
        "mavlink_base_port": base,
        "pids": {},
    }


def test_ergodic_forecast_flies_a_run_in_a_truth_its_forecast_gets_wrong(server: Server, api: httpx.Client) -> None:
    # its re-plans (4 windows, K = 10) take seconds of wall time on a loaded machine: at 2 sim s a
    # wall second they still land within the run's 10 s periods
    team = scenario(api, seed=12, side=60, n_targets=3, name="forecast")
    response = api.post(
        "/runs",
        json={
            "scenario_id": team["id"],
            "method": "ergodic-forecast",
            "forecast_error": True,
            "t_final_s": 40,
            "t_update_s": 10,
            "horizon": 20,
            "speedup": 2,
        },
    )
    assert response.status_code == 202, response.text
    run = wait_run(api, response.json()["id"], lambda r: r["state"] in TERMINAL, timeout_s=180)
    assert run["state"] == "finished", run["error"]
    assert run["replans"] >= 3 and run["uncertainty_reduction_pct"] > 0, (run["failed_replans"], run["replan_timings"])
    forecast = api.get(f"/scenarios/{team['id']}/forecast").json()
    assert forecast["members"] == 4  # simulated for the run, with the members ergodic-forecast weighs
    stored = api.get("/plans", params={"scenario_id": team["id"]}).json()["data"]
    assert stored and all(p["request"]["forecast_windows"] == 4 and p["request"]["modes"] == 10 for p in stored)


def test_run_requests_are_checked(server: Server, api: httpx.Client) -> None:
    team = scenario(api, seed=8, name="checked")
    good = {"scenario_id": team["id"]}
    with server.client(auth=False) as anon:
        assert anon.post("/runs", json=good).status_code == 401
        assert anon.post("/runs/00000000-0000-4000-8000-000000000000/stop").status_code == 401
        assert anon.get("/runs").status_code == 200
    missing = "00000000-0000-4000-8000-000000000000"
    assert api.post("/runs", json={"scenario_id": missing}).status_code == 404
    for body in (
        {"drones": 4},
        {"method": "spiral"},
        {"swarm": "external"},
        {"t_final_s": 0},
        {"zenoh": "tcp/127.0.0.1:7447", "mavlink_base_port": 14540},
        {"swarm": "external", "zenoh": "tcp/127.0.0.1:7447", "mavlink_base_port": 14540, "forecast_error": True},
    ):
        response = api.post("/runs", json={**good, **body})
        assert response.status_code == 422, (body, response.text)
    assert api.get(f"/runs/{missing}").status_code == 404
    assert api.get(f"/runs/{missing}/events").status_code == 404
    assert api.post(f"/runs/{missing}/stop").status_code == 404
    first = api.post("/runs", json={**good, "t_final_s": 500}).json()
    assert api.post("/runs", json=good).status_code == 409  # one run at a time owns a scenario's map
    assert api.post(f"/runs/{first['id']}/stop").json()["state"] == "stopped"


def test_the_openapi_schema_documents_runs(api: httpx.Client) -> None:
    schema = api.get("/openapi.json").json()
    paths = schema["paths"]
    create = paths["/runs"]["post"]
    assert "202" in create["responses"] and create["security"] == [{"bearerAuth": []}]
    body = schema["components"]["schemas"]["RunCreate"]
    assert body["examples"] and body["properties"]["method"]["default"] == "ergodic-shannon"
    assert set(schema["components"]["schemas"]["RunPublic"]["required"]) >= {
        "id",
        "scenario_id",
        "method",
        "state",
        "sim_time_s",
        "t_final_s",
        "t_update_s",
        "replans",
        "initial_uncertainty",
        "total_uncertainty",
        "uncertainty_reduction_pct",
        "drones",
        "observations",
        "error",
        "extent",
        "home",
    }
    stream = paths["/runs/{run_id}/events"]["get"]["responses"]["200"]["content"]["text/event-stream"]
    assert stream["schema"]["properties"]["event"]["enum"] == [
        "progress",
        "replan",
        "drone_lost",
        "drone_rejoined",
        "finished",
        "failed",
        "stopped",
    ]
    assert "/runs/{run_id}/stop" in paths and "/runs/{run_id}" in paths
