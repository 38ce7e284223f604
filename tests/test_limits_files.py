"""Hostile .npz and HOA files (issue 12, class 1 and 8): declared sizes are never trusted.

A zip bomb, a ``.npy`` header declaring shape (10^11,), a non-array member, ``States:
1000000000`` with an empty body: each is a one-line ``FormatError`` found from the zip
directory, the array header or the body, before anything large is allocated.
"""

from __future__ import annotations

import io
import resource
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ltlshield.automata.hoa import read_hoa
from ltlshield.automata.limits import MAX_AUTOMATON_STATES
from ltlshield.errors import FormatError
from ltlshield.mdp.counts import counts_from_dict, load_counts, save_counts
from ltlshield.mdp.counts_npz import MAX_NPZ_BYTES

GOOD = {
    "format": "ltlshield.counts/1",
    "actions": ["go", "stay"],
    "states": ["a", "b"],
    "initial": "a",
    "labels": {"b": ["bomb"]},
    "counts": {"a": {"go": {"b": 3, "a": 1}}},
}


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {i.filename: z.read(i) for i in z.infolist()}


def _write_zip(path: Path, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)


@pytest.fixture()
def good_npz(tmp_path: Path) -> Path:
    path = tmp_path / "c.npz"
    save_counts(counts_from_dict(GOOD), path)
    return path


def test_zip_bomb_is_refused_from_the_zip_directory(good_npz: Path, tmp_path: Path) -> None:
    """A few-MB archive whose member expands beyond the limit: refused before decompressing."""
    members = _members(good_npz)
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name, data in members.items():
            if name != "count.npy":
                z.writestr(name, data)
        with z.open("count.npy", "w", force_zip64=True) as out:
            zeros = bytes(1 << 20)
            for _ in range(MAX_NPZ_BYTES // len(zeros) + 8):
                out.write(zeros)
    assert bomb.stat().st_size < 5 * 2**20
    before, start = _rss_mb(), time.perf_counter()
    with pytest.raises(FormatError, match=r"bomb\.npz: the archive expands to \d+ bytes, more"):
        load_counts(bomb)
    assert time.perf_counter() - start < 1.0 and _rss_mb() - before < 50


def test_npy_header_declaring_a_huge_shape_is_refused(good_npz: Path, tmp_path: Path) -> None:
    """A header declaring shape (10^11,) over a few bytes used to allocate 5.7 GB."""
    members = _members(good_npz)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<i8", "fortran_order": False, "shape": (10**11,)}
    )
    members["count.npy"] = header.getvalue() + bytes(64)
    path = tmp_path / "shape.npz"
    _write_zip(path, members)
    before = _rss_mb()
    with pytest.raises(FormatError, match=r"\$\.count: the header declares shape \(100000000000,"):
        load_counts(path)
    assert _rss_mb() - before < 50


@pytest.mark.parametrize(
    ("name", "data", "message"),
    [
        ("notes.txt", b"hello", r"member 'notes.txt' is not a numpy array"),
        ("count.npy", b"hello, not an array", r"\$\.count: not a numpy array"),
        ("sub/", b"", r"member 'sub/' is not a numpy array"),
    ],
)
def test_non_array_members_are_format_errors(
    good_npz: Path, tmp_path: Path, name: str, data: bytes, message: str
) -> None:
    members = _members(good_npz)
    members[name] = data
    path = tmp_path / "odd.npz"
    _write_zip(path, members)
    with pytest.raises(FormatError, match=message):
        load_counts(path)


def test_object_arrays_are_refused_without_unpickling(good_npz: Path, tmp_path: Path) -> None:
    members = _members(good_npz)
    buf = io.BytesIO()
    np.save(buf, np.array([{"x": 1}], dtype=object), allow_pickle=True)
    members["states.npy"] = buf.getvalue()
    path = tmp_path / "obj.npz"
    _write_zip(path, members)
    with pytest.raises(FormatError, match=r"\$\.states: unsupported array type '\|O'"):
        load_counts(path)


