"""The observation stream cannot be taken over: each attack sent for real from a second Zenoh session.

The ingest listens on a free tcp/127.0.0.1 port (multicast scouting off); the genuine drone
and world publish through the swarm's own link classes on one client session, the attacker
from another. Each test asserts what was refused (and counted) and that the genuine
messages that follow are still taken. The last tests do the same to a run of a real
``mission-service serve``: its own swarm, and an external one with a drone whose autopilot
stops while its Zenoh session lives on.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator

import httpx
import msgpack
import pytest
import zenoh
from service_helpers import Server, external_swarm

from mission_service.runs.ingest import DroneJoined, DroneLost, DroneState, ObservationIngest
from mission_service.runs.swarm_link import free_udp_base, run_folder
from mission_service.runs.watchdog import silence
from protocols.mavlink import DEFAULT_HOME
from protocols.zenoh import keys
from protocols.zenoh.integrity import seal
from protocols.zenoh.messages import Clock, Observation, TargetMoved, Telemetry, decode, encode
from protocols.zenoh.publishers import DroneLink, WorldLink
from protocols.zenoh.session import free_tcp_endpoint, open_client
from sim.swarm.drone import SimulatedDrone
from sim.swarm.launcher import seeded_truth

SCENARIO = "hostile"
EXTENT = (100.0, 100.0)
WORLD_KEY = bytes(range(32))
TERMINAL = ("finished", "failed", "stopped")


@pytest.fixture
def endpoint() -> str:
    return free_tcp_endpoint()


@pytest.fixture
def ingest(endpoint: str) -> Iterator[ObservationIngest]:
    with ObservationIngest.listen(
        endpoint, SCENARIO, drone_ids=range(3), extent=EXTENT, world_key=WORLD_KEY
    ) as running:
        yield running


@pytest.fixture
def sessions(endpoint: str, ingest: ObservationIngest) -> Iterator[Callable[[], zenoh.Session]]:
    """Open client sessions of the ingest's hub (each closed at teardown)."""
    opened: list[zenoh.Session] = []

    def open_one() -> zenoh.Session:
        session = open_client(endpoint)
        opened.append(session)
        time.sleep(0.3)  # let the ingest's subscriptions reach the client
        return session

    yield open_one
    for session in opened:
        session.close()


def _put(session: zenoh.Session, key: str, payload: bytes, attachment: bytes | None = None) -> None:
    session.put(key, payload, attachment=attachment, congestion_control=zenoh.CongestionControl.BLOCK)


def _observe(link: DroneLink, k: int) -> Observation:
    return link.publish_observation(float(k), 10.0 + k, 20.0, 30.0, 0.5, 1.0)


def _observations(ingest: ObservationIngest) -> list[Observation]:
    return [e for e in ingest.drain() if isinstance(e, Observation)]


def test_a_forged_boot_is_refused_and_a_new_boot_taken_only_at_a_rejoin(ingest, sessions) -> None:
    genuine, attacker = sessions(), sessions()
    drone = DroneLink(genuine, SCENARIO, 1, boot=1_000)
    assert ingest.wait(lambda i: 1 in i.alive(), 5.0)
    sent = [_observe(drone, k) for k in range(5)]
    assert ingest.wait(lambda i: i.stats.applied == 5, 5.0)
    key = keys.observation_key(SCENARIO, 1)
    for seq in range(5):  # the takeover of the report: a boot far ahead
        _put(attacker, key, encode(Observation(1, 2**64 - 1, seq, 1.0, 50.0, 50.0, 30.0, 0.0, 1.0, ())))
    sent += [_observe(drone, k) for k in range(5, 10)]
    assert ingest.wait(lambda i: i.stats.applied == 10 and i.stats.unexpected_boot == 5, 5.0)

    drone.close()  # the drone restarts: its token goes and comes back, with a new boot
    assert ingest.wait(lambda i: 1 in i.lost(), 5.0)
    restarted = DroneLink(genuine, SCENARIO, 1, boot=2_000)
    assert ingest.wait(lambda i: 1 in i.alive(), 5.0)
    sent += [_observe(restarted, k) for k in range(3)]
    assert ingest.wait(lambda i: i.stats.applied == 13, 5.0)
    _put(attacker, key, encode(Observation(1, 2**64 - 1, 0, 1.0, 50.0, 50.0, 30.0, 0.0, 1.0, ())))
    _put(attacker, key, encode(Observation(1, 1_000, 10, 1.0, 50.0, 50.0, 30.0, 0.0, 1.0, ())))  # the old boot
    _observe(restarted, 3)
    assert ingest.wait(lambda i: i.stats.applied == 14 and i.stats.unexpected_boot + i.stats.out_of_order == 7, 5.0)
    stats = ingest.stats
    assert (stats.unexpected_boot, stats.out_of_order, stats.duplicates, stats.missing) == (6, 1, 0, 0)
    taken = _observations(ingest)
    assert [(o.boot, o.seq) for o in taken] == [(1_000, k) for k in range(10)] + [(2_000, k) for k in range(4)]
    assert taken[:13] == sent  # nothing forged among them


