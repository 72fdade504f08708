"""Grids as PNG pictures: north up, colour-mapped from zero to the grid's maximum."""

from __future__ import annotations

import io

import numpy as np
from fastapi import Response
from PIL import Image

PNG = "image/png"
PNG_RESPONSE = {
    "content": {PNG: {"schema": {"type": "string", "format": "binary"}}},
    "description": "JSON, or a PNG picture when Accept prefers image/png",
}
MIN_PIXELS = 256


def grid_png(grid: np.ndarray, *, cmap: str = "viridis") -> bytes:
    """A PNG of ``grid`` (ny, nx) indexed [y, x]: row 0 at the bottom, cells enlarged to >= 256 px."""
    from matplotlib import colormaps  # imported on first use: only pictures need it

    values = np.asarray(grid, dtype=float)
    peak = values.max(initial=0.0)
    scaled = values / peak if peak > 0 else np.zeros_like(values)
    rgba = (colormaps[cmap](scaled[::-1]) * 255).astype(np.uint8)
    image = Image.fromarray(rgba)
    factor = -(-MIN_PIXELS // max(values.shape))
    if factor > 1:
        image = image.resize((values.shape[1] * factor, values.shape[0] * factor), Image.Resampling.NEAREST)
    out = io.BytesIO()
    image.save(out, format="PNG")
    return out.getvalue()


def png_response(grid: np.ndarray, *, cmap: str = "viridis") -> Response:
    return Response(grid_png(grid, cmap=cmap), media_type=PNG)
