"""``mission-service swarm``: simulated drones and the world, over MAVLink and Zenoh."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from protocols.mavlink import DEFAULT_HOME
from protocols.mavlink.signing import read_signing_key
from protocols.zenoh.session import parse_endpoint
from sim.swarm._process import stop_on_signals
from sim.swarm.drone import parse_home
from sim.swarm.launcher import Swarm, SwarmConfig, seeded_truth

from ._common import positive_int


def _ids(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(",")) if text else ()
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated drone ids, got {text!r}") from None


def _endpoint(text: str) -> str:
    try:
        return parse_endpoint(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise ValueError(text)
    return value


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the ``swarm`` subcommand."""
    parser = subparsers.add_parser(
        "swarm",
        help="start simulated drones (MAVLink autopilots publishing over Zenoh) and the world",
        description=(
            "Start N simulated autopilots, each in its own process (drone i on UDP "
            "127.0.0.1:P+i, system id i+1), and the world (the true smoke, simulated ahead, and "
            "the true targets). Each drone publishes what its camera sees on "
            "wildfire/<scenario>/drone/<i>/observation. Runs until SIGINT or SIGTERM, which "
            "stop every child process. Prints one JSON line with the pids and addresses."
        ),
    )
    parser.add_argument("--drones", type=positive_int, default=5, metavar="N", help="team size (default 5)")
    parser.add_argument("--scenario", default="default", metavar="NAME", help="scenario name in the Zenoh keys")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="scenario seed (default 0)")
    parser.add_argument(
        "--zenoh",
        type=_endpoint,
        default="tcp/127.0.0.1:7447",
        metavar="ENDPOINT",
        help="Zenoh hub to connect to, or to listen on with --listen (default tcp/127.0.0.1:7447)",
    )
    parser.add_argument("--listen", action="store_true", help="the world listens on --zenoh as a router")
    parser.add_argument(
        "--mavlink-base-port",
        type=int,
        default=14540,
        metavar="P",
        help="drone i's autopilot listens on UDP P+i (default 14540)",
    )
    parser.add_argument(
        "--mavlink-host", default="127.0.0.1", metavar="HOST", help="address the autopilots bind (default 127.0.0.1)"
    )
    parser.add_argument("--speedup", type=_positive, default=1.0, metavar="X", help="sim seconds per wall second")
    parser.add_argument("--moving", action="store_true", help="targets move (target-moved events)")
    parser.add_argument(
        "--duration",
        type=_positive,
        default=600.0,
        metavar="S",
        help="sim seconds of smoke simulated ahead (held after; default 600)",
    )
    parser.add_argument(
        "--home", type=parse_home, default=DEFAULT_HOME, metavar="LAT,LON,ALT", help="home point of the local frame"
    )
    parser.add_argument(
        "--ids",
        type=_ids,
        default=None,
        metavar="I,J,...",
        help="run only these drones of the team here (the rest run on other hosts; '' for none)",
    )
    parser.add_argument(
        "--no-world", dest="world", action="store_false", help="do not run the world here (another host does)"
    )
    parser.add_argument(
        "--zenoh-config",
        type=Path,
        metavar="FILE",
        help="Zenoh configuration the sessions start from (credentials: a secret file)",
    )
    parser.add_argument(
        "--mavlink-signing-key-file",
        type=Path,
        metavar="FILE",
        help="the autopilots require MAVLink 2 signing with the key in FILE (64 hex digits, a secret file)",
    )
    parser.add_argument(
        "--world-key-file",
        type=Path,
        metavar="FILE",
        help="the world seals its clock and target events with the key in FILE (64 hex digits, a secret file), "
        "the drones take only those",
    )
    parser.add_argument(
        "--alive-file",
        type=Path,
        metavar="FILE",
        help="touched every 0.5 s while every process runs (for a container's healthcheck)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise FileNotFoundError(f"--zenoh-config: no such file {args.zenoh_config}")
    key_file = args.mavlink_signing_key_file
    if key_file is not None:
        read_signing_key(key_file)  # a bad file is refused here, not in every drone
    world_key_file = args.world_key_file
    if world_key_file is not None:
        read_signing_key(world_key_file)
    stop = stop_on_signals()
    config = SwarmConfig(
        scenario=args.scenario,
        endpoint=args.zenoh,
        listen=args.listen,
        mavlink_base_port=args.mavlink_base_port,
        mavlink_host=args.mavlink_host,
        speedup=args.speedup,
        home=args.home,
        drone_ids=args.ids,
        world=args.world,
        zenoh_config=os.fspath(args.zenoh_config) if args.zenoh_config is not None else None,
        mavlink_signing_key_file=os.fspath(key_file) if key_file is not None else None,
        world_key_file=os.fspath(world_key_file) if world_key_file is not None else None,
    )
    truth = seeded_truth(args.seed, args.drones, moving=args.moving, duration_s=args.duration)
    swarm = Swarm(truth, config)
    try:
        swarm.start()
        print(
            json.dumps(
                {
                    "scenario": config.scenario,
                    "zenoh": config.endpoint,
                    "listen": config.listen,
                    "world_pid": swarm.pids.get("world"),
                    "drones": [
                        {
                            "id": i,
                            "system_id": swarm.system_id(i),
                            "pid": swarm.drone_pid(i),
                            "mavlink": "udp:{}:{}".format(*swarm.mavlink_address(i)),
                        }
                        for i in swarm.drone_ids
                    ],
                }
            ),
            flush=True,
        )
        reported: set[str] = set()
        while not stop.wait(0.5):
            exited = swarm.exited()
            if args.alive_file is not None and not exited:
                args.alive_file.touch()
            for name, code in exited.items():
                if name not in reported:
                    print(f"mission-service swarm: {name} exited with status {code}", file=sys.stderr)
                    reported.add(name)
    finally:
        swarm.stop()
    return 0
