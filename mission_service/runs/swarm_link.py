"""A run's link to its swarm: Zenoh ingest, MAVLink ground station and, for an own swarm, its processes.

:class:`SwarmLink` is what the closed loop talks to. With an own swarm it opens a Zenoh
hub on a free port of 127.0.0.1 and launches the drones (:class:`sim.swarm.launcher.Swarm`,
world left out) on free UDP ports; :meth:`SwarmLink.start_world` launches the world
(clock and targets) once the first missions are on board, so sim time starts when the
team is ready. With an external swarm it connects to the given Zenoh endpoint as a
client (with the credentials of a Zenoh configuration file, when given) and to the
autopilots at ``mavlink_host:base + i`` (``{id}`` in the host standing for the drone's id). :meth:`SwarmLink.close`
stops what it launched, each child by its pid.

MAVLink is signed (MAVLink 2 signing): an own swarm gets a key made for the run, in a file
of the run's folder (mode 0600) that the drones read, and the ground station signs with
it, so that the autopilots ignore every partner but the run's own; an external swarm is
signed when a key file is given (the one its ``swarm --mavlink-signing-key-file`` reads).
Likewise the world seals its clock and target events (:mod:`protocols.zenoh.integrity`)
with a world key of the run's own (an own swarm's, in the run's folder; an external
swarm's when a key file is given), and the ingest takes them from it only.

The run's folder (the truth the processes read, the key files) is ``workdir``: it is
emptied when the link opens (what a service killed in a run left there goes) and removed
when it closes.
"""

from __future__ import annotations

import os
import shutil
import socket
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import zenoh

from mission_service.core.config import is_loopback
from mission_service.runs.ingest import ObservationIngest
from mission_service.service import ScenarioSpec
from protocols.mavlink import GroundStation, Home, LinkTiming, Vehicle
from protocols.mavlink.signing import new_signing_key, read_signing_key, write_signing_key
from protocols.zenoh.session import free_tcp_endpoint, load_config, open_client
from sim.forecast import SmokeForecast
from sim.swarm.launcher import Swarm, SwarmConfig
from sim.truth import Truth

CONNECT_TIMEOUT_MS = 10_000
"""How long connecting to an external swarm's Zenoh endpoint may take."""
RUN_FILES = "run-files"
"""The folder of the service's data dir that holds the runs' folders."""


def run_folder(data_dir: Path, run_id: str) -> Path:
    """The folder of run ``run_id``'s files: ``<data_dir>/run-files/<run id>``."""
    return Path(data_dir) / RUN_FILES / run_id


def free_udp_base(count: int, host: str = "127.0.0.1", tries: int = 100) -> int:
    """A port P with P .. P + count - 1 all free for UDP on ``host`` right now."""
    for _ in range(tries):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind((host, 0))
            base = probe.getsockname()[1]
        if base + count > 65535:
            continue
        held: list[socket.socket] = []
        try:
            for port in range(base, base + count):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                held.append(sock)
                sock.bind((host, port))
        except OSError:
            continue
        finally:
            for sock in held:
                sock.close()
        return base
    raise RuntimeError(f"no {count} consecutive free UDP ports on {host}")


