"""The incremental re-synthesis (shield/resynth.py) gives what a fresh synthesis gives from
the same counts: values, allowed sets, fallbacks, table rows and stats, by (s, q), on random
models whose counts grow a few rows at a time (new successors, rows becoming known, states
found later), finite and unbounded horizons."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from incremental_cases import DisjointRooms, GrowingCounts

from ltlshield.shield import resynth
from ltlshield.shield.rule import Rule
from ltlshield.shield.runtime import ShieldTable
from ltlshield.shield.synthesis import Synthesizer

SPEC = "G !(bad & X bad) & G (p -> X !p)"


@pytest.fixture(autouse=True)
def incremental_on_small_products(monkeypatch: pytest.MonkeyPatch) -> None:
    """These models are small: take the incremental path anyway (resynth.MIN_PRODUCT_STATES)."""
    monkeypatch.setattr(resynth, "MIN_PRODUCT_STATES", 0)


def by_state(table: ShieldTable) -> dict[tuple[int, str], Any]:
    return {(q, s): (e[0], e[1], e[2], e[4]) for q, row in enumerate(table.entries)
            for s, e in row.items()}  # fmt: skip


STATS = ("product_states", "product_transitions", "unsafe_states", "fallback_states",
         "shielded_reachable_states", "shielded_unsafe_states", "shielded_fallback_states",
         "blocked_pairs", "unknown_pairs", "initial_value")  # fmt: skip
GRAPH_STATS = ("product_states", "product_transitions", "unsafe_states", "unknown_pairs")


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("horizon", [3, None])
def test_incremental_run_equals_fresh_synthesis(seed: int, horizon: int | None) -> None:
    case = GrowingCounts(seed, n_states=40, hidden=10 if seed % 2 else 0, prior=seed % 3 == 0)
    rule = Rule.max_risk(0.2, horizon=horizon) if seed % 4 else Rule.threshold(0.8, horizon=horizon)
    synth = Synthesizer(SPEC, rule, warn_unlabelled=False)
    synth.run(case.counts())
    used = 0
    for _ in range(10):
        rows = case.step(int(case.rng.integers(1, 5)))
        counts = case.counts()
        table = synth.run(counts, changed_rows=rows)
        fresh = Synthesizer(SPEC, rule, warn_unlabelled=False)
        ref = fresh.run(counts)
        used += table.stats["warm_start"].get("incremental_run", False)
        assert table.data.labels == ref.data.labels and table.data.states == ref.data.states
        doc, ref_doc = table.to_dict(support=False), ref.to_dict(support=False)
        assert doc["labels"] == ref_doc["labels"] and list(doc["labels"]) == list(ref_doc["labels"])
        got, want = by_state(table), by_state(ref)
        assert got.keys() == want.keys()
        for key, (allowed, aset, values, fb) in want.items():
            g = got[key]
            if horizon is not None:
                assert g == (allowed, aset, values, fb), key  # finite: the same floats
                continue
            # unbounded: values within the solver's tolerance of each other, and the same
            # decisions (the rule's tolerance for unbounded rules, 1e-9, is above what two
            # solves may differ by: a true tie is one in both, shield/rule.py)
            assert np.allclose(g[2], values, rtol=0.0, atol=2e-10), key
            assert (g[0], g[1], g[3]) == (allowed, aset, fb), key
        same_decisions = all(got[k][:2] + got[k][3:] == v[:2] + v[3:] for k, v in want.items())
        for k in STATS:
            if horizon is None and k == "initial_value":
                assert abs(table.stats[k] - ref.stats[k]) < 2e-10
            elif same_decisions or k in GRAPH_STATS:
                assert table.stats[k] == ref.stats[k], k
    assert used > 0


def test_small_products_take_the_full_pipeline(monkeypatch: pytest.MonkeyPatch) -> None:
    """Only probabilities moved: below the threshold the full pipeline runs from the product
    on (it reuses the product and W); a row gaining a successor takes the incremental run."""
    monkeypatch.setattr(resynth, "MIN_PRODUCT_STATES", 10**9)
    case = GrowingCounts(1)
    rule = Rule.max_risk(0.2, horizon=3)
    synth = Synthesizer(SPEC, rule, warn_unlabelled=False)
    counts = case.counts()
    synth.run(counts)
    more = counts.count.copy()
    more[[0, 5]] += 1  # existing entries: the same graph
    moved = dataclasses.replace(counts, count=more)
    table = synth.run(moved, changed_rows=sorted({int(counts.row[0]), int(counts.row[5])}))
    assert "incremental_run" not in table.stats["warm_start"]
    assert by_state(table) == by_state(Synthesizer(SPEC, rule, warn_unlabelled=False).run(moved))
    synth = Synthesizer(SPEC, rule, warn_unlabelled=False)
    synth.run(counts)
    grew = False
    for _ in range(10):  # rounds until a row gains a successor (or a hidden state is found)
        before = synth.state.product.mdp.n_transitions  # type: ignore[union-attr]
        rows = case.step(3)
        counts = case.counts()
        table = synth.run(counts, changed_rows=rows)
        if synth.state.product.mdp.n_transitions > before:  # type: ignore[union-attr]
            assert table.stats["warm_start"].get("incremental_run")
            grew = True
        ref = Synthesizer(SPEC, rule, warn_unlabelled=False).run(counts)
        assert by_state(table) == by_state(ref)
    assert grew


def test_small_products_that_grow_take_the_incremental_path(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """States appended (a new layout): the full pipeline would build the product again, so
    the incremental run is taken below the threshold too, and equals a fresh synthesis."""
    monkeypatch.setattr(resynth, "MIN_PRODUCT_STATES", 10**9)
    case = DisjointRooms(0)
    rule = Rule.max_risk(0.2, horizon=3)
    starts = [case.names[0]]
    synth = Synthesizer(ROOMS_SPEC, rule, initial_states=starts)
    synth.run(case.counts())
    rows = case.step(3)
    table = synth.run(case.counts(), changed_rows=rows)  # same states: the full pipeline
    assert "incremental_run" not in table.stats["warm_start"]
    starts.append(case.grow())
    rows = case.step(3)
    counts = case.counts()
    synth.initial_states = tuple(starts)
    table = synth.run(counts, changed_rows=rows)
    assert table.stats["warm_start"].get("incremental_run")
    ref = Synthesizer(ROOMS_SPEC, rule, initial_states=starts).run(counts)
    assert by_state(table) == by_state(ref)


@pytest.mark.parametrize("seed", range(6))
def test_added_start_states_equal_a_fresh_synthesis(seed: int) -> None:
    """Start states added between runs (an online shield's new episode starts): the product
    update appends their (s, q0) and what they reach."""
    case = GrowingCounts(seed, n_states=40, hidden=10)
    rule = Rule.max_risk(0.2, horizon=3)
    counts = case.counts()
    starts = [counts.states[0]]
    synth = Synthesizer(SPEC, rule, warn_unlabelled=False, initial_states=starts)
    synth.run(counts)
    used = 0
    for _ in range(6):
        rows = case.step(3)
        counts = case.counts()
        starts = [*starts, counts.states[int(case.rng.integers(counts.n_states))]]
        synth.initial_states = tuple(starts)
        table = synth.run(counts, changed_rows=rows)
        used += table.stats["warm_start"].get("incremental_run", False)
        ref = Synthesizer(SPEC, rule, warn_unlabelled=False, initial_states=starts).run(counts)
        assert by_state(table) == by_state(ref)
        for k in STATS:
            assert table.stats[k] == ref.stats[k], k
        assert table.allowed_in(starts[0], 0) == ref.allowed_in(starts[0], 0)
    assert used


ROOMS_SPEC = "G !crash & G !(hazard & X hazard)"


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("horizon", [3, None])
def test_disjoint_growth_equals_a_fresh_synthesis(seed: int, horizon: int | None) -> None:
    """Each run adds a component disjoint from the product (a new room with a start state:
    an online shield's new layout) and new observations in a few rows: the incremental run
    appends it and gives what a fresh synthesis gives."""
    case = DisjointRooms(seed)
    rule = Rule.max_risk(0.2, horizon=horizon)
    starts = [case.names[0]]
    synth = Synthesizer(ROOMS_SPEC, rule, initial_states=starts)
    synth.run(case.counts())
    for _ in range(4):
        before = synth.state.product.n_states  # type: ignore[union-attr]
        starts.append(case.grow())
        rows = case.step(3)
        counts = case.counts()
        synth.initial_states = tuple(starts)
        table = synth.run(counts, changed_rows=rows)
        assert table.stats["warm_start"].get("incremental_run")
        assert table.stats["product_states"] > before
        ref = Synthesizer(ROOMS_SPEC, rule, initial_states=starts).run(counts)
        got, want = by_state(table), by_state(ref)
        assert got.keys() == want.keys()
        values = np.array([v[2] for v in want.values()], dtype=float)
        assert ((values > 0) & (values < 1)).mean() > 0.5  # a hard model
        if horizon is not None:
            assert got == want
        else:
            for key, (allowed, aset, values, fb) in want.items():
                assert np.allclose(got[key][2], values, rtol=0.0, atol=2e-10), key
                if got[key][2] == values:
                    assert (got[key][0], got[key][1], got[key][3]) == (allowed, aset, fb), key
        for k in STATS:
            if k == "initial_value":
                assert abs(table.stats[k] - ref.stats[k]) < 2e-10
            else:
                assert table.stats[k] == ref.stats[k], k
