"""Hostile array uploads over HTTP: headers that lie about their size, zip bombs, truncated files,
pickles. Each gets a 422 naming the problem before anything is allocated, and the stored map or
forecast is as it was; a pickle is never unpickled (it would create a file if it were)."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest

SPEC = {"extent": [20.0, 10.0], "shape": [10, 20], "starts": [[1.0, 1.0]], "background": 1.0}


class _Opens:
    """Unpickled, this opens (creates) ``path``: the proof that a pickle was loaded."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (str(self.path), "w"))


def _header(shape: tuple[int, ...], descr: str = "<f8", *, version: tuple[int, int] = (1, 0)) -> bytes:
    """An .npy magic string and header claiming ``shape`` of ``descr``, with no data."""
    buffer = io.BytesIO()
    header = {"descr": descr, "fortran_order": False, "shape": shape}
    if version == (1, 0):
        np.lib.format.write_array_header_1_0(buffer, header)
    else:
        np.lib.format.write_array_header_2_0(buffer, header)
    return buffer.getvalue()


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=True)
    return buffer.getvalue()


def _zip(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(f"{name}.npy", data)
    return buffer.getvalue()


@pytest.fixture
def space(api) -> str:
    """A scenario whose map is 1 everywhere, with a two-frame forecast."""
    sid = api.post("/scenarios", json=SPEC).json()["id"]
    good = _zip({"density": _npy(np.full((2, 10, 20), 0.5)), "times": _npy(np.array([0.0, 10.0]))})
    assert api.put(f"/scenarios/{sid}/forecast", files={"file": ("f.npz", good)}).status_code == 200
    return sid


def _stored(api, sid: str) -> dict:
    """What a refused upload must leave as it was: the map, the forecast and its frames."""
    return {
        "map": api.get(f"/scenarios/{sid}/map").json(),
        "forecast": {k: v for k, v in api.get(f"/scenarios/{sid}/forecast").json().items() if k != "updated_at"},
        "frames": [api.get(f"/scenarios/{sid}/forecast/frame", params={"t": t}).json()["values"] for t in (0, 10)],
    }


def _refused(response, *fragments: str) -> str:
    """The message of a 422 about the uploaded file; checks that it names each of ``fragments``."""
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == "application/problem+json" and len(response.content) < 4096
    error = response.json()["errors"][0]
    assert error["loc"] == ["body", "file"]
    for fragment in fragments:
        assert fragment in error["msg"], (fragment, error["msg"])
    return error["msg"]


def test_a_192_byte_npy_claiming_4e12_cells_is_refused(api, space):
    data = _header((4_000_000_000_000,)) + bytes(64)
    assert len(data) == 192
    before = _stored(api, space)
    response = api.put(f"/scenarios/{space}/map/file", files={"file": ("v.npy", data)})
    _refused(response, "[4000000000000]", "4000000000000 cells", "more than")
    assert _stored(api, space) == before


@pytest.mark.parametrize(
    ("data", "fragments"),
    [
        (_header((10, 20)) + bytes(64), ("truncated", "1600 bytes", "64 sent")),
        (_npy(np.ones((10, 20)))[:-100], ("truncated", "1500 sent")),
        (_npy(np.ones((10, 20))) + b"junk", ("4 bytes follow",)),
        (_header((200_000, 200_000)) + bytes(64), ("40000000000 cells",)),
        (_header((10, 20, 1)) + bytes(1600), ("[10, 20, 1]", "(ny, nx)")),
        (_header((10, 20), "<c16") + bytes(3200), ("numeric", "complex128")),
        (_header((10, 20), "<U4") + bytes(800), ("numeric",)),
        (_header((20, 10), version=(2, 0)) + bytes(1600), ("differs from the scenario's",)),  # read, then shape
        (b"\x93NUMPY\x03\x00" + bytes(20), ("version (3, 0)",)),
        (b"\x93NUMPY\x01\x00\xff\xff{'descr': ", ("not a readable .npy header",)),
        (b"", ("not a readable .npy header",)),
    ],
)
def test_npy_headers_that_lie_or_break_the_limits_are_refused(api, space, data, fragments):
    before = _stored(api, space)
    _refused(api.put(f"/scenarios/{space}/map/file", files={"file": ("v.npy", data)}), *fragments)
    assert _stored(api, space) == before


def test_an_object_npy_is_refused_unpickled(api, space, tmp_path):
    marker = tmp_path / "unpickled"
    data = _npy(np.array([_Opens(marker)] * 200, dtype=object).reshape(10, 20))
    assert b"open" in data and str(marker).encode() in data  # a pickle that would create the marker
    before = _stored(api, space)
    _refused(api.put(f"/scenarios/{space}/map/file", files={"file": ("v.npy", data)}), "object", "pickles")
    assert not marker.exists() and _stored(api, space) == before


@pytest.mark.parametrize("layout", ["fortran", "big-endian", "int16", "bool", "version 2.0"])
def test_honest_npy_layouts_still_load(api, space, layout):
    grid = np.arange(200, dtype=float).reshape(10, 20)
    array = {
        "fortran": np.asfortranarray(grid),
        "big-endian": grid.astype(">f8"),
        "int16": grid.astype(np.int16),
        "bool": grid % 2 == 0,
        "version 2.0": grid,
    }[layout]
    data = _npy(array)
    if layout == "version 2.0":
        data = _header((10, 20), version=(2, 0)) + grid.tobytes()
    response = api.put(f"/scenarios/{space}/map/file", files={"file": ("v.npy", data)})
    assert response.status_code == 200, response.text
    values = np.array(api.get(f"/scenarios/{space}/map").json()["values"]).reshape(10, 20)
    np.testing.assert_array_equal(values, np.asarray(array, dtype=float))


def test_an_npz_whose_density_claims_100000_frames_of_256x256_is_refused(api, space):
    data = _zip({"density": _header((100_000, 256, 256)) + bytes(64), "times": _npy(np.arange(3.0))})
    before = _stored(api, space)
    response = api.put(f"/scenarios/{space}/forecast", files={"file": ("f.npz", data)})
    _refused(response, "density", "[100000, 256, 256]", "6553600000 cells")
    assert _stored(api, space) == before


def test_a_zip_bomb_is_refused_unopened(api, space):
    """A real one: 183 MB of float32 zeros deflated to about 180 kB, beyond the 161 MB limit."""
    buffer = io.BytesIO()
    with (
        zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive,
        archive.open("density.npy", "w", force_zip64=True) as member,
    ):
        member.write(_header((700, 256, 256), "<f4"))
        chunk, left = bytes(4 * 2**20), 700 * 256 * 256 * 4
        while left > 0:
            member.write(chunk[: min(left, len(chunk))])
            left -= len(chunk)
    data = buffer.getvalue()
    assert len(data) < 1_000_000
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        assert archive.getinfo("density.npy").file_size > 180_000_000
    before = _stored(api, space)
    response = api.put(f"/scenarios/{space}/forecast", files={"file": ("f.npz", data)})
    _refused(response, "unpacks to", "more than the 161000000 allowed")
    assert _stored(api, space) == before


@pytest.mark.parametrize(
    ("members", "fragments"),
    [
        ({"density": _header((2, 10, 20)) + bytes(10), "times": _npy(np.arange(2.0))}, ("density", "truncated")),
        ({"density": _npy(np.ones((2, 10, 20))), "times": _header((2,)) + bytes(3)}, ("times", "truncated")),
        ({"density": _npy(np.ones((2, 10, 20))), "times": _npy(np.ones((2, 2)))}, ("times", "(T,)")),
        ({"density": _npy(np.ones((1001, 2, 2))), "times": _npy(np.arange(2.0))}, ("density", "(T, ny, nx)")),
        (
            {"density": _npy(np.ones((2, 10, 20))), "times": _npy(np.arange(2.0)), "extent": _npy(np.ones(3))},
            ("extent",),
        ),
        ({"density": b"not an npy at all", "times": _npy(np.arange(2.0))}, ("density", "not a readable")),
    ],
)
def test_npz_members_that_lie_or_break_the_limits_are_refused(api, space, members, fragments):
    before = _stored(api, space)
    _refused(api.put(f"/scenarios/{space}/forecast", files={"file": ("f.npz", _zip(members))}), *fragments)
    assert _stored(api, space) == before


def test_a_truncated_npz_is_refused(api, space):
    data = _zip({"density": _npy(np.ones((2, 10, 20))), "times": _npy(np.arange(2.0))})
    before = _stored(api, space)
    _refused(
        api.put(f"/scenarios/{space}/forecast", files={"file": ("f.npz", data[: len(data) // 2])}),
        "not a readable .npz",
    )
    assert _stored(api, space) == before


def test_an_object_npz_is_refused_unpickled(api, space, tmp_path):
    marker = tmp_path / "unpickled"
    density = np.array([_Opens(marker)] * 400, dtype=object).reshape(2, 10, 20)
    data = _zip({"density": _npy(density), "times": _npy(np.arange(2.0))})
    before = _stored(api, space)
    _refused(api.put(f"/scenarios/{space}/forecast", files={"file": ("f.npz", data)}), "density", "pickles")
    assert not marker.exists() and _stored(api, space) == before


def test_a_corrupt_member_fails_its_crc_and_changes_nothing(api, space):
    """Deflated data altered after the header: the archive's CRC check refuses it."""
    density = np.random.default_rng(0).uniform(0, 1, (2, 10, 20))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        archive.writestr("density.npy", _npy(density))
        archive.writestr("times.npy", _npy(np.arange(2.0)))
    data = bytearray(buffer.getvalue())
    data[data.index(b"NUMPY") + 200] ^= 0xFF  # a byte of the density's data, stored uncompressed
    before = _stored(api, space)
    _refused(api.put(f"/scenarios/{space}/forecast", files={"file": ("f.npz", bytes(data))}), "density", "CRC")
    assert _stored(api, space) == before
