"""Argument helpers shared by the subcommands: loading arrays, printing results."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def load_array(path: Path, name: str) -> np.ndarray:
    """Load a ``.npy`` file given as option ``name``, with a one-line error when it fails."""
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise ValueError(f"{name}: no such file {path}") from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"{name}: cannot read {path} as a .npy array ({exc})") from None


def print_json(payload: dict) -> None:
    """Print one JSON object on stdout."""
    json.dump(payload, sys.stdout)
    sys.stdout.write("\n")


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise ValueError(text)
    return value
