"""``Shield.load`` keeps no container of the parsed document (issue 14): the cyclic collector's
first pass after loading walked all of them (0.3-0.45 s of ~1 s at 10^5 product states), and
every later full collection of the user's process did again. The document is parsed again
from the file's text when ``to_dict`` or ``support`` needs it; both give what the file holds."""

from __future__ import annotations

import gc
import json
import sys

import numpy as np
import pytest
from test_shield_support import grid_monitor, random_mdp

from ltlshield.shield.runtime import Shield
from ltlshield.shield.synthesis import synthesize


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    mdp = random_mdp(np.random.default_rng(7), n_states=400, actions=("a", "b", "c"))
    with pytest.warns(UserWarning):
        sh = synthesize(grid_monitor(), mdp, mode="max-risk", delta=0.1)
    path = tmp_path_factory.mktemp("gc") / "s.json"
    sh.save(path)
    return path


@pytest.mark.parametrize("orjson", [True, False])
def test_load_keeps_no_parsed_containers(saved, monkeypatch, orjson):
    if orjson:
        pytest.importorskip("orjson")
    else:
        monkeypatch.setitem(sys.modules, "orjson", None)  # import orjson raises ImportError
    doc = json.loads(saved.read_text())
    n_containers = sum(len(row) for row in doc["table"].values()) * 3  # entry, allowed, values
    assert n_containers > 3000
    gc.collect()
    before = len(gc.get_objects())
    shield = Shield.load(saved)
    kept = len(gc.get_objects()) - before
    assert kept < n_containers / 4, (kept, n_containers)
    # the document, parsed again on demand, is the file's
    assert shield.to_dict() == doc
    assert {s: {a: list(v) for a, v in row.items()} for s, row in shield.support.items()} == {
        s: {a: list(v) for a, v in row.items()} for s, row in doc["support"].items()
    }


def test_load_leaves_the_collector_as_it_was(saved):
    gc.disable()
    try:
        Shield.load(saved)
        assert not gc.isenabled()
    finally:
        gc.enable()
    Shield.load(saved)
    assert gc.isenabled()
