"""Absorbed skips (shield/absorb.py) leave the solver state a full synthesis would give: after
each absorbed skip of a chain of count updates on random models the synthesizer's state
(values, almost-sure region and actions, product rows, decision, reachable set, table arrays)
is compared with a fresh synthesis from the same counts, and the re-syntheses that follow
absorbed skips give the fresh synthesis's allowed sets. Finite horizons and unbounded rules,
the full and the incremental re-synthesis path."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
import pytest
from test_online_skip import audited_walk
from test_product_build import action_monitor, bomb_monitor
from test_solve_warm import add_counts, base_counts

import ltlshield.shield.online as online_module
import ltlshield.shield.resynth as resynth
import ltlshield.shield.skipunbounded as skipunbounded
from ltlshield.mdp.counts_value import Counts
from ltlshield.mdp.estimate import estimate
from ltlshield.shield.rule import Rule
from ltlshield.shield.skipaudit import allowed_sets
from ltlshield.shield.skipbound import rounding, rows_of
from ltlshield.shield.skipunbounded import UNBOUNDED_TOL, OnlineSkipper
from ltlshield.shield.synthesis import SolverState, Synthesizer
from ltlshield.solve import native

pytestmark = pytest.mark.filterwarnings("ignore::ltlshield.shield.runtime.ShieldWarning")


@pytest.fixture(autouse=True)
def _skip_test_on_small_products(monkeypatch: pytest.MonkeyPatch) -> None:
    """These products are small: run the skip test anyway (online.SKIP_MIN_PRODUCT_STATES)."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)


def rule_of(rng: np.random.Generator, kind: int, finite: bool) -> Rule:
    horizon = int(rng.integers(1, 7)) if finite else None
    if kind == 0:
        return Rule.max_risk(float(rng.choice([0.02, 0.1, 0.3, 0.6])), horizon=horizon)
    if kind == 1:
        return Rule.threshold(float(rng.choice([0.5, 0.9, 0.99])), horizon=horizon)
    return Rule.almost_sure(horizon=horizon)


def by_pair(state: SolverState) -> dict[tuple[int, int], int]:
    p = state.product
    assert p is not None
    return {(int(s), int(q)): i for i, (s, q) in enumerate(zip(p.s_of, p.q_of, strict=True))}


def assert_like_fresh(got: SolverState, fresh: SolverState, rule: Rule) -> None:
    """The absorbed state equals the fresh synthesis's, up to the values' rounding/error."""
    assert got.product is not None and fresh.product is not None
    mine, theirs = by_pair(got), by_pair(fresh)
    assert mine.keys() >= theirs.keys()
    idx = np.array([mine[k] for k in theirs])  # fresh order -> absorbed index
    n_a = got.product.n_actions
    slack = (
        rounding(rule.horizon)
        if rule.horizon is not None
        else (got.error + fresh.error + UNBOUNDED_TOL)
    )
    q_got = got.Q.reshape(-1, n_a)[idx]
    assert np.abs(q_got - fresh.Q.reshape(-1, n_a)).max(initial=0.0) <= slack
    assert np.abs(got.V[idx] - fresh.V).max(initial=0.0) <= slack
    assert np.array_equal(got.almost_sure[idx], fresh.almost_sure)
    assert got.action_mask is not None and fresh.action_mask is not None
    assert np.array_equal(got.action_mask.reshape(-1, n_a)[idx], fresh.action_mask)
    assert got.allowed is not None and fresh.allowed is not None
    assert np.array_equal(got.allowed[idx], fresh.allowed)
    if got.positive is not None:  # kept for the incremental solve and the tolerance test
        from ltlshield.solve.qualitative import positive_region

        assert np.array_equal(got.positive, positive_region(got.product, got.almost_sure))
    assert got.shielded is not None and fresh.shielded is not None
    assert np.array_equal(got.shielded[idx], fresh.shielded)
    # the product rows: same successors (as (s, q)) and probabilities
    gp, fp = got.product, fresh.product
    for i_f, i_g in enumerate(idx.tolist()):
        for a in range(n_a):
            rf, rg = i_f * n_a + a, i_g * n_a + a
            sf = fp.succ[fp.row_ptr[rf] : fp.row_ptr[rf + 1]]
            sg = gp.succ[gp.row_ptr[rg] : gp.row_ptr[rg + 1]]
            assert sorted(idx[sf].tolist()) == sorted(sg.tolist())
            pf = dict(
                zip(idx[sf].tolist(), fp.prob[fp.row_ptr[rf] : fp.row_ptr[rf + 1]], strict=True)
            )
            pg = dict(zip(sg.tolist(), gp.prob[gp.row_ptr[rg] : gp.row_ptr[rg + 1]], strict=True))
            assert all(abs(pf[k] - pg[k]) <= 1e-12 for k in pf)
    if got.table is not None and fresh.table is not None:
        assert np.abs(got.table.values[idx] - fresh.table.values).max(initial=0.0) <= 1e-9


