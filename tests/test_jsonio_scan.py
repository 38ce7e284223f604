"""The compiled counts.json table scan (ltlshield/_jsonio.c ``scan_counts``/``table_end``):
taken on valid files, the same ``Counts`` as the numpy scan and the exact path, and on
hostile files (truncated, bytes flipped, huge numbers and names, deep nesting, non-ASCII,
duplicate keys at every level) the same error as without it -- never a crash."""

from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from jsonio_cases import mutated
from test_mdp_counts import GOOD, _same

import ltlshield.mdp.counts_json as counts_json
import ltlshield.mdp.counts_scan as counts_scan
from ltlshield.errors import FormatError
from ltlshield.jsonio import compiled, disabled
from ltlshield.mdp.counts import load_counts
from ltlshield.mdp.counts_value import MAX_COUNT

native = compiled()
pytestmark = pytest.mark.skipif(native is None, reason="ltlshield._jsonio is not built")


def grid_doc(n: int = 12) -> dict[str, Any]:
    """A counts document of an n x n grid (4 successors per action, labels on some cells)."""
    states = [f"{x},{y}" for y in range(n) for x in range(n)] + ["pit"]
    actions = ["right", "down", "left", "up"]
    moves = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    table: dict[str, Any] = {}
    for y in range(n):
        for x in range(n):
            per: dict[str, Any] = {}
            for a, (dx, dy) in zip(actions, moves, strict=True):
                t = f"{min(max(x + dx, 0), n - 1)},{min(max(y + dy, 0), n - 1)}"
                succ = {f"{x},{y}": 90, t: 890, "pit": 20}
                per[a] = succ
            table[f"{x},{y}"] = per
    return {
        "format": "ltlshield.counts/1",
        "actions": actions,
        "states": states,
        "initial": "0,0",
        "labels": {"pit": ["crash"], "3,3": ["hazard"]},
        "counts": table,
    }


def outcome(data: bytes, tmp_path: Path) -> Any:
    """load_counts of the bytes (the scan on for any size): Counts or the FormatError text."""
    p = tmp_path / "c.json"
    p.write_bytes(data)
    try:
        return load_counts(p)
    except FormatError as err:
        return str(err)


def same_outcome(data: bytes, tmp_path: Path) -> Any:
    """The outcome with the compiled scan and without it (numpy scan, then the general
    reader), asserted equal."""
    got = outcome(data, tmp_path)
    with disabled():
        want = outcome(data, tmp_path)
    if isinstance(want, str) or isinstance(got, str):
        assert got == want
    else:
        _same(got, want)
    return got


