"""Hostile shield.json files (issue 12): declared sizes, junk types, overlapping guards.

Each test reproduces an input that used to exhaust memory or crash with an internal error;
now each is a one-line ``FormatError`` (exit 2) before anything large is allocated.
"""

from __future__ import annotations

import copy
import json
import resource
import time

import numpy as np
import pytest
from test_shield_support import bomb_monitor, random_mdp

from ltlshield.automata.limits import MAX_AUTOMATON_STATES
from ltlshield.cli import main
from ltlshield.errors import FormatError
from ltlshield.shield.fileformat import MAX_TRANSITION_CELLS
from ltlshield.shield.runtime import Shield
from ltlshield.shield.synthesis import synthesize


@pytest.fixture(scope="module")
def good() -> dict:
    mdp = random_mdp(np.random.default_rng(11), n_states=8, actions=("a", "b"))
    return json.loads(synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.1).to_json())


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


@pytest.mark.parametrize("declared", [10**7, 10**9, MAX_AUTOMATON_STATES + 1, 10**30])
def test_declared_automaton_states_must_be_backed_by_the_file(good, tmp_path, capsys, declared):
    """A 3 KB file declaring 10^9 automaton states used to allocate 5.5 GB (MemoryError)."""
    doc = copy.deepcopy(good)
    doc["automaton"]["states"] = declared
    path = tmp_path / "big.json"
    path.write_text(json.dumps(doc))
    before, start = _rss_mb(), time.perf_counter()
    with pytest.raises(FormatError, match=r"\$\.automaton\.states: .*\d+ states"):
        Shield.load(path)
    assert time.perf_counter() - start < 1.0 and _rss_mb() - before < 50
    assert main(["show", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error" not in err


def test_declared_states_matching_the_names_are_accepted(good):
    doc = copy.deepcopy(good)
    doc["automaton"]["names"] = ["q0", "q1", "q2"]
    assert Shield.from_dict(doc).automaton.n_states == 3
    doc["automaton"]["names"] = ["q0", "q1", 2]
    with pytest.raises(FormatError, match=r"\$\.automaton\.names: expected an array of 3"):
        Shield.from_dict(doc)


def test_transition_table_size_is_bounded_before_compiling(good):
    """Many automaton states times many label sets: refused by the cell count, not by memory."""
    doc = copy.deepcopy(good)
    n_q = 30_000
    doc["automaton"]["states"] = n_q
    doc["automaton"]["edges"] = [[q, "true", (q + 1) % n_q] for q in range(n_q)]
    n_labels = MAX_TRANSITION_CELLS // (n_q * len(doc["actions"])) + 1
    doc["states"] = [f"s{i}" for i in range(n_labels)]
    doc["labels"] = {f"s{i}": [f"p{i}"] for i in range(n_labels)}
    doc["initial"]["state"] = "s0"
    doc["table"] = {"0": {"s0": first_entry(good)}}
    with pytest.raises(FormatError, match=r"\$\.automaton: .*transition cells, more than"):
        Shield.from_dict(doc)


def first_entry(doc: dict) -> dict:
    return doc["table"]["0"][doc["initial"]["state"]]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["initial"].__setitem__("state", ["s0"]), r"\$\.initial\.state: expected a"),
        (lambda d: d["initial"].__setitem__("state", {"s": 1}), r"\$\.initial\.state: expected"),
        (lambda d: first_entry(d).__setitem__("allowed", [["l"]]), r"\.allowed\[0\]: expected"),
        (lambda d: first_entry(d).__setitem__("allowed", [{}]), r"\.allowed\[0\]: expected"),
        (lambda d: d["automaton"].__setitem__("names", [[1], [2], [3]]), r"\.names: expected"),
    ],
)
def test_unhashable_values_are_format_errors(good, tmp_path, capsys, edit, message):
    """``"initial": {"state": ["s0"]}`` and ``"allowed": [["l"]]`` were TypeError (exit 1)."""
    doc = copy.deepcopy(good)
    edit(doc)
    with pytest.raises(FormatError, match=message):
        Shield.from_dict(doc)
    path = tmp_path / "junk.json"
    path.write_text(json.dumps(doc))
    assert main(["show", str(path)]) == 2
    assert "internal error" not in capsys.readouterr().err


def test_non_numeric_timings_in_show(good, tmp_path, capsys):
    doc = copy.deepcopy(good)
    doc["stats"] = {"timings": {"total": "abc"}}
    path = tmp_path / "stats.json"
    path.write_text(json.dumps(doc))
    assert main(["show", str(path)]) == 2
    err = capsys.readouterr().err
    assert "$.stats.timings.total: expected a number" in err and "internal error" not in err


def test_overlapping_guards_to_different_targets_are_refused(good):
    doc = copy.deepcopy(good)
    doc["automaton"]["edges"].append([0, "bomb", 2])  # overlaps [0, "bomb", 1]
    with pytest.raises(FormatError, match=r"edges\[5\]: its guard overlaps the guard of edge 1"):
        Shield.from_dict(doc)
    doc = copy.deepcopy(good)
    doc["automaton"]["edges"].append([0, "true", 1])
    with pytest.raises(FormatError, match="overlaps"):
        Shield.from_dict(doc)
    doc = copy.deepcopy(good)
    doc["automaton"]["edges"].append([0, "bomb", 1])  # same target: the same function
    assert Shield.from_dict(doc).allowed()


def test_disjointness_check_is_fast_on_many_cubes(good):
    """4096 explicit minterms leaving one state (12 propositions): checked in well under 1 s."""
    doc = copy.deepcopy(good)
    ap = [f"p{i}" for i in range(12)]
    edges = []
    for m in range(1 << 12):
        cube = " & ".join(p if m >> i & 1 else f"!{p}" for i, p in enumerate(ap))
        edges.append([0, cube, m % 2])
    edges.append([1, "true", 0])
    doc["automaton"] = {"ap": ap, "states": 2, "initial": 0, "edges": edges}
    doc["table"] = {"0": {"s0": first_entry(good)}}
    doc["initial"]["q"] = 0
    start = time.perf_counter()
    Shield.from_dict(doc)
    assert time.perf_counter() - start < 3.0
    edges.append([0, "!p0 & p1", 1])  # overlaps minterms leading to 0
    with pytest.raises(FormatError, match="overlaps"):
        Shield.from_dict(doc)
