"""The counts.json table readers (counts_json.scanned_counts: the compiled scan of
ltlshield/_jsonio.c when it is built, and the numpy one of mdp/counts_scan): the same
``Counts`` as the exact per-value path on every file they accept, and None -- then the exact
message -- on every bad file, byte edits of the table included. Every test runs with each
reader (the module-scoped ``reader`` fixture)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jsonio_cases import each_path
from test_mdp_counts import BAD, GOOD, _mutate, _same

import ltlshield.mdp.counts_json as counts_json
import ltlshield.mdp.counts_scan as counts_scan
from ltlshield.errors import FormatError
from ltlshield.mdp.counts import Counts, counts_from_dict, load_counts, save_counts
from ltlshield.mdp.counts_json import parse_json_text, scanned_counts
from ltlshield.mdp.counts_value import MAX_COUNT
from ltlshield.mdp.generate import pit_grid_mdp


@pytest.fixture(scope="module", autouse=True, params=["compiled", "numpy"])
def reader(request: pytest.FixtureRequest) -> Any:
    """Which table reader ``scanned_counts`` uses: the compiled one or numpy's."""
    yield from each_path(request)


FORMATS: list[dict[str, Any]] = [
    {},
    {"indent": 1},
    {"indent": 4},
    {"separators": (",", ":")},
    {"indent": "\t", "separators": (",", ": ")},
]


def exact(data: bytes) -> Any:
    return counts_from_dict(parse_json_text(data.decode("utf-8-sig"), "c.json"), "c.json")


def exact_or_error(data: bytes) -> Any:
    try:
        return exact(data)
    except FormatError as err:
        return err


@pytest.mark.parametrize("fmt", FORMATS)
def test_good_file_is_scanned_in_every_layout(fmt: dict[str, Any]) -> None:
    data = json.dumps(GOOD, **fmt).encode()
    got = scanned_counts(data)
    assert got is not None
    _same(got, exact(data))
    assert got.succ.dtype == np.int32 and got.count.dtype == np.int64


@pytest.mark.parametrize(("block", "slice_bytes"), [(counts_scan.BLOCK, 1 << 18), (7, 5)])
def test_hard_grid_as_saved(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, block: int, slice_bytes: int
) -> None:
    """A file written by save_counts (indent 1), read through load_counts with the scan on
    (its keys read a block at a time, its bytes searched a slice at a time: the defaults,
    and 7 keys per block, 5 bytes per slice: strings cut by the slices' edges)."""
    monkeypatch.setattr(counts_scan, "BLOCK", block)
    monkeypatch.setattr(counts_scan, "SLICE_BYTES", slice_bytes)
    monkeypatch.setattr(counts_json, "SCAN_MIN_BYTES", 0)
    mdp = pit_grid_mdp(12, 12, seed=1)
    row = np.repeat(np.arange(mdp.n_states * mdp.n_actions), np.diff(mdp.row_ptr))
    count = np.maximum(1, np.round(mdp.prob * 1000)).astype(np.int64)
    empty = np.zeros(0, dtype=np.int64)
    big = Counts(
        mdp.states, mdp.actions, mdp.initial, mdp.label_sets, mdp.label_of,
        row, mdp.succ, count, empty, empty.astype(np.int32), np.zeros(0),
    )  # fmt: skip
    path = tmp_path / "grid.json"
    save_counts(big, path)
    data = path.read_bytes()
    got = scanned_counts(data)
    assert got is not None
    _same(got, exact(data))
    _same(load_counts(path), got)
    # an edit in the last key (the table's last successor, "pit") is refused as well
    at = data.rindex(b'"pit"')
    assert at > data.rindex(b'"counts"')
    assert scanned_counts(data[:at] + b'"pot"' + data[at + 5 :]) is None


@pytest.mark.parametrize(("path", "value", "fragment"), BAD)
def test_every_bad_file_gets_the_exact_message_with_the_scan_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, path: list[Any], value: Any, fragment: str
) -> None:
    monkeypatch.setattr(counts_json, "SCAN_MIN_BYTES", 0)
    data = json.dumps(_mutate(path, value), indent=1).encode()
    assert scanned_counts(data) is None
    p = tmp_path / "bad.json"
    p.write_bytes(data)
    with pytest.raises(FormatError) as info:
        load_counts(p)
    assert fragment in str(info.value)


