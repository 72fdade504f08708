"""Markdown tables for the benchmarks' printed results."""

from __future__ import annotations


def print_table(rows: list[dict], title: str) -> None:
    """Print ``rows`` (dicts with the same keys) under ``title``; floats to 3 significant digits."""
    print(f"\n{title}")
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for row in rows:
        print("| " + " | ".join(f"{row[k]:.3g}" if isinstance(row[k], float) else str(row[k]) for k in keys) + " |")
