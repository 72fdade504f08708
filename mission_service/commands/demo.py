"""``mission-service demo``: the main job on embedded defaults, through the service.

Starts the service in this process (uvicorn on a free port of 127.0.0.1, its worker pool,
a temporary SQLite database), stores a seeded scenario, and runs it with ``POST /runs``:
the service simulates its smoke, launches a simulated swarm (one process per drone, their
Zenoh hub on loopback), plans, uploads MAVLink missions, takes in the observations and
re-plans every t_u until t_f, while a progress bar follows the run's event stream. Then it
writes a report folder (:mod:`mission_service.reports.run_report`), prints where it is, and stops
everything it started (the swarm and the workers, by pid). With ``--service URL`` it uses a
service that runs already instead (the compose stack's, over HTTPS with ``--cafile`` and
``--token-file``), and with ``--external-swarm`` the swarm that service is told of. The
in-process comparison of every method is ``mission-service episode --method all``.
"""

from __future__ import annotations

import argparse
import contextlib
import ssl
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mission_service.api.local import Client, LocalService, ServiceError
from mission_service.cli import CLIError
from mission_service.planning.episode import METHODS
from mission_service.reports.run_report import write_run_report
from sim.forecast import SmokeForecast

from ._common import positive_int


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the ``demo`` subcommand."""
    parser = subparsers.add_parser(
        "demo",
        help="run the end-to-end demo through the service on embedded defaults and write a report folder",
        description="Start the service, run a simulated swarm's closed-loop search through POST /runs, "
        "write pictures, an animation, missions and a summary.",
    )
    parser.add_argument("--drones", type=positive_int, default=5, metavar="N", help="team size (default 5)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="scenario seed (default 0)")
    parser.add_argument(
        "--tf", type=positive_int, default=100, metavar="SECONDS", help="t_f, sim seconds (steps of 1 s; default 100)"
    )
    parser.add_argument("--tu", type=positive_int, default=20, metavar="SECONDS", help="t_u (default 20)")
    parser.add_argument("--method", choices=METHODS, default="ergodic-shannon", help="search method")
    parser.add_argument("--speedup", type=float, default=10.0, metavar="X", help="sim seconds per wall second")
    parser.add_argument(
        "--forecast-error",
        action="store_true",
        help="the drones fly in a truth the service's forecast gets wrong (its own swarm only)",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out/demo"), metavar="DIR", help="report folder (default out/demo)"
    )
    parser.add_argument("--service", metavar="URL", help="use this running service instead of starting one")
    parser.add_argument("--token-file", type=Path, metavar="FILE", help="--service's bearer token")
    parser.add_argument("--cafile", type=Path, metavar="PEM", help="CA that --service's TLS certificate is signed by")
    parser.add_argument(
        "--external-swarm",
        action="store_true",
        help="run on the swarm the service is configured with (swarm: external)",
    )
    parser.set_defaults(func=run)


def _map(client: Client, scenario_id: str) -> np.ndarray:
    grid = client.get(f"/scenarios/{scenario_id}/map")
    return np.asarray(grid["values"], dtype=float).reshape(grid["shape"])


def _smoke(client: Client, scenario_id: str, extent: tuple[float, float]) -> SmokeForecast:
    times = client.get(f"/scenarios/{scenario_id}/forecast")["times"]
    frames = [client.get(f"/scenarios/{scenario_id}/forecast/frame?t={t}") for t in times]
    density = np.stack([np.asarray(f["values"], dtype=float).reshape(f["shape"]) for f in frames])
    return SmokeForecast(density=density, times=np.asarray(times, dtype=float), extent=extent)


def _follow(client: Client, run_id: str, scenario_id: str, t_final: float) -> list[tuple[float, np.ndarray]]:
    """Follow the run's events with a progress bar until it ends; snapshots of the map on the way."""
    snapshots: list[tuple[float, np.ndarray]] = []
    with tqdm(
        total=t_final,
        unit="sim s",
        desc="run",
        bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim s [{elapsed}<{remaining}] {postfix}",
    ) as bar:
        for name, data in client.events(f"/runs/{run_id}/events"):
            if name == "progress":
                bar.update(min(data["sim_time_s"], t_final) - bar.n)
                if data["total_uncertainty"] is not None:
                    bar.set_postfix_str(f"uncertainty {data['total_uncertainty']:.1f}")
                    snapshots.append((data["sim_time_s"], _map(client, scenario_id)))
            elif name == "replan":
                bar.write(f"re-plan at {data['sim_time_s']:.0f} s ({data['reason']}): {len(data['plans'])} drones")
            elif name == "drone_lost":
                bar.write(f"drone {data['id']} lost at {data['sim_time_s']:.0f} s: {data.get('reason', 'gone')}")
            elif name in ("finished", "failed", "stopped"):
                bar.update(t_final - bar.n if name == "finished" else 0)
                break
    return snapshots