GOOD_TABLE = '"counts": {"0,0": {"right": {"1,0": 9, "0,0": 1}, "down": {"0,1": 10}}}'
EDITS = [
    # (replacement of the table text, whether the exact path accepts it)
    ('"counts": {"0,0": {"right": {"1,0": 9, "0,0": 1,}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9 "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9, "0,0": 1} "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0"; 9, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 09, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": -9, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9.0, "0,0": 1}, "down": {"0,1": 10}}}', True),
    ('"counts": {"0,0": {"right": {"1,0": 9e0, "0,0": 1}, "down": {"0,1": 10}}}', True),
    ('"counts": {"0,0": {"right": {"1,0": 9x, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9, "0,0": null}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": [9], "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": "9", "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9, "0,0": 1}}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9, "0,0": 1}, "down": {"0,1": 10}}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9, "1,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9}, "right": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9}}, "0,0": {"down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,": 9, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0 ": 9, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,00": 9, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"righ": {"1,0": 9, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"0,0": {"1,0": 9, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"right": {"right": {"1,0": 9, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9, "0,0": 1}, "down": {}}}', True),
    ('"counts": {"0,0": {"right": {"1,0": 9, "0,0": 1}, "down": {"0,1": {"x": 1}}}}', False),
    ('"counts": {"0,0": {"right": {"1,0" : 9, "0,0": 1}, "down": {"0,1": 10}}}', True),
    ('"counts": {"0,0": {"right": {"1,0":  9, "0,0": 1}, "down": {"0,1": 10}}}', True),
    ('"counts": {"0,0": {"right": {"1,0":\n9 , "0,0": 1}, "down": {"0,1": 10}}}', True),
    ('"counts": {"0,0": {"right": {"1,0": 9\u000b, "0,0": 1}, "down": {"0,1": 10}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9, "0,0": 1}, "down": {"0,1": 10}},}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9, "0,0": 1}, "down": {"0,1": 10}}, 3}', False),
    ('"counts": {"0,0": {"right": {"1,0": 9, "0,0": 1}, "down": {"0,1": 100}}}', True),
    ('"counts": {"0,0": {"right": {"1,0": 123456789012345, "0,0": 1}}}', True),
    ('"counts": {"0,0": {"right": {"1,0": 12345678, "0,0": 1}}}', True),
    ('"counts": {"0,0": {"right": {"1,0": 1234567890123456, "0,0": 1}}}', True),
    ('"counts": {"0,0": {"right": {"1,0": ' + str(MAX_COUNT + 1) + ', "0,0": 1}}}', False),
    ('"counts": {"0,0": {"right": {"1,0": 0, "0,0": 1}}}', True),
    ('"counts": {}', True),
    ('"counts": {"0,0": {}}', True),
    ('"meta": {"counts": {"0,0": {"down": {"0,1": 2}}}}, ' + GOOD_TABLE, True),
    (GOOD_TABLE + ', "meta": {"counts": {"0,0": {"down": {"0,1": 2}}}}', True),
    ('"comment": "counts", ' + GOOD_TABLE, True),
    ('"meta": {"counts": {"0,0": {"down": {"0,1": 2}}}}', True),
]


def _with_table(table: str) -> bytes:
    text = json.dumps(GOOD)
    assert GOOD_TABLE in text
    return text.replace(GOOD_TABLE, table).encode()


@pytest.mark.parametrize(("table", "valid"), EDITS)
def test_table_edits_are_scanned_only_when_valid(table: str, valid: bool) -> None:
    data = _with_table(table)
    want = exact_or_error(data)
    assert isinstance(want, FormatError) != valid, want
    got = scanned_counts(data)
    if not valid:
        assert got is None
    elif got is not None:
        _same(got, want)


