"""mission_service.runs.ingest: the ingest of a swarm's Zenoh traffic, on real sessions.

Publishers are real Zenoh clients on 127.0.0.1: in-process for crafted payloads, and
``python -m sim.swarm.burst`` processes (the drones' own publisher class) for the load and
liveliness tests, each ended by its pid.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import msgpack
import pytest
import zenoh

from mission_service.runs.ingest import DroneJoined, DroneLost, ObservationIngest
from protocols.zenoh import keys
from protocols.zenoh.messages import Observation, Telemetry, encode
from protocols.zenoh.publishers import WorldLink
from protocols.zenoh.session import free_tcp_endpoint, open_client

SCENARIO = "ingest-test"


@pytest.fixture
def endpoint() -> str:
    return free_tcp_endpoint()


@pytest.fixture
def ingest(endpoint: str) -> Iterator[ObservationIngest]:
    with ObservationIngest.listen(endpoint, SCENARIO) as running:
        yield running


@pytest.fixture
def client(endpoint: str, ingest: ObservationIngest) -> Iterator[zenoh.Session]:
    session = open_client(endpoint)
    time.sleep(0.3)  # let the ingest's subscriptions reach the client
    yield session
    session.close()


@pytest.fixture
def spawn(endpoint: str) -> Iterator:
    """Start ``python -m sim.swarm.burst`` publishers; each is ended by its pid at teardown."""
    started: list[subprocess.Popen] = []

    def start(drone_id: int, *, rate: float = 50.0, seconds: float = 2.0, count: int | None = None) -> subprocess.Popen:
        command = [
            sys.executable,
            "-m",
            "sim.swarm.burst",
            "--zenoh",
            endpoint,
            "--scenario",
            SCENARIO,
            "--id",
            str(drone_id),
            "--rate",
            str(rate),
            "--seconds",
            str(seconds),
            "--delay",
            "1.0",
        ]
        if count is not None:
            command += ["--count", str(count)]
        process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
        started.append(process)
        return process

    yield start
    for process in started:
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)


def _obs(drone_id: int, seq: int, *, boot: int = 10, t: float = 1.0) -> Observation:
    return Observation(drone_id, boot, seq, t, 1.0, 2.0, 30.0, 0.5, 1.0, ())


def _put(session: zenoh.Session, key: str, payload: bytes) -> None:
    session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)


def test_bad_messages_are_counted_dropped_and_the_ingest_keeps_running(ingest, client) -> None:
    key1, key2 = keys.observation_key(SCENARIO, 1), keys.observation_key(SCENARIO, 2)
    _put(client, key1, b"\x00garbage\xc1")
    _put(client, key1, msgpack.packb([1, 99, 1, 10, 0, 1.0]))  # unknown version
    _put(client, key1, encode(Telemetry(1, 10, 0, 1.0, 0, 0, 0, 50.0, True, False, "hold", 0)))
    _put(client, key2, encode(_obs(1, 0)))  # drone 1 on drone 2's key
    for seq in (0, 1, 2, 1, 5, 3, 4, 5):  # 1 and 5 twice: duplicates; 3 and 4 late: out of order
        _put(client, key1, encode(_obs(1, seq)))
    _put(client, key1, encode(_obs(1, 9, boot=9)))  # an older boot: stale
    _put(client, key1, encode(_obs(1, 0, boot=11)))  # a newer boot without a re-join of its token
    admitted = [(10, 0), (10, 1), (10, 2), (10, 5)]
    assert ingest.wait(lambda i: i.stats.received == 14, 5.0)
    stats = ingest.stats
    assert (stats.malformed, stats.duplicates, stats.out_of_order, stats.missing) == (4, 2, 3, 2)
    assert stats.unexpected_boot == 1
    assert ingest.last_error and "drone 1" in ingest.last_error
    assert [(o.boot, o.seq) for o in ingest.drain()] == admitted
    _put(client, key2, encode(_obs(2, 0)))
    assert ingest.wait(lambda i: i.pending == 1, 5.0)
    assert [o.drone_id for o in ingest.drain()] == [2]
    assert stats.applied == len(admitted)


def test_unknown_drones_are_refused_when_the_team_is_known(endpoint) -> None:
    with ObservationIngest.listen(endpoint, SCENARIO, drone_ids=range(2)) as ingest:
        session = open_client(endpoint)
        try:
            time.sleep(0.3)
            _put(session, keys.observation_key(SCENARIO, 5), encode(_obs(5, 0)))
            _put(session, keys.observation_key(SCENARIO, 1), encode(_obs(1, 0)))
            assert ingest.wait(lambda i: i.stats.received == 2, 5.0)
            assert ingest.stats.malformed == 1 and ingest.stats.applied == 1
        finally:
            session.close()


def test_telemetry_keeps_the_newest_state(ingest, client) -> None:
    key = keys.telemetry_key(SCENARIO, 0)
    for seq, x in ((0, 1.0), (2, 3.0), (1, 2.0)):
        _put(client, key, encode(Telemetry(0, 10, seq, 1.0, x, 0.0, 5.0, 80.0, True, False, "mission", 1)))
    assert ingest.wait(lambda i: i.stats.received == 3, 5.0)
    assert ingest.drones()[0].telemetry.x_m == 3.0
    assert ingest.stats.telemetry == 2 and ingest.stats.out_of_order == 1
    assert ingest.pending == 0  # telemetry is state, not an event to apply


def test_target_moves_and_the_clock_are_surfaced(ingest, client) -> None:
    world = WorldLink(client, SCENARIO)
    world.publish_clock(100.0, 10.0)
    moves = [
        world.publish_target_moved(3, 101.0, 10.0, 20.0),
        world.publish_target_moved(5, 101.0, 1.0, 2.0),
        world.publish_target_moved(3, 102.0, 11.0, 21.0),
    ]
    _put(client, keys.target_key(SCENARIO, 4), encode(moves[0]))  # target 3's event on target 4's key
    assert ingest.wait(lambda i: i.stats.received == 6, 5.0)  # the token, the clock, 4 events
    assert ingest.world_alive
    assert list(ingest.drain()) == moves
    assert ingest.stats.malformed == 1
    assert ingest.clock.sim_time_s == 100.0
    time.sleep(0.2)
    assert 101.0 < ingest.sim_time_s() < 110.0  # extrapolated at 10 sim s per wall s
    world.close()
    assert ingest.wait(lambda i: not i.world_alive, 3.0)


def test_callbacks_never_wait_for_the_consumer(ingest, client) -> None:
    publisher = client.declare_publisher(
        keys.observation_key(SCENARIO, 0), congestion_control=zenoh.CongestionControl.BLOCK
    )
    began = time.monotonic()
    for seq in range(3000):
        publisher.put(encode(_obs(0, seq)))
    sending = time.monotonic() - began
    assert ingest.wait(lambda i: i.pending == 3000, 10.0)  # nobody drained meanwhile
    assert sending < 5.0
    assert [o.seq for o in ingest.drain(max_items=10)] == list(range(10))
    assert ingest.pending == 2990


def test_a_burst_from_three_processes_is_applied_exactly_once(ingest, spawn) -> None:
    publishers = [spawn(i, rate=50.0, seconds=2.0) for i in range(3)]
    for process in publishers:
        assert process.stdout.readline().strip() == "ready"
    assert ingest.wait(lambda i: i.alive() == {0, 1, 2}, 5.0)
    for process in publishers:
        assert process.stdout.readline().strip() == "done 100"
    assert ingest.wait(lambda i: i.stats.applied >= 300, 10.0)
    events = list(ingest.drain())
    seqs = {i: [e.seq for e in events if isinstance(e, Observation) and e.drone_id == i] for i in range(3)}
    assert seqs == {i: list(range(100)) for i in range(3)}
    stats = ingest.stats
    assert (stats.applied, stats.duplicates, stats.out_of_order, stats.missing, stats.malformed) == (300, 0, 0, 0, 0)
    assert {e.drone_id for e in events if isinstance(e, DroneJoined)} == {0, 1, 2}


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP], ids=["killed", "frozen"])
def test_a_drone_gone_is_marked_lost_within_3_s(ingest, spawn, sig) -> None:
    doomed, survivor = spawn(0, count=0), spawn(1, count=0)
    for process in (doomed, survivor):
        assert process.stdout.readline().strip() == "ready"
    assert ingest.wait(lambda i: i.alive() == {0, 1}, 5.0)
    list(ingest.drain())
    began = time.monotonic()
    os.kill(doomed.pid, sig)
    try:
        assert ingest.wait(lambda i: 0 in i.lost(), 3.0)
        took = time.monotonic() - began
    finally:
        if sig == signal.SIGSTOP:
            os.kill(doomed.pid, signal.SIGKILL)
    assert took < 3.0
    assert ingest.alive() == {1}
    lost = [e for e in ingest.drain() if isinstance(e, DroneLost)]
    assert [e.drone_id for e in lost] == [0] and lost[0].at >= began
    assert ingest.drones()[0].lost_at == lost[0].at