def _remote(args: argparse.Namespace, timeout_s: float = 180.0) -> Client:
    """A client of ``--service`` once it answers ready."""
    if args.token_file is None:
        raise CLIError("--service needs --token-file")
    try:
        token = args.token_file.read_text().strip()
        context = ssl.create_default_context(cafile=args.cafile) if args.cafile is not None else None
    except (OSError, ssl.SSLError) as exc:
        raise CLIError(f"cannot read --token-file or --cafile: {exc}") from None
    client = Client(args.service.rstrip("/"), token, context=context)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            if client.get("/readyz")["status"] == "ready":
                return client
        except (ServiceError, OSError):
            pass
        if time.monotonic() > deadline:
            raise CLIError(f"{args.service} did not answer ready within {timeout_s:g} s")
        time.sleep(1.0)


@contextlib.contextmanager
def _service(args: argparse.Namespace) -> Iterator[Client]:
    """A client of ``--service``, or of a service started here (stopped on exit)."""
    if args.service is not None:
        print(f"service at {args.service}", flush=True)
        yield _remote(args)
        return
    with tempfile.TemporaryDirectory(prefix="mission-demo-") as data, LocalService(Path(data)) as service:
        print(f"service on {service.url} (data in {data})", flush=True)
        yield service.client()


def run(args: argparse.Namespace) -> int:
    if not args.speedup > 0:
        raise CLIError("--speedup must be positive")
    began = time.perf_counter()
    with _service(args) as client:
        scenario = client.post("/scenarios/generate", {"seed": args.seed, "n_drones": args.drones, "name": "demo"})
        initial_map = _map(client, scenario["id"])
        run = client.post(
            "/runs",
            {
                "scenario_id": scenario["id"],
                "drones": args.drones,
                "method": args.method,
                "t_final_s": float(args.tf),
                "t_update_s": float(args.tu),
                "speedup": args.speedup,
                "swarm": "external" if args.external_swarm else "own",
                "forecast_error": args.forecast_error,
            },
        )
        snapshots = [(0.0, initial_map), *_follow(client, run["id"], scenario["id"], float(args.tf))]
        run = client.get(f"/runs/{run['id']}")
        if run["state"] != "finished":
            raise CLIError(f"the run {run['state']}: {run['error']}")
        extent = (float(scenario["extent"][0]), float(scenario["extent"][1]))
        summary = write_run_report(
            args.out,
            run,
            starts=np.asarray(scenario["starts"], dtype=float),
            initial_map=initial_map,
            final_map=_map(client, scenario["id"]),
            smoke=_smoke(client, scenario["id"], extent),
            snapshots=snapshots,
            extra={"seed": args.seed, "wall_seconds": time.perf_counter() - began},
        )
    timings = [t["total_s"] for t in run["replan_timings"] if t["reason"] != "start"]
    print(
        f"{run['method']}: {summary['uncertainty_reduction_pct']:.1f} % of the uncertainty removed in "
        f"{run['t_final_s']:g} sim s by {len(run['drones'])} drones; {run['replans']} plans "
        f"(re-plan to missions on board: {np.mean(timings) if timings else 0.0:.2f} s), "
        f"{run['observations']['applied']} observations taken in, {run['observations']['measurements']} applied"
    )
    print(f"report written to {args.out.resolve()}")
    return 0
