"""Uploaded ``.npy`` and ``.npz`` files, checked before anything is allocated.

An array's header (:mod:`numpy.lib.format`) is read first and its dtype, shape and size
checked against the caller's limits and against the bytes actually sent; an ``.npz``'s
members are checked by their declared sizes in the zip directory before one is inflated,
and each member's header before its data. Only then is the array read, by exactly the
number of bytes its header claims. Object dtypes (pickles) are never loaded. Every refusal
is an :class:`~mission_service.service.errors.InputError` that names the problem.

Example
-------
>>> import io, numpy as np
>>> buffer = io.BytesIO(); np.save(buffer, np.ones((2, 3)))
>>> read_npy(buffer.getvalue(), ("body", "file"), ArrayLimits(((1, 10), (1, 10)), max_cells=100)).shape
(2, 3)
"""

from __future__ import annotations

import io
import math
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import IO

import numpy as np
from numpy.lib import format as npy_format

from mission_service.service.errors import InputError

NUMERIC_KINDS = frozenset("biuf")
"""dtype kinds accepted: booleans, signed and unsigned integers, floats."""
MAX_HEADER_BYTES = 10_000
"""Longest .npy header read, bytes (numpy's own default)."""
ZIP_MAGIC = b"PK\x03\x04"


@dataclass(frozen=True)
class ArrayLimits:
    """What an array may be: one (low, high) inclusive bound of its length per dimension, at
    most ``max_cells`` elements in all; ``layout`` names the dimensions for errors ("(ny, nx)")."""

    bounds: tuple[tuple[int, int], ...]
    max_cells: int
    layout: str = ""


@dataclass(frozen=True)
class _Header:
    shape: tuple[int, ...]
    fortran: bool
    dtype: np.dtype
    offset: int

    @property
    def cells(self) -> int:
        return math.prod(self.shape)

    @property
    def data_bytes(self) -> int:
        return self.cells * self.dtype.itemsize


def _read_header(stream: IO[bytes], loc: Sequence[str | int], what: str) -> _Header:
    """The .npy header at the start of ``stream`` (left just past it); refuses object dtypes."""
    try:
        version = npy_format.read_magic(stream)
        if version == (1, 0):
            shape, fortran, dtype = npy_format.read_array_header_1_0(stream, max_header_size=MAX_HEADER_BYTES)
        elif version == (2, 0):
            shape, fortran, dtype = npy_format.read_array_header_2_0(stream, max_header_size=MAX_HEADER_BYTES)
        else:
            raise InputError(loc, f"{what}: .npy format version {version} is not supported (1.0 or 2.0)")
    except InputError:
        raise
    except (ValueError, OSError, EOFError, SyntaxError, TypeError) as exc:
        raise InputError(loc, f"{what}: not a readable .npy header ({exc})") from None
    if dtype.hasobject:
        raise InputError(loc, f"{what}: object arrays (pickles) are refused, got dtype {dtype}")
    if dtype.kind not in NUMERIC_KINDS or dtype.fields is not None or dtype.subdtype is not None:
        raise InputError(loc, f"{what}: the array must be numeric (bool, int or float), got dtype {dtype}")
    return _Header(tuple(int(n) for n in shape), bool(fortran), dtype, stream.tell())


def _check(header: _Header, limits: ArrayLimits, available: int, loc: Sequence[str | int], what: str) -> None:
    """Refuse a header whose shape breaks ``limits`` or whose data is not the ``available`` bytes."""
    shape = list(header.shape)
    if header.cells > limits.max_cells:
        raise InputError(
            loc, f"{what}: shape {shape} holds {header.cells} cells, more than the {limits.max_cells} allowed"
        )
    if len(shape) != len(limits.bounds) or not all(
        low <= n <= high for n, (low, high) in zip(shape, limits.bounds, strict=True)
    ):
        wanted = " x ".join(f"{low}..{high}" if low != high else str(low) for low, high in limits.bounds)
        layout = f"{limits.layout}: " if limits.layout else ""
        raise InputError(loc, f"{what}: shape {shape} must be {layout}{wanted}")
    if available < header.data_bytes:
        raise InputError(
            loc, f"{what}: truncated: shape {shape} of {header.dtype} needs {header.data_bytes} bytes, {available} sent"
        )
    if available > header.data_bytes:
        raise InputError(
            loc, f"{what}: {available - header.data_bytes} bytes follow the {header.data_bytes} bytes of the array"
        )


def _array(data: bytes, header: _Header) -> np.ndarray:
    """The array of ``header`` from ``data`` (its bytes from ``header.offset``), as a fresh copy."""
    flat = np.frombuffer(data, dtype=header.dtype, count=header.cells, offset=header.offset)
    return flat.reshape(header.shape, order="F" if header.fortran else "C").copy()


def read_npy(data: bytes, loc: Sequence[str | int], limits: ArrayLimits) -> np.ndarray:
    """The array of an ``.npy`` file's bytes ``data``, checked first (see the module docstring).

    Parameters
    ----------
    data : the file as sent.
    loc : the input it came from, for errors (``("body", "file")``).
    limits : what the array may be.
    """
    if data.startswith(ZIP_MAGIC):
        raise InputError(loc, "the file: an .npz archive, not a single .npy array")
    stream = io.BytesIO(data)
    header = _read_header(stream, loc, "the file")
    _check(header, limits, len(data) - header.offset, loc, "the file")
    return _array(data, header)


def read_npz(
    data: bytes,
    loc: Sequence[str | int],
    members: Mapping[str, ArrayLimits],
    *,
    max_bytes: int,
    required: Sequence[str] = (),
) -> dict[str, np.ndarray]:
    """The arrays ``members`` (name -> limits) of an ``.npz`` file's bytes ``data``, checked first.

    The archive's members together may unpack to at most ``max_bytes`` (as their sizes in the
    zip directory declare: a zip bomb is refused unopened); each wanted member must be a
    valid .npy within its limits, whose header accounts for exactly its declared size. Members
    not in ``members`` are not read. ``required`` names the members that must be there.
    """
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise InputError(loc, f"not a readable .npz file ({exc})") from None
    with archive:
        infos = {info.filename.removesuffix(".npy"): info for info in archive.infolist()}
        declared = sum(info.file_size for info in archive.infolist())
        if declared > max_bytes:
            raise InputError(loc, f"the .npz unpacks to {declared} bytes, more than the {max_bytes} allowed")
        missing = [name for name in required if name not in infos]
        if missing:
            raise InputError(loc, f"the .npz lacks {', '.join(missing)}")
        arrays = {}
        for name, limits in members.items():
            if name in infos:
                arrays[name] = _member(archive, infos[name], limits, loc, name)
        return arrays


def _member(
    archive: zipfile.ZipFile, info: zipfile.ZipInfo, limits: ArrayLimits, loc: Sequence[str | int], name: str
) -> np.ndarray:
    """One member's array: its header checked against ``limits`` and its declared size, then its data."""
    try:
        with archive.open(info) as stream:
            header = _read_header(stream, loc, name)
            _check(header, limits, info.file_size - header.offset, loc, name)
            body = stream.read(header.data_bytes)
            if len(body) != header.data_bytes:
                raise InputError(loc, f"{name}: truncated: {len(body)} of {header.data_bytes} bytes")
            stream.read(1)  # at the end: lets the archive check the member's CRC
    except InputError:
        raise
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, NotImplementedError, RuntimeError) as exc:
        raise InputError(loc, f"{name}: not a readable .npz member ({exc})") from None
    return _array(body, _Header(header.shape, header.fortran, header.dtype, 0))