def test_a_sequence_jump_is_refused_and_the_genuine_readings_after_it_are_taken(ingest, sessions) -> None:
    genuine, attacker = sessions(), sessions()
    drone = DroneLink(genuine, SCENARIO, 2)
    assert ingest.wait(lambda i: 2 in i.alive(), 5.0)
    for k in range(3):
        _observe(drone, k)
    state = {"battery_pct": 80.0, "armed": True, "landed": False, "mode": "mission"}
    drone.publish_telemetry(2.0, 11.0, 20.0, 30.0, mission_item=2, **state)
    assert ingest.wait(lambda i: i.stats.applied == 3 and i.stats.telemetry == 1, 5.0)
    jump = Observation(2, drone.boot, 2 + 100_000, 3.0, 50.0, 50.0, 30.0, 0.0, 1.0, ())
    _put(attacker, keys.observation_key(SCENARIO, 2), encode(jump))
    telemetry = Telemetry(2, drone.boot, 100_000, 3.0, 50.0, 50.0, 30.0, 90.0, True, False, "mission", 1)
    _put(attacker, keys.telemetry_key(SCENARIO, 2), encode(telemetry))
    for k in range(3, 6):
        _observe(drone, k)
    real = drone.publish_telemetry(5.0, 12.0, 20.0, 30.0, mission_item=3, **state)
    ok = ingest.wait(lambda i: i.stats.applied == 6 and i.stats.telemetry == 2 and i.stats.seq_jumps == 2, 5.0)
    assert ok, (ingest.stats, ingest.last_error)
    stats = ingest.stats
    assert (stats.seq_jumps, stats.missing, stats.out_of_order, stats.duplicates) == (2, 0, 0, 0)
    assert [o.seq for o in _observations(ingest)] == list(range(6))
    assert ingest.drones()[2].telemetry == real


def test_positions_outside_the_map_are_refused(ingest, sessions) -> None:
    genuine, attacker = sessions(), sessions()
    drone = DroneLink(genuine, SCENARIO, 2)
    world = WorldLink(genuine, SCENARIO, world_key=WORLD_KEY)
    real = drone.publish_telemetry(
        1.0, 40.0, 40.0, 30.0, battery_pct=90.0, armed=True, landed=False, mode="mission", mission_item=1
    )
    assert ingest.wait(lambda i: i.stats.telemetry == 1, 5.0)
    moved = Telemetry(2, drone.boot, 1, 1.0, -777.0, -777.0, 30.0, 90.0, True, False, "mission", 2)
    _put(attacker, keys.telemetry_key(SCENARIO, 2), encode(moved))  # its boot and next number, far away
    _put(
        attacker,
        keys.observation_key(SCENARIO, 2),
        encode(Observation(2, drone.boot, 0, 1.0, -777.0, -777.0, 30.0, 0.0, 1.0, ())),
    )
    world.publish_target_moved(0, 1.0, 100.0 + 50.0, 50.0)  # even the world's own
    _observe(drone, 0)
    assert ingest.wait(lambda i: i.stats.applied == 1 and i.stats.off_map == 3, 5.0)
    assert ingest.drones()[2].telemetry == real
    assert ingest.stats.targets == 0 and "outside the 100 x 100 m map" in (ingest.last_error or "")
    assert [(o.x_m, o.y_m) for o in _observations(ingest)] == [(10.0, 20.0)]


