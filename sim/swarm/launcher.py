"""The swarm launcher: N simulated drones and the world, each in its own process.

:class:`Swarm` writes the truth (:class:`sim.truth.Truth`: the scenario's targets and
starts, and its true smoke simulated ahead over the whole mission) into a folder, then
starts ``python -m sim.swarm.world_process`` (the clock and the targets) and one
``python -m sim.swarm.drone`` per drone: drone ``i``'s autopilot listens for MAVLink on UDP
``mavlink_host:mavlink_base_port + i`` as system id ``i + 1``, and publishes its
observations and telemetry on Zenoh. :meth:`Swarm.stop` ends every child by its pid
(SIGTERM, then SIGKILL after a grace period); children also exit when the launcher dies.

Example
-------
::

    truth = seeded_truth(seed=0, n_drones=3, moving=True, duration_s=600)
    config = SwarmConfig(scenario="s1", endpoint="tcp/127.0.0.1:7447", speedup=10)
    with Swarm(truth, config) as swarm:
        swarm.drone_pid(0), swarm.mavlink_address(0)   # (pid, ("127.0.0.1", 14540))
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocols.mavlink import DEFAULT_HOME, Home
from protocols.zenoh.keys import check_scenario
from protocols.zenoh.session import parse_endpoint
from sim.sensor import Sensor
from sim.truth import Truth
from sim.world import generate_scenario, scenario_smoke

__all__ = ["Swarm", "SwarmConfig", "seeded_truth"]

"""The service's default scenario home."""


@dataclass(frozen=True)
class SwarmConfig:
    """How to run a swarm.

    Attributes
    ----------
    scenario : scenario name in the Zenoh keys.
    endpoint : the Zenoh hub, ``tcp/127.0.0.1:<port>``: the drones and the world connect
        to it, or with ``listen`` the world listens on it (as a router).
    listen : the world is the hub.
    mavlink_base_port : drone i's autopilot listens on UDP ``mavlink_host:base + i``.
    mavlink_host : address the autopilots bind.
    speedup : sim seconds per wall second.
    home : origin of the local frame (missions are flown relative to it).
    drone_ids : which drones of the team to run here (default all); others may run on
        other hosts.
    world : run the world process here (exactly one host does).
    sensor_radius_m : camera footprint radius.
    min_altitude_m : drones observe at or above this altitude.
    start_timeout_s : the world starts its clock when every drone is up, or after this.
    zenoh_config : a Zenoh configuration file the children's sessions start from (credentials).
    mavlink_signing_key_file : a file of the MAVLink 2 signing key (64 hex digits) the
        autopilots require; None: unsigned.
    world_key_file : a file of the key (64 hex digits) the world seals its clock and target
        events with (:mod:`protocols.zenoh.integrity`), and the drones take them with only;
        None: unsealed.
    """

    scenario: str
    endpoint: str
    listen: bool = False
    mavlink_base_port: int = 14540
    mavlink_host: str = "127.0.0.1"
    speedup: float = 1.0
    home: Home = DEFAULT_HOME
    drone_ids: tuple[int, ...] | None = None
    world: bool = True
    sensor_radius_m: float = Sensor().radius
    min_altitude_m: float = 1.0
    start_timeout_s: float = 30.0
    zenoh_config: str | None = None
    mavlink_signing_key_file: str | None = None
    world_key_file: str | None = None

    def __post_init__(self) -> None:
        check_scenario(self.scenario)
        parse_endpoint(self.endpoint)
        if not self.speedup > 0:
            raise ValueError(f"speedup must be positive, got {self.speedup}")
        if not 1 <= self.mavlink_base_port <= 65535:
            raise ValueError(f"MAVLink base port must be in 1..65535, got {self.mavlink_base_port}")


def seeded_truth(
    seed: int, n_drones: int, *, moving: bool = False, duration_s: float = 600.0, frame_s: float = 1.0
) -> Truth:
    """The truth of :func:`sim.world.generate_scenario` ``(seed, n_drones, moving)``, with its
    smoke simulated every ``frame_s`` over ``[0, duration_s]`` sim seconds (held after)."""
    if not duration_s > 0 or not frame_s > 0:
        raise ValueError("duration_s and frame_s must be positive")
    scenario = generate_scenario(seed, n_drones=n_drones, moving=moving)
    times = np.arange(0.0, duration_s + frame_s / 2, frame_s)
    return Truth.from_scenario(scenario, scenario_smoke(scenario, times))


