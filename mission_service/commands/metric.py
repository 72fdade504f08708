"""``mission-service metric``: the ergodic metric of trajectories against a distribution."""

from __future__ import annotations

import argparse
from pathlib import Path

from mission_service.commands._common import load_array, print_json
from mission_service.planning.ergodic import ergodic_metric, unit_metric


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the ``metric`` subcommand."""
    parser = subparsers.add_parser(
        "metric",
        help="ergodic metric of trajectories (N, T, 2) against a distribution (ny, nx)",
        description="Print the ergodic metric of trajectories against a gridded distribution as JSON.",
    )
    parser.add_argument("--trajectories", type=Path, required=True, metavar="T.npy", help="(N, T, 2) positions, metres")
    parser.add_argument("--phi", type=Path, required=True, metavar="P.npy", help="(ny, nx) distribution indexed [y, x]")
    parser.add_argument("--extent", type=float, nargs=2, required=True, metavar=("LX", "LY"), help="metres")
    parser.add_argument("--modes", type=int, default=10, metavar="K", help="modes per axis (default 10)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    trajectories = load_array(args.trajectories, "--trajectories")
    phi = load_array(args.phi, "--phi")
    extent = (args.extent[0], args.extent[1])
    value = ergodic_metric(trajectories, phi, extent, args.modes)
    print_json({"ergodic_metric": value, "ergodic_metric_unit": unit_metric(value, extent), "modes": args.modes})
    return 0
