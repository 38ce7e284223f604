"""``Shield.load`` with the table and support scanned by the compiled kernels
(shield/table_scan.py, ltlshield/_jsonio.c): taken on saved shields, the same shield as
the orjson path, and on bad or hostile files (every bad document of the load tests, bytes
flipped, inserted or cut, huge numbers, deep nesting, non-ASCII, duplicate keys) the same
outcome -- never a crash."""

from __future__ import annotations

import json
import random
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from jsonio_cases import mutated
from test_shield_load_fast import _bad_docs
from test_shield_support import bomb_monitor, grid_monitor, random_mdp

from ltlshield.errors import FormatError
from ltlshield.jsonio import compiled, disabled
from ltlshield.shield.fileformat import check_shield_doc
from ltlshield.shield.runtime import Shield
from ltlshield.shield.synthesis import synthesize
from ltlshield.shield.table_scan import scanned_shield

pytest.importorskip("orjson")
native = compiled()
pytestmark = pytest.mark.skipif(native is None, reason="ltlshield._jsonio is not built")


@pytest.fixture(scope="module")
def saved() -> list[bytes]:
    """shield.json bytes of a few synthesized shields (several automaton states, fallbacks,
    non-ASCII and long names, one action)."""
    out = []
    for seed, monitor, rule in [
        (4, grid_monitor(), {"mode": "max-risk", "delta": 0.1}),
        (5, bomb_monitor(), {"mode": "threshold", "lam": 0.8}),
        (6, grid_monitor(), {"mode": "almost-sure"}),
    ]:
        mdp = random_mdp(np.random.default_rng(seed), n_states=24, actions=("a", "b", "c"))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sh = synthesize(monitor, mdp, **rule)
        out.append(sh.to_json_bytes())
    doc = json.loads(out[0])
    rename = {s: s + "-é-" + "x" * 70 for s in doc["states"]}
    text = json.dumps(doc, ensure_ascii=False, separators=(",", ":"))
    for old, new in rename.items():
        text = text.replace(f'"{old}"', f'"{new}"')
    out.append(text.encode())
    out.append(json.dumps(doc, indent=2).encode())
    return out


def outcome(data: bytes, path: Path) -> Any:
    path.write_bytes(data)
    try:
        return Shield.load(path)
    except FormatError as err:
        return str(err)


def same_outcome(data: bytes, path: Path) -> Any:
    got = outcome(data, path)
    with disabled():
        want = outcome(data, path)
    if isinstance(got, str) or isinstance(want, str):
        assert got == want
        return got
    assert got.product_states() == want.product_states()
    for s, q in got.product_states():
        assert got.allowed_in(s, q) == want.allowed_in(s, q)
        assert got.values_in(s, q) == want.values_in(s, q)
        assert got.fallback_in(s, q) == want.fallback_in(s, q)
    assert got.to_dict() == want.to_dict()
    assert got.stats == want.stats
    return got


def test_saved_shields_are_scanned_and_equal(saved: list[bytes], tmp_path: Path) -> None:
    for data in saved:
        assert scanned_shield(data, "s.json", check_shield_doc) is not None
        got = same_outcome(data, tmp_path / "s.json")
        assert not isinstance(got, str)
        assert got.support == Shield.from_dict(json.loads(data)).support


def test_bad_documents_give_the_same_message(saved: list[bytes], tmp_path: Path) -> None:
    good = json.loads(saved[0])
    for text, _ in _bad_docs(good):
        same_outcome(text.encode(), tmp_path / "bad.json")


