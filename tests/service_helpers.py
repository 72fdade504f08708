"""Helpers of the service tests: a real ``mission-service serve`` process on a free port
with its own SQLite file, and readers of plans and event streams."""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx

from protocols.mavlink import Home

TOKEN = secrets.token_urlsafe(24)
AUTH = {"Authorization": f"Bearer {TOKEN}"}
TERMINAL = ("succeeded", "failed")
HOME = Home(38.2912, -122.4568, 35.0)
"""The default home of the service's scenarios."""


def child_pids(pid: int) -> list[int]:
    """Ids of the processes whose parent is ``pid`` (read from /proc)."""
    children = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                children.append(int(entry.name))
    return children


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


@contextlib.contextmanager
def external_swarm(endpoint: str, base: int, scenario: str, *options: str) -> Iterator[dict]:
    """``mission-service swarm --listen`` of 2 drones (seed 5, speedup 10, 120 sim s) on
    ``endpoint`` with autopilots from UDP ``base``, under the Zenoh key ``scenario``, plus
    ``options``: its JSON line. Stopped by SIGTERM, then each of its processes killed by id."""
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mission_service.cli",
            "swarm",
            "--drones",
            "2",
            *options,
            "--seed",
            "5",
            "--scenario",
            scenario,
            "--zenoh",
            endpoint,
            "--listen",
            "--mavlink-base-port",
            str(base),
            "--speedup",
            "10",
            "--duration",
            "120",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert process.stdout is not None
    info = json.loads(process.stdout.readline())
    try:
        yield info
    finally:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(15)
        finally:
            for pid in [process.pid, info["world_pid"], *(d["pid"] for d in info["drones"])]:
                if alive(pid):
                    os.kill(pid, signal.SIGKILL)


class Server:
    """``mission-service serve --port 0`` as a subprocess, with settings from ``env``."""

    def __init__(self, data_dir: Path, *, token: str | None = TOKEN, env: dict[str, str] | None = None) -> None:
        self.data_dir = data_dir
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("MISSION_SERVICE_")}
        self.env.update(
            {
                "MISSION_SERVICE_DATA_DIR": str(data_dir),
                "MISSION_SERVICE_WORKERS": "2",
                "MISSION_SERVICE_LOG_LEVEL": "warning",
                "MISSION_SERVICE_MAVLINK_TIMEOUT_S": "0.3",
                "MISSION_SERVICE_MAVLINK_RETRIES": "2",
                "MISSION_SERVICE_UPLOAD_TIMEOUT_S": "20",
            }
        )
        if token is not None:
            self.env["MISSION_SERVICE_TOKEN"] = token
        self.env.update(env or {})
        self.lines: list[str] = []
        self.url = ""
        self.process: subprocess.Popen | None = None

    def start(self, timeout_s: float = 90.0) -> Server:
        """Start and wait until /readyz answers 200."""
        self.lines.clear()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "mission_service.cli", "serve", "--port", "0"],
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        listening = threading.Event()

        def read(stream=self.process.stdout) -> None:
            for line in stream:
                self.lines.append(line)
                match = re.search(r"listening on (http://[^ ]+)", line)
                if match:
                    self.url = match.group(1)
                    listening.set()

        threading.Thread(target=read, daemon=True).start()
        deadline = time.monotonic() + timeout_s
        while not listening.wait(0.1):
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.kill()
                raise RuntimeError("the server did not start:\n" + "".join(self.lines))
        while True:
            try:
                if httpx.get(f"{self.url}/readyz", timeout=2.0).status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                self.kill()
                raise RuntimeError("the server did not get ready:\n" + "".join(self.lines))
            time.sleep(0.1)

    def stop(self, timeout_s: float = 30.0) -> int:
        """SIGTERM (a graceful stop), then wait; returns the exit code."""
        assert self.process is not None
        self.process.send_signal(signal.SIGTERM)
        try:
            return self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise

    def kill(self) -> None:
        """SIGKILL the server and then its worker processes, each by its id."""
        if self.process is None or self.process.poll() is not None:
            return
        workers = child_pids(self.process.pid)
        self.process.kill()
        self.process.wait(10)
        for pid in workers:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)

    def client(self, *, auth: bool = True) -> httpx.Client:
        return httpx.Client(base_url=self.url, headers=AUTH if auth else {}, timeout=60.0)


def wait_plan(client: httpx.Client, plan_id: str, timeout_s: float = 120.0) -> dict:
    """Poll a plan until it has finished; returns it."""
    deadline = time.monotonic() + timeout_s
    while True:
        plan = client.get(f"/plans/{plan_id}").json()
        if plan["status"] in TERMINAL:
            return plan
        if time.monotonic() > deadline:
            raise TimeoutError(f"plan {plan_id} still {plan['status']}")
        time.sleep(0.05)


def read_events(client: httpx.Client, path: str) -> list[tuple[str, dict]]:
    """The (event, data) pairs of a server-sent event stream, until the server ends it."""
    events, name = [], None
    with client.stream("GET", path) as response:
        assert response.status_code == 200
        assert response.headers["content-type"].startswith("text/event-stream")
        for line in response.iter_lines():
            if line.startswith("event: "):
                name = line.removeprefix("event: ")
            elif line.startswith("data: "):
                events.append((name, json.loads(line.removeprefix("data: "))))
    return events
