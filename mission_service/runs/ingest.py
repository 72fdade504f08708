"""The service's ingest of a swarm's Zenoh traffic: observations to apply, exactly once.

:class:`ObservationIngest` subscribes, for one scenario, to every drone's observations and
telemetry, to the drones' (and the world's) liveliness tokens, to the clock and to the
target-moved events. Zenoh's callbacks only put the raw sample on a bounded queue (they
never block): a payload longer than :data:`~protocols.zenoh.messages.MAX_PAYLOAD_BYTES` is
dropped there (``oversized``), before it is copied, and so is any sample while
:data:`MAX_QUEUED` samples or :data:`MAX_QUEUED_BYTES` wait (``queue_full``). One worker
thread decodes (msgpack with length limits) and validates each sample, in arrival order;
every refusal is counted and dropped:

- a payload that does not decode as the key's message type and version, or whose sender
  differs from the id in its key, is ``malformed``;
- a drone's boot (incarnation) is fixed by its first message, and again by its first
  message after each re-join (its liveliness token went and came back): a message of a
  newer boot meanwhile is an ``unexpected_boot``, never a restart by itself; one of an
  older boot is ``out_of_order``;
- per sender, boot and key the sequence numbers must grow: a number seen already is a
  ``duplicate``, one older than the newest that was skipped earlier is ``out_of_order``.
  Gaps are counted as ``missing``. A jump further ahead than a sender can have sent
  since its last admitted message (:data:`SEQ_JUMP_BASE` plus :data:`SEQ_JUMP_RATE_HZ`
  per wall second) is a ``seq_jump`` and does not move the sequence, so the sender's
  genuine messages that follow are still taken. So each observation is handed out at
  most once, and with the publishers' reliable, blocking QoS on one session, exactly once;
- telemetry, observations and target moves outside the map (``extent``, with
  :data:`MAP_MARGIN_M`) are ``off_map``;
- with a ``world_key``, the clock and target events must carry the world's seal
  (:mod:`protocols.zenoh.integrity`), else they are ``not_from_world``;
- a drone whose liveliness token goes away (its session closed, its process killed, or
  silent for the link lease) is marked lost, at once; so is one the run gives up on
  (:meth:`ObservationIngest.mark_lost`: alive but silent), whose messages are then
  ``from_lost`` until its token goes and comes back.

What these rules cannot stop, without credentials on the router: a client that speaks
first for a drone (before it, or right after its re-join) fixes its boot and sequence
start, and one that sniffs a drone's messages can send its next numbers before it. Against
those the router's user/password authentication and access control
(:mod:`protocols.zenoh.access`) keep every session but drone ``i``'s off its keys.

Validated :class:`~protocols.zenoh.messages.Observation` and
:class:`~protocols.zenoh.messages.TargetMoved` messages, and :class:`DroneJoined` /
:class:`DroneLost` events, come out of :meth:`ObservationIngest.drain` in arrival order;
apply an observation with the paper's update V <- (1 - m w) V and a target event by
resetting its peak.

Example
-------
::

    with ObservationIngest.listen("tcp/127.0.0.1:7447", "s1") as ingest:
        ...
        for event in ingest.drain():
            if isinstance(event, Observation):
                belief.apply_factor(1 - event.visibility * footprint(event.x_m, event.y_m))
            elif isinstance(event, TargetMoved):
                belief.reset_peak(event.target_id, event.position)
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, fields, replace
from typing import Any, TypeGuard

import zenoh

from protocols.zenoh import keys
from protocols.zenoh.integrity import attachment_tag, verify
from protocols.zenoh.messages import (
    MAX_PAYLOAD_BYTES,
    Clock,
    Message,
    MessageError,
    Observation,
    TargetMoved,
    Telemetry,
    decode,
)
from protocols.zenoh.session import open_hub

__all__ = ["DroneJoined", "DroneLost", "DroneState", "Event", "IngestStats", "ObservationIngest"]

_MAX_REMEMBERED_GAP = 100_000
_LIVELINESS = "liveliness"

MAX_QUEUED = 100_000
"""Raw samples that may wait for the worker; more are dropped (liveliness changes have
:data:`TOKEN_RESERVE` places more)."""
MAX_QUEUED_BYTES = 32 * 2**20
"""Bytes of raw samples that may wait (each counted as its payload plus :data:`_ITEM_BYTES`)."""
TOKEN_RESERVE = 1_000
_ITEM_BYTES = 256
SEQ_JUMP_BASE = 1_000
"""Sequence numbers a sender may skip at once, whatever the time since its last message."""
SEQ_JUMP_RATE_HZ = 200.0
"""Messages a wall second a sender may send on one key (the drones send 20 observations and
5 telemetry messages), for the skip allowed after a silence."""
MAP_MARGIN_M = 5.0
"""Metres beyond the map's edges a reported position may lie (a drone overshooting an edge)."""
PROGRESS_M = 0.5
"""Movement, metres, that counts as progress in :attr:`DroneState.progress_at`."""


