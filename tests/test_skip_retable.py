"""A failed skip test finishes the re-synthesis (shield/absorb.py ``retable``,
``OnlineSkipper.check_rows(finish=True)`` / ``retabled``, ``Synthesizer.retabled``, online.py
``_retable``): when the exact finite-horizon check finds decisions changing, its values are
absorbed as a skip's are and only the table is built. Pinned to a fresh full synthesis from
the same counts: the solver state (values, W, actions, product rows, decision, reachable
set, table arrays), the table's allowed sets and values, over chains of count updates on
random models, random walks (audited: ``AuditedOnlineShield`` compares every re-tabled
re-synthesis), the grid world and (with minigrid) a MiniGrid training run; and the
same walk with the path off gives the same log and tables."""

from __future__ import annotations

import contextlib
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from test_online_skip import audited_gridworld_runs, audited_walk
from test_skip_absorb import assert_like_fresh, chain_start
from test_solve_warm import add_counts

import ltlshield.shield.online as online_module
import ltlshield.shield.resynth as resynth
from ltlshield.mdp.estimate import estimate
from ltlshield.shield.online import OnlineShield
from ltlshield.shield.online_diff import _coded_changes, _rewritten_changes, table_changes
from ltlshield.shield.skipaudit import allowed_sets, same_values
from ltlshield.shield.skipbound import rows_of
from ltlshield.shield.skipunbounded import OnlineSkipper
from ltlshield.shield.synthesis import Synthesizer
from ltlshield.solve import native

pytestmark = pytest.mark.filterwarnings("ignore::ltlshield.shield.runtime.ShieldWarning")


@pytest.fixture(autouse=True)
def _skip_test_on_small_products(monkeypatch: pytest.MonkeyPatch) -> None:
    """These products are small: run the skip test anyway (online.SKIP_MIN_PRODUCT_STATES)."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)


def same_document(a: Any, b: Any) -> bool:
    """The shield.json documents agree on every key but the table (values up to rounding:
    ``same_values``) and so do the stats but timings, the warm start's info, the solver's
    iterations and the examples (the first few in product state order, which an
    incremental product keeps from before)."""
    da, db = a.to_dict(), b.to_dict()
    keys = set(da) | set(db)
    assert "support" in keys
    sa, sb = a.stats, b.stats
    inexact = {"timings", "warm_start", "solver_iterations", "initial_value"}
    inexact |= {"unsafe_examples", "fallback_examples"}  # (the first few in state order)
    assert abs(sa["initial_value"] - sb["initial_value"]) <= 1e-9
    return all(da.get(k) == db.get(k) for k in keys - {"table", "stats"}) and all(
        sa.get(k) == sb.get(k) for k in (set(sa) | set(sb)) - inexact
    )


def retable_chain(seed: int, finite: bool = True) -> tuple[int, int]:
    """A chain of count updates tested with ``finish``: every re-tabled state and table is
    compared with a fresh synthesis, and so is every later table (skips, re-syntheses from
    the re-tabled state)."""
    rng, rule, counts, make, synth, table = chain_start(seed, finite)
    skipper = OnlineSkipper()
    pending: set[int] = set()
    retabled = runs = 0
    for _ in range(16):
        counts, rows = add_counts(counts, rng, int(rng.integers(1, 3)))
        pending |= set(rows)
        new = rows_of(estimate(counts), np.array(sorted(rows)))
        check = skipper.check_rows(synth, new, finish=True)
        fresh = make()
        fresh_table = fresh.run(counts, warm=False)
        assert fresh.state is not None
        if check.fixed:
            assert allowed_sets(fresh_table) == allowed_sets(table)
            continue
        if check.absorbed:
            got = skipper.retabled(synth)
            assert got is not None and synth.state is not None
            assert table_changes(table, got[0], got[1]) == table_changes(table, got[0])
            table = got[0]
            retabled += 1
            assert_like_fresh(synth.state, fresh.state, rule)
            assert allowed_sets(table) == allowed_sets(fresh_table)
            assert same_values(table, fresh_table)
            assert same_document(table, fresh_table)
            continue  # the state's counts stay the last run's: the rows stay pending
        skipper.settle(synth)
        table = synth.run(counts, changed_rows=sorted(pending))
        pending = set()
        runs += 1
        assert allowed_sets(table) == allowed_sets(fresh_table)
        assert same_values(table, fresh_table)
    return retabled, runs


@pytest.mark.parametrize("kernels", [True, False])
@pytest.mark.parametrize("incremental", [False, True])
@pytest.mark.parametrize("finite", [True, False])
def test_retabled_state_and_table_are_a_full_synthesis(
    finite: bool, incremental: bool, kernels: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    if incremental:  # the incremental re-synthesis path on these small products too
        monkeypatch.setattr(resynth, "MIN_PRODUCT_STATES", 0)
    with contextlib.nullcontext() if kernels else native.disabled():
        outcomes = [retable_chain(seed, finite) for seed in range(80)]
    assert sum(r for r, _ in outcomes) > 10 and sum(n for _, n in outcomes) > 10


@pytest.mark.parametrize("finite", [True, False])
@pytest.mark.parametrize("mode", ["max-risk", "threshold", "almost-sure"])
def test_online_retabled_resyntheses_are_full_syntheses(mode: str, finite: bool) -> None:
    """Random walks: every re-tabled re-synthesis (allowed sets and values) and every other
    table are a full synthesis's (``AuditedOnlineShield``)."""
    retabled = 0
    for seed in range(6):
        shield = audited_walk(seed, mode, finite=finite, steps=1500, audit_resyntheses=True)
        assert shield.lost == 0 and shield.resyntheses_lost == 0 and shield.retabled_lost == 0
        assert shield.retabled_checked == sum(e.retabled for e in shield.log)
        assert all(e.kind == "incremental" and e.warm for e in shield.log if e.retabled)
        retabled += shield.retabled_checked
    assert retabled > 0


