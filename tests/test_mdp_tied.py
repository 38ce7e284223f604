"""Pooled counts (tied parameters, ltlshield.mdp.tied) against per-cell counts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ltlshield.mdp.tied import TiedCounts

N = 10  # a line of cells 0..9; "right" moves right with 0.8, stays with 0.2


def outcomes(s, a):
    return {"moved": min(s + 1, N - 1), "stayed": s}


def test_one_observation_teaches_every_row_of_its_class():
    store = TiedCounts(lambda s, a: "move", outcomes)
    store.row(7, "right")  # met before: it must be reported as changed
    store.record(0, "right", 1)
    assert store.row(7, "right") == {8: 1.0}
    assert store.samples(7, "right") == 1
    assert {(0, "right"), (7, "right")} <= store.pop_changed()
    assert store.pop_changed() == set()  # forgotten once taken
    store.record(3, "right", 3)
    assert store.row(5, "right") == {6: 1.0, 5: 1.0}
    assert store.effect_counts("move") == {"moved": 1.0, "stayed": 1.0}


def test_unexplained_is_residual_and_ambiguous_is_ignored():
    store = TiedCounts(lambda s, a: "move", outcomes)
    store.record(2, "right", 7)  # no effect leads to 7: kept for its own row only
    assert store.row(2, "right") == {7: 1.0} and store.row(4, "right") == {}
    store.record(N - 1, "right", N - 1)  # at the border "moved" and "stayed" coincide
    assert store.ambiguous == 1 and store.pooled == 0 and store.observations == 2
    assert store.row(N - 1, "right") == {}


def test_rows_without_a_class_are_learned_alone():
    store = TiedCounts(lambda s, a: None if a == "stay" else "move", outcomes)
    store.record(1, "stay", 1)
    assert store.row(1, "stay") == {1: 1.0} and store.row(2, "stay") == {}


def test_save_and_load_round_trip():
    store = TiedCounts(lambda s, a: "move", lambda s, a: {"moved": str(int(s) + 1), "stayed": s})
    for s2 in ("1", "0", "1"):
        store.record("0", "right", s2)
    store.record("4", "right", "9")
    doc = json.loads(json.dumps(store.to_json_obj()))
    again = TiedCounts(store.outcome_class, store.outcomes)
    again.restore(doc)
    assert again.row("5", "right") == store.row("5", "right") == {"6": 2.0, "5": 1.0}
    assert again.row("4", "right") == store.row("4", "right")
    assert again.observations == 4
    from ltlshield.errors import FormatError

    with pytest.raises(FormatError, match=r"x.json: \$.store: expected a ltlshield.tied-counts"):
        again.restore({"kind": "nope"}, "x.json")
    with pytest.raises(FormatError, match=r"\$.store.residual\[0\]"):
        again.restore({"kind": "ltlshield.tied-counts/1", "residual": [[1, 2]]}, "x.json")
    assert sorted(r[:2] for r in again.rows(["0", "4", "5"], ["right"])) == [
        ("0", "right"),
        ("4", "right"),
        ("5", "right"),
    ]
    with pytest.raises(TypeError):
        TiedCounts("move", outcomes)  # type: ignore[arg-type]


def test_pooled_estimates_converge_where_per_cell_has_no_data():
    """The same 200 observations, spread over the line: pooled counts estimate the slip in
    every cell within 0.1; per-cell counts leave most cells with a handful of samples."""
    rng = np.random.default_rng(0)
    from ltlshield.shield.store import CellCounts

    pooled, per_cell = TiedCounts(lambda s, a: "move", outcomes), CellCounts()
    for _ in range(200):
        s = int(rng.integers(0, N - 1))
        s2 = s + 1 if rng.random() < 0.8 else s
        pooled.record(s, "right", s2)
        per_cell.record(s, "right", s2)
    for s in range(N - 1):
        row = pooled.row(s, "right")
        assert abs(row[s + 1] / sum(row.values()) - 0.8) < 0.1
        assert pooled.samples(s, "right") == 200
        assert per_cell.samples(s, "right") < 40