def test_the_clock_and_target_events_are_taken_from_the_world_only(ingest, sessions) -> None:
    genuine, attacker = sessions(), sessions()
    sealed: list[tuple[str, bytes, bytes]] = []
    sniffer = attacker.declare_subscriber(
        keys.clock_key(SCENARIO),
        lambda s: sealed.append((str(s.key_expr), s.payload.to_bytes(), s.attachment.to_bytes())),
    )
    time.sleep(0.3)
    world = WorldLink(genuine, SCENARIO, world_key=WORLD_KEY)
    deadline = time.monotonic() + 5.0
    while not sealed:  # the clock goes out "latest wins": tick until the attacker has one
        assert time.monotonic() < deadline, "the attacker sniffed no sealed clock"
        world.publish_clock(10.0, 10.0)
        time.sleep(0.05)
    real_move = world.publish_target_moved(0, 10.0, 40.0, 40.0)
    assert ingest.wait(lambda i: i.stats.clock >= 1 and i.stats.targets == 1, 5.0)
    clock_key, payload, tag = sealed[0]
    target_key = keys.target_key(SCENARIO, 0)
    ended = encode(Clock("world", world.boot, 10_000, 400.0, 10.0))  # "the run is over"
    reset = encode(TargetMoved("world", world.boot, 5, 11.0, 0, 90.0, 90.0))  # "the target moved"
    _put(attacker, clock_key, ended)  # unsealed
    _put(attacker, clock_key, ended, seal(bytes(32), clock_key, ended))  # sealed with another key
    _put(attacker, clock_key, ended, tag)  # the world's tag on another payload
    _put(attacker, target_key, reset)
    _put(attacker, target_key, payload, tag)  # a sealed clock copied onto a target's key
    _put(attacker, clock_key, payload, tag)  # replayed where it belongs: an old sequence number
    world.publish_clock(11.0, 10.0)
    ok = ingest.wait(lambda i: i.clock.sim_time_s == 11.0 and i.stats.not_from_world + i.stats.out_of_order == 6, 5.0)
    stats = ingest.stats
    assert ok and (stats.not_from_world, stats.out_of_order, stats.targets) == (5, 1, 1), stats
    assert ingest.clock is not None and ingest.clock.sim_time_s == 11.0
    assert [e for e in ingest.drain() if isinstance(e, TargetMoved)] == [real_move]
    sniffer.undeclare()


def test_an_oversized_payload_is_dropped_in_the_callback(ingest, sessions) -> None:
    attacker = sessions()
    key = keys.observation_key(SCENARIO, 0)
    _put(attacker, key, b"\x00" * 30_000_000)  # one 30 MB "observation"
    _put(attacker, key, encode(Observation(0, 7, 0, 1.0, 10.0, 10.0, 30.0, 0.5, 1.0, ())))
    assert ingest.wait(lambda i: i.stats.applied == 1, 10.0)
    stats = ingest.stats
    assert (stats.oversized, stats.received, stats.malformed) == (1, 1, 0)  # never queued, never decoded
    assert ingest.backlog == 0 and ingest.pending == 1


def test_the_queue_is_bounded_and_a_full_queue_drops_without_blocking(endpoint) -> None:
    with ObservationIngest.listen(endpoint, SCENARIO, max_queued=50) as ingest:
        attacker = open_client(endpoint)
        try:
            time.sleep(0.3)
            key = keys.observation_key(SCENARIO, 0)
            with ingest._changed:  # the worker stalls (a consumer that cannot keep up)
                for seq in range(200):
                    _put(attacker, key, encode(Observation(0, 7, seq, 1.0, 10.0, 10.0, 30.0, 0.5, 1.0, ())))
                deadline = time.monotonic() + 10.0
                while ingest.stats.queue_full + ingest.backlog < 199:
                    assert time.monotonic() < deadline, "the callbacks did not all return"
                    time.sleep(0.02)
                assert ingest.backlog <= 50
            assert ingest.wait(lambda i: i.stats.applied + i.stats.queue_full == 200, 5.0)
            assert 149 <= ingest.stats.queue_full <= 150
        finally:
            attacker.close()


def test_msgpack_is_unpacked_with_length_limits(ingest, sessions) -> None:
    attacker = sessions()
    key = keys.observation_key(SCENARIO, 0)
    for payload in (
        msgpack.packb([1, 1, 0, 7, 0, 1.0, 1.0, 1.0, 30.0, 0.5, 1.0, list(range(2000))]),  # too many ids
        msgpack.packb([1, 1, "x" * 7000]),  # a long string
        b"\xdd\xff\xff\xff\xff",  # an array header claiming 2**32 - 1 items
        msgpack.packb([1, 1, {"a": 1}]),  # a map
    ):
        _put(attacker, key, payload)
    assert ingest.wait(lambda i: i.stats.malformed == 4, 5.0)
    assert ingest.stats.applied == 0


