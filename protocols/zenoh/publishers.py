"""The senders' side: a drone's and the world's publishers, with QoS per key.

Each link owns its sequence numbers (from 0 per key, under one lock so the order on the
wire is the order of the numbers) and its ``boot`` (the start time in ns, so a restarted
sender is told apart from a replay). Observations and target events are reliable with
congestion control BLOCK: a full queue slows the sender down instead of dropping. Telemetry
and the clock are state that the next sample supersedes, so they are sent with DROP.

A world given a key seals each of its messages (:mod:`protocols.zenoh.integrity`), so the
service takes the clock and the target events from it and no one else.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import TypeVar

import zenoh

from . import keys
from .integrity import seal
from .messages import Clock, Message, Observation, TargetMoved, Telemetry, encode

__all__ = ["DroneLink", "WorldLink", "new_boot"]

M = TypeVar("M", bound=Message)

_RELIABLE = {"congestion_control": zenoh.CongestionControl.BLOCK, "reliability": zenoh.Reliability.RELIABLE}
_LATEST = {"congestion_control": zenoh.CongestionControl.DROP}


def new_boot() -> int:
    """A fresh incarnation number: the wall time in ns (grows from one start to the next)."""
    return time.time_ns()


class _Link:
    def __init__(self, session: zenoh.Session, boot: int | None, seal_key: bytes | None = None) -> None:
        self._session = session
        self._seal_key = seal_key
        self.boot = new_boot() if boot is None else int(boot)
        self._lock = threading.Lock()
        self._seq: dict[str, int] = {}
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._closed = False

    def _publisher(self, key: str, qos: dict) -> zenoh.Publisher:
        publisher = self._publishers.get(key)
        if publisher is None:
            publisher = self._session.declare_publisher(key, encoding=zenoh.Encoding("application/msgpack"), **qos)
            self._publishers[key] = publisher
        return publisher

    def _put(self, key: str, qos: dict, build: Callable[[int], M]) -> M:
        with self._lock:
            if self._closed:
                raise RuntimeError("link closed")
            seq = self._seq.get(key, 0)
            message = build(seq)
            payload = encode(message)
            attachment = None if self._seal_key is None else seal(self._seal_key, key, payload)
            self._publisher(key, qos).put(payload, attachment=attachment)
            self._seq[key] = seq + 1
            return message

    def next_seq(self, key: str) -> int:
        """The sequence number the next message on ``key`` will carry."""
        with self._lock:
            return self._seq.get(key, 0)

    def close(self) -> None:
        """Undeclare the publishers (the session stays open). Idempotent."""
        with self._lock:
            self._closed = True
            for publisher in self._publishers.values():
                publisher.undeclare()
            self._publishers.clear()


class DroneLink(_Link):
    """A drone on the swarm's Zenoh: its liveliness token and its two channels.

    Parameters
    ----------
    session : an open session (usually a client of the hub).
    scenario : the scenario name.
    drone_id : the drone's index in the scenario.
    boot : the incarnation (default: now in ns).
    """

    def __init__(self, session: zenoh.Session, scenario: str, drone_id: int, *, boot: int | None = None) -> None:
        super().__init__(session, boot)
        self.scenario = keys.check_scenario(scenario)
        self.drone_id = drone_id
        self._observation_key = keys.observation_key(scenario, drone_id)
        self._telemetry_key = keys.telemetry_key(scenario, drone_id)
        self._publisher(self._observation_key, _RELIABLE)
        self._publisher(self._telemetry_key, _LATEST)
        self._token = session.liveliness().declare_token(keys.drone_token(scenario, drone_id))

    def publish_observation(
        self,
        sim_time_s: float,
        x_m: float,
        y_m: float,
        altitude_m: float,
        visibility: float,
        footprint_radius_m: float,
        target_ids: Sequence[int] = (),
    ) -> Observation:
        """Send one observation (blocks while the link is congested); returns it."""
        ids = tuple(int(i) for i in target_ids)
        return self._put(
            self._observation_key,
            _RELIABLE,
            lambda seq: Observation(
                self.drone_id, self.boot, seq, sim_time_s, x_m, y_m, altitude_m, visibility, footprint_radius_m, ids
            ),
        )

    def publish_telemetry(
        self,
        sim_time_s: float,
        x_m: float,
        y_m: float,
        altitude_m: float,
        *,
        battery_pct: float,
        armed: bool,
        landed: bool,
        mode: str,
        mission_item: int,
    ) -> Telemetry:
        """Send the drone's state (dropped rather than queued when congested); returns it."""
        return self._put(
            self._telemetry_key,
            _LATEST,
            lambda seq: Telemetry(
                self.drone_id,
                self.boot,
                seq,
                sim_time_s,
                x_m,
                y_m,
                altitude_m,
                battery_pct,
                bool(armed),
                bool(landed),
                mode,
                int(mission_item),
            ),
        )

    def close(self) -> None:
        """Drop the liveliness token and the publishers. Idempotent."""
        if not self._closed:
            self._token.undeclare()
        super().close()


class WorldLink(_Link):
    """The world on the swarm's Zenoh: the clock, target events and its liveliness token.

    ``world_key``: the run's 32-byte key its messages are sealed with (None: unsealed).
    """

    def __init__(
        self,
        session: zenoh.Session,
        scenario: str,
        *,
        source: str = "world",
        boot: int | None = None,
        world_key: bytes | None = None,
    ) -> None:
        super().__init__(session, boot, world_key)
        self.scenario = keys.check_scenario(scenario)
        self.source = source
        self._clock_key = keys.clock_key(scenario)
        self._publisher(self._clock_key, _LATEST)
        self._token = session.liveliness().declare_token(keys.world_token(scenario))

    def publish_clock(self, sim_time_s: float, speedup: float) -> Clock:
        """Send the sim time now."""
        return self._put(self._clock_key, _LATEST, lambda seq: Clock(self.source, self.boot, seq, sim_time_s, speedup))

    def publish_target_moved(self, target_id: int, sim_time_s: float, x_m: float, y_m: float) -> TargetMoved:
        """Send that target ``target_id`` moved to (x, y) metres at ``sim_time_s``."""
        return self._put(
            keys.target_key(self.scenario, target_id),
            _RELIABLE,
            lambda seq: TargetMoved(self.source, self.boot, seq, sim_time_s, int(target_id), x_m, y_m),
        )

    def close(self) -> None:
        """Drop the liveliness token and the publishers. Idempotent."""
        if not self._closed:
            self._token.undeclare()
        super().close()
