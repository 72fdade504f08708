"""One simulated drone: a MAVLink autopilot and its camera, publishing over Zenoh.

The autopilot (:class:`sim.swarm.autopilot.SimulatedAutopilot`) listens for a ground station
on its UDP port and flies what it is told. On every kinematic tick its position hook
hands the position to the sensor thread (the hook never blocks the vehicle); while the
drone is airborne (at or above ``min_altitude_m``) and the world's clock has started,
the sensor reads the truth there and then (:class:`TruthSensor`: the visibility of the
true smoke frame at the footprint centre, the targets in the footprint) and publishes an
:class:`~protocols.zenoh.messages.Observation`. Telemetry goes out a few times a wall
second, from the ground too. Sim time is the world's clock (``wildfire/<scenario>/clock``)
extrapolated at its speedup (never below 0 nor backwards), and target positions follow the
world's target-moved events; given the run's world key, only those the world sealed
(:mod:`protocols.zenoh.integrity`): a forged clock would otherwise push the drone's time
ahead for good.

Run one as a process (the swarm launcher does)::

    python -m sim.swarm.drone --truth DIR --id 0 --scenario s1 --zenoh tcp/127.0.0.1:7447 \
        --mavlink-port 14540 --speedup 10
"""

from __future__ import annotations

import argparse
import logging
import os
import queue
import sys
import threading
import time
from collections.abc import Sequence

import numpy as np
import zenoh

from protocols.mavlink import Home
from protocols.mavlink.signing import read_signing_key
from protocols.zenoh import keys
from protocols.zenoh.integrity import attachment_tag, verify
from protocols.zenoh.messages import Clock, MessageError, TargetMoved, decode
from protocols.zenoh.publishers import DroneLink
from protocols.zenoh.session import load_config, open_client, parse_endpoint
from sim.forecast import SmokeForecast
from sim.sensor import Sensor
from sim.swarm._process import stop_on_signals, wait_while_parent_lives
from sim.swarm.autopilot import SimulatedAutopilot
from sim.truth import Truth

__all__ = ["SimulatedDrone", "TruthSensor", "main"]

log = logging.getLogger(__name__)

ACCEPTANCE_RADIUS_M = 1.0
"""The swarm's NAV_ACC_RAD, metres: its drones take off to 3 m and more."""


def publish_telemetry(link: DroneLink, autopilot: SimulatedAutopilot, t: float, x: float, y: float, alt: float) -> None:
    """Send ``autopilot``'s state at sim time ``t`` s and local position (x, y, alt) m."""
    link.publish_telemetry(
        t,
        x,
        y,
        alt,
        battery_pct=autopilot.battery_pct,
        armed=autopilot.armed,
        landed=autopilot.landed,
        mode=autopilot.mode.value,
        mission_item=max(autopilot.current_item, 0),
    )


class TruthSensor:
    """A camera reading the true world: visibility of the smoke and targets in view.

    Parameters
    ----------
    smoke : the true smoke (frames (T, ny, nx) over the extent, at sim times).
    sensor : the footprint and visibility model (:class:`sim.sensor.Sensor`).
    targets : (n, 2) target positions now, metres (updated by :meth:`move_target`).
    """

    def __init__(self, smoke: SmokeForecast, sensor: Sensor, targets: np.ndarray) -> None:
        self.smoke = smoke
        self.sensor = sensor
        self.targets = np.array(targets, dtype=float).reshape(-1, 2)
        self._cache: tuple[int, np.ndarray] | None = None

    def _frame_index(self, t: float) -> int:
        times = self.smoke.times
        t = float(np.clip(t, times[0], times[-1]))
        k = int(np.searchsorted(times, t, side="right")) - 1
        if k >= len(times) - 1:
            return len(times) - 1
        return k + int((t - times[k]) / (times[k + 1] - times[k]) > 0.5)

    def visibility_grid(self, t: float) -> np.ndarray:
        """(ny, nx) visibility m of the true smoke frame nearest to sim time ``t``."""
        k = self._frame_index(t)
        if self._cache is None or self._cache[0] != k:
            self._cache = (k, self.sensor.visibility(np.asarray(self.smoke.density[k], dtype=float)))
        return self._cache[1]

    def visibility_at(self, t: float, x: float, y: float) -> float:
        """Visibility m of the cell containing (x, y) metres (clipped to the map) at ``t``."""
        grid = self.visibility_grid(t)
        ny, nx = grid.shape
        lx, ly = self.smoke.extent
        col = min(max(int(x / lx * nx), 0), nx - 1)
        row = min(max(int(y / ly * ny), 0), ny - 1)
        return float(grid[row, col])

    def read(self, t: float, x: float, y: float) -> tuple[float, tuple[int, ...]]:
        """(visibility at the footprint centre, ids of the targets in the footprint).

        A target is detected when it lies within the footprint's reach and the camera sees
        at all there (visibility > 0).
        """
        m = self.visibility_at(t, x, y)
        if m <= 0.0 or len(self.targets) == 0:
            return m, ()
        d2 = np.sum((self.targets - (x, y)) ** 2, axis=1)
        return m, tuple(int(i) for i in np.flatnonzero(d2 <= self.sensor.reach**2))

    def move_target(self, target_id: int, x: float, y: float) -> None:
        """Target ``target_id`` is now at (x, y) metres (unknown ids are ignored)."""
        if 0 <= target_id < len(self.targets):
            self.targets[target_id] = (x, y)