def chain_start(
    seed: int, finite: bool
) -> tuple[np.random.Generator, Rule, Counts, Callable[[], Synthesizer], Synthesizer, Any]:
    """A random model's counts and rule for a chain of count updates: the generator (drawn
    on), the rule, the counts, a maker of synthesizers for them, one that has run, its table."""
    rng = np.random.default_rng(seed)
    n, n_a = int(rng.integers(3, 25)), int(rng.integers(1, 4))
    aut = bomb_monitor() if seed % 2 else action_monitor()
    rule = rule_of(rng, seed % 3, finite)
    counts = base_counts(n, n_a, seed, float(rng.choice([0.0, 0.1])))
    make = partial(
        Synthesizer, aut, rule, initial_states=list(counts.states), warn_unlabelled=False
    )
    synth = make()
    return rng, rule, counts, make, synth, synth.run(counts)


def run_chain(seed: int, finite: bool, defer: bool = True) -> tuple[int, int]:
    """A chain of count updates: absorbed skips checked against fresh syntheses, others
    re-synthesized (warm/incremental from the absorbed state) and checked too."""
    rng, rule, counts, make, synth, table = chain_start(seed, finite)
    skipper = OnlineSkipper(defer=defer)
    pending: set[int] = set()
    absorbed = resyntheses = 0
    for _ in range(6):
        # mostly probability moves on known successors: what absorbs
        counts, rows = add_counts(counts, rng, int(rng.integers(1, 3)))
        pending |= set(rows)
        check = skipper.check_rows(synth, rows_of(estimate(counts), np.array(rows)))
        fresh = make()
        fresh_table = fresh.run(counts, warm=False)
        assert fresh.state is not None and synth.state is not None
        if check.fixed:
            assert allowed_sets(fresh_table) == allowed_sets(table)  # the kept table
        if check.absorbed:
            absorbed += 1
            settled = skipper.settled(synth)  # deferred: what the skips so far left to do
            assert settled is not None and (settled is synth.state) == (not defer)
            assert_like_fresh(settled, fresh.state, rule)
            continue
        if check.fixed:
            continue  # not absorbed: the rows stay to test (not here: re-synthesize below)
        skipper.settle(synth)
        table = synth.run(counts, changed_rows=sorted(pending))
        pending = set()
        resyntheses += 1
        assert allowed_sets(table) == allowed_sets(fresh_table)
    return absorbed, resyntheses


