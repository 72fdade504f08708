"""Argument checks shared by the planning modules."""

from __future__ import annotations

import numpy as np


def check_grid(name: str, grid: np.ndarray, *, positive_sum: bool = False) -> np.ndarray:
    """``grid`` as a float array, refused (ValueError naming ``name``) unless it is a 2-D
    (ny, nx) grid of finite, nonnegative values (with a positive sum, if asked)."""
    grid = np.asarray(grid, dtype=float)
    if grid.ndim != 2:
        raise ValueError(f"{name} must be a 2-D grid (ny, nx), got shape {grid.shape}")
    if not np.all(np.isfinite(grid)):
        raise ValueError(f"{name} must contain only finite values")
    if np.any(grid < 0):
        raise ValueError(f"{name} must be nonnegative")
    if positive_sum and grid.sum() <= 0:
        raise ValueError(f"{name} must have a positive sum")
    return grid
