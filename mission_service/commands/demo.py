"""``mission-service demo``: the main job on embedded defaults.

Simulates the smoke of a default scenario, runs the closed-loop search with every method
(the ergodic planner on the three EIDs, lawnmower and greedy), and writes a report folder:
pictures, an animation, each drone's QGroundControl ``.plan`` and ``summary.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mission_service.planning.episode import METHODS
from mission_service.report import run_and_report


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the ``demo`` subcommand."""
    parser = subparsers.add_parser(
        "demo",
        help="run the end-to-end demo on embedded defaults and write a report folder",
        description="Simulate smoke, run every search method on a default scenario, write pictures and missions.",
    )
    parser.add_argument("--drones", type=int, default=5, metavar="N", help="team size (default 5)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="scenario seed (default 0)")
    parser.add_argument("--tf", type=int, default=100, metavar="STEPS", help="t_f, steps of 1 s (default 100)")
    parser.add_argument("--out", type=Path, default=Path("out/demo"), metavar="DIR", help="report folder (default out/demo)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    summary = run_and_report(args.out, seed=args.seed, drones=args.drones, methods=METHODS, t_final=args.tf, gif=True)
    width = max(len(m) for m in METHODS)
    print(f"{'method':<{width}}  reduction %  iterations/re-plan  seconds")
    for row in summary["episodes"]:
        its = "-" if row["iterations_to_converge"] is None else f"{row['iterations_to_converge']:.1f}"
        print(f"{row['method']:<{width}}  {row['uncertainty_reduction_pct']:11.2f}  {its:>18}  {row['seconds']:7.2f}")
    print(f"report written to {args.out.resolve()}")
    return 0