@dataclass(frozen=True)
class DroneJoined:
    """A drone's liveliness token appeared (first time, or back after being lost)."""

    drone_id: int
    at: float
    """``time.monotonic()`` when the ingest saw it."""


@dataclass(frozen=True)
class DroneLost:
    """A drone is lost: its liveliness token went away (its process or link is gone), or the
    run gave up on it (:meth:`ObservationIngest.mark_lost`)."""

    drone_id: int
    at: float
    """``time.monotonic()`` when the ingest saw it."""
    reason: str = "its liveliness token went away"


Event = Observation | TargetMoved | DroneJoined | DroneLost
"""What :meth:`ObservationIngest.drain` yields."""


@dataclass(frozen=True)
class IngestStats:
    """Counters since the start (a snapshot)."""

    received: int = 0
    """Samples taken off the wire (every key, liveliness included)."""
    applied: int = 0
    """Observations validated and queued for :meth:`ObservationIngest.drain`."""
    targets: int = 0
    """Target-moved events validated and queued."""
    telemetry: int = 0
    clock: int = 0
    malformed: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    missing: int = 0
    """Sequence numbers of observations and target events skipped within a sender's boot,
    after the first of its messages seen here (so never what it sent before we subscribed)."""
    unexpected_boot: int = 0
    """Messages of a boot the drone did not re-join with."""
    seq_jumps: int = 0
    """Messages further ahead in their sequence than their sender can have got."""
    off_map: int = 0
    """Positions outside the map."""
    not_from_world: int = 0
    """Clock and target events without the world's seal."""
    from_lost: int = 0
    """Messages of a drone given up on, before it re-joined."""
    oversized: int = 0
    """Payloads above the size limit, dropped in the callback."""
    queue_full: int = 0
    """Samples dropped in the callback because the queue was full."""


@dataclass(frozen=True)
class DroneState:
    """What the ingest knows about one drone (a snapshot)."""

    drone_id: int
    alive: bool
    joined_at: float | None = None
    """``time.monotonic()`` of the last join."""
    lost_at: float | None = None
    """``time.monotonic()`` when its token went, while it is lost."""
    observations: int = 0
    last_observation: Observation | None = None
    telemetry: Telemetry | None = None
    lost_reason: str | None = None
    """Why it is lost, while it is."""
    telemetry_at: float | None = None
    """``time.monotonic()`` when its newest admitted telemetry arrived."""
    observation_at: float | None = None
    """``time.monotonic()`` when its newest admitted observation arrived."""
    progress_at: float | None = None
    """``time.monotonic()`` when its telemetry last showed it :data:`PROGRESS_M` from where it
    was, or at another mission item."""
    progress_from: tuple[float, float, float, int] | None = None
    """(x, y, altitude, mission item) at ``progress_at``."""


class _Sequence:
    """Exactly-once admission of one sender's messages on one key.

    ``at``: ``time.monotonic()`` of the first message; a jump ahead is bounded by the time
    since the last admitted one.
    """

    def __init__(self, boot: int, seq: int, at: float) -> None:
        self.boot, self.last, self.at = boot, seq, at
        self.skipped: set[int] = set()

    def admit(self, boot: int, seq: int, at: float) -> tuple[str, int]:
        """("ok" | "duplicate" | "out_of_order" | "seq_jump", gap); gap counts newly skipped numbers.

        A newer ``boot`` is taken as a restart: the caller admits one only when the sender
        re-joined.
        """
        if boot < self.boot:
            return "out_of_order", 0
        if boot > self.boot:  # the sender restarted
            self.boot, self.last, self.at = boot, seq, at
            self.skipped.clear()
            return "ok", 0
        if seq > self.last:
            gap = seq - self.last - 1
            if gap > SEQ_JUMP_BASE + SEQ_JUMP_RATE_HZ * max(0.0, at - self.at):
                return "seq_jump", 0
            if 0 < gap <= _MAX_REMEMBERED_GAP:
                self.skipped.update(range(self.last + 1, seq))
            self.last, self.at = seq, at
            return "ok", gap
        return ("out_of_order" if seq in self.skipped else "duplicate"), 0