def test_a_drone_given_up_on_stays_lost_until_its_token_goes_and_comes_back(ingest, sessions) -> None:
    genuine = sessions()
    drone = DroneLink(genuine, SCENARIO, 0)
    assert ingest.wait(lambda i: 0 in i.alive(), 5.0)
    _observe(drone, 0)
    assert ingest.wait(lambda i: i.stats.applied == 1, 5.0)
    assert ingest.mark_lost(0, "silent: no telemetry for 3.0 s")
    assert not ingest.mark_lost(0, "again")
    assert ingest.lost() == {0} and ingest.drones()[0].lost_reason == "silent: no telemetry for 3.0 s"
    _observe(drone, 1)  # it talks again, its token never went: still lost
    assert ingest.wait(lambda i: i.stats.from_lost == 1, 5.0)
    drone.close()
    restarted = DroneLink(genuine, SCENARIO, 0)
    assert ingest.wait(lambda i: 0 in i.alive(), 5.0)
    _observe(restarted, 0)
    assert ingest.wait(lambda i: i.stats.applied == 2, 5.0)
    events = list(ingest.drain())
    assert [type(e) for e in events] == [DroneJoined, Observation, DroneLost, DroneJoined, Observation]
    assert events[2].reason == "silent: no telemetry for 3.0 s" and events[4].boot == restarted.boot
    assert ingest.drones()[0].lost_reason is None


def test_a_drone_reporting_the_same_place_while_its_plan_moves_is_seen_frozen(ingest, sessions) -> None:
    drone = DroneLink(sessions(), SCENARIO, 0)
    state = {"battery_pct": 80.0, "armed": True, "landed": False, "mode": "mission"}
    drone.publish_telemetry(1.0, 10.0, 10.0, 30.0, mission_item=1, **state)
    assert ingest.wait(lambda i: i.stats.telemetry == 1, 5.0)
    first = ingest.drones()[0]
    for k in range(5):  # telemetry and readings go on, from the same place at the same item
        time.sleep(0.05)
        _observe(drone, k)
        drone.publish_telemetry(2.0 + k, 10.2, 10.1, 30.0, mission_item=1, **state)
    assert ingest.wait(lambda i: i.stats.telemetry == 6 and i.stats.applied == 5, 5.0)
    stuck = ingest.drones()[0]
    assert stuck.progress_at == first.progress_at and stuck.telemetry_at > first.telemetry_at
    now, bound = stuck.telemetry_at, (stuck.telemetry_at - first.progress_at) / 2  # it talks, but stays
    assert silence(stuck, now=now, since=0.0, bound_s=bound, plan_moved_m=20.0, plan_moves_m=5.0).startswith(
        "frozen: no progress for "
    )
    drone.publish_telemetry(8.0, 10.0, 10.0, 30.0, mission_item=2, **state)  # at the next item: progress
    assert ingest.wait(lambda i: i.stats.telemetry == 7, 5.0)
    moved = ingest.drones()[0]
    assert moved.progress_at == moved.telemetry_at > stuck.progress_at


def _telemetry(*, landed: bool = False, altitude: float = 30.0) -> Telemetry:
    return Telemetry(0, 1, 0, 1.0, 10.0, 10.0, altitude, 90.0, True, landed, "mission", 1)


@pytest.mark.parametrize(
    ("state", "plan_moved_m", "reason"),
    [
        (
            DroneState(0, True, telemetry=_telemetry(), telemetry_at=100.0, observation_at=106.0, progress_at=106.0),
            20.0,
            "silent: no telemetry for 6.0 s",
        ),
        (
            DroneState(0, True, telemetry=_telemetry(), telemetry_at=106.0, observation_at=101.0, progress_at=106.0),
            20.0,
            "silent: no observation for 5.0 s while airborne",
        ),
        (
            DroneState(0, True, telemetry=_telemetry(), telemetry_at=106.0, observation_at=106.0, progress_at=102.0),
            20.0,
            "frozen: no progress for 4.0 s while its plan moved it 20 m",
        ),
        (
            DroneState(0, True, telemetry=_telemetry(), telemetry_at=106.0, observation_at=106.0, progress_at=102.0),
            1.0,
            None,
        ),
        (DroneState(0, True, telemetry=_telemetry(landed=True), telemetry_at=106.0, progress_at=106.0), 0.0, None),
        (
            DroneState(0, True, telemetry=_telemetry(), telemetry_at=None, observation_at=None, progress_at=None),
            20.0,
            None,
        ),
    ],
    ids=["no-telemetry", "no-observation", "no-progress", "holding-where-its-plan-holds", "landed", "just-started"],
)
def test_the_watchdog_tells_silent_and_frozen_drones(
    state: DroneState, plan_moved_m: float, reason: str | None
) -> None:
    since = 104.0 if state.telemetry_at is None else 90.0
    assert silence(state, now=106.0, since=since, bound_s=3.0, plan_moved_m=plan_moved_m, plan_moves_m=5.0) == reason