class Swarm:
    """The world and the drones of one run, as child processes.

    Parameters
    ----------
    truth : what the world and the drones share.
    config : endpoints, ports, speedup, which drones.
    workdir : where to write the truth (default: a temporary folder, removed by :meth:`stop`).
    python : the interpreter the children run.
    """

    def __init__(
        self,
        truth: Truth,
        config: SwarmConfig,
        *,
        workdir: str | os.PathLike[str] | None = None,
        python: str = sys.executable,
    ) -> None:
        ids = tuple(range(truth.n_drones)) if config.drone_ids is None else tuple(config.drone_ids)
        bad = [i for i in ids if not 0 <= i < truth.n_drones]
        if bad or len(set(ids)) != len(ids):
            raise ValueError(f"drone ids must be distinct and in 0..{truth.n_drones - 1}, got {list(ids)}")
        if config.mavlink_base_port + max(ids, default=0) > 65535:
            raise ValueError("MAVLink ports would pass 65535")
        self.truth = truth
        self.config = config
        self.drone_ids = ids
        self._python = python
        self._own_workdir = workdir is None
        self._workdir = Path(workdir) if workdir is not None else None
        self._children: dict[str, subprocess.Popen] = {}

    # -- life cycle ---------------------------------------------------------------------

    def start(self) -> Swarm:
        """Write the truth and start the children; returns ``self``."""
        if self._children:
            raise RuntimeError("swarm already started")
        if self._workdir is None:
            self._workdir = Path(tempfile.mkdtemp(prefix=f"swarm-{self.config.scenario}-"))
        self.truth.save(self._workdir)
        try:
            if self.config.world:
                self._spawn("world", self._world_command())
            for i in self.drone_ids:
                self._spawn(f"drone/{i}", self._drone_command(i))
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self, grace_s: float = 5.0) -> dict[str, int]:
        """End every child by its pid: SIGTERM, then SIGKILL after ``grace_s``. Idempotent.

        Returns each child's exit status.
        """
        for child in self._children.values():
            if child.poll() is None:
                child.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for child in self._children.values():
            try:
                child.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        if self._own_workdir and self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
        return {name: child.returncode for name, child in self._children.items()}

    def __enter__(self) -> Swarm:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- what a caller reads ------------------------------------------------------------

    @property
    def workdir(self) -> Path | None:
        """The folder holding the truth."""
        return self._workdir

    @property
    def pids(self) -> dict[str, int]:
        """Every child's pid: ``"world"`` and ``"drone/<id>"``."""
        return {name: child.pid for name, child in self._children.items()}

    def drone_pid(self, drone_id: int) -> int:
        """The pid of drone ``drone_id``'s process."""
        return self._children[f"drone/{drone_id}"].pid

    def system_id(self, drone_id: int) -> int:
        """Drone ``drone_id``'s MAVLink system id."""
        return drone_id + 1

    def mavlink_address(self, drone_id: int) -> tuple[str, int]:
        """(host, UDP port) of drone ``drone_id``'s autopilot."""
        return (self.config.mavlink_host, self.config.mavlink_base_port + drone_id)

    def exited(self) -> dict[str, int]:
        """The children that have ended, with their exit status."""
        return {name: code for name, child in self._children.items() if (code := child.poll()) is not None}

    # -- commands -----------------------------------------------------------------------

    def _spawn(self, name: str, command: list[str]) -> None:
        self._children[name] = subprocess.Popen(command, stdin=subprocess.DEVNULL)

    def _world_command(self) -> list[str]:
        c = self.config
        command = [
            self._python,
            "-m",
            "sim.swarm.world_process",
            "--truth",
            str(self._workdir),
            "--scenario",
            c.scenario,
            "--zenoh",
            c.endpoint,
            "--speedup",
            repr(c.speedup),
            "--start-timeout",
            repr(c.start_timeout_s),
        ]
        return command + (["--listen"] if c.listen else []) + self._zenoh_config() + self._world_key()

    def _drone_command(self, drone_id: int) -> list[str]:
        c = self.config
        home = f"{c.home.latitude_deg!r},{c.home.longitude_deg!r},{c.home.altitude_m!r}"
        return [
            self._python,
            "-m",
            "sim.swarm.drone",
            "--truth",
            str(self._workdir),
            "--id",
            str(drone_id),
            "--scenario",
            c.scenario,
            "--zenoh",
            c.endpoint,
            "--mavlink-port",
            str(self.mavlink_address(drone_id)[1]),
            "--mavlink-host",
            c.mavlink_host,
            "--home",
            home,
            "--speedup",
            repr(c.speedup),
            "--sensor-radius",
            repr(c.sensor_radius_m),
            "--min-altitude",
            repr(c.min_altitude_m),
            *self._zenoh_config(),
            *(["--mavlink-signing-key-file", c.mavlink_signing_key_file] if c.mavlink_signing_key_file else []),
            *self._world_key(),
        ]

    def _zenoh_config(self) -> list[str]:
        return ["--zenoh-config", self.config.zenoh_config] if self.config.zenoh_config else []

    def _world_key(self) -> list[str]:
        return ["--world-key-file", self.config.world_key_file] if self.config.world_key_file else []
