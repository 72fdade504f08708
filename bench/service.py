"""Benchmark of the HTTP service against the planning library called directly.

Starts ``mission-service serve`` on a free port (its own data directory, two workers) and
times, with httpx on the same machine:

- creating a seeded scenario (POST /scenarios/generate) vs generate_scenario + the map;
- reading a Shannon EID at a time with a smoke frame (GET .../eids/shannon) vs compute_eid;
- planning 5 drones, horizon 40 (POST /plans, then the event stream until it has
  succeeded) vs compute_eid + plan_ergodic, both with the solver built already. The
  service's own overhead is the API latency minus the EID and planner time the worker
  measured around the same library calls;
- /healthz latency while two long plans run in the workers.

Prints tables; run with ``python bench/service.py``.
"""

from __future__ import annotations

import io
import json
import os
import re
import secrets
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable

import httpx
import numpy as np

from mission_service.planning.belief import UncertaintyMap
from mission_service.planning.eid import compute_eid, normalise
from mission_service.planning.optimizer import PlannerConfig, plan_ergodic
from sim.world import generate_scenario, scenario_smoke

REPEATS = 15
PLAN_REPEATS = 8
HEALTH_REQUESTS = 2000


def start_server(data_dir: str, token: str) -> tuple[subprocess.Popen, str]:
    """``mission-service serve --port 0`` in a subprocess; returns it and its URL once ready."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MISSION_SERVICE_")}
    env.update(MISSION_SERVICE_TOKEN=token, MISSION_SERVICE_DATA_DIR=data_dir, MISSION_SERVICE_LOG_LEVEL="warning")
    process = subprocess.Popen(
        [sys.executable, "-m", "mission_service.cli", "serve", "--port", "0"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    url = ""
    for line in process.stdout:
        match = re.search(r"listening on (http://\S+)", line)
        if match:
            url = match.group(1)
            break
    threading.Thread(target=lambda: [None for _ in process.stdout], daemon=True).start()
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{url}/readyz").status_code == 200:
                return process, url
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    process.kill()
    raise RuntimeError("the service did not get ready")


def timed(call: Callable[[], object], repeats: int) -> list[float]:
    """Wall milliseconds of ``repeats`` calls."""
    out = []
    for _ in range(repeats):
        began = time.perf_counter()
        call()
        out.append((time.perf_counter() - began) * 1e3)
    return out


def wait_succeeded(client: httpx.Client, plan_id: str) -> dict:
    """Follow the plan's event stream until it has finished; returns the plan."""
    with client.stream("GET", f"/plans/{plan_id}/events") as stream:
        for line in stream.iter_lines():
            if line.startswith("data: ") and json.loads(line[6:])["status"] in ("succeeded", "failed"):
                break
    plan = client.get(f"/plans/{plan_id}").json()
    if plan["status"] != "succeeded":
        raise RuntimeError(f"plan failed: {plan['error']}")
    return plan


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q))


def row(name: str, library: list[float], api: list[float], overhead: list[float] | None = None) -> str:
    extra = overhead if overhead is not None else [a - statistics.median(library) for a in api]
    return (
        f"| {name} | {statistics.median(library):9.1f} | {statistics.median(api):9.1f} | "
        f"{percentile(api, 95):9.1f} | {statistics.median(extra):9.1f} |"
    )


def main() -> None:
    token = secrets.token_urlsafe(24)
    seed = 3
    world = generate_scenario(seed, n_drones=5)
    smoke = scenario_smoke(world, np.array([0.0, 20.0]))
    frame = smoke.frame(20.0)
    with tempfile.TemporaryDirectory() as data_dir:
        process, url = start_server(data_dir, token)
        try:
            with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=120) as client:
                run(client, world, smoke, frame, seed)
        finally:
            process.terminate()
            process.wait(30)