@pytest.fixture(autouse=True)
def scan_small_files(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(counts_json, "SCAN_MIN_BYTES", 0)


def test_compiled_scan_is_taken_and_equals_numpy(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for indent in (None, 1, 4):
        data = json.dumps(grid_doc(), indent=indent).encode()
        with disabled():
            want = counts_json.scanned_counts(data)
        assert want is not None

        def refuse(*args: object) -> None:
            raise AssertionError("the numpy scan ran")

        monkeypatch.setattr(counts_scan, "locate_table", refuse)
        monkeypatch.setattr(counts_scan, "read_table", refuse)
        got = counts_json.scanned_counts(data)
        monkeypatch.undo()
        monkeypatch.setattr(counts_json, "SCAN_MIN_BYTES", 0)
        assert got is not None
        _same(got, want)
        assert got.row.dtype == np.int64 and got.succ.dtype == np.int32
        assert got.count.dtype == np.int64


def test_names_after_the_table_and_unordered_entries(tmp_path: Path) -> None:
    """States listed after the table (its end found by table_end, then scanned), entries out
    of order and zero counts (canonical_coo sorts and drops them as before)."""
    doc = grid_doc(5)
    table = doc.pop("counts")
    first = next(iter(table))
    table[first] = dict(reversed(list(table[first].items())))
    table[first]["down"] = {"pit": 3, "0,0": 0, "1,0": 5}
    moved = {"format": doc["format"], "counts": table, **doc}
    data = json.dumps(moved, indent=1).encode()
    got = same_outcome(data, tmp_path)
    assert not isinstance(got, str)
    assert counts_json.scanned_counts(data) is not None
    data = json.dumps({**doc, "counts": table}).encode()
    assert not isinstance(same_outcome(data, tmp_path), str)


def test_what_follows_the_table_decides_whether_the_head_is_the_document(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Only JSON whitespace and "}" after the table: the head's parse is the document (one
    orjson parse, not two); anything else (a key, a form feed, junk) parses the skeleton or
    fails, with the same outcome as without the scan."""
    base = json.dumps(grid_doc(5), indent=1).encode()
    import orjson

    loads: list[int] = []
    monkeypatch.setattr(orjson, "loads", lambda b: loads.append(len(b)) or json.loads(b))
    assert counts_json.scanned_counts(base) is not None
    assert len(loads) == 1  # the head only
    monkeypatch.undo()
    monkeypatch.setattr(counts_json, "SCAN_MIN_BYTES", 0)
    tails = [b"\n}\n", b"}", b" \t\r\n} \n", b"\x0c}", b"}\x0c", b"} }", b"}x", b"", b"]"]
    for tail in tails:
        data = base[: base.rindex(b"}")] + tail
        got = same_outcome(data, tmp_path)
        assert isinstance(got, str) == (tail.strip(b" \t\r\n") != b"}"), tail
    moved = json.dumps({**grid_doc(5), "prior": {}, "meta": {"a": 1}}, indent=1).encode()
    assert not isinstance(same_outcome(moved, tmp_path), str)


def test_long_and_non_ascii_names(tmp_path: Path) -> None:
    states = ["é" * 40, "日本" * 30, "x" * 300, "a b", "go"]
    doc = {
        "format": "ltlshield.counts/1",
        "actions": ["go", "ü"],
        "states": states,
        "initial": states[0],
        "counts": {s: {"go": {t: i + 1 for i, t in enumerate(states)}, "ü": {s: 2}}
                   for s in states},
    }  # fmt: skip
    for ascii_only in (True, False):
        data = json.dumps(doc, ensure_ascii=ascii_only).encode()
        got = same_outcome(data, tmp_path)
        assert not isinstance(got, str)
        assert (counts_json.scanned_counts(data) is None) == ascii_only  # (escapes: \\u)


def hostile(base: bytes) -> list[bytes]:
    """Hand-made hostile edits of a valid file."""
    start = base.index(b'"counts"')
    key = base.index(b'"1,0"', start)
    out = [base[:k] for k in (start + 12, start + 40, len(base) // 2, len(base) - 1)]
    out += [
        base.replace(b": 890", b": 1" + b"0" * 400, 1),  # a huge number
        base.replace(b": 890", b": " + str(MAX_COUNT + 1).encode(), 1),
        base.replace(b": 890", b": 1e400", 1),
        base.replace(b": 890", b": -0", 1),
        base[:key] + b'"' + b"z" * 100_000 + b'"' + base[key + 5 :],  # a huge name
        base[:key] + b'"1,\xff"' + base[key + 5 :],  # invalid UTF-8
        base[:key] + b'"1,\xc3\xa9"' + base[key + 5 :],  # an unknown non-ASCII name
        base[:key] + b'"1,\x01"' + base[key + 5 :],  # a control character
        base[:key] + b'"1,\\u0030"' + base[key + 5 :],  # an escape
        base.replace(b'"counts": {', b'"counts": {"0,0": ' + b'{"a": ' * 5000, 1),  # deep
        base.replace(b'"counts": {', b'"counts": ' + b"[" * 100_000, 1),
        base.replace(b'"counts": {', b'"counts": {"0,0": {"right": {"0,0": 1}}, ', 1),  # dup
        base.replace(b'"right": {', b'"right": {"pit": 1, ', 1),  # duplicate successor
        base.replace(b'"down": {', b'"right": {', 1),  # duplicate action
        base.replace(b'"counts": {', b'"counts": {}, "x": {', 1),
        base + b"}",
        base.rstrip() + b" x",
        base.replace(b'"counts"', b'"counts"', 1).replace(b"{", b"{\x00", 1),
    ]
    return out


def test_hostile_files_give_the_same_error(tmp_path: Path) -> None:
    base = json.dumps(grid_doc(6), indent=1).encode()
    for data in hostile(base):
        same_outcome(data, tmp_path)


def test_random_mutations_give_the_same_outcome(tmp_path: Path) -> None:
    """Flips, inserts, deletes and cuts of structural bytes (the thorough run: the fuzz
    script in the docs, 5000+ inputs under MALLOC_CHECK_)."""
    rng = random.Random(14)
    base = json.dumps(grid_doc(4), indent=1).encode()
    start = base.index(b'"counts"')
    alphabet = b'{}[]:,"0123456789 \n-.e\\\x00\xff\xc3'
    for _ in range(150):
        same_outcome(mutated(base, start, rng, alphabet), tmp_path)


def _scan_args(doc: dict[str, Any], room: int) -> tuple[bytes, int, Any, Any]:
    """``doc``'s bytes, its table's start, its (states, actions) and outputs of ``room``."""
    data = json.dumps(doc).encode()
    start = counts_scan.find_table(data)
    assert start is not None
    names = (tuple(doc["states"]), tuple(doc["actions"]))
    return data, start, names, (np.empty(room, np.int64), np.empty(room, np.int32),
                                np.empty(room, np.int64))  # fmt: skip


def test_kernel_arguments_are_checked() -> None:
    assert native is not None
    data, start, names, out = _scan_args(GOOD, 64)
    got = native.scan_counts(data, start, *names, MAX_COUNT, *out)
    assert got is not None and got[1] == native.table_end(data, start)
    for bad_start in (-1, len(data), 1 << 40, 0):
        assert native.scan_counts(data, bad_start, *names, MAX_COUNT, *out) is None
        assert native.table_end(data, bad_start) == -1 or bad_start == 0
    small = (np.empty(1, np.int64), np.empty(1, np.int32), np.empty(1, np.int64))
    assert native.scan_counts(data, start, *names, MAX_COUNT, *small) is None
    for states in (list(names[0]), ("a", 3), ("\ud800",), (), ("a", "a"), ("",)):
        assert native.scan_counts(data, start, states, names[1], MAX_COUNT, *out) is None
    with pytest.raises(TypeError):
        native.scan_counts(data, start, *names, MAX_COUNT, out[1], out[1], out[2])
    with pytest.raises(TypeError):
        native.scan_counts(data, start, *names, MAX_COUNT, out[0], out[0].astype(float), out[2])
    with pytest.raises(TypeError):
        native.scan_counts("text", start, *names, MAX_COUNT, *out)
    assert native.scan_counts(data, start, *names, 0, *out) is None  # counts above max_count


def test_cli_error_is_one_line_exit_2_either_way(tmp_path: Path) -> None:
    """A bad big file through ``ltlshield synth``: exit 2, one line, the same with the
    compiled scan and with LTLSHIELD_NO_KERNELS=1."""
    doc = grid_doc(80)  # > 1 MiB indented: the scan runs
    data = json.dumps(doc, indent=1).encode()
    assert len(data) >= counts_json.SCAN_MIN_BYTES or len(data) > 1 << 20
    at = data.rindex(b'"pit"')
    bad = tmp_path / "bad.json"
    bad.write_bytes(data[:at] + b'"pot"' + data[at + 5 :])
    spec = tmp_path / "s.ltl"
    spec.write_text("state crash\nsafety s: G !crash\n", encoding="utf-8")
    errors = []
    for env in ({}, {"LTLSHIELD_NO_KERNELS": "1"}):
        import os

        res = subprocess.run(
            [sys.executable, "-m", "ltlshield.cli", "synth", str(spec), "--mdp", str(bad),
             "-o", str(tmp_path / "o.json"), "-q"],
            capture_output=True, text=True, env={**os.environ, **env},
        )  # fmt: skip
        assert res.returncode == 2, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr
        errors.append(res.stderr)
    assert errors[0] == errors[1]
    assert "pot" in errors[0]


def test_name_indices() -> None:
    assert native is not None
    assert native.name_indices(("a", "bé", "c" * 20), ["c" * 20, "a", "x", 3, "", "bé"]) == [
        2, 0, -1, -1, -1, 1,
    ]  # fmt: skip
    for names in (["a"], ("a", "a"), ("",), (), ("a", 1), ("\ud800",)):
        assert native.name_indices(names, ["a"]) is None
    with pytest.raises(TypeError):
        native.name_indices(("a",), 5)


def test_scan_counts_finds_the_keys_from_its_own_hash_table() -> None:
    """``scan_counts(..., keys)``: the same scan plus ``name_indices(states, keys)`` as a
    fourth item (from the states' hash table the scan built); None or a rejected table as
    without keys; keys that are not a sequence are a TypeError."""
    assert native is not None
    data, start, names, out = _scan_args(grid_doc(5), 4096)
    plain = native.scan_counts(data, start, *names, MAX_COUNT, *out)
    entries = [a.copy() for a in out]
    for keys in (["0,0", "pit", "3,3"], ["x", 3, None, "", "4,4", "pit"], [], ("pit",)):
        got = native.scan_counts(data, start, *names, MAX_COUNT, *out, keys)
        assert got[:3] == plain and got[3] == native.name_indices(names[0], keys)
        assert all((a == b).all() for a, b in zip(out, entries, strict=True))
    assert native.scan_counts(data, start, *names, MAX_COUNT, *out, None) == plain
    assert native.scan_counts(data, start, *names, 0, *out, ["pit"]) is None
    assert native.scan_counts(data, start, ("a", "a"), names[1], MAX_COUNT, *out, ["a"]) is None
    with pytest.raises(TypeError):
        native.scan_counts(data, start, *names, MAX_COUNT, *out, 5)


@pytest.mark.parametrize(
    "change",
    [{}, {"initial": "4,4"}, {"initial": 3}, {"initial": "nowhere"}, {"labels": {"zz": ["crash"]}},
     {"labels": []}, {"labels": {"pit": ["crash"], "4,4": ["hazard"], "0,0": []}}],
)  # fmt: skip
def test_counts_json_names_looked_up_once(
    tmp_path: Path, change: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Reading counts.json, the initial state and the labels' states are found by the table
    scan itself (``CompiledTable.found``; ``name_indices`` is not called again): the same
    Counts, or the same message, as without the compiled scan."""
    doc = {**grid_doc(5), **change}
    data = json.dumps(doc, indent=1).encode()
    start = counts_scan.find_table(data)
    assert start is not None
    table = counts_json._located(data, start)
    assert isinstance(table, counts_json.CompiledTable)
    if isinstance(doc["labels"], dict):
        keys = [doc["initial"], *doc["labels"]]
        assert native is not None and table.names is not None
        assert table.found == (keys, native.name_indices(table.names[0], keys))
        want = counts_json._scanned_index(doc, table)

        class NoLookups:  # the compiled module without name_indices
            def __getattr__(self, name: str) -> Any:
                assert name != "name_indices"
                return getattr(native, name)

        monkeypatch.setattr(counts_json, "compiled", NoLookups)
        assert counts_json._scanned_index(doc, table) == want
        monkeypatch.undo()
        monkeypatch.setattr(counts_json, "SCAN_MIN_BYTES", 0)
    else:
        assert table.found is None
    same_outcome(data, tmp_path)