@pytest.mark.parametrize("incremental", [False, True])
@pytest.mark.parametrize("finite", [True, False])
def test_absorbed_state_is_a_full_synthesis(
    finite: bool, incremental: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    if incremental:  # the incremental re-synthesis path on these small products too
        monkeypatch.setattr(resynth, "MIN_PRODUCT_STATES", 0)
    outcomes = [run_chain(seed, finite) for seed in range(40)]
    assert sum(a for a, _ in outcomes) > 20 and sum(r for _, r in outcomes) > 10
    # absorbing skip by skip (no deferred table / reachable-set stages): the same outcomes
    assert [run_chain(seed, finite, defer=False) for seed in range(0, 40, 4)] == outcomes[::4]


def walk(seed: int, mode: str, finite: bool, **kwargs: Any) -> Any:
    shield = audited_walk(seed, mode, finite=finite, steps=1500, **kwargs)
    assert shield.lost == 0 and shield.resyntheses_lost == 0
    return shield


@pytest.mark.parametrize("finite", [True, False])
@pytest.mark.parametrize("mode", ["max-risk", "threshold", "almost-sure"])
def test_online_absorbed_skips_and_later_tables_are_full_syntheses(mode: str, finite: bool) -> None:
    absorbed = 0
    for seed in range(3):
        shield = walk(seed, mode, finite, audit_resyntheses=True)
        absorbed += sum(e.absorbed for e in shield.log)
        assert all(e.kind == "skipped" for e in shield.log if e.absorbed)
        assert not shield._unabsorbed.size or shield.log[-1].kind == "skipped"
    assert absorbed > 0


def test_absorbed_skips_test_only_fresh_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    """After an absorbed skip its rows are not tested again (the next test checks only rows
    with new data since); without absorption the rows of skips pile up in later tests."""
    tested: list[int] = []
    check_rows = OnlineSkipper.check_rows

    def spy(self: OnlineSkipper, synth: Any, new: Any, *args: Any, **kwargs: Any) -> Any:
        tested.append(int(new.rows.size))
        return check_rows(self, synth, new, *args, **kwargs)

    monkeypatch.setattr(OnlineSkipper, "check_rows", spy)
    sizes = {}
    for absorb in (True, False):
        monkeypatch.setattr(online_module, "OnlineSkipper", partial(OnlineSkipper, absorb=absorb))
        tested.clear()
        shield = audited_walk(5, "max-risk", finite=True, steps=1500)
        assert shield.lost == 0
        skips = [e for e in shield.log if e.kind == "skipped"]
        assert skips and any(e.absorbed for e in skips) == absorb
        sizes[absorb] = sum(tested)
    assert sizes[True] < sizes[False]


@pytest.mark.parametrize("absorb", [True, False])
def test_resynthesis_after_skips_gets_every_row_since_the_last(
    absorb: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A re-synthesis after skips is given every row with new data since the last synthesis
    (the skips' rows are kept pending, grown in place on each skip), and nothing else."""
    taken: list[set[int]] = []  # the rows each trigger took, since the last one
    given: list[tuple[int, set[int]]] = []  # (triggers so far, changed_rows) per synthesis
    take, run = online_module.OnlineShield._take_changed, Synthesizer.run

    def take_spy(self: Any) -> set[int]:
        rows = take(self)
        taken.append(set(rows))
        return rows

    def run_spy(self: Synthesizer, counts: Any, *args: Any, **kwargs: Any) -> Any:
        rows = kwargs.get("changed_rows")
        if rows is not None:
            given.append((len(taken), {int(r) for r in rows}))
        return run(self, counts, *args, **kwargs)

    monkeypatch.setattr(online_module.OnlineShield, "_take_changed", take_spy)
    monkeypatch.setattr(Synthesizer, "run", run_spy)
    monkeypatch.setattr(online_module, "OnlineSkipper", partial(OnlineSkipper, absorb=absorb))
    shield = audited_walk(5, "max-risk", finite=True, steps=1500)
    assert shield.lost == 0
    assert sum(e.kind == "skipped" for e in shield.log) > 0
    last, checked = 0, 0
    for upto, rows in given:
        if upto == 0:
            continue  # the first synthesis
        since = set().union(*taken[last:upto])
        checked += len(taken[last:upto]) > 1  # skips came before this one
        assert rows == since
        last = upto
    assert checked > 0


def _arrays(state: SolverState) -> dict[str, np.ndarray]:
    """Every array of a solver state that an absorption rewrites (copies, for later)."""
    product = state.product
    assert product is not None
    out = {"V": state.V, "Q": state.Q, "W": state.almost_sure, "actions": state.action_mask}
    for name in ("row_ptr", "succ", "prob"):
        out[name] = getattr(product, name)
        out["mdp " + name] = getattr(product.mdp, name)
    if state.reverse is not None:
        out["reverse ptr"], out["reverse rows"] = state.reverse
    return {k: np.array(v, copy=True) for k, v in out.items() if v is not None}


@pytest.mark.parametrize("finite", [True, False])
def test_earlier_tables_unchanged_by_later_absorbed_skips(
    finite: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Absorptions write the V and Q of the state they installed in place (absorb.Held.owned):
    every table the online shield installed, its allowed sets and its synthesis's solver state
    (solver_state) are unchanged after all the later absorbed skips and re-syntheses."""
    from ltlshield.shield.synthesis import solver_state

    seen: list[tuple[Any, dict[Any, Any], dict[str, np.ndarray]]] = []
    set_table = online_module.OnlineShield._set_table

    def spy(self: Any, table: Any, rows: Any) -> None:
        state = solver_state(table)
        assert state is not None
        seen.append((table, allowed_sets(table), _arrays(state)))
        set_table(self, table, rows)

    monkeypatch.setattr(online_module.OnlineShield, "_set_table", spy)
    absorbed = 0
    for seed in range(4):
        shield = walk(seed, "max-risk", finite)
        absorbed += sum(e.absorbed for e in shield.log)
    assert absorbed > 5 and len(seen) > 5
    for table, allowed, arrays in seen:
        assert allowed_sets(table) == allowed
        state = solver_state(table)
        assert state is not None
        now = _arrays(state)
        assert now.keys() == arrays.keys()
        for name, before in arrays.items():
            assert np.array_equal(now[name], before), name


Walked = tuple[list[tuple[str, bool]], dict[str, np.ndarray]]


def walked(seed: int, mode: str, finite: bool) -> Walked:
    """An audited walk's log (kind, absorbed) and its final solver state's arrays."""
    shield = walk(seed, mode, finite)
    state = shield._synth.state
    assert state is not None
    return [(e.kind, e.absorbed) for e in shield.log], _arrays(state)


def assert_same_walks(runs: list[Walked], others: list[Walked]) -> None:
    """The same logs and final arrays, bit for bit."""
    for (log_a, arrays_a), (log_b, arrays_b) in zip(runs, others, strict=True):
        assert log_a == log_b
        assert arrays_a.keys() == arrays_b.keys()
        for name in arrays_a:
            a, b = arrays_a[name], arrays_b[name]
            assert a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8)), name


@pytest.mark.parametrize("mode", ["max-risk", "threshold"])
def test_in_place_absorption_matches_copies(mode: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Absorbing into the last absorption's own arrays (absorb.Buffers: MDP, product, reverse
    graph, W, actions) gives the log and, after every walk, the solver state that copying
    them each time gives, bit for bit."""
    import ltlshield.shield.absorb as absorb_module

    seeds = range(3)
    in_place = [walked(seed, mode, True) for seed in seeds]
    assert sum(a for log, _ in in_place for _, a in log) > 3
    monkeypatch.setattr(absorb_module, "_lies_in", lambda *args: False)
    copied = [walked(seed, mode, True) for seed in seeds]
    assert_same_walks(in_place, copied)


def test_unbounded_copies_into_spare_buffers_match_fresh_ones(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The unbounded test's copy of the model written into the buffers of the absorbed state
    it replaced (absorb.spare_of) gives the log and, after every walk, the solver state that
    fresh buffers give, bit for bit; and a spare that shares memory with the state copied
    from is not used (absorb._fits)."""
    import ltlshield.shield.absorb as absorb_module

    if native.growth() is None or native.online() is None:
        pytest.skip("compiled kernels not built")  # (the spare buffers are the kernels')
    used: list[bool] = []
    apply_compiled = absorb_module._apply_compiled

    def spy(*args: Any, spare: Any = None, **kwargs: Any) -> Any:
        done = apply_compiled(*args, spare=spare, **kwargs)
        if spare is not None and not isinstance(done, str) and done is not None:
            assert done.buffers is not None
            used.append(done.buffers.mdp[1] is spare.mdp[1])
        return done

    monkeypatch.setattr(absorb_module, "_apply_compiled", spy)
    seeds = range(8)
    spared = [walked(seed, "max-risk", False) for seed in seeds]
    assert sum(used) > 3
    monkeypatch.setattr(skipunbounded, "spare_of", lambda *args: None)
    used.clear()
    fresh = [walked(seed, "max-risk", False) for seed in seeds]
    assert not used
    assert_same_walks(spared, fresh)


def test_a_spare_sharing_the_states_memory_is_not_written() -> None:
    """``apply_rows(spare=)`` with the buffers the state itself lies in copies into fresh
    buffers: the state copied from keeps its arrays."""
    from ltlshield.shield import absorb as absorb_module
    from ltlshield.shield.skipbound import _changed_product_rows

    if native.growth() is None or native.online() is None:
        pytest.skip("compiled kernels not built")  # (the spare buffers are the kernels')
    checked = 0
    for seed in range(40):
        rng, _, counts, _, synth, _ = chain_start(seed, False)
        skipper = OnlineSkipper()
        for _ in range(6):
            counts, rows = add_counts(counts, rng, int(rng.integers(1, 3)))
            state, held = synth.state, skipper._held
            new = rows_of(estimate(counts), np.array(rows))
            if state is None or held is None or skipper._held_for is not state:
                skipper.check_rows(synth, new)
                continue
            if held.buffers is None or state.product is None:
                skipper.check_rows(synth, new)
                continue
            found = _changed_product_rows(state.product, state.V, new)
            if isinstance(found, str):
                break
            before = _arrays(state)
            applied = absorb_module.apply_rows(state, new, found, spare=held.buffers)
            if applied is not None:
                checked += 1
                assert applied.buffers is None or applied.buffers.mdp[1] is not held.buffers.mdp[1]
                for name, array in _arrays(state).items():
                    assert np.array_equal(array, before[name]), name
            skipper.check_rows(synth, new)
    assert checked > 3
