"""protocols.zenoh.session and .publishers: loopback hub and clients, QoS, liveliness."""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from protocols.zenoh import keys
from protocols.zenoh.messages import Clock, Observation, TargetMoved, Telemetry, decode
from protocols.zenoh.publishers import DroneLink, WorldLink
from protocols.zenoh.session import (
    client_config,
    free_tcp_endpoint,
    hub_config,
    is_loopback,
    load_config,
    open_client,
    open_hub,
    parse_endpoint,
)

ROUTER_CONFIG = Path(__file__).resolve().parents[2] / "docs" / "zenoh-router.json5"


def _get(config: zenoh.Config, key: str):
    return json.loads(config.get_json(key))


@pytest.fixture
def sessions() -> Iterator[list[zenoh.Session]]:
    """Sessions a test opens, closed at teardown."""
    opened: list[zenoh.Session] = []
    yield opened
    for session in reversed(opened):
        session.close()


def _collect(session: zenoh.Session, selector: str) -> queue.SimpleQueue:
    samples: queue.SimpleQueue = queue.SimpleQueue()
    session.declare_subscriber(selector, lambda s: samples.put((str(s.key_expr), s.payload.to_bytes())))
    return samples


@pytest.mark.parametrize("text", ["tcp/127.0.0.1:7447", "tcp/localhost:1", "tcp/[::1]:7447", "udp/10.0.0.2:9"])
def test_parse_endpoint_accepts(text: str) -> None:
    assert parse_endpoint(text) == text


@pytest.mark.parametrize(
    "text", ["127.0.0.1:7447", "tcp/127.0.0.1", "tcp/127.0.0.1:0", "tcp/127.0.0.1:70000", "http/x:1", "tcp/a b:1", ""]
)
def test_parse_endpoint_refuses(text: str) -> None:
    with pytest.raises(ValueError, match="Zenoh endpoint"):
        parse_endpoint(text)


def test_is_loopback() -> None:
    assert is_loopback("tcp/127.0.0.1:7447") and is_loopback("tcp/localhost:1") and is_loopback("tcp/[::1]:2")
    assert not is_loopback("tcp/0.0.0.0:7447") and not is_loopback("tcp/192.168.1.10:7447")


