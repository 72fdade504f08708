"""Versioned message schemas of the swarm's Zenoh traffic, one type per key, in msgpack.

Every message is one msgpack array, positional (no field names on the wire, so an
observation is about 60 bytes):

``[kind, version, sender, boot, seq, sim_time_s, field, ...]``

- ``kind``: the message type's code (:attr:`Observation.KIND`, ...), so a payload sent on
  the wrong key is refused; ``version``: the schema version of that type.
- ``sender``: the drone id (int) for drone messages, a source name (str) otherwise.
- ``boot``: the sender's incarnation, an integer that grows from one start of the sender
  to the next (its start time in ns); ``seq``: per sender, boot and key, from 0, +1 a
  message. Together they give exactly-once application (see
  :mod:`mission_service.runs.ingest`).
- ``sim_time_s``: the shared sim time of the reading or event.

msgpack is compact, schema-free and fast in Python (a C extension); positional arrays
keep field names off the wire. A change to a type's fields bumps its version; decoders
refuse versions they do not know (:class:`MessageError`) rather than guess. A payload
longer than :data:`MAX_PAYLOAD_BYTES` is refused before it is unpacked, and msgpack unpacks
with length limits (strings, arrays, no maps, binaries or extensions), so no payload makes
the decoder allocate more than its own size.

Example
-------
>>> obs = Observation(drone_id=2, boot=1, seq=0, sim_time_s=1.5, x_m=10.0, y_m=20.0,
...                   altitude_m=30.0, visibility=0.8, footprint_radius_m=1.0, target_ids=(4,))
>>> decode(encode(obs), Observation) == obs
True
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, ClassVar, TypeVar

import msgpack

__all__ = [
    "MAX_PAYLOAD_BYTES",
    "Clock",
    "Message",
    "MessageError",
    "Observation",
    "TargetMoved",
    "Telemetry",
    "decode",
    "encode",
]

_MAX_ID = 2**31 - 1
_MAX_U64 = 2**64 - 1
_MAX_TARGETS = 1024
_MAX_TEXT = 64
MAX_PAYLOAD_BYTES = 8192
"""The longest payload of any message type, bytes (an observation with 1024 target ids
takes about 5.2 kB; a usual one about 60 bytes)."""
_UNPACK_LIMITS = {
    "max_str_len": 4 * _MAX_TEXT,  # bytes of UTF-8
    "max_bin_len": 0,
    "max_ext_len": 0,
    "max_map_len": 0,
    "max_array_len": _MAX_TARGETS + 16,
}


class MessageError(ValueError):
    """A payload that is not a valid message of the expected type and version."""


def _int(value: Any, low: int = 0, high: int = _MAX_U64) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise MessageError(f"expected an integer in [{low}, {high}], got {value!r}")
    return value


def _id(value: Any) -> int:
    return _int(value, 0, _MAX_ID)


def _float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise MessageError(f"expected a finite number, got {value!r}")
    return float(value)


def _nonnegative(value: Any) -> float:
    number = _float(value)
    if number < 0:
        raise MessageError(f"expected a number >= 0, got {value!r}")
    return number


def _unit(value: Any) -> float:
    number = _float(value)
    if not 0.0 <= number <= 1.0:
        raise MessageError(f"expected a number in [0, 1], got {value!r}")
    return number


def _bool(value: Any) -> bool:
    if not isinstance(value, bool):
        raise MessageError(f"expected a boolean, got {value!r}")
    return value


def _text(value: Any) -> str:
    if not isinstance(value, str) or not 0 < len(value) <= _MAX_TEXT:
        raise MessageError(f"expected a string of 1 to {_MAX_TEXT} characters, got {value!r}")
    return value


def _ids(value: Any) -> tuple[int, ...]:
    if not isinstance(value, list | tuple) or len(value) > _MAX_TARGETS:
        raise MessageError(f"expected a list of at most {_MAX_TARGETS} ids, got {value!r}")
    return tuple(_id(v) for v in value)


@dataclass(frozen=True)
class Message:
    """Common header: who sent it, its incarnation, its sequence number and sim time."""

    KIND: ClassVar[int] = 0
    VERSION: ClassVar[int] = 1
    CHECKS: ClassVar[tuple[Callable[[Any], Any], ...]] = ()

    @property
    def sender(self) -> int | str:
        """The sender's identity (first field)."""
        return getattr(self, fields(self)[0].name)