def test_valid_archives_still_load(good_npz: Path) -> None:
    c = load_counts(good_npz)
    assert c.states == ("a", "b") and c.count.tolist() == [1, 3]


HOA_HEAD = 'HOA: v1\nStates: {n}\nStart: 0\nAP: 1 "a"\nAcceptance: 0 t\n--BODY--\n'


@pytest.mark.parametrize("declared", [10**7, 10**9, MAX_AUTOMATON_STATES + 1])
def test_hoa_declared_states_must_be_backed_by_the_body(declared: int) -> None:
    """``States: 1000000000`` and an empty body used to allocate until MemoryError."""
    before, start = _rss_mb(), time.perf_counter()
    with pytest.raises(FormatError, match=r"x\.hoa: States: .*\d+ states"):
        read_hoa(HOA_HEAD.format(n=declared) + "--END--\n", "x.hoa")
    with pytest.raises(FormatError, match=r"x\.hoa: States: "):
        # no States: header, but an edge to a huge state number
        head = HOA_HEAD.replace("States: {n}\n", "")
        read_hoa(head + f"State: 0\n[0] {declared - 1}\n--END--\n", "x.hoa")
    assert time.perf_counter() - start < 1.0 and _rss_mb() - before < 50


def test_hoa_small_declarations_still_load() -> None:
    aut = read_hoa(HOA_HEAD.format(n=2) + "State: 0\n[0] 1\nState: 1\n[t] 1\n--END--\n")
    assert aut.n_states == 2


def test_huge_maps_are_refused_before_building_cells(tmp_path: Path, capsys) -> None:
    """A 10^8-cell map was a MemoryError; a 2000x2000 one hung ``export-mdp`` for minutes."""
    from ltlshield.cli import main
    from ltlshield.envs.gridmap import MAX_MAP_BYTES, MAX_MAP_CELLS, load_map

    side = 2000
    row = " ".join("." * side)
    path = tmp_path / "big.map"
    path.write_text("grid:\n" + "S P" + row[3:] + "\n" + "\n".join([row] * (side - 1)) + "\n")
    start = time.perf_counter()
    assert main(["gridworld", "export-mdp", "--map", str(path), "-o", str(tmp_path / "c.npz")]) == 2
    err = capsys.readouterr().err
    assert f"more than {MAX_MAP_CELLS} cells" in err and "big.map:" in err
    one_line = tmp_path / "line.map"  # one row of 10^7 cells
    one_line.write_text("grid:\nS P" + "." * 10**7 + "\n")
    with pytest.raises(FormatError, match=r"line\.map:2:1: the grid has more than"):
        load_map(one_line)
    sparse = tmp_path / "sparse.map"  # 10^8 bytes, never read beyond the limit
    with open(sparse, "wb") as handle:
        handle.truncate(10**8)
    before = _rss_mb()
    with pytest.raises(FormatError, match=f"larger than {MAX_MAP_BYTES} bytes"):
        load_map(sparse)
    assert time.perf_counter() - start < 5.0 and _rss_mb() - before < 100


@pytest.mark.parametrize("parity", [False, True])
def test_hoa_many_implicit_edges_read_in_linear_time(parity: bool) -> None:
    """12 propositions, 4096 implicit-label edges per state: 26.5 s before (pairwise unions)."""
    n = 12
    head = HOA_HEAD.format(n=2).replace(
        'AP: 1 "a"', f"AP: {n} " + " ".join(f'"p{i}"' for i in range(n))
    )
    dst = [bin(k).count("1") % 2 if parity else k % 2 for k in range(1 << n)]
    body = "State: 0\n" + "\n".join(map(str, dst)) + "\nState: 1\n" + "0\n" * (1 << n)
    start = time.perf_counter()
    aut = read_hoa(head + body + "--END--\n")
    assert aut.n_states == 2 and time.perf_counter() - start < 5.0
    if not parity:
        assert [len(e.guard) for e in aut.edges] == [1, 1, 1]  # merged to p0 / !p0 / true
