"""The world of a swarm run: the shared clock and the true targets, over Zenoh.

It waits until every drone's liveliness token is up (or ``start_timeout_s`` has passed),
then starts sim time at 0 and runs it ``speedup`` times faster than the wall clock,
publishing it on ``wildfire/<scenario>/clock`` ``clock_hz`` times a wall second. Every
``step_s`` sim seconds the moving targets move with :func:`sim.world.move_targets`, as in
the planner's episodes (seeded by the scenario's seed), and each move goes out as a
:class:`~protocols.zenoh.messages.TargetMoved` on ``wildfire/<scenario>/target/<id>``,
as an external tracker would report it. The true smoke was simulated ahead by the
launcher (:class:`sim.truth.Truth`); the drones read it at the clock's time.

Run it as a process (the swarm launcher does)::

    python -m sim.swarm.world_process --truth DIR --scenario s1 --zenoh tcp/127.0.0.1:7447 --speedup 10
"""

from __future__ import annotations

import argparse
import os
import queue
import sys
import threading
import time
from collections.abc import Sequence

import numpy as np
import zenoh

from protocols.mavlink.signing import read_signing_key
from protocols.zenoh import keys
from protocols.zenoh.publishers import WorldLink
from protocols.zenoh.session import load_config, open_client, open_hub, parse_endpoint
from sim.swarm._process import stop_on_signals, wait_while_parent_lives
from sim.truth import Truth
from sim.world import move_targets

__all__ = ["WorldClock", "main"]


class WorldClock:
    """The clock and the targets of one scenario, on a Zenoh session.

    Parameters
    ----------
    truth : the shared truth (targets, which move, extent, cell size, seed).
    scenario : scenario name in the keys.
    session : an open Zenoh session (not closed by :meth:`stop`).
    speedup : sim seconds per wall second.
    step_s : sim seconds between target moves.
    clock_hz : wall rate of clock messages.
    expected_drones : how many drone tokens to wait for before starting the clock.
    start_timeout_s : wall seconds to wait for them at most.
    world_key : the run's 32-byte key the world seals its messages with (None: unsealed;
        see :mod:`protocols.zenoh.integrity`).
    """

    def __init__(
        self,
        truth: Truth,
        scenario: str,
        session: zenoh.Session,
        *,
        speedup: float = 1.0,
        step_s: float = 1.0,
        clock_hz: float = 10.0,
        expected_drones: int | None = None,
        start_timeout_s: float = 30.0,
        world_key: bytes | None = None,
    ) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        if not step_s > 0:
            raise ValueError(f"step_s must be positive, got {step_s}")
        self.truth = truth
        self.scenario = keys.check_scenario(scenario)
        self.speedup = float(speedup)
        self.step_s = float(step_s)
        self._period = 1.0 / clock_hz
        self._expected = truth.n_drones if expected_drones is None else expected_drones
        self._start_timeout = start_timeout_s
        self._session = session
        self._world_key = world_key
        self._tokens: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._subscriber: zenoh.Subscriber[None] | None = None
        self.link: WorldLink | None = None
        self.targets = np.array(truth.targets, dtype=float).reshape(-1, 2)
        self._rng = np.random.default_rng(truth.seed)
        self.started = threading.Event()

    def start(self) -> WorldClock:
        """Declare the world's token and start the clock thread; returns ``self``."""
        put = self._tokens.put

        def on_token(sample: zenoh.Sample) -> None:
            put((str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))

        self._subscriber = self._session.liveliness().declare_subscriber(
            keys.drone_tokens_selector(self.scenario), on_token, history=True
        )
        self.link = WorldLink(self._session, self.scenario, world_key=self._world_key)
        self._thread = threading.Thread(target=self._run, name="world", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the clock and drop the token. Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None
        if self.link is not None:
            self.link.close()

    def __enter__(self) -> WorldClock:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _wait_for_drones(self) -> None:
        alive: set[str] = set()
        deadline = time.monotonic() + self._start_timeout
        while len(alive) < self._expected and not self._stop.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                return
            try:
                key, present = self._tokens.get(timeout=min(left, 0.1))
            except queue.Empty:
                continue
            (alive.add if present else alive.discard)(key)

    def _move(self, sim_time: float) -> None:
        assert self.link is not None
        self.targets, moved = move_targets(
            self.targets, self.truth.moving, self.truth.extent, self.truth.cell_size, self._rng
        )
        for i in np.flatnonzero(moved):
            self.link.publish_target_moved(int(i), sim_time, float(self.targets[i, 0]), float(self.targets[i, 1]))

    def _run(self) -> None:
        assert self.link is not None
        self._wait_for_drones()
        origin = time.monotonic()
        self.started.set()
        moving = bool(self.truth.moving.any())
        next_step = self.step_s
        while not self._stop.is_set():
            now = time.monotonic()
            sim_time = (now - origin) * self.speedup
            while moving and next_step <= sim_time:
                self._move(next_step)
                next_step += self.step_s
            self.link.publish_clock(sim_time, self.speedup)
            self._stop.wait(max(0.0, self._period - (time.monotonic() - now)))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sim.swarm.world_process", description="The world of a swarm run.")
    parser.add_argument("--truth", required=True, help="folder written by sim.truth.Truth.save")
    parser.add_argument("--scenario", required=True, help="scenario name in the Zenoh keys")
    parser.add_argument(
        "--zenoh", type=parse_endpoint, required=True, help="hub endpoint (to connect to, or to listen on)"
    )
    parser.add_argument("--zenoh-config", help="Zenoh configuration to start from (credentials)")
    parser.add_argument("--listen", action="store_true", help="be the hub: listen on --zenoh as a router")
    parser.add_argument("--speedup", type=float, default=1.0, help="sim seconds per wall second")
    parser.add_argument("--step", type=float, default=1.0, help="sim seconds between target moves")
    parser.add_argument(
        "--world-key-file", help="file of 64 hex digits: seal the clock and target events with this key"
    )
    parser.add_argument("--start-timeout", type=float, default=30.0, help="wall seconds to wait for the drones")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the world until SIGINT or SIGTERM, or until the parent process goes away."""
    args = build_parser().parse_args(argv)
    stop = stop_on_signals()
    parent = os.getppid()
    truth = Truth.load(args.truth)
    world_key = read_signing_key(args.world_key_file) if args.world_key_file else None
    base = load_config(args.zenoh_config) if args.zenoh_config else None
    session = open_hub(args.zenoh, base=base) if args.listen else open_client(args.zenoh, base=base)
    try:
        with WorldClock(
            truth,
            args.scenario,
            session,
            speedup=args.speedup,
            step_s=args.step,
            start_timeout_s=args.start_timeout,
            world_key=world_key,
        ):
            wait_while_parent_lives(stop, parent)
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