def run(client: httpx.Client, world, smoke, frame: np.ndarray, seed: int) -> None:
    def library_scenario() -> None:
        UncertaintyMap.from_scenario(generate_scenario(seed, n_drones=5))

    def api_scenario() -> None:
        assert client.post("/scenarios/generate", json={"seed": seed}).status_code == 201

    scenario_lib, scenario_api = timed(library_scenario, REPEATS), timed(api_scenario, REPEATS)

    sid = client.post("/scenarios/generate", json={"seed": seed}).json()["id"]
    buffer = io.BytesIO()
    np.savez(buffer, density=smoke.density, times=smoke.times)
    assert client.put(f"/scenarios/{sid}/forecast", files={"file": ("f.npz", buffer.getvalue())}).status_code == 200
    v = UncertaintyMap.from_scenario(world).values
    eid_lib = timed(lambda: compute_eid("shannon", v, frame), REPEATS)
    eid_api = timed(lambda: client.get(f"/scenarios/{sid}/eids/shannon", params={"t": 20}).raise_for_status(), REPEATS)

    config = PlannerConfig(horizon=40, n_modes=5)
    request = {"scenario_id": sid, "eid": "shannon", "t": 20.0, "horizon": 40, "modes": 5}

    def library_plan() -> None:
        plan_ergodic(normalise(compute_eid("shannon", v, frame)), world.starts, world.extent, config)

    library_plan()  # builds and caches the solver in this process
    warm = [client.post("/plans", json=request).json()["id"] for _ in range(2)]  # and in both workers
    for plan_id in warm:
        wait_succeeded(client, plan_id)
    plan_lib, plan_api, plan_overhead = [], [], []
    for _ in range(PLAN_REPEATS):
        plan_lib += timed(library_plan, 1)
        began = time.perf_counter()
        plan = wait_succeeded(client, client.post("/plans", json=request).json()["id"])
        total = (time.perf_counter() - began) * 1e3
        plan_api.append(total)
        plan_overhead.append(total - (plan["result"]["eid_seconds"] + plan["result"]["plan_seconds"]) * 1e3)

    print("Service latency against the library, milliseconds (median of runs; overhead: API minus library)")
    print()
    print("| operation | library | API | API p95 | overhead |")
    print("|---|---|---|---|---|")
    print(row(f"create a scenario (seed, 100x100, 8 targets) x{REPEATS}", scenario_lib, scenario_api))
    print(row(f"read a Shannon EID at t (100x100, JSON) x{REPEATS}", eid_lib, eid_api))
    print(row(f"plan 5 drones, horizon 40, K 5 (202, SSE, GET) x{PLAN_REPEATS}", plan_lib, plan_api, plan_overhead))
    print()
    print("Plan overhead: API latency minus the EID and planner seconds the worker measured; under 50 ms is the aim.")

    heavy = {"scenario_id": sid, "starts": [[10.0 * i, 5.0] for i in range(10)], "horizon": 100, "modes": 8}
    running = [client.post("/plans", json=heavy).json()["id"] for _ in range(2)]
    deadline = time.monotonic() + 60
    while any(client.get(f"/plans/{p}").json()["status"] != "running" for p in running):
        if time.monotonic() > deadline:
            raise RuntimeError("the long plans did not start")
        time.sleep(0.05)
    with httpx.Client(base_url=str(client.base_url)) as probe:
        health = timed(lambda: probe.get("/healthz").raise_for_status(), HEALTH_REQUESTS)
    still = [client.get(f"/plans/{p}").json()["status"] for p in running]
    for plan_id in running:
        client.delete(f"/plans/{plan_id}")
    print()
    print(f"/healthz while two plans (10 drones, horizon 100, K 8) run: {HEALTH_REQUESTS} sequential requests")
    print()
    print("| p50 ms | p99 ms | max ms | plans still running at the end |")
    print("|---|---|---|---|")
    print(
        f"| {percentile(health, 50):.2f} | {percentile(health, 99):.2f} | {max(health):.2f} | "
        f"{sum(s == 'running' for s in still)} of 2 |"
    )


if __name__ == "__main__":
    main()