def test_names_the_scan_reads_byte_for_byte(reader: str) -> None:
    """Non-ASCII names, names with spaces, long names (up to MAX_NAME_BYTES), a state that is
    also an action, a state named like the table: the scan reads them or declines."""
    for states in (
        ["é", "ü,ß", "日本"],
        ["a b", " c", "d  e "],
        ["x" * 9, "x" * 17, "y" * 64],
        ["go", "stay", "s"],
    ):
        obj: dict[str, Any] = {
            "format": "ltlshield.counts/1",
            "actions": ["go", "stay"],
            "states": states,
            "initial": states[0],
            "counts": {s: {"go": {t: i + 1 for i, t in enumerate(states)}} for s in states},
        }
        data = json.dumps(obj, ensure_ascii=False).encode()
        got = scanned_counts(data)
        assert got is not None
        _same(got, exact(data))
    obj["states"] = [*obj["states"], "counts"]  # a state named "counts": declined, same result
    obj["counts"]["counts"] = {"go": {"go": 3}}
    data = json.dumps(obj).encode()
    assert scanned_counts(data) is None
    assert exact(data).count.sum() > 0
    long = {**obj, "states": ["z" * 65, "go"], "initial": "go", "counts": {"go": {"go": {"go": 1}}}}
    got = scanned_counts(json.dumps(long).encode())
    if reader == "numpy":
        assert got is None  # longer than MAX_NAME_BYTES
    else:  # the compiled scan reads names of any length
        assert got is not None
        _same(got, exact(json.dumps(long).encode()))


def test_escapes_and_bom() -> None:
    escaped = json.dumps({**GOOD, "comment": "a \\ b"}).encode()
    assert scanned_counts(escaped) is None
    data = json.dumps(GOOD).encode()
    assert counts_json.fast_counts(b"\xef\xbb\xbf" + data) is not None


ALPHABET = list(b'{}[]:,"0123456789 \n-.eaxr\x00\\')


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_one_byte_edits_never_accepted_wrongly(data: st.DataObject) -> None:
    """Any single byte replaced, inserted or deleted in the table: the scan returns None or
    exactly what the exact path returns (never a file the exact path refuses)."""
    text = bytearray(json.dumps(GOOD, indent=data.draw(st.sampled_from([None, 1]))).encode())
    start = text.index(b'"counts"')
    at = data.draw(st.integers(start, len(text) - 1))
    how = data.draw(st.sampled_from(["replace", "insert", "delete"]))
    byte = data.draw(st.sampled_from(ALPHABET))
    if how == "replace":
        text[at] = byte
    elif how == "insert":
        text.insert(at, byte)
    else:
        del text[at]
    edited = bytes(text)
    counts_scan.BLOCK, before = data.draw(st.sampled_from([2, 5, 1 << 13])), counts_scan.BLOCK
    counts_scan.SLICE_BYTES = data.draw(st.sampled_from([3, 64, 1 << 18]))
    try:
        got = scanned_counts(edited)
    finally:
        counts_scan.BLOCK, counts_scan.SLICE_BYTES = before, 1 << 18
    if got is not None:
        want = exact_or_error(edited)
        assert not isinstance(want, FormatError), (edited, want)
        _same(got, want)


names = st.lists(
    st.text(st.characters(blacklist_characters='\\"', blacklist_categories=["Cc", "Cs"]),
            min_size=1, max_size=10),
    min_size=1, max_size=6, unique=True,
)  # fmt: skip


@settings(max_examples=80, deadline=None)
@given(data=st.data(), states=names, actions=names)
def test_scan_equals_exact_on_random_files(
    data: st.DataObject, states: list[str], actions: list[str]
) -> None:
    table: dict[str, Any] = {}
    for s in data.draw(st.lists(st.sampled_from(states), unique=True, min_size=1)):
        table[s] = {
            a: {
                t: data.draw(st.integers(0, 10**15 - 1))
                for t in data.draw(st.lists(st.sampled_from(states), unique=True, min_size=1))
            }
            for a in data.draw(st.lists(st.sampled_from(actions), unique=True, min_size=1))
        }
    obj = {
        "format": "ltlshield.counts/1",
        "actions": actions,
        "states": states,
        "initial": data.draw(st.sampled_from(states)),
        "counts": table,
    }
    fmt = data.draw(st.sampled_from(FORMATS))
    text = json.dumps(obj, ensure_ascii=data.draw(st.booleans()), **fmt).encode()
    counts_scan.BLOCK, before = data.draw(st.sampled_from([3, 1 << 13])), counts_scan.BLOCK
    try:
        got = scanned_counts(text)
    finally:
        counts_scan.BLOCK = before
    joined = "".join(states + actions)  # (':' in a name: the skeleton's count; '}': the scan's)
    must = '"counts"' not in json.dumps(states + actions) and not set(joined) & set(":}")
    if must and "\\" not in text.decode() and max(len(n.encode()) for n in states + actions) <= 64:
        assert got is not None, text
    if got is not None:
        _same(got, exact(text))
