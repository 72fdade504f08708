"""The compose stack for real (docker/compose.yaml): the router, the service, the world and five
drones as containers on the stack's own network, and what the run does when a part fails.

Skipped only where no Docker engine answers. The images come from docker/images.sh (offline:
a Debian base and host wheels; each part skipped when up to date), the secrets from
docker/secrets.sh in a temporary folder; the stack is a compose project of its own, taken
down (containers, network, volume) at the end. The figures go to out/compose-failures.json.
"""

from __future__ import annotations

import json
import os
import shutil
import ssl
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from mission_service.api.local import Client, ServiceError
from protocols.zenoh.session import free_tcp_endpoint

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"
OUT = ROOT / "out" / "compose-failures.json"


def _docker_answers() -> bool:
    if shutil.which("docker") is None:
        return False
    return subprocess.run(["docker", "info"], capture_output=True, timeout=30).returncode == 0


pytestmark = [
    pytest.mark.slow,
    pytest.mark.timeout(1500),
    pytest.mark.skipif(not _docker_answers(), reason="no Docker engine answers"),
]


def _compose_command() -> list[str]:
    if subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        return ["docker", "compose"]
    return ["docker-compose"]


class Stack:
    """One compose project of docker/compose.yaml, addressed by its container ids."""

    def __init__(self, secrets: Path, port: int) -> None:
        self.project = f"wildfire-test-{uuid.uuid4().hex[:8]}"
        self.env = {
            **os.environ,
            "SECRETS_DIR": str(secrets),
            "SERVICE_PORT": str(port),
            "SWARM_SPEEDUP": "4",
            "SWARM_DURATION": "900",
        }
        self.command = [*_compose_command(), "-p", self.project, "-f", str(DOCKER / "compose.yaml")]

    def compose(self, *args: str, timeout_s: float = 300) -> str:
        done = subprocess.run([*self.command, *args], env=self.env, capture_output=True, text=True, timeout=timeout_s)
        assert done.returncode == 0, done.stderr[-2000:]
        return done.stdout

    def id(self, service: str) -> str:
        return self.compose("ps", "-q", service).strip()

    @property
    def network(self) -> str:
        return f"{self.project}_swarm"

    def wait_healthy(self, timeout_s: float = 300) -> None:
        deadline = time.monotonic() + timeout_s
        for container in self.compose("ps", "-q").split():
            while _docker("inspect", "-f", "{{.State.Health.Status}}", container) != "healthy":
                assert time.monotonic() < deadline, self.compose("logs", "--tail", "20")
                time.sleep(1.0)


def _docker(*args: str) -> str:
    done = subprocess.run(["docker", *args], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Stack, Client]]:
    began = time.monotonic()
    subprocess.run([str(DOCKER / "images.sh")], env={**os.environ, "PYTHON": sys.executable}, check=True, timeout=1800)
    built = time.monotonic() - began
    secrets = tmp_path_factory.mktemp("stack") / "secrets"
    subprocess.run([str(DOCKER / "secrets.sh"), str(secrets), "5"], check=True, capture_output=True)
    port = int(free_tcp_endpoint().rsplit(":", 1)[1])
    stack = Stack(secrets, port)
    try:
        stack.compose("up", "--detach", "--no-build")
        stack.wait_healthy()
        client = Client(
            f"https://127.0.0.1:{port}",
            (secrets / "api_token").read_text().strip(),
            context=ssl.create_default_context(cafile=str(secrets / "ca.pem")),
        )
        client.images_s, client.up_s = built, time.monotonic() - began - built
        yield stack, client
    finally:
        stack.compose("down", "--volumes", "--timeout", "20")


def _until(what: str, predicate: Callable[[], object], timeout_s: float, poll_s: float = 0.1) -> float:
    """Seconds until ``predicate()`` is truthy (errors of a restarting service count as not yet)."""
    began = time.monotonic()
    while True:
        try:
            if predicate():
                return time.monotonic() - began
        except (ServiceError, OSError, KeyError):
            pass
        assert time.monotonic() - began < timeout_s, f"{what}: not within {timeout_s} s"
        time.sleep(poll_s)