@dataclass(frozen=True)
class Observation(Message):
    """One sensor reading of a drone, at the position it reached.

    Attributes
    ----------
    drone_id : the drone (its index in the scenario's starts; MAVLink system id - 1).
    boot, seq, sim_time_s : the header (see the module docstring).
    x_m, y_m : footprint centre, metres east and north of home.
    altitude_m : above home.
    visibility : m in [0, 1] of the true smoke at the footprint centre.
    footprint_radius_m : the camera footprint's radius (the sensor's ``radius``).
    target_ids : targets detected in the footprint.
    """

    KIND: ClassVar[int] = 1
    drone_id: int
    boot: int
    seq: int
    sim_time_s: float
    x_m: float
    y_m: float
    altitude_m: float
    visibility: float
    footprint_radius_m: float
    target_ids: tuple[int, ...] = ()

    CHECKS: ClassVar = (_id, _int, _int, _float, _float, _float, _float, _unit, _nonnegative, _ids)


@dataclass(frozen=True)
class Telemetry(Message):
    """A drone's state, published a few times a second (latest wins; may be dropped).

    Attributes
    ----------
    drone_id, boot, seq, sim_time_s : the header.
    x_m, y_m, altitude_m : position, metres from home (altitude above it).
    battery_pct : 0 to 100.
    armed, landed : vehicle state.
    mode : the autopilot's mode ("hold", "mission", "rtl", "land", "takeoff").
    mission_item : index of the current mission item.
    """

    KIND: ClassVar[int] = 2
    drone_id: int
    boot: int
    seq: int
    sim_time_s: float
    x_m: float
    y_m: float
    altitude_m: float
    battery_pct: float
    armed: bool
    landed: bool
    mode: str
    mission_item: int

    CHECKS: ClassVar = (_id, _int, _int, _float, _float, _float, _float, _nonnegative, _bool, _bool, _text, _id)


@dataclass(frozen=True)
class Clock(Message):
    """The shared sim time, published by the world several times a wall second.

    Attributes
    ----------
    source : who keeps the clock ("world").
    boot, seq, sim_time_s : the header; ``sim_time_s`` is the time now.
    speedup : sim seconds per wall second.
    """

    KIND: ClassVar[int] = 3
    source: str
    boot: int
    seq: int
    sim_time_s: float
    speedup: float

    CHECKS: ClassVar = (_text, _int, _int, _float, _nonnegative)


@dataclass(frozen=True)
class TargetMoved(Message):
    """A target moved (an external tracker's feed): its uncertainty peak is to be reset.

    Attributes
    ----------
    source : who reports it ("world", or a tracker's name).
    boot, seq, sim_time_s : the header.
    target_id : the target (index in the scenario's targets).
    x_m, y_m : its new position, metres from home.
    """

    KIND: ClassVar[int] = 4
    source: str
    boot: int
    seq: int
    sim_time_s: float
    target_id: int
    x_m: float
    y_m: float

    CHECKS: ClassVar = (_text, _int, _int, _float, _id, _float, _float)

    @property
    def position(self) -> tuple[float, float]:
        """(x, y) metres."""
        return (self.x_m, self.y_m)


M = TypeVar("M", bound=Message)


def encode(message: Message) -> bytes:
    """The msgpack bytes of ``message`` (validated first, so nothing invalid is sent)."""
    values = _check(type(message), [getattr(message, f.name) for f in fields(message)])
    return msgpack.packb([message.KIND, message.VERSION, *values], use_bin_type=True)


def decode(payload: bytes | bytearray | memoryview, expected: type[M]) -> M:
    """The message of type ``expected`` in ``payload``; :class:`MessageError` if it is not one."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise MessageError(f"payload of {len(payload)} bytes, more than {MAX_PAYLOAD_BYTES}")
    try:
        data = msgpack.unpackb(bytes(payload), raw=False, use_list=True, strict_map_key=True, **_UNPACK_LIMITS)
    except Exception as exc:  # msgpack raises several unrelated types on garbage
        raise MessageError(f"not msgpack: {exc}") from None
    if not isinstance(data, list) or len(data) < 2:
        raise MessageError("expected a msgpack array [kind, version, ...]")
    kind, version = data[0], data[1]
    if kind != expected.KIND or isinstance(kind, bool):
        raise MessageError(f"expected a {expected.__name__} (kind {expected.KIND}), got kind {kind!r}")
    if version != expected.VERSION or isinstance(version, bool):
        raise MessageError(f"unsupported {expected.__name__} version {version!r}")
    return expected(*_check(expected, data[2:]))


def _check(kind: type[Message], values: list[Any]) -> list[Any]:
    checks = kind.CHECKS
    if len(values) != len(checks):
        raise MessageError(f"{kind.__name__} has {len(checks)} fields, got {len(values)}")
    return [check(value) for check, value in zip(checks, values, strict=False)]
