"""Benchmark of the closed loop through the service (``POST /runs``), 5 and 10 drones.

Each table comes from a real ``mission-service serve`` subprocess (two workers) on 127.0.0.1:

1. *Observations taken in per second.* The run's swarm is external and lives in this
   process: N simulated autopilots (MAVLink) whose cameras publish observations through
   the drones' own publisher (:class:`protocols.zenoh.publishers.DroneLink`: reliable,
   congestion control BLOCK) as fast as they can for a few seconds, with their telemetry and
   the world's clock on this process's Zenoh router. The rate is what the run took in
   (validated, exactly once by sequence numbers) per wall second while the flood lasted,
   read from ``GET /runs/{id}``; every observation sent must be taken in, none twice.
2. *Re-plan latency.* The service's own swarm (a process per drone): from a re-plan's
   trigger (a step of t_u closed) to every drone's mission on board, split into the plan
   (EID and IPOPT in a worker) and the upload (MAVLink, to every drone at once, then
   MISSION_SET_CURRENT), with what the run took in per wall second meanwhile.

Run with ``python bench/runs.py`` (about 90 s on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import re
import secrets
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

from _tables import print_table

from mission_service.api.local import Client, ServiceError
from mission_service.runs.swarm_link import free_udp_base
from protocols.mavlink import DEFAULT_HOME
from protocols.zenoh import keys
from protocols.zenoh.publishers import DroneLink
from protocols.zenoh.session import free_tcp_endpoint, open_hub
from sim.swarm.autopilot import SimulatedAutopilot
from sim.swarm.drone import publish_telemetry
from sim.swarm.launcher import seeded_truth
from sim.swarm.world_process import WorldClock

SEED = 3
SPEEDUP = 10.0


def start_server(data_dir: str, token: str) -> tuple[subprocess.Popen, Client]:
    """``mission-service serve --port 0``; returns it and a client once it is ready."""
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
        if match := re.search(r"listening on (http://\S+)", line):
            url = match.group(1)
            break
    threading.Thread(target=lambda: [None for _ in process.stdout], daemon=True).start()
    client = Client(url, token)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        try:
            if client.get("/readyz")["status"] == "ready":
                return process, client
        except (ServiceError, OSError):
            pass
        time.sleep(0.1)
    process.kill()
    raise RuntimeError("the service did not get ready")


def wait_state(client: Client, run_id: str, states: tuple[str, ...], timeout_s: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while (run := client.get(f"/runs/{run_id}"))["state"] not in states:
        if run["state"] in ("failed", "stopped", "finished") or time.monotonic() > deadline:
            raise RuntimeError(f"run {run_id} {run['state']}: {run['error']}")
        time.sleep(0.1)
    return run


class FloodDrone:
    """A simulated autopilot whose camera publishes as fast as its link lets it, and its telemetry."""

    def __init__(
        self, drone_id: int, port: int, start: tuple[float, float], hub, world: WorldClock, origin: list[float]
    ) -> None:
        self.autopilot = SimulatedAutopilot(drone_id + 1, port, home=DEFAULT_HOME, start_xy=start, speedup=SPEEDUP)
        self.link = DroneLink(hub, "bench", drone_id)
        self.key = keys.observation_key("bench", drone_id)
        self._world, self._origin = world, origin
        self.flooding = threading.Event()
        self.stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> FloodDrone:
        self.autopilot.start()
        self._thread.start()
        return self

    def _run(self) -> None:
        next_telemetry = 0.0
        while not self.stop.is_set():
            if not self._world.started.is_set():
                time.sleep(0.01)
                continue
            now = time.monotonic()
            t = (now - self._origin[0]) * SPEEDUP
            x, y, alt = self.autopilot.position_local
            if now >= next_telemetry:
                publish_telemetry(self.link, self.autopilot, t, x, y, alt)
                next_telemetry = now + 0.2
            if self.flooding.is_set() and alt >= 1.0:
                self.link.publish_observation(t, x, y, alt, 1.0, 1.0)
            else:
                time.sleep(0.01)

    @property
    def sent(self) -> int:
        return self.link.next_seq(self.key)

    def close(self) -> None:
        self.stop.set()
        self._thread.join(5.0)
        self.link.close()
        self.autopilot.stop()


def intake(client: Client, drones: int, seconds: float) -> dict:
    """Table 1's row: a flood of ``seconds`` from ``drones`` flood drones into a run."""
    truth = seeded_truth(SEED, drones, duration_s=60.0)
    endpoint, base = free_tcp_endpoint(), free_udp_base(drones)
    hub = open_hub(endpoint)
    origin = [0.0]
    world = WorldClock(truth, "bench", hub, speedup=SPEEDUP, expected_drones=drones)
    team = [FloodDrone(i, base + i, tuple(truth.starts[i]), hub, world, origin) for i in range(drones)]
    try:
        for drone in team:
            drone.start()
        world.start()
        world.started.wait(30.0)
        origin[0] = time.monotonic()
        scenario = client.post("/scenarios/generate", {"seed": SEED, "n_drones": drones, "name": "flood"})
        run = client.post(
            "/runs",
            {
                "scenario_id": scenario["id"],
                "t_final_s": 3000,
                "t_update_s": 1000,
                "swarm": "external",
                "zenoh": endpoint,
                "mavlink_base_port": base,
                "zenoh_scenario": "bench",
            },
        )
        wait_state(client, run["id"], ("running",))
        before = client.get(f"/runs/{run['id']}")["observations"]["applied"]
        for drone in team:
            drone.flooding.set()
        began = time.monotonic()
        time.sleep(seconds)
        for drone in team:
            drone.flooding.clear()
        flood_s = time.monotonic() - began
        sent = sum(d.sent for d in team)
        deadline = time.monotonic() + 60
        while (counts := client.get(f"/runs/{run['id']}")["observations"])["applied"] < sent:
            if time.monotonic() > deadline:
                break
            time.sleep(0.05)
        drained_s = time.monotonic() - began
        client.post(f"/runs/{run['id']}/stop")
    finally:
        for drone in team:
            drone.close()
        world.stop()
        hub.close()
    return {
        "drones": drones,
        "sent": sent,
        "taken in": counts["applied"],
        "lost": counts["missing"],
        "duplicated": counts["duplicates"],
        "flood s": flood_s,
        "sent/s": sent / flood_s,
        "taken in/s": (counts["applied"] - before) / drained_s,
        "drained after s": drained_s - flood_s,
    }


