"""protocols.zenoh.messages: versioned msgpack schemas, round trips and refusals."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from protocols.zenoh.integrity import TAG_BYTES, seal, verify
from protocols.zenoh.messages import (
    MAX_PAYLOAD_BYTES,
    Clock,
    MessageError,
    Observation,
    TargetMoved,
    Telemetry,
    decode,
    encode,
)

OBS = Observation(
    drone_id=3,
    boot=1_700_000_000_000_000_000,
    seq=41,
    sim_time_s=12.5,
    x_m=40.25,
    y_m=-3.0,
    altitude_m=30.0,
    visibility=0.75,
    footprint_radius_m=1.0,
    target_ids=(2, 5),
)
SAMPLES = [
    OBS,
    Telemetry(
        drone_id=0,
        boot=1,
        seq=0,
        sim_time_s=0.0,
        x_m=1.0,
        y_m=2.0,
        altitude_m=0.0,
        battery_pct=99.5,
        armed=True,
        landed=False,
        mode="mission",
        mission_item=4,
    ),
    Clock(source="world", boot=2, seq=7, sim_time_s=3.25, speedup=10.0),
    TargetMoved(source="world", boot=2, seq=1, sim_time_s=4.0, target_id=6, x_m=55.0, y_m=44.0),
]


@pytest.mark.parametrize("message", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(message) -> None:
    assert decode(encode(message), type(message)) == message


def test_wire_form_is_a_compact_positional_array() -> None:
    payload = encode(OBS)
    assert msgpack.unpackb(payload) == [
        Observation.KIND,
        Observation.VERSION,
        3,
        OBS.boot,
        41,
        12.5,
        40.25,
        -3.0,
        30.0,
        0.75,
        1.0,
        [2, 5],
    ]
    assert len(payload) < 80


def test_numpy_scalars_are_sent_as_plain_numbers() -> None:
    message = Observation(1, 1, 0, np.float64(2.0), np.float64(1.0), 2.0, 3.0, np.float64(0.5), 1.0, ())
    assert decode(encode(message), Observation).sim_time_s == 2.0


@pytest.mark.parametrize(
    "payload",
    [
        b"",
        b"\xc1",
        b"\x92\x01",
        msgpack.packb({"kind": 1}),
        msgpack.packb("text"),
        msgpack.packb([1]),
        msgpack.packb([2, 1, 3, 1, 0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0, []]),  # a telemetry kind
        msgpack.packb([1, 2, 3, 1, 0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0, []]),  # an unknown version
        msgpack.packb([1, 1, 3, 1, 0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0]),  # a field short
        msgpack.packb([1, 1, 3, 1, 0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0, [], 0]),  # a field long
        msgpack.packb([1, 1, -3, 1, 0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0, []]),  # negative drone id
        msgpack.packb([1, 1, 3, 1, -1, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0, []]),  # negative seq
        msgpack.packb([1, 1, 3, 1, 0, math.nan, 1.0, 1.0, 1.0, 0.5, 1.0, []]),  # NaN time
        msgpack.packb([1, 1, 3, 1, 0, 1.0, math.inf, 1.0, 1.0, 0.5, 1.0, []]),  # infinite x
        msgpack.packb([1, 1, 3, 1, 0, 1.0, 1.0, 1.0, 1.0, 1.5, 1.0, []]),  # visibility > 1
        msgpack.packb([1, 1, 3, 1, 0, 1.0, 1.0, 1.0, 1.0, 0.5, -1.0, []]),  # negative radius
        msgpack.packb([1, 1, 3, 1, 0, 1.0, "1", 1.0, 1.0, 0.5, 1.0, []]),  # a string for x
        msgpack.packb([1, 1, 3, 1, 0, 1.0, True, 1.0, 1.0, 0.5, 1.0, []]),  # a bool for x
        msgpack.packb([1, 1, 3, 1, 0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0, [1.5]]),  # a float target id
        msgpack.packb([1, 1, 3, 1, 0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0, 7]),  # targets not a list
        msgpack.packb([1, 1, 3, 1, 0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0, []])[:-3],  # truncated
    ],
)
def test_malformed_payloads_are_refused(payload: bytes) -> None:
    with pytest.raises(MessageError):
        decode(payload, Observation)


def test_invalid_messages_are_not_sent() -> None:
    with pytest.raises(MessageError, match=r"\[0, 1\]"):
        encode(Observation(1, 1, 0, 1.0, 1.0, 1.0, 1.0, 2.0, 1.0, ()))
    with pytest.raises(MessageError):
        encode(Telemetry(1, 1, 0, 1.0, 1.0, 1.0, 1.0, 50.0, True, False, "", 0))
    with pytest.raises(MessageError):
        encode(TargetMoved("world", 1, 0, 1.0, np.int64(3), 1.0, 1.0))


def test_each_type_has_its_own_kind() -> None:
    kinds = [type(m).KIND for m in SAMPLES]
    assert len(set(kinds)) == len(kinds)
    for message in SAMPLES:
        for other in {type(m) for m in SAMPLES} - {type(message)}:
            with pytest.raises(MessageError, match="kind"):
                decode(encode(message), other)


def test_sender_and_position() -> None:
    assert OBS.sender == 3
    assert SAMPLES[2].sender == "world"
    assert SAMPLES[3].position == (55.0, 44.0)


@pytest.mark.parametrize(
    "payload",
    [
        msgpack.packb([1, 1, 0, 7, 0, 1.0, 1.0, 1.0, 30.0, 0.5, 1.0, list(range(1100))]),  # more ids than allowed
        msgpack.packb([3, 1, "w" * 300, 1, 0, 1.0, 1.0]),  # a 300-byte string
        b"\xdd\xff\xff\xff\xff",  # an array header claiming 2**32 - 1 items
        b"\xdb\xff\xff\xff\xff",  # a string header claiming 4 GiB
        msgpack.packb([1, 1, {"a": 1}]),  # a map
        msgpack.packb([1, 1, b"\x00" * 10]),  # binary
        b"\x91" * 5000,  # 5000 nested arrays
        bytes(MAX_PAYLOAD_BYTES + 1),  # too long to unpack at all
    ],
    ids=["array", "string", "array-header", "string-header", "map", "bin", "nesting", "size"],
)
def test_payloads_are_unpacked_with_length_limits(payload: bytes) -> None:
    with pytest.raises(MessageError):
        decode(payload, Observation)


def test_the_world_seal_binds_key_and_payload() -> None:
    key = bytes(range(32))
    tag = seal(key, "wildfire/s1/clock", b"payload")
    assert len(tag) == TAG_BYTES and verify(key, "wildfire/s1/clock", b"payload", tag)
    assert not verify(key, "wildfire/s1/clock", b"payload!", tag)
    assert not verify(key, "wildfire/s1/target/0", b"payload", tag)
    assert not verify(bytes(32), "wildfire/s1/clock", b"payload", tag)
    assert not verify(key, "wildfire/s1/clock", b"payload", None)
    with pytest.raises(ValueError, match="32 bytes"):
        seal(b"short", "wildfire/s1/clock", b"payload")