def test_configs_listen_only_where_told_and_never_scout() -> None:
    hub = hub_config("tcp/127.0.0.1:7447", lease_ms=1500)
    assert _get(hub, "mode") == "router"
    assert _get(hub, "listen/endpoints") == ["tcp/127.0.0.1:7447"]
    assert _get(hub, "scouting/multicast/enabled") is False
    assert _get(hub, "transport/link/tx/lease") == 1500
    client = client_config("tcp/127.0.0.1:7447")
    assert _get(client, "mode") == "client"
    assert _get(client, "listen/endpoints") == []
    assert _get(client, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    assert _get(client, "scouting/multicast/enabled") is False
    with pytest.raises(ValueError):
        hub_config("tcp/127.0.0.1:7447", lease_ms=10)


def test_router_config_file_is_valid_and_a_hub_can_start_from_it(sessions) -> None:
    config = load_config(ROUTER_CONFIG)
    assert _get(config, "mode") == "router"
    assert _get(config, "scouting/multicast/enabled") is False
    endpoint = free_tcp_endpoint()
    sessions.append(zenoh.open(hub_config(endpoint, base=config)))
    client = open_client(endpoint, connect_timeout_ms=3000)
    sessions.append(client)
    assert client.info.routers_zid()
    with pytest.raises(FileNotFoundError):
        load_config(ROUTER_CONFIG.with_name("missing.json5"))


def test_clients_reach_each_other_through_the_hub(sessions) -> None:
    endpoint = free_tcp_endpoint()
    hub = open_hub(endpoint)
    sessions.append(hub)
    drone_session, service_session = open_client(endpoint), open_client(endpoint)
    sessions.extend([drone_session, service_session])
    received = _collect(service_session, "wildfire/s/**")
    time.sleep(0.3)  # let the subscription reach the drone's side
    drone, world = DroneLink(drone_session, "s", 2), WorldLink(drone_session, "s")
    sent = [
        drone.publish_observation(1.0, 10.0, 20.0, 30.0, 0.5, 1.0, [3]),
        drone.publish_telemetry(
            1.0, 10.0, 20.0, 30.0, battery_pct=90.0, armed=True, landed=False, mode="mission", mission_item=2
        ),
        world.publish_clock(1.0, 10.0),
        world.publish_target_moved(4, 1.0, 5.0, 6.0),
    ]
    types = {
        keys.observation_key("s", 2): Observation,
        keys.telemetry_key("s", 2): Telemetry,
        keys.clock_key("s"): Clock,
        keys.target_key("s", 4): TargetMoved,
    }
    got = {}
    for _ in sent:
        key, payload = received.get(timeout=5.0)
        got[key] = decode(payload, types[key])
    assert sorted(got.values(), key=repr) == sorted(sent, key=repr)
    assert drone.next_seq(keys.observation_key("s", 2)) == 1
    drone.close(), world.close()
    with pytest.raises(RuntimeError):
        drone.publish_observation(1.0, 10.0, 20.0, 30.0, 0.5, 1.0)


def test_liveliness_token_follows_the_session(sessions) -> None:
    endpoint = free_tcp_endpoint()
    hub = open_hub(endpoint)
    sessions.append(hub)
    drone_session = open_client(endpoint)
    link = DroneLink(drone_session, "s", 7)  # the token lives as long as the link object
    time.sleep(0.3)
    events: queue.SimpleQueue = queue.SimpleQueue()
    hub.liveliness().declare_subscriber(  # declared after the token: history reports it
        keys.drone_tokens_selector("s"), lambda s: events.put((str(s.key_expr), s.kind)), history=True
    )
    assert events.get(timeout=3.0) == (keys.drone_token("s", 7), zenoh.SampleKind.PUT)
    drone_session.close()
    assert events.get(timeout=3.0) == (keys.drone_token("s", 7), zenoh.SampleKind.DELETE)
    assert link.drone_id == 7


def test_a_client_started_before_the_hub_waits_for_it(sessions) -> None:
    endpoint = free_tcp_endpoint()
    opened: queue.SimpleQueue = queue.SimpleQueue()
    thread = threading.Thread(target=lambda: opened.put(open_client(endpoint)), daemon=True)
    thread.start()
    time.sleep(0.5)
    assert opened.empty()
    sessions.append(open_hub(endpoint))
    client = opened.get(timeout=5.0)
    sessions.append(client)
    assert client.info.routers_zid()


def test_a_client_with_a_timeout_fails_without_a_hub() -> None:
    with pytest.raises(zenoh.ZError):
        open_client(free_tcp_endpoint(), connect_timeout_ms=300)


def _router(endpoint: str) -> subprocess.Popen:
    """``mission-service zenoh-router`` on ``endpoint`` (loopback, open), once it listens."""
    process = subprocess.Popen(
        [sys.executable, "-m", "mission_service.cli", "zenoh-router", "--listen", endpoint],
        stdout=subprocess.PIPE,
        text=True,
    )
    line = process.stdout.readline() if process.stdout is not None else ""
    assert "listening on " + endpoint in line, line
    return process


def _stop(process: subprocess.Popen) -> None:
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=10) == 0


def test_a_drones_token_and_observations_come_back_after_the_router_restarts(sessions) -> None:
    """The router's process ended (SIGTERM, as ``docker restart`` does) and started again on the
    same port: the clients reconnect by themselves, the drone's token is reported gone then back
    to a subscriber that never re-declared anything, and its publisher reaches it again."""
    endpoint = free_tcp_endpoint()
    router = _router(endpoint)
    try:
        service, drone_session = open_client(endpoint), open_client(endpoint)
        sessions.extend([service, drone_session])
        tokens: queue.SimpleQueue = queue.SimpleQueue()
        liveliness = service.liveliness().declare_subscriber(
            keys.drone_tokens_selector("s"), lambda s: tokens.put((str(s.key_expr), s.kind)), history=True
        )
        observations = _collect(service, keys.observation_key("s", 1))
        link = DroneLink(drone_session, "s", 1)
        assert tokens.get(timeout=5.0) == (keys.drone_token("s", 1), zenoh.SampleKind.PUT)

        _stop(router)
        assert tokens.get(timeout=5.0) == (keys.drone_token("s", 1), zenoh.SampleKind.DELETE)
        router = _router(endpoint)
        assert tokens.get(timeout=15.0) == (keys.drone_token("s", 1), zenoh.SampleKind.PUT)
        deadline = time.monotonic() + 10.0  # the publisher learns of the subscriber again
        while observations.empty():
            assert time.monotonic() < deadline, "no observation reached the service after the restart"
            link.publish_observation(1.0, 2.0, 3.0, 10.0, 0.5, 1.0)
            time.sleep(0.1)
        key, payload = observations.get()
        assert key == keys.observation_key("s", 1) and decode(payload, Observation).drone_id == 1
        assert service.info.routers_zid() and drone_session.info.routers_zid()
        link.close()
        liveliness.undeclare()
    finally:
        _stop(router)
