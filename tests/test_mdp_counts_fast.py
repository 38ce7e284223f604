"""The fast counts.json reader (mdp/counts_json.fast_counts) against the exact per-value path."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_mdp_counts import BAD, GOOD, _mutate, _same

from ltlshield.errors import FormatError
from ltlshield.mdp.counts import counts_from_dict, load_counts
from ltlshield.mdp.counts_json import fast_counts, parse_json_text


def exact(text: str) -> Any:
    return counts_from_dict(parse_json_text(text, "c.json"), "c.json")


def test_good_file_takes_the_fast_path() -> None:
    text = json.dumps(GOOD, indent=1)
    fast = fast_counts(text)
    assert fast is not None
    _same(fast, exact(text))
    assert fast.succ.dtype == np.int32 and fast.count.dtype == np.int64


@pytest.mark.parametrize(("path", "value", "fragment"), BAD)
def test_every_bad_file_gets_the_exact_message(
    tmp_path: Path, path: list[Any], value: Any, fragment: str
) -> None:
    text = json.dumps(_mutate(path, value))
    assert fast_counts(text) is None
    p = tmp_path / "bad.json"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(FormatError) as info:
        load_counts(p)
    assert fragment in str(info.value)


def test_duplicate_keys_colons_and_notes_fall_back(tmp_path: Path) -> None:
    text = json.dumps(GOOD)
    dup = text.replace('"down": {"0,1": 10}', '"down": {"0,1": 10, "0,1": 3}')
    assert dup != text and fast_counts(dup) is None
    p = tmp_path / "dup.json"
    p.write_text(dup, encoding="utf-8")
    with pytest.raises(FormatError, match="duplicate key"):
        load_counts(p)
    # a colon inside a name or objects in "meta": the fast path declines, the result is the same
    for obj in (
        {**GOOD, "meta": {"a": {"b": 1}, "note": "x:y"}},
        json.loads(text.replace('"4,2"', '"4:2"')),
    ):
        t = json.dumps(obj)
        assert fast_counts(t) is None
        p.write_text(t, encoding="utf-8")
        _same(load_counts(p), exact(t))


def test_number_forms_the_exact_path_accepts() -> None:
    """3.0 is a valid count (integral float): the fast path declines, the exact one accepts."""
    text = json.dumps(_mutate(["counts", "0,0", "right", "1,0"], 3.0))
    assert fast_counts(text) is None
    assert exact(text).count.dtype == np.int64


names = st.lists(st.text(min_size=1, max_size=4), min_size=1, max_size=6, unique=True)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), states=names, actions=names)
def test_fast_equals_exact_on_random_files(
    data: st.DataObject, states: list[str], actions: list[str]
) -> None:
    def table(values: st.SearchStrategy[Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for s in data.draw(st.lists(st.sampled_from(states), unique=True)):
            out[s] = {
                a: {
                    t: data.draw(values)
                    for t in data.draw(st.lists(st.sampled_from(states), unique=True))
                }
                for a in data.draw(st.lists(st.sampled_from(actions), unique=True))
            }
        return out

    obj = {
        "format": "ltlshield.counts/1",
        "actions": actions,
        "states": states,
        "initial": data.draw(st.sampled_from(states)),
        "labels": {s: ["p"] for s in data.draw(st.lists(st.sampled_from(states), unique=True))},
        "counts": table(st.integers(0, 10**6)),
        "prior": table(st.one_of(st.integers(0, 9), st.floats(0, 5))),
    }
    text = json.dumps(obj, ensure_ascii=data.draw(st.booleans()))
    fast = fast_counts(text)
    if ":" not in "".join(states + actions) and fast is None:
        raise AssertionError("a valid file without colons in names must take the fast path")
    if fast is not None:
        _same(fast, exact(text))