class SimulatedDrone:
    """An autopilot plus its sensor publisher on a Zenoh session.

    Parameters
    ----------
    truth : the shared truth (smoke, targets, starts).
    drone_id : index in the scenario; MAVLink system id ``drone_id + 1``.
    scenario : scenario name in the keys.
    session : an open Zenoh session (not closed by :meth:`stop`).
    mavlink_port, mavlink_host : where the autopilot listens (UDP).
    home : origin of the local frame.
    speedup : sim seconds per wall second.
    sensor : the camera model.
    min_altitude_m : no observation below this altitude above home.
    acceptance_radius_m : the autopilot's default waypoint acceptance radius (NAV_ACC_RAD),
        small enough for the swarm's low take-offs (PX4 refuses one below it + 1 m).
    signing_key : 32-byte MAVLink 2 signing key the autopilot requires, or None.
    world_key : the run's 32-byte world key: clock and target events without its seal are
        ignored (None: all are taken).
    telemetry_hz : wall rate of telemetry.
    tick_hz : the autopilot's kinematic tick (one observation a tick when airborne).
    """

    def __init__(
        self,
        truth: Truth,
        drone_id: int,
        scenario: str,
        session: zenoh.Session,
        *,
        mavlink_port: int = 0,
        mavlink_host: str = "127.0.0.1",
        home: Home = Home(0.0, 0.0, 0.0),
        speedup: float = 1.0,
        sensor: Sensor = Sensor(),
        min_altitude_m: float = 1.0,
        acceptance_radius_m: float = ACCEPTANCE_RADIUS_M,
        signing_key: bytes | None = None,
        world_key: bytes | None = None,
        telemetry_hz: float = 5.0,
        tick_hz: float = 20.0,
    ) -> None:
        if not 0 <= drone_id < truth.n_drones:
            raise ValueError(f"drone id must be in 0..{truth.n_drones - 1}, got {drone_id}")
        self.drone_id = drone_id
        self.scenario = keys.check_scenario(scenario)
        self.sensor = TruthSensor(truth.smoke, sensor, truth.targets)
        self.min_altitude_m = min_altitude_m
        self._session = session
        self._world_key = world_key
        self.refused = 0
        """Clock and target events ignored for want of the world's seal."""
        self._telemetry_period = 1.0 / telemetry_hz
        self._positions: queue.SimpleQueue = queue.SimpleQueue()
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._clock: tuple[float, float, float] | None = None  # (sim time, monotonic, speedup)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._subscribers: list = []
        self.link: DroneLink | None = None
        start = truth.starts[drone_id]
        self.autopilot = SimulatedAutopilot(
            drone_id + 1,
            mavlink_port,
            host=mavlink_host,
            home=home,
            start_xy=(float(start[0]), float(start[1])),
            speedup=speedup,
            acceptance_radius_m=acceptance_radius_m,
            signing_key=signing_key,
            tick_hz=tick_hz,
            on_position=lambda t, x, y, alt: self._positions.put((time.monotonic(), x, y, alt)),
        )

    def start(self) -> SimulatedDrone:
        """Start the autopilot, subscribe to the clock and targets, declare the token."""
        put = self._inbox.put

        def on_sample(sample: zenoh.Sample) -> None:
            tag = attachment_tag(sample.attachment)
            put((str(sample.key_expr), sample.payload.to_bytes(), tag, time.monotonic()))

        self._subscribers = [
            self._session.declare_subscriber(keys.clock_key(self.scenario), on_sample),
            self._session.declare_subscriber(keys.targets_selector(self.scenario), on_sample),
        ]
        self.link = DroneLink(self._session, self.scenario, self.drone_id)
        self.autopilot.start()
        self._thread = threading.Thread(target=self._run, name=f"sensor-{self.drone_id}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop sensing and flying; drop the token. Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.autopilot.stop()
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self._subscribers.clear()
        if self.link is not None:
            self.link.close()

    def __enter__(self) -> SimulatedDrone:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def sim_time_at(self, monotonic_s: float) -> float | None:
        """The world's sim time at wall ``monotonic_s``, or None before its first clock."""
        if self._clock is None:
            return None
        sim, received, speedup = self._clock
        return sim + (monotonic_s - received) * speedup

    def _read_inbox(self) -> None:
        while True:
            try:
                key, payload, tag, received = self._inbox.get_nowait()
            except queue.Empty:
                return
            if self._world_key is not None and not verify(self._world_key, key, payload, tag):
                self.refused += 1
                continue
            try:
                if key == keys.clock_key(self.scenario):
                    clock = decode(payload, Clock)
                    # stamped when it arrived, not when read: the inbox is read once a tick
                    self._clock = (clock.sim_time_s, received, clock.speedup)
                else:
                    moved = decode(payload, TargetMoved)
                    self.sensor.move_target(moved.target_id, moved.x_m, moved.y_m)
            except MessageError as exc:
                log.warning("drone %d: dropped %s: %s", self.drone_id, key, exc)

    def _run(self) -> None:
        next_telemetry = 0.0
        last_t = 0.0
        failing = False
        while not self._stop.is_set():
            try:
                stamp, x, y, alt = self._positions.get(timeout=0.1)
            except queue.Empty:
                continue
            self._read_inbox()
            t = self.sim_time_at(stamp)
            if t is None:
                continue
            t = last_t = max(t, last_t)  # clock jitter never runs a drone's time backwards
            telemetry = stamp >= next_telemetry
            try:
                self._publish(t, x, y, alt, telemetry=telemetry)
            except zenoh.ZError as exc:  # the session reconnects by itself: sense on, say it once
                if not failing:
                    log.warning("drone %d: publishing failed, going on: %s", self.drone_id, exc)
                failing = True
            else:
                if failing:
                    log.warning("drone %d: publishing again", self.drone_id)
                failing = False
                if telemetry:
                    next_telemetry = stamp + self._telemetry_period

    def _publish(self, t: float, x: float, y: float, alt: float, *, telemetry: bool) -> None:
        """Send the observation at sim time ``t`` (when airborne) and, if ``telemetry``, the state."""
        assert self.link is not None
        if alt >= self.min_altitude_m:
            m, seen = self.sensor.read(t, x, y)
            self.link.publish_observation(t, x, y, alt, m, self.sensor.sensor.radius, seen)
        if telemetry:
            publish_telemetry(self.link, self.autopilot, t, x, y, alt)


def parse_home(text: str) -> Home:
    """``LAT,LON,ALT`` (degrees, degrees, metres) as a :class:`Home`."""
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
        return Home(lat, lon, alt)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT, got {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sim.swarm.drone", description="One simulated drone process.")
    parser.add_argument("--truth", required=True, help="folder written by sim.truth.Truth.save")
    parser.add_argument("--id", type=int, required=True, help="drone index (MAVLink system id = id + 1)")
    parser.add_argument("--scenario", required=True, help="scenario name in the Zenoh keys")
    parser.add_argument("--zenoh", type=parse_endpoint, required=True, help="hub endpoint to connect to")
    parser.add_argument("--zenoh-config", help="Zenoh configuration to start from (credentials)")
    parser.add_argument("--mavlink-port", type=int, required=True, help="UDP port of the autopilot")
    parser.add_argument("--mavlink-host", default="127.0.0.1", help="address the autopilot binds")
    parser.add_argument(
        "--mavlink-signing-key-file", help="file of 64 hex digits: require MAVLink 2 signing with this key"
    )
    parser.add_argument(
        "--world-key-file", help="file of 64 hex digits: take the clock and target events sealed with this key only"
    )
    parser.add_argument("--home", type=parse_home, default=Home(0.0, 0.0, 0.0), help="LAT,LON,ALT")
    parser.add_argument("--speedup", type=float, default=1.0, help="sim seconds per wall second")
    parser.add_argument("--sensor-radius", type=float, default=Sensor().radius, help="footprint radius, m")
    parser.add_argument("--min-altitude", type=float, default=1.0, help="observe at or above this altitude, m")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one drone until SIGINT or SIGTERM, or until the parent process goes away."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format=f"drone {args.id}: %(message)s")
    stop = stop_on_signals()
    parent = os.getppid()
    truth = Truth.load(args.truth)
    key = read_signing_key(args.mavlink_signing_key_file) if args.mavlink_signing_key_file else None
    world_key = read_signing_key(args.world_key_file) if args.world_key_file else None
    session = open_client(args.zenoh, base=load_config(args.zenoh_config) if args.zenoh_config else None)
    try:
        drone = SimulatedDrone(
            truth,
            args.id,
            args.scenario,
            session,
            mavlink_port=args.mavlink_port,
            mavlink_host=args.mavlink_host,
            home=args.home,
            speedup=args.speedup,
            sensor=Sensor(radius=args.sensor_radius),
            min_altitude_m=args.min_altitude,
            signing_key=key,
            world_key=world_key,
        )
        with drone:
            wait_while_parent_lives(stop, parent)
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