# -- a run of a real service ------------------------------------------------------------


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    srv = Server(tmp_path_factory.mktemp("hostile")).start()
    yield srv
    srv.stop()


def _scenario(api: httpx.Client, **options) -> dict:
    response = api.post("/scenarios/generate", json=options)
    assert response.status_code == 201, response.text
    return response.json()


def _wait_run(api: httpx.Client, run_id: str, until, timeout_s: float = 90.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while not until(run := api.get(f"/runs/{run_id}").json()):
        assert run["state"] not in TERMINAL, run["error"]
        assert time.monotonic() < deadline, f"run {run_id}: still {run['state']} at {run['sim_time_s']:.1f} s"
        time.sleep(0.05)
    return run


class _Events:
    """A run's event stream, read in a thread: (event, data) as they arrive."""

    def __init__(self, server: Server, run_id: str) -> None:
        self.items: list[tuple[str, dict]] = []
        self._thread = threading.Thread(target=self._read, args=(server, run_id), daemon=True)
        self._thread.start()

    def _read(self, server: Server, run_id: str) -> None:
        name = ""
        with server.client() as client, client.stream("GET", f"/runs/{run_id}/events", timeout=120) as response:
            for line in response.iter_lines():
                if line.startswith("event: "):
                    name = line.removeprefix("event: ")
                elif line.startswith("data: "):
                    self.items.append((name, json.loads(line.removeprefix("data: "))))

    def of(self, name: str) -> list[dict]:
        return [data for event, data in list(self.items) if event == name]


def test_a_runs_observation_stream_cannot_be_taken_over(server: Server) -> None:
    """The issue's attacks on a running run of the service's own swarm, from a client with no
    credentials on the run's endpoint: none is applied, and the genuine drones fly and measure on."""
    with server.client() as api:
        team = _scenario(api, seed=6, n_drones=3, name="taken-over")
        run_id = api.post(
            "/runs", json={"scenario_id": team["id"], "t_final_s": 300, "t_update_s": 20, "speedup": 10}
        ).json()["id"]
        run = _wait_run(api, run_id, lambda r: r["state"] == "running" and r["sim_time_s"] > 3)
        folder = run_folder(server.data_dir, run_id)
        assert (folder / "world.key").is_file() and (folder / "mavlink.key").is_file()
        key, attacker = run["swarm"]["zenoh_scenario"], open_client(run["swarm"]["zenoh"])
        try:
            seen: dict[str, bytes] = {}
            watched = [keys.observation_key(key, 2), keys.telemetry_key(key, 2), keys.clock_key(key)]
            sniffers = [
                attacker.declare_subscriber(k, lambda s, k=k: seen.__setitem__(k, s.payload.to_bytes()))
                for k in watched
            ]
            deadline = time.monotonic() + 10
            while len(seen) < len(watched):
                assert time.monotonic() < deadline, f"sniffed only {sorted(seen)}"
                time.sleep(0.05)
            for sniffer in sniffers:
                sniffer.undeclare()
            obs2 = decode(seen[watched[0]], Observation)
            tel2 = decode(seen[watched[1]], Telemetry)
            clock = decode(seen[watched[2]], Clock)
            before = api.get(f"/runs/{run_id}").json()
            for seq in range(20):  # drone 1's readings under a boot of the attacker's
                forged = Observation(1, 2**64 - 1, seq, obs2.sim_time_s, 50.0, 50.0, 30.0, 0.0, 1.0, ())
                _put(attacker, keys.observation_key(key, 1), encode(forged))
            jump = Observation(2, obs2.boot, obs2.seq + 100_000, obs2.sim_time_s, 50.0, 50.0, 30.0, 0.0, 1.0, ())
            _put(attacker, keys.observation_key(key, 2), encode(jump))
            away = Telemetry(
                2, tel2.boot, tel2.seq + 1, tel2.sim_time_s, -777.0, -777.0, 30.0, 90.0, True, False, "mission", 1
            )
            _put(attacker, keys.telemetry_key(key, 2), encode(away))
            _put(attacker, keys.clock_key(key), encode(Clock("world", clock.boot, clock.seq + 50, 400.0, 10.0)))
            move = TargetMoved("world", clock.boot, 0, clock.sim_time_s, 0, 1.0, 1.0)
            _put(attacker, keys.target_key(key, 0), encode(move))
            after = _wait_run(api, run_id, lambda r: r["sim_time_s"] > before["sim_time_s"] + 10)
        finally:
            attacker.close()
        counts = after["observations"]
        assert (counts["unexpected_boot"], counts["seq_jumps"], counts["off_map"], counts["not_from_world"]) == (
            20,
            1,
            1,
            2,
        )
        assert after["state"] == "running" and after["sim_time_s"] < 100  # no forged "400 s": not finished
        for i in range(3):
            assert after["drones"][i]["state"] == "flying"
            assert after["drones"][i]["observations"]["count"] > before["drones"][i]["observations"]["count"]
            x, y = after["drones"][i]["position"]
            assert 0 <= x <= 100 and 0 <= y <= 100
        assert after["drones"][1]["observations"]["boot"] == before["drones"][1]["observations"]["boot"]
        # the drones too ignored the forged clock: their readings still land in the steps they were taken in
        assert after["observations"]["measurements"] >= before["observations"]["measurements"] + 3 * 6
        stopped = api.post(f"/runs/{run_id}/stop").json()
    assert stopped["state"] == "stopped"
    assert not folder.exists()  # the run's folder went with the run


def test_a_drone_alive_but_silent_is_lost_with_its_reason_and_the_team_replans(server: Server) -> None:
    """An external swarm whose drone 1's autopilot stops while its process and Zenoh session
    live on (its token stays): the run marks it lost, says why, and re-plans for drone 0."""
    endpoint, base = free_tcp_endpoint(), free_udp_base(2)
    with external_swarm(endpoint, base, "frozen", "--ids", "0"):  # drone 0 and the world
        session = open_client(endpoint)
        truth = seeded_truth(5, 2, duration_s=120)
        drone = SimulatedDrone(truth, 1, "frozen", session, mavlink_port=base + 1, home=DEFAULT_HOME, speedup=10)
        drone.start()
        try:
            with server.client() as api, ObservationIngest(session, "frozen") as witness:
                team = _scenario(api, seed=5, n_drones=2, name="frozen")
                body = {
                    "scenario_id": team["id"],
                    "t_final_s": 300,
                    "t_update_s": 100,
                    "swarm": "external",
                    "zenoh": endpoint,
                    "mavlink_base_port": base,
                    "zenoh_scenario": "frozen",
                }
                run_id = api.post("/runs", json=body).json()["id"]
                events = _Events(server, run_id)
                _wait_run(api, run_id, lambda r: r["state"] == "running" and r["sim_time_s"] > 5)
                drone.autopilot.stop()  # its loop ends: no telemetry, no observations; the token stays
                lost = _wait_run(api, run_id, lambda r: r["drones"][1]["state"] == "lost", timeout_s=20)
                assert lost["drones"][0]["state"] == "flying" and lost["drones"][1]["plan"] == []
                reason = lost["drones"][1]["lost_reason"]
                assert reason.startswith("silent: no telemetry for ")  # both stopped; telemetry is checked first
                assert witness.wait(lambda i: i.alive() == {0, 1}, 5.0)  # alive on Zenoh all along
                deadline = time.monotonic() + 30
                while not any(r["reason"] == "drone_lost" for r in events.of("replan")):
                    assert time.monotonic() < deadline, events.items[-5:]
                    time.sleep(0.1)
                replan = next(r for r in events.of("replan") if r["reason"] == "drone_lost")
                assert set(replan["plans"]) == {"0"}
                assert [(e["id"], e["reason"]) for e in events.of("drone_lost")] == [(1, reason)]
                assert api.post(f"/runs/{run_id}/stop").json()["state"] == "stopped"
        finally:
            drone.stop()
            session.close()