@dataclass
class _Incarnation:
    """Which boot of a drone is admitted: ``boot`` (None: the next message's), ``closed``
    while the run has given up on it."""

    boot: int | None = None
    floor: int = 0
    """The newest boot admitted before: an older one never is."""
    closed: bool = False


class ObservationIngest:
    """Subscribe to one scenario's swarm and hand out validated events.

    Parameters
    ----------
    session : an open Zenoh session that reaches the drones (the service's hub, or a
        client of the router); not closed by :meth:`close` unless made by :meth:`listen`.
    scenario : the scenario name in the keys.
    drone_ids : the drones expected, if known; messages from others are malformed.
    extent : the map's (Lx, Ly), metres, if known; positions outside are refused.
    world_key : the run's world key, if known; clock and target events must be sealed with it.
    max_queued, max_queued_bytes : how many raw samples, and bytes of them, may wait for
        the worker.
    """

    def __init__(
        self,
        session: zenoh.Session,
        scenario: str,
        *,
        drone_ids: Iterable[int] | None = None,
        extent: tuple[float, float] | None = None,
        world_key: bytes | None = None,
        max_queued: int = MAX_QUEUED,
        max_queued_bytes: int = MAX_QUEUED_BYTES,
    ) -> None:
        self.scenario = keys.check_scenario(scenario)
        self._session = session
        self._owns_session = False
        self._expected = None if drone_ids is None else frozenset(drone_ids)
        self._extent = None if extent is None else (float(extent[0]), float(extent[1]))
        self._world_key = world_key
        self._max_queued = int(max_queued)
        self._max_queued_bytes = int(max_queued_bytes)
        self._queued_bytes = 0
        self._raw: queue.SimpleQueue = queue.SimpleQueue()
        self._queued = 0
        self._queue_lock = threading.Lock()
        self._dropped = {"oversized": 0, "queue_full": 0}
        self._out: deque[Event] = deque()
        self._changed = threading.Condition()
        self._counts = dict.fromkeys((f.name for f in fields(IngestStats)), 0)
        self._drones: dict[int, DroneState] = {}
        self._incarnations: dict[int, _Incarnation] = {}
        self._sequences: dict[tuple, _Sequence] = {}
        self._clock: tuple[Clock, float] | None = None
        self._world_alive = False
        self._last_error: str | None = None
        self._handles: list = []
        self._worker: threading.Thread | None = None
        self._stop = threading.Event()

    @classmethod
    def listen(cls, endpoint: str, scenario: str, **options: Any) -> ObservationIngest:
        """An ingest on its own hub session listening on ``endpoint`` (closed with it);
        ``options`` as the constructor's."""
        ingest = cls(open_hub(endpoint), scenario, **options)
        ingest._owns_session = True
        return ingest

    # -- life cycle ---------------------------------------------------------------------

    def start(self) -> ObservationIngest:
        """Declare the subscribers and start the worker; returns ``self``."""
        if self._worker is not None:
            raise RuntimeError("ingest already started")
        self._worker = threading.Thread(target=self._run, name=f"ingest-{self.scenario}", daemon=True)
        self._worker.start()
        session, enqueue = self._session, self._enqueue

        def on_sample(sample: zenoh.Sample) -> None:
            if len(sample.payload) > MAX_PAYLOAD_BYTES:  # never copied, never queued
                self._drop("oversized")
                return
            tag = attachment_tag(sample.attachment)
            payload = sample.payload.to_bytes()
            enqueue((str(sample.key_expr), (payload, tag), time.monotonic()), len(payload) + _ITEM_BYTES, 0)

        def on_token(sample: zenoh.Sample) -> None:
            item = (str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
            enqueue((_LIVELINESS, item, time.monotonic()), _ITEM_BYTES, TOKEN_RESERVE)

        for channel in keys.DRONE_CHANNELS:
            self._handles.append(
                session.declare_subscriber(keys.drone_channels_selector(self.scenario, channel), on_sample)
            )
        self._handles.append(session.declare_subscriber(keys.targets_selector(self.scenario), on_sample))
        self._handles.append(session.declare_subscriber(keys.clock_key(self.scenario), on_sample))
        liveliness = session.liveliness()
        self._handles.append(
            liveliness.declare_subscriber(keys.drone_tokens_selector(self.scenario), on_token, history=True)
        )
        self._handles.append(liveliness.declare_subscriber(keys.world_token(self.scenario), on_token, history=True))
        return self

    def close(self) -> None:
        """Undeclare the subscribers, stop the worker (and close an owned session). Idempotent."""
        for handle in self._handles:
            handle.undeclare()
        self._handles.clear()
        self._stop.set()
        if self._worker is not None:
            self._worker.join(timeout=5.0)
        if self._owns_session and not self._session.is_closed():
            self._session.close()

    def __enter__(self) -> ObservationIngest:
        return self.start() if self._worker is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- what the service reads ---------------------------------------------------------

    def drain(self, max_items: int | None = None) -> Iterator[Event]:
        """Yield the validated events received so far (each once), oldest first."""
        count = 0
        while max_items is None or count < max_items:
            try:
                event = self._out.popleft()
            except IndexError:
                return
            count += 1
            yield event

    @property
    def pending(self) -> int:
        """Validated events not drained yet."""
        return len(self._out)

    @property
    def backlog(self) -> int:
        """Raw samples received but not processed yet."""
        with self._queue_lock:
            return self._queued

    @property
    def stats(self) -> IngestStats:
        """The counters now."""
        with self._queue_lock:
            dropped = dict(self._dropped)
        with self._changed:
            return IngestStats(**(self._counts | dropped))

    @property
    def last_error(self) -> str | None:
        """Why the last sample was refused."""
        with self._changed:
            return self._last_error

    def drones(self) -> dict[int, DroneState]:
        """Every drone seen (by liveliness or message), by id."""
        with self._changed:
            return dict(self._drones)

    def alive(self) -> set[int]:
        """Ids of the drones whose liveliness token is present (and not given up on)."""
        with self._changed:
            return {i for i, d in self._drones.items() if d.alive}

    def lost(self) -> set[int]:
        """Ids of the drones seen once whose liveliness token is gone, or that were given up on."""
        with self._changed:
            return {i for i, d in self._drones.items() if not d.alive}

    def mark_lost(self, drone_id: int, reason: str) -> bool:
        """Give up on a drone that is alive but silent or frozen: it is lost (a
        :class:`DroneLost` with ``reason`` is queued) and its messages are refused until its
        liveliness token goes and comes back. False if it was not alive."""
        with self._changed:
            drone = self._drones.get(drone_id)
            if drone is None or not drone.alive:
                return False
            now = time.monotonic()
            self._drones[drone_id] = replace(drone, alive=False, lost_at=now, lost_reason=reason)
            self._incarnation(drone_id).closed = True
            self._out.append(DroneLost(drone_id, now, reason))
            self._changed.notify_all()
            return True

    @property
    def world_alive(self) -> bool:
        """Whether the world process's liveliness token is present."""
        with self._changed:
            return self._world_alive

    @property
    def clock(self) -> Clock | None:
        """The newest clock message."""
        with self._changed:
            return None if self._clock is None else self._clock[0]

    def sim_time_s(self) -> float | None:
        """The sim time now: the newest clock extrapolated at its speedup, or None before one."""
        with self._changed:
            if self._clock is None:
                return None
            clock, received = self._clock
        return clock.sim_time_s + (time.monotonic() - received) * clock.speedup

    def wait(self, predicate: Callable[[ObservationIngest], bool], timeout_s: float) -> bool:
        """Wait until ``predicate(self)`` holds (checked after each processed sample)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while not predicate(self):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._changed.wait(min(left, 0.1))
            return True

    # -- the callbacks' side ------------------------------------------------------------

    def _drop(self, counter: str) -> None:
        with self._queue_lock:
            self._dropped[counter] += 1

    def _enqueue(self, item: tuple, size: int, reserve: int) -> None:
        """Queue ``item`` of ``size`` bytes unless the queue is full, ``reserve`` places (and
        as many times :data:`_ITEM_BYTES`) beyond the limits; else count it."""
        with self._queue_lock:
            full_bytes = self._queued_bytes + size > self._max_queued_bytes + reserve * _ITEM_BYTES
            if self._queued >= self._max_queued + reserve or full_bytes:
                self._dropped["queue_full"] += 1
                return
            self._queued += 1
            self._queued_bytes += size
        self._raw.put((item, size))

    # -- worker -------------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                (key, payload, received), size = self._raw.get(timeout=0.1)
            except queue.Empty:
                continue
            with self._queue_lock:
                self._queued -= 1
                self._queued_bytes -= size
            with self._changed:
                self._counts["received"] += 1
                if key == _LIVELINESS:
                    self._on_token(*payload)
                else:
                    data, tag = payload
                    self._on_sample(key, data, tag, received)
                self._changed.notify_all()

    def _count(self, **increments: int) -> None:
        for name, value in increments.items():
            self._counts[name] += value

    def _refuse(self, reason: str, counter: str = "malformed") -> None:
        self._last_error = reason
        self._count(**{counter: 1})

    def _drone(self, drone_id: int) -> DroneState:
        return self._drones.get(drone_id) or DroneState(drone_id, alive=False)

    def _incarnation(self, drone_id: int) -> _Incarnation:
        return self._incarnations.setdefault(drone_id, _Incarnation())

    def _on_token(self, key: str, present: bool) -> None:
        try:
            parsed = keys.parse_key(key)
        except ValueError as exc:
            self._refuse(str(exc))
            return
        if parsed.kind == "world":
            self._world_alive = present
            return
        if parsed.kind != "drone" or not self._known(parsed.ident):
            return
        now = time.monotonic()
        drone = self._drone(parsed.ident)
        if present and not drone.alive:
            self._drones[parsed.ident] = replace(drone, alive=True, joined_at=now, lost_at=None, lost_reason=None)
            incarnation = self._incarnation(parsed.ident)
            if incarnation.boot is not None:  # a re-join: the next message may bring a new boot
                incarnation.floor, incarnation.boot = incarnation.boot, None
            incarnation.closed = False
            self._out.append(DroneJoined(parsed.ident, now))
        elif not present and drone.alive:
            self._drones[parsed.ident] = replace(
                drone, alive=False, lost_at=now, lost_reason="its liveliness token went away"
            )
            self._out.append(DroneLost(parsed.ident, now))

    def _known(self, drone_id: int | None) -> TypeGuard[int]:
        if drone_id is None or (self._expected is not None and drone_id not in self._expected):
            self._refuse(f"unknown drone {drone_id}")
            return False
        return True

    def _on_sample(self, key: str, payload: bytes, tag: bytes | None, received: float) -> None:
        try:
            parsed = keys.parse_key(key)
        except ValueError as exc:
            self._refuse(str(exc))
            return
        kinds: dict[str, type[Message]] = {
            "observation": Observation,
            "telemetry": Telemetry,
            "clock": Clock,
            "target": TargetMoved,
        }
        kind = kinds.get(parsed.kind)
        if kind is None or parsed.scenario != self.scenario:
            self._refuse(f"unexpected key {key}")
            return
        world = kind in (Clock, TargetMoved)
        if world and self._world_key is not None and not verify(self._world_key, key, payload, tag):
            self._refuse(f"{key}: not sealed by the world", "not_from_world")
            return
        try:
            message = decode(payload, kind)
        except MessageError as exc:
            self._refuse(f"{key}: {exc}")
            return
        if isinstance(message, Clock):
            self._on_clock(message, received)
            return
        assert parsed.ident is not None  # parse_key gives every drone and target key its id
        if isinstance(message, Observation):
            self._on_observation(parsed.ident, message, received)
        elif isinstance(message, Telemetry):
            self._on_telemetry(parsed.ident, message, received)
        elif isinstance(message, TargetMoved):
            self._on_target(parsed.ident, message, received)

    def _on_map(self, what: str, x: float, y: float) -> bool:
        if self._extent is None:
            return True
        lx, ly = self._extent
        if -MAP_MARGIN_M <= x <= lx + MAP_MARGIN_M and -MAP_MARGIN_M <= y <= ly + MAP_MARGIN_M:
            return True
        self._refuse(f"{what} at ({x:g}, {y:g}) m, outside the {lx:g} x {ly:g} m map", "off_map")
        return False

    def _admit_boot(self, drone_id: int, boot: int) -> bool:
        """Whether drone ``drone_id``'s message of ``boot`` is of the incarnation admitted now."""
        incarnation = self._incarnation(drone_id)
        if incarnation.closed:
            self._refuse(f"drone {drone_id} was given up on and has not re-joined", "from_lost")
            return False
        if incarnation.boot is None and boot >= incarnation.floor:
            incarnation.boot = boot
        if boot == incarnation.boot:
            return True
        if incarnation.boot is not None and boot > incarnation.boot:
            self._refuse(f"drone {drone_id}: boot {boot} without a re-join", "unexpected_boot")
        else:
            self._count(out_of_order=1)
        return False

    def _admit(self, key: tuple, boot: int, seq: int, received: float, *, count_missing: bool = True) -> bool:
        tracker = self._sequences.get(key)
        if tracker is None:
            self._sequences[key] = _Sequence(boot, seq, received)
            return True
        verdict, gap = tracker.admit(boot, seq, received)
        if verdict == "duplicate":
            self._count(duplicates=1)
        elif verdict == "out_of_order":
            self._count(out_of_order=1)
        elif verdict == "seq_jump":
            self._refuse(f"{key}: sequence number {seq} jumps from {tracker.last}", "seq_jumps")
        elif gap and count_missing:
            self._count(missing=gap)
        return verdict == "ok"

    def _on_observation(self, drone_id: int, message: Observation, received: float) -> None:
        if message.drone_id != drone_id:
            self._refuse(f"observation from drone {message.drone_id} on drone {drone_id}'s key")
            return
        if (
            not self._known(drone_id)
            or not self._on_map(f"drone {drone_id}'s observation", message.x_m, message.y_m)
            or not self._admit_boot(drone_id, message.boot)
            or not self._admit(("observation", drone_id), message.boot, message.seq, received)
        ):
            return
        drone = self._drone(drone_id)
        self._drones[drone_id] = replace(
            drone, observations=drone.observations + 1, last_observation=message, observation_at=received
        )
        self._count(applied=1)
        self._out.append(message)

    def _on_telemetry(self, drone_id: int, message: Telemetry, received: float) -> None:
        if message.drone_id != drone_id:
            self._refuse(f"telemetry from drone {message.drone_id} on drone {drone_id}'s key")
            return
        if (
            not self._known(drone_id)
            or not self._on_map(f"drone {drone_id}'s telemetry", message.x_m, message.y_m)
            or not self._admit_boot(drone_id, message.boot)
            or not self._admit(("telemetry", drone_id), message.boot, message.seq, received, count_missing=False)
        ):
            return
        drone = self._drone(drone_id)
        where = (message.x_m, message.y_m, message.altitude_m, message.mission_item)
        progress_at, progress_from = drone.progress_at, drone.progress_from
        if progress_from is None or where[3] != progress_from[3] or _distance(where, progress_from) >= PROGRESS_M:
            progress_at, progress_from = received, where
        self._drones[drone_id] = replace(
            drone, telemetry=message, telemetry_at=received, progress_at=progress_at, progress_from=progress_from
        )
        self._count(telemetry=1)

    def _on_target(self, target_id: int, message: TargetMoved, received: float) -> None:
        if message.target_id != target_id:
            self._refuse(f"event of target {message.target_id} on target {target_id}'s key")
            return
        if not self._on_map(f"target {target_id}", message.x_m, message.y_m):
            return
        if not self._admit(("target", message.source, target_id), message.boot, message.seq, received):
            return
        self._count(targets=1)
        self._out.append(message)

    def _on_clock(self, message: Clock, received: float) -> None:
        """``received``: when the sample arrived (the clock is extrapolated from then)."""
        if self._clock is not None and (message.boot, message.seq) <= (self._clock[0].boot, self._clock[0].seq):
            self._count(out_of_order=1)
            return
        self._clock = (message, received)
        self._count(clock=1)


def _distance(a: tuple[float, float, float, int], b: tuple[float, float, float, int]) -> float:
    """Metres between the positions of two (x, y, altitude, item) telemetry points."""
    return math.dist(a[:3], b[:3])