def replans(client: Client, drones: int) -> dict:
    """Table 2's row: a run of the service's own swarm with a re-plan every 10 sim s."""
    scenario = client.post("/scenarios/generate", {"seed": SEED, "n_drones": drones, "name": f"replans-{drones}"})
    run = client.post("/runs", {"scenario_id": scenario["id"], "t_final_s": 80, "t_update_s": 10, "speedup": SPEEDUP})
    running = wait_state(client, run["id"], ("running",))
    began, taken = time.monotonic(), running["observations"]["applied"]
    done = wait_state(client, run["id"], ("finished",))
    wall = time.monotonic() - began
    periodic = [t for t in done["replan_timings"] if t["reason"] == "period"]
    total = [t["total_s"] for t in periodic]
    return {
        "drones": drones,
        "re-plans": len(periodic),
        "plan s median": statistics.median(t["plan_s"] for t in periodic),
        "upload s median": statistics.median(t["upload_s"] for t in periodic),
        "upload s max": max(t["upload_s"] for t in periodic),
        "trigger to uploaded s median": statistics.median(total),
        "max": max(total),
        "taken in/s": (done["observations"]["applied"] - taken) / wall,
        "measurements/s": done["observations"]["measurements"] / wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="wall seconds of each flood")
    args = parser.parse_args()
    token = secrets.token_urlsafe(24)
    with tempfile.TemporaryDirectory() as data_dir:
        process, client = start_server(data_dir, token)
        try:
            flood = [intake(client, n, args.seconds) for n in (5, 10)]
            latency = [replans(client, n) for n in (5, 10)]
        finally:
            process.send_signal(signal.SIGTERM)
            process.wait(60)
    print_table(flood, "Observations taken in by a run (external swarm flooding over Zenoh, exactly once)")
    print_table(latency, f"Re-plans of a run (own swarm, t_u = 10 sim s, speed-up {SPEEDUP:g}), wall seconds")


if __name__ == "__main__":
    main()
