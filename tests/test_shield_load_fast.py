"""``Shield.load`` parses with orjson when installed; with or without it, the same shield and,
for a bad file, the same error message (the exact json path explains every problem)."""

from __future__ import annotations

import copy
import json
import sys

import numpy as np
import pytest
from test_shield_support import grid_monitor, random_mdp

from ltlshield.errors import FormatError
from ltlshield.shield.runtime import Shield
from ltlshield.shield.synthesis import synthesize

pytest.importorskip("orjson")


@pytest.fixture(scope="module")
def good() -> dict:
    mdp = random_mdp(np.random.default_rng(4), n_states=20, actions=("a", "b", "c"))
    with pytest.warns(UserWarning):
        sh = synthesize(grid_monitor(), mdp, mode="max-risk", delta=0.1)
    return json.loads(sh.to_json())


def _load(path, monkeypatch, *, orjson: bool):
    with monkeypatch.context() as m:
        if not orjson:
            m.setitem(sys.modules, "orjson", None)  # import orjson raises ImportError
        return Shield.load(path)


def _error(path, monkeypatch, *, orjson: bool) -> str:
    with pytest.raises(FormatError) as err:
        _load(path, monkeypatch, orjson=orjson)
    return str(err.value)


def test_same_shield_with_and_without_orjson(good, tmp_path, monkeypatch):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(good))
    a, b = _load(path, monkeypatch, orjson=True), _load(path, monkeypatch, orjson=False)
    assert a.product_states() == b.product_states()
    for s, q in a.product_states():
        assert a.allowed_in(s, q) == b.allowed_in(s, q)
        assert a.values_in(s, q) == b.values_in(s, q)
        assert a.fallback_in(s, q) == b.fallback_in(s, q)
        for act in a.actions:
            assert a.next_q(s, q, act) == b.next_q(s, q, act)
    assert a.support == b.support and a.to_dict() == b.to_dict()


def _entry(doc: dict) -> dict:
    return doc["table"]["0"][doc["initial"]["state"]]


def _bad_docs(good: dict) -> list[tuple[str, str]]:
    """(file text, what the message must say) for problems of every part of the file."""
    out = []

    def put(change, expect: str) -> None:
        doc = copy.deepcopy(good)
        change(doc)
        out.append((json.dumps(doc), expect))

    put(lambda d: _entry(d)["values"].update(a=1.5), "expected a probability in [0, 1]")
    put(lambda d: _entry(d)["values"].update(a=True), "expected a probability in [0, 1]")
    put(lambda d: _entry(d)["values"].pop("a"), "missing the value of action 'a'")
    put(lambda d: _entry(d).update(allowed=["zz"]), "unknown action 'zz'")
    put(lambda d: _entry(d).update(allowed=[]), "expected a non-empty array of action names")
    put(lambda d: _entry(d).update(fallback=1), "expected a boolean")
    put(lambda d: _entry(d).pop("allowed"), "missing required key 'allowed'")
    put(lambda d: d["table"].update({"7": {}}), "expected an automaton state 0..")
    put(lambda d: d["table"]["0"].update(nowhere={}), "unknown state 'nowhere'")
    put(lambda d: d["labels"].update(nowhere=["bomb"]), "unknown state 'nowhere'")
    put(lambda d: d["labels"].update({d["states"][1]: ["bomb", "bomb"]}), "duplicate name")
    put(lambda d: d["labels"].update({d["states"][1]: [""]}), "expected a non-empty string")
    put(lambda d: d["states"].append(d["states"][0]), "duplicate name")
    put(lambda d: d["initial"].update(q=18446744073709551616), "expected an integer in [0, 2]")
    put(lambda d: d["initial"].update(q=2.0), "expected an integer, got a number")
    put(lambda d: d.update(support={"nowhere": {}}), "")  # support is checked on first use
    text = json.dumps(good)
    out.append((text[: len(text) // 2], "not valid JSON"))
    out.append(("\ufeff" + text, "not valid JSON"))
    out.append((text.replace('"a"', '"\\ud800"', 1), "lone UTF-16 surrogate"))
    out.append(("[" * 5000 + "]" * 5000, "nested too deeply"))
    return out


def test_same_error_messages_with_and_without_orjson(good, tmp_path, monkeypatch):
    path = tmp_path / "bad.json"
    for text, expect in _bad_docs(good):
        path.write_text(text, encoding="utf-8")
        if not expect:  # a valid table: loads both ways, the support fails on first use
            for orjson in (True, False):
                with pytest.raises(FormatError, match="unknown state 'nowhere'"):
                    _ = _load(path, monkeypatch, orjson=orjson).support
            continue
        with_orjson = _error(path, monkeypatch, orjson=True)
        assert with_orjson == _error(path, monkeypatch, orjson=False)
        assert expect in with_orjson and with_orjson.startswith(str(path))