def hostile(base: bytes) -> list[bytes]:
    doc = json.loads(base)
    start = base.index(b'"table"')
    q0 = next(iter(doc["table"]))
    s0 = next(iter(doc["table"][q0]))
    entry = b'"%s":{"allowed"' % s0.encode()
    out = [base[:k] for k in (start + 9, start + 200, len(base) // 2, len(base) - 2)]
    first_value = base.index(b'"values":{', start) + 10
    colon = base.index(b":", first_value) + 1
    out += [
        base[:colon] + b"1e400" + base[colon:],
        base[:colon] + b"-" + base[colon:],
        base[:colon] + b"0.30000000000000004," + base[colon:],
        base[:colon] + b"1" + b"0" * 400 + base[colon:],
        base.replace(b'"table":{', b'"table":{"' + b"9" * 30 + b'":{},', 1),
        base.replace(b'"table":{', b'"table":{"00":{},', 1),
        base.replace(b'"table":{', b'"table":' + b"[" * 10_000, 1),
        base.replace(b'"support":{', b'"support":' + b"[" * 100 + b"]" * 100 + b",", 1),
        base.replace(b'"support":{', b'"support":{"x":' + b"[" * 70 + b"]" * 70 + b",", 1),
        base.replace(b'"support":{', b'"support":{"x":[1e999],', 1),
        base.replace(b'"support":{', b'"support":{"\xff":[],', 1),
        base.replace(b'"support":{', b'"support":{"\xed\xa0\x80":[],', 1),
        base.replace(b'"support":{', b'"support":{"\xc0\xaf":[],', 1),
        base.replace(b'"support":{', b'"support":{"\xf4\x90\x80\x80":[],', 1),
        base.replace(b'"support":{', b'"support":{"\xe2\x82":[],', 1),
        base.replace(entry, entry.replace(b"allowed", b"allowed\x01"), 1),
        base.replace(entry, entry + b':["a"],"allowed"', 1),
        base.replace(entry, b'"%s":{"fallback":true,"allowed"' % s0.encode(), 1),
        base.replace(entry, b'"%s":{"fallback":null,"allowed"' % s0.encode(), 1),
        base.replace(entry, b'"%s":{"extra":1,"allowed"' % s0.encode(), 1),
        base.replace(b"{" + entry, b"{" + entry[:-10] + b"{},", 1),  # an empty entry
        base.replace(b'"table":{', b'"table":{},"table":{', 1),
        base.replace(b'"table":{', b'"tables":{}, "table":{', 1),
        base.rstrip(b"}\n") + b',"table":{}}',
        base.rstrip(b"}\n") + b',"support":{}}',
        base.rstrip(b"}\n") + b',"stats":{"table":{"table":1}}}',
        base + b"x",
        base.replace(b'"format":', b'"format":"ltlshield.shield/2","f":', 1),
    ]
    return out


def test_hostile_files_give_the_same_outcome(saved: list[bytes], tmp_path: Path) -> None:
    for base in saved[:4]:  # (compact: the edits find their places by exact bytes)
        for data in hostile(base):
            same_outcome(data, tmp_path / "h.json")


def test_random_mutations_give_the_same_outcome(saved: list[bytes], tmp_path: Path) -> None:
    """Bytes flipped, inserted, deleted or cut in the table and support (the thorough run:
    the fuzz script of docs/shield.md, thousands of inputs under MALLOC_CHECK_)."""
    rng = random.Random(14)
    alphabet = b'{}[]:,"0123456789 \n-.eE+\\\x00\xff\xc3truefalsn'
    for _ in range(120):
        base = rng.choice(saved)
        data = mutated(base, base.index(b'"table"'), rng, alphabet)
        same_outcome(data, tmp_path / "m.json")


def test_numbers_are_read_exactly(saved: list[bytes], tmp_path: Path) -> None:
    """Numbers of every JSON form the fast path reads, as the parsers read them."""
    base = saved[0]
    first_value = base.index(b'"values":{', base.index(b'"table"')) + 10
    colon = base.index(b":", first_value) + 1
    end = colon + min(base.index(b",", colon), base.index(b"}", colon)) - colon
    for text in [b"0", b"1", b"-0", b"-0.0", b"0.0", b"1.0", b"1e0", b"1E-0", b"5e-1",
                 b"0.1", b"0.9999999999999999", b"1e-22", b"2.5e-5", b"0.000000000123",
                 b"12345678901234567e-17", b"1.00000000000000000001", b"0e5"]:  # fmt: skip
        got = same_outcome(base[:colon] + text + base[end:], tmp_path / "n.json")
        if not isinstance(got, str):
            value = float(json.loads(text))
            assert value in got.values_in(*got.product_states()[0]).values() or value > 1


def test_kernel_arguments_are_checked() -> None:
    assert native is not None
    data = b'{"0":{"s":{"allowed":["a"],"values":{"a":0.5}}}}'
    out = [np.empty(4, np.int32), np.empty(4, np.int32), np.empty(4, np.int64),
           np.empty(4, np.float64), np.empty(4, bool), np.empty(4, np.int32),
           np.empty(5, np.int64)]  # fmt: skip
    got = native.scan_shield_table(data, 0, ("s",), ("a",), *out)
    assert got == (1, 1, len(data))
    assert out[3][0] == 0.5 and out[0][0] == 0 and out[1][0] == 0
    for start in (-1, len(data), 1 << 40, 1):
        assert native.scan_shield_table(data, start, ("s",), ("a",), *out) is None
    small = [a[:0] for a in out[:5]] + out[5:]
    assert native.scan_shield_table(data, 0, ("s",), ("a",), *small) is None
    assert native.scan_shield_table(data, 0, ("s",), ("a",), *out[:6], out[6][:1]) is None
    assert native.scan_shield_table(data, 0, ("s",), ("b",), *out) is None
    assert native.scan_shield_table(data, 0, ["s"], ("a",), *out) is None
    with pytest.raises(TypeError):
        native.scan_shield_table(data, 0, ("s",), ("a",), out[2], *out[1:])
    with pytest.raises(TypeError):
        native.scan_shield_table(data, 0, ("s",), ("a",), *out[:3], out[2], *out[4:])
    assert native.names_value_end(b' {"a": ["b", {}], "c": []} x', 1) == 26
    for bad in (b"[1]", b'["a",]', b'{"a"}', b"[", b'["\\n"]', b"[true]", b"[" * 65 + b"]" * 65):
        assert native.names_value_end(bad, 0) == -1
    assert native.names_value_end(b"[" * 64 + b"]" * 64, 0) == 128
    assert native.names_value_end(b"[]", 5) == -1