def log_of(shield: OnlineShield) -> list[tuple[Any, ...]]:
    return [(e.step, e.reason, e.state, e.q, e.action, e.changed, e.decisions,
             e.kind == "skipped") for e in shield.log]  # fmt: skip


@pytest.mark.parametrize("seed", range(4))
def test_retabling_changes_no_trigger_and_no_table(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The same walk with the path on and off (a re-synthesis instead): the same triggers
    (the value check re-based alike), skips, changed decisions and final table, values to
    the table's rounding."""
    logs, tables = [], []
    for finish in (True, False):
        with monkeypatch.context() as mp:
            if not finish:
                mp.setattr(OnlineShield, "_finish", property(lambda self: False))
            shield = audited_walk(seed, "max-risk", finite=True, steps=1500)
        logs.append(log_of(shield))
        tables.append(shield.table)
        assert (shield.retabled_checked > 0) == finish
    assert logs[0] == logs[1]
    assert allowed_sets(tables[0]) == allowed_sets(tables[1])
    assert same_values(tables[0], tables[1])


def test_gridworld_training_retables_soundly() -> None:
    """The project's grid world (Q-learning, max-risk, H = 5): re-tabled re-syntheses happen
    and each equals a full synthesis."""
    checked = 0
    for shield in audited_gridworld_runs():
        assert shield.lost == 0 and shield.retabled_lost == 0
        checked += shield.retabled_checked
    assert checked > 0


class RetableAudit(OnlineShield):
    """Compares only the re-tabled re-syntheses with a full synthesis (cheaper than
    ``AuditedOnlineShield``'s audit of every skip)."""

    checked = 0
    lost = 0

    def _resynthesize(self, reason: str, s: str, q: int, action: str) -> bool:
        old = self.table
        done = super()._resynthesize(reason, s, q, action)
        if done and self.log[-1].retabled:
            assert old is not None and self.table is not None
            entry = self.log[-1]
            assert (entry.changed, entry.decisions) == table_changes(old, self.table)
            full = Synthesizer(self._parts, self._synth.rule, warn_unlabelled=False)
            full.initial_states = tuple(self._starts)
            fresh = full.run(self.counts(), warm=False)
            assert self.table is not None
            self.lost += allowed_sets(fresh) != allowed_sets(self.table)
            self.lost += not same_values(fresh, self.table)
            self.checked += 1
        return done


def test_minigrid_retabled_resyntheses_are_full_syntheses(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """MiniGrid LavaCrossingS9N1 (the issue's model, product ~7 400 states: the skip test
    runs at its real size), 100 000 training steps: every re-tabled re-synthesis equals a
    full synthesis."""
    pytest.importorskip("minigrid")
    from ltlshield.experiments.gym_setup import GymConfig, build_shield
    from ltlshield.experiments.gym_train import train_gym

    monkeypatch.undo()  # the real SKIP_MIN_PRODUCT_STATES
    base = GymConfig(adapter="minigrid", map="LavaCrossingS9N1", shield="online",
                     steps=100_000, eval_episodes=0)  # fmt: skip
    made: list[RetableAudit] = []

    def fn(adapter: Any) -> RetableAudit:
        plain = build_shield(adapter, base)
        sh = RetableAudit(
            plain._parts, plain.prior, actions=plain.actions, labels=plain.labels,
            prior_weight=plain.prior_weight, min_new_samples=plain.min_new_samples,
            rule=plain.rule,
        )  # fmt: skip
        made.append(sh)
        return sh

    train_gym(base, shield_fn=fn)
    assert made and sum(sh.checked for sh in made) >= 3
    assert sum(sh.lost for sh in made) == 0


def test_walk_without_kernels_retables_soundly() -> None:
    """The numpy paths (exact check, absorption) give re-tabled tables too, audited."""
    with native.disabled():
        shield = audited_walk(5, "max-risk", finite=True, steps=1500)
    assert shield.lost == 0 and shield.retabled_lost == 0 and shield.retabled_checked > 0


@pytest.mark.parametrize("finite", [True, False])
def test_decisions_on_the_failed_cone_equal_the_held_states(
    finite: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``retable`` deciding only on the failed test's cone (``decide_on``: the skips before
    proved their states' decisions) gives the state of deciding on every held state: the
    same decision, table arrays, reachable set and rewritten states, bit for bit."""
    import ltlshield.shield.skipunbounded as skipunbounded
    from ltlshield.shield.absorb import retable

    coned, smaller = [0], [0]

    def spy(state: Any, held: Any, rule: Any, decide_on: Any = None) -> Any:
        got = retable(state, held, rule, decide_on)
        if decide_on is None or got is None:
            return got
        coned[0] += 1
        assert held.states[decide_on].all()
        smaller[0] += int(np.count_nonzero(held.states)) > np.unique(decide_on).size
        want = retable(state, held, rule)
        assert want is not None
        assert np.array_equal(got[1], want[1])
        a, b = got[0], want[0]
        assert np.array_equal(a.allowed, b.allowed) and np.array_equal(a.fallback, b.fallback)
        assert np.array_equal(a.shielded, b.shielded)
        ta, tb = a.table, b.table
        assert np.array_equal(ta.values, tb.values) and ta.patterns == tb.patterns
        assert np.array_equal(ta.pattern_of, tb.pattern_of)
        assert np.array_equal(ta.fallback, tb.fallback)
        return got

    monkeypatch.setattr(skipunbounded, "retable", spy)
    outcomes = [retable_chain(seed, finite) for seed in range(40)]
    assert sum(r for r, _ in outcomes) > 5 and coned[0] == sum(r for r, _ in outcomes)
    assert smaller[0] > 0  # (skips before the failed test: more held states than its cone)


@pytest.mark.parametrize("seed", range(6))
def test_rewritten_changes_by_pattern_index_equal_the_numbered_diff(seed: int) -> None:
    """``_rewritten_changes``' shortcut (the new table's ranked lists extend the old's and
    are distinct: a changed index is a changed list) counts what numbering both tables'
    lists and sets counts, brute force too; other pattern lists (renumbered, repeated) take
    the numbered path."""
    rng = np.random.default_rng(seed)
    lists = [["a"], ["b"], ["a", "b"], ["b", "a"], ["c"], ["a", "c"], ["c", "a", "b"], []]
    for case in range(40):
        k = int(rng.integers(1, 6))
        old_p = [lists[i] for i in rng.permutation(len(lists))[:k]]
        new_p = old_p + [p for p in lists if p not in old_p][: int(rng.integers(0, 3))]
        if case % 4 == 1:  # renumbered: not a prefix
            new_p = new_p[::-1]
        if case % 4 == 2:  # a list twice
            new_p = [*new_p, new_p[0]]
        n = 50
        a = SimpleNamespace(patterns=old_p, pattern_of=rng.integers(0, len(old_p), n))
        pb = a.pattern_of.copy()
        if case % 4 == 1:  # the same lists under the reversed numbering
            pb = len(new_p) - 1 - pb
        at = np.sort(rng.choice(n, int(rng.integers(0, n)), replace=False)).astype(np.int64)
        moved = at[rng.random(at.size) < 0.4]
        pb[moved] = rng.integers(0, len(new_p), moved.size)
        b = SimpleNamespace(patterns=new_p, pattern_of=pb)
        got = _rewritten_changes(a, b, at)
        pa_at, pb_at = a.pattern_of[at], b.pattern_of[at]
        assert got == _coded_changes(a, b, pa_at, pb_at)
        want = (
            sum(old_p[i] != new_p[j] for i, j in zip(pa_at, pb_at, strict=True)),
            sum(set(old_p[i]) != set(new_p[j]) for i, j in zip(pa_at, pb_at, strict=True)),
        )
        assert got == want