class SwarmLink:
    """Ingest, ground station and (own swarm) processes of one run.

    Parameters
    ----------
    n_drones : the team size; drone ids 0..n - 1.
    active : the drones to fly (the others were lost).
    zenoh_scenario : the scenario name in the Zenoh keys.
    timing : the MAVLink mission protocol's timeouts.
    workdir : the run's folder (an own swarm's truth and key files), made when the swarm is
        launched (emptied first) and removed by :meth:`close`.
    extent : the map's (Lx, Ly), metres: positions outside are refused by the ingest.
    """

    def __init__(
        self,
        n_drones: int,
        active: list[int],
        zenoh_scenario: str,
        timing: LinkTiming,
        *,
        workdir: Path,
        extent: tuple[float, float] | None = None,
    ) -> None:
        self.n_drones = n_drones
        self.active = list(active)
        self.zenoh_scenario = zenoh_scenario
        self.timing = timing
        self.mode = "own"
        self.endpoint: str | None = None
        self.mavlink_host = "127.0.0.1"
        self.mavlink_base_port: int | None = None
        self.ingest: ObservationIngest | None = None
        self.station: GroundStation | None = None
        self.vehicles: dict[int, Vehicle] = {}
        self.signing_key: bytes | None = None
        """The run's MAVLink 2 signing key (None: unsigned)."""
        self._session: zenoh.Session | None = None
        self._truth: Truth | None = None
        self._config: SwarmConfig | None = None
        self._swarms: list[Swarm] = []
        self.workdir = Path(workdir)
        self.extent = extent
        self._lock = threading.Lock()  # a close waits for a launch under way, then undoes it
        self._closed = False

    # -- opening ------------------------------------------------------------------------

    def launch(self, truth: Truth, *, speedup: float, home: Home, sensor_radius_m: float) -> None:
        """Own swarm: a hub on a free port, the active drones on free UDP ports (no world yet)."""
        with self._lock:
            self._check_open()
            self._launch(truth, speedup, home, sensor_radius_m)

    def _launch(self, truth: Truth, speedup: float, home: Home, sensor_radius_m: float) -> None:
        shutil.rmtree(self.workdir, ignore_errors=True)
        self.workdir.mkdir(mode=0o700, parents=True)
        world_key = new_signing_key()
        world_key_file = write_signing_key(self.workdir / "world.key", world_key)
        self.endpoint = free_tcp_endpoint()
        self.ingest = ObservationIngest.listen(
            self.endpoint,
            self.zenoh_scenario,
            drone_ids=range(self.n_drones),
            extent=self.extent,
            world_key=world_key,
        )
        self.ingest.start()
        self.mavlink_base_port = free_udp_base(self.n_drones)
        self.signing_key = new_signing_key()
        key_file = write_signing_key(self.workdir / "mavlink.key", self.signing_key)
        self._truth = truth
        self._config = SwarmConfig(
            scenario=self.zenoh_scenario,
            endpoint=self.endpoint,
            mavlink_base_port=self.mavlink_base_port,
            speedup=speedup,
            home=home,
            drone_ids=tuple(self.active),
            world=False,
            sensor_radius_m=sensor_radius_m,
            start_timeout_s=1.0,
            mavlink_signing_key_file=str(key_file),
            world_key_file=os.fspath(world_key_file),
        )
        self._swarms.append(Swarm(truth, self._config, workdir=self.workdir / "drones").start())
        self._open_station()

    def start_world(self) -> None:
        """Own swarm: launch the world; its clock starts at once (the drones are up)."""
        with self._lock:
            self._check_open()
            self._start_world()

    def _start_world(self) -> None:
        assert self._truth is not None and self._config is not None
        config = replace(self._config, drone_ids=(), world=True)
        # its own copy of the truth: rewriting the drones' would pull their memory-mapped smoke away
        self._swarms.append(Swarm(self._truth, config, workdir=self.workdir / "world").start())

    def connect(
        self,
        endpoint: str,
        mavlink_host: str,
        mavlink_base_port: int,
        zenoh_config: Path | None = None,
        mavlink_key_file: Path | None = None,
        world_key_file: Path | None = None,
    ) -> None:
        """External swarm: a Zenoh client of ``endpoint`` (starting from ``zenoh_config``) and
        the autopilots at host:base + i (signed with the key in ``mavlink_key_file``, if given;
        the world's events sealed with the key in ``world_key_file``, if given)."""
        with self._lock:
            self._check_open()
            self._connect(endpoint, mavlink_host, mavlink_base_port, zenoh_config, mavlink_key_file, world_key_file)

    def _connect(
        self,
        endpoint: str,
        mavlink_host: str,
        mavlink_base_port: int,
        zenoh_config: Path | None,
        mavlink_key_file: Path | None,
        world_key_file: Path | None,
    ) -> None:
        self.mode = "external"
        self.signing_key = read_signing_key(mavlink_key_file) if mavlink_key_file is not None else None
        world_key = read_signing_key(world_key_file) if world_key_file is not None else None
        self.endpoint, self.mavlink_host, self.mavlink_base_port = endpoint, mavlink_host, mavlink_base_port
        base = load_config(zenoh_config) if zenoh_config is not None else None
        self._session = open_client(endpoint, connect_timeout_ms=CONNECT_TIMEOUT_MS, base=base)
        self.ingest = ObservationIngest(
            self._session,
            self.zenoh_scenario,
            drone_ids=range(self.n_drones),
            extent=self.extent,
            world_key=world_key,
        )
        self.ingest.start()
        self._open_station()

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the run's swarm link is closed")

    def _open_station(self) -> None:
        assert self.mavlink_base_port is not None
        hosts = {self.vehicle_address(i)[0] for i in self.active}
        local = all(is_loopback(host) for host in hosts)
        self.station = GroundStation(
            timing=self.timing, signing_key=self.signing_key, bind=("127.0.0.1" if local else "0.0.0.0", 0)
        )
        for i in self.active:
            self.add_vehicle(i)

    def vehicle_address(self, drone_id: int) -> tuple[str, int]:
        """(host, UDP port) of drone ``drone_id``'s autopilot."""
        assert self.mavlink_base_port is not None
        return self.mavlink_host.replace("{id}", str(drone_id)), self.mavlink_base_port + drone_id

    def add_vehicle(self, drone_id: int) -> Vehicle:
        """The ground station's vehicle for drone ``drone_id`` (added on first use)."""
        assert self.station is not None
        if drone_id not in self.vehicles:
            self.vehicles[drone_id] = self.station.add_vehicle(self.vehicle_address(drone_id), drone_id + 1)
        return self.vehicles[drone_id]

    # -- what the loop reads ------------------------------------------------------------

    @property
    def pids(self) -> dict[str, int]:
        """The processes launched for the run, by name (``world``, ``drone/<id>``)."""
        return {name: pid for swarm in self._swarms for name, pid in swarm.pids.items()}

    def exited(self) -> dict[str, int]:
        """Launched processes that have ended, with their exit status."""
        return {name: code for swarm in self._swarms for name, code in swarm.exited().items()}

    def drone_pid(self, drone_id: int) -> int | None:
        return self.pids.get(f"drone/{drone_id}")

    # -- closing ------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the launched processes (by pid), the ground station and the ingest. Idempotent."""
        with self._lock:
            self._closed = True
            self._close()

    def _close(self) -> None:
        for swarm in self._swarms:
            swarm.stop()
        if self.station is not None:
            self.station.close()
        if self.ingest is not None:
            self.ingest.close()
        if self._session is not None and not self._session.is_closed():
            self._session.close()
        shutil.rmtree(self.workdir, ignore_errors=True)


def truth_for(
    spec: ScenarioSpec, starts: np.ndarray, targets: np.ndarray, forecast: SmokeForecast, time_offset_s: float
) -> Truth:
    """The own swarm's truth: the scenario's targets (where last seen) and its forecast as the true smoke.

    ``starts`` (N, 2) and ``targets`` (M, 2) metres; ``time_offset_s`` is the run time the
    swarm's clock 0 stands for (a resumed run), so the drones read the frame of the run's time.
    """
    ny, nx = spec.shape
    smoke = replace(forecast, times=np.asarray(forecast.times, dtype=float) - time_offset_s)
    return Truth(
        extent=spec.extent,
        cell_size=float(min(spec.extent[0] / nx, spec.extent[1] / ny)),
        starts=np.asarray(starts, dtype=float),
        targets=np.asarray(targets, dtype=float).reshape(-1, 2),
        moving=np.array([t.moving for t in spec.targets], dtype=bool),
        smoke=smoke,
        seed=spec.seed,
    )