def test_the_run_lives_through_a_killed_drone_a_cut_link_and_restarts(stack: tuple[Stack, Client]) -> None:
    stack_, client = stack
    figures: dict[str, float] = {"images_s": client.images_s, "stack_up_s": client.up_s}
    scenario = client.post("/scenarios/generate", {"seed": 0, "n_drones": 5, "name": "compose-failures"})
    run = client.post(
        "/runs",
        {
            "scenario_id": scenario["id"],
            "drones": 5,
            "swarm": "external",
            "speedup": 4,
            "t_final_s": 400,
            "t_update_s": 20,
        },
    )
    path = f"/runs/{run['id']}"
    state = lambda: client.get(path)  # noqa: E731
    _until("running", lambda: state()["state"] == "running" and state()["sim_time_s"] > 10, 180)

    # a drone's container killed: lost within 3 s, the rest re-plan
    _docker("kill", stack_.id("drone4"))
    figures["killed_drone_lost_s"] = _until("drone 4 lost", lambda: state()["drones"][4]["state"] == "lost", 10)
    _until("re-plan without drone 4", lambda: any(t["reason"] == "drone_lost" for t in state()["replan_timings"]), 60)
    assert figures["killed_drone_lost_s"] < 3.0

    # a drone cut off the network for 10 s: lost, then back in the run, nothing taken in twice
    drone3 = stack_.id("drone3")
    cut = time.monotonic()
    _docker("network", "disconnect", stack_.network, drone3)
    figures["cut_drone_lost_s"] = _until("drone 3 lost", lambda: state()["drones"][3]["state"] == "lost", 10)
    time.sleep(max(0.0, 10.0 - (time.monotonic() - cut)))
    _docker("network", "connect", "--alias", "drone3", stack_.network, drone3)
    figures["cut_drone_rejoined_s"] = _until("drone 3 back", lambda: state()["drones"][3]["state"] == "flying", 60)
    _until("re-plan with drone 3", lambda: any(t["reason"] == "drone_rejoined" for t in state()["replan_timings"]), 60)
    seen = state()["drones"][3]["observations"]
    assert seen["count"] <= seen["last_seq"] - seen["first_seq"] + 1  # each sequence number at most once

    # the service's container restarted: the run resumes from the volume
    before = state()["sim_time_s"]
    _docker("restart", "--time", "20", stack_.id("service"))
    figures["service_restart_resumed_s"] = _until(
        "run resumed", lambda: state()["state"] == "running" and state()["sim_time_s"] > before + 5, 240, 0.5
    )

    # the router's container restarted: everyone reconnects by themselves and the run goes on
    before = state()["sim_time_s"]
    _docker("restart", stack_.id("zenoh"))
    try:
        figures["router_restart_back_s"] = _until(
            "swarm back",
            lambda: all(d["state"] == "flying" for d in state()["drones"][:4]) and state()["sim_time_s"] > before + 5,
            120,
            0.5,
        )
    except AssertionError as exc:
        now = state()
        logs = {name: _docker("logs", "--tail", "15", stack_.id(name)) for name in ("service", "drone0", "world")}
        raise AssertionError(
            f"{exc}: {now['state']} at {now['sim_time_s']} (before {before}), drones "
            f"{[d['state'] for d in now['drones']]}, {now['error']}, {figures}, {logs}"
        ) from None

    _until("finished", lambda: state()["state"] in ("finished", "failed", "stopped"), 600, 1.0)
    final = state()
    figures["uncertainty_reduction_pct"] = final["uncertainty_reduction_pct"]
    figures["observations"] = final["observations"]
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(figures, indent=2) + "\n")
    print(json.dumps(figures))
    assert final["state"] == "finished", final["error"]
    assert [d["state"] for d in final["drones"]][4] == "lost"
    # the world's clock and target events came sealed with the stack's key, and nothing forged them
    assert final["observations"]["not_from_world"] == 0 and final["observations"]["applied"] > 0
