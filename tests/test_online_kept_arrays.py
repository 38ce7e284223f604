"""The online model keeps its count and prior arrays incrementally (shield/online_model.py):
``counts()`` and ``row_estimates`` must equal what a rebuild from the store and the prior
dictionaries gives, at every point of a run (states found online, prior functions, the
unknown-row rule, skipped re-syntheses, a pooled store's fractional weights, save/load)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_online_skip import random_walk

from ltlshield.mdp.counts import Counts, canonical_coo
from ltlshield.mdp.generate import random_mdp
from ltlshield.shield.online import OnlineShield
from ltlshield.shield.online_arrays import _gather
from ltlshield.shield.online_diff import _entry_changes, _kept_in_place, table_changes
from ltlshield.shield.rule import Rule
from ltlshield.shield.store import CellCounts
from ltlshield.solve import native

SPEC = "state bad\nsafety s: G !(bad & X bad)"


def rebuilt(shield: OnlineShield) -> Counts:
    """The Counts of ``shield`` from scratch: every store row and every prior row (the
    algorithm before the arrays were kept)."""
    n_a, index = len(shield.actions), shield._s_index
    obs: list[tuple[int, int, float]] = []
    for s, a, row in list(shield.store.rows(shield._states, shield.actions)):
        base = shield._index_of(s) * n_a + shield.actions.index(a)
        obs.extend((base, shield._index_of(n2), float(n)) for n2, n in row.items())
    n_s = len(shield._states)
    pri = [(r, j, w) for r, row in shield._prior_rows.items() for j, w in row.items()]
    if shield.unknown == "stay":
        pri += [(r, r // n_a, shield.prior_weight) for r in range(n_s * n_a)
                if not shield._prior_rows.get(r)]  # fmt: skip
    values = np.array([v for _, _, v in obs], np.float64)
    integral = bool((values == np.trunc(values)).all())
    if not integral:
        pri, obs = pri + obs, []

    def coo(entries: list[tuple[int, int, float]], dtype: type) -> tuple[np.ndarray, ...]:
        r0, j0, v0 = zip(*entries, strict=True) if entries else ((), (), ())
        return canonical_coo(np.array(r0, np.int64), np.array(j0, np.int64),
                             np.array(v0, dtype), n_s, dtype)  # fmt: skip

    r, j, c = coo(obs, np.int64)
    pr, pj, pv = coo(pri, np.float64)
    del index
    return Counts(
        tuple(shield._states), shield.actions, 0, tuple(shield._label_sets),
        np.asarray(shield._state_label, dtype=np.int32), r, j, c, pr, pj, pv,
    )  # fmt: skip


def assert_same(got: Counts, want: Counts) -> None:
    assert got.states == want.states
    for name in ("row", "succ", "count", "prior_row", "prior_succ", "prior_value"):
        a, b = getattr(got, name), getattr(want, name)
        assert a.tolist() == b.tolist(), name
        assert a.dtype == b.dtype, name


def unique_estimates(shield: OnlineShield, rows: list[int]) -> tuple[np.ndarray, ...]:
    """``row_estimates`` as it was before the merge sort (``np.unique`` over the keys of the
    gathered prior and observation entries, ``np.bincount`` sums): owner, succ, prob."""
    want = np.asarray(rows, dtype=np.int64)
    r, j, w = shield._observed()
    pr, pj, pv = shield._prior_coo()
    o_owner, o_pos = _gather(r, want)
    p_owner, p_pos = _gather(pr, want)
    live = w[o_pos] > 0
    owner = np.concatenate([p_owner, o_owner[live]])
    succ = np.concatenate([pj[p_pos], j[o_pos][live]]).astype(np.int64)
    weight = np.concatenate([pv[p_pos], w[o_pos][live]])
    n = max(len(shield._states), 1)
    key, inv = np.unique(owner * n + succ, return_inverse=True)
    total_w = np.bincount(inv, weights=weight, minlength=key.size)
    owner, succ = key // n, key % n
    keep = total_w > 0
    owner, succ, total_w = owner[keep], succ[keep], total_w[keep]
    per_row = np.bincount(owner, weights=total_w, minlength=want.size)
    return owner, succ, total_w / per_row[owner]


def assert_estimates(shield: OnlineShield, rows: list[int]) -> None:
    with native.disabled():  # the numpy path ...
        assert_estimates_once(shield, rows)
    assert_estimates_once(shield, rows)  # ... and the compiled kernel's, when built


def assert_estimates_once(shield: OnlineShield, rows: list[int]) -> None:
    new = shield.row_estimates(rows)
    assert new.rows.tolist() == rows
    owner, succ, prob = unique_estimates(shield, rows)  # bit for bit
    assert new.owner.tolist() == owner.tolist() and new.succ.tolist() == succ.tolist()
    assert new.prob.view(np.int64).tolist() == prob.view(np.int64).tolist()
    assert new.owner.dtype == np.int64 and new.succ.dtype == np.int64
    for k, r in enumerate(rows):
        weights = {j: w for j, w in shield._row_weights(r).items() if w > 0}
        total = sum(weights.values())
        mine = {int(j): float(p) for j, p in
                zip(new.succ[new.owner == k], new.prob[new.owner == k], strict=True)}  # fmt: skip
        assert mine.keys() == weights.keys()
        for j, p in mine.items():
            assert p == pytest.approx(weights[j] / total, rel=1e-12)


def walk(shield: OnlineShield, mdp: Any, rng: np.random.Generator, steps: int) -> None:
    """test_online_skip's random walk, the kept arrays compared with a rebuild every 97 steps."""

    def check(t: int) -> None:
        if t % 97 == 0:
            assert_same(shield.counts(), rebuilt(shield))
            n_rows = len(shield._states) * mdp.n_actions
            assert_estimates(shield, sorted(rng.choice(n_rows, size=min(6, n_rows),
                                                       replace=False).tolist()))  # fmt: skip

    random_walk(shield, mdp, rng, steps, after_step=check)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("unknown", ["stay", "unsafe"])
def test_kept_arrays_equal_a_rebuild_with_a_prior_function(seed: int, unknown: str) -> None:
    rng = np.random.default_rng(seed)
    mdp = random_mdp(int(rng.integers(8, 30)), 3, seed=seed, props=("bad",), label_density=0.2)
    labels = {s: set(mdp.label_sets[k]) for s, k in zip(mdp.states, mdp.label_of.tolist(),
                                                       strict=True)}  # fmt: skip
    half = set(mdp.states[::2])  # the prior knows every other state's rows

    def prior(s: Any, a: str) -> dict[str, float] | None:
        if s not in half:
            return None
        r = mdp.states.index(s) * mdp.n_actions + mdp.actions.index(a)
        lo, hi = int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])
        return {mdp.states[int(mdp.succ[k])]: float(mdp.prob[k]) for k in range(lo, hi)}

    shield = OnlineShield(SPEC, prior, actions=list(mdp.actions), labels=labels.__getitem__,
                          min_new_samples=2, mode="max-risk", delta=0.2, horizon=3,
                          unknown=unknown, prior_weight=2.0)  # fmt: skip
    walk(shield, mdp, rng, 1200)
    assert shield.log  # re-synthesized (or skipped) along the way


class HalfStore(CellCounts):
    """Fractional weights (a pooled store's kind): they go with the pseudo-counts."""

    def row(self, s: str, a: str) -> dict[str, float]:
        return {s2: n / 2 for s2, n in super().row(s, a).items()}

    def rows(self, states: Any, actions: Any) -> Any:
        for s, a, _ in list(super().rows(states, actions)):
            yield s, a, self.row(s, a)


def test_bulk_store_reads_equal_the_row_by_row_ones() -> None:
    """``CellCounts.rows_of`` (the online model's bulk read) gives what ``row`` gives key
    by key, a subclass's own ``row`` included."""
    for store in (CellCounts(), HalfStore()):
        for s, a, s2 in [("x", "go", "y"), ("x", "go", "y"), ("x", "go", "z"), ("y", "up", "x")]:
            store.record(s, a, s2)
        keys = [("x", "go"), ("y", "up"), ("z", "go"), ("x", "up")]
        assert store.rows_of(iter(keys)) == [store.row(s, a) for s, a in keys]
    assert HalfStore().rows_of([]) == []


def online_on(mdp: Any, **options: Any) -> OnlineShield:
    """An online shield of SPEC over ``mdp``'s actions and labels (states found online),
    max-risk 0.3 at H = 3 and a value check after 2 new samples unless ``options`` say
    otherwise."""
    labels = {s: set(mdp.label_sets[k]) for s, k in zip(mdp.states, mdp.label_of.tolist(),
                                                       strict=True)}  # fmt: skip
    rule = {"min_new_samples": 2, "mode": "max-risk", "delta": 0.3, "horizon": 3} | options
    return OnlineShield(SPEC, actions=list(mdp.actions), labels=labels.__getitem__, **rule)


class CountedStore(CellCounts):
    """A store without the bulk reads' fast path (``row`` overridden): the online model
    reads it row by row and the kept arrays are the same."""

    def row(self, s: str, a: str) -> Any:
        return dict(super().row(s, a))


def test_kept_arrays_with_a_store_read_row_by_row() -> None:
    mdp = random_mdp(14, 2, seed=4, props=("bad",), label_density=0.3)
    shield = online_on(mdp, store=CountedStore())
    walk(shield, mdp, np.random.default_rng(5), 500)
    assert shield.log


def test_kept_arrays_with_fractional_weights() -> None:
    mdp = random_mdp(15, 2, seed=3, props=("bad",), label_density=0.3)
    shield = online_on(mdp, store=HalfStore())
    walk(shield, mdp, np.random.default_rng(2), 600)
    assert shield.counts().has_prior and shield.counts().count.size == 0


def test_kept_arrays_survive_save_and_load(tmp_path: Any) -> None:
    mdp = random_mdp(12, 2, seed=5, props=("bad",), label_density=0.3)
    labels = {s: set(mdp.label_sets[k]) for s, k in zip(mdp.states, mdp.label_of.tolist(),
                                                       strict=True)}  # fmt: skip
    kw: dict[str, Any] = {"labels": labels.__getitem__}
    shield = OnlineShield(SPEC, actions=list(mdp.actions), min_new_samples=2, mode="max-risk",
                          delta=0.3, horizon=3, **kw)  # fmt: skip
    rng = np.random.default_rng(7)
    walk(shield, mdp, rng, 400)
    shield.save(tmp_path / "run")
    resumed = OnlineShield.load(tmp_path / "run", **kw)
    assert_same(resumed.counts(), rebuilt(resumed))
    for sh in (shield, resumed):
        sh.record(mdp.states[0], mdp.actions[0], mdp.states[1])
    assert_same(resumed.counts(), shield.counts())
    assert_same(resumed.counts(), rebuilt(resumed))


class Diffed(OnlineShield):
    """At every re-synthesis, the vectorized table diff equals the entry-by-entry one."""

    compared = 0
    in_place = 0  # diffs taken by the path of tables that keep the old states in place

    def _resynthesize(self, reason: str, s: str, q: int, action: str) -> bool:
        old = self.table
        done = super()._resynthesize(reason, s, q, action)
        if done:
            assert old is not None and self.table is not None
            self.in_place += _kept_in_place(old.data.arrays, self.table.data.arrays)
            want = _entry_changes(old, self.table)
            assert table_changes(old, self.table) == want
            assert (self.log[-1].changed, self.log[-1].decisions) == want
            self.compared += 1
        return done


@pytest.mark.parametrize("seed", range(3))
def test_table_changes_equal_the_entry_by_entry_diff(seed: int) -> None:
    rng = np.random.default_rng(seed)
    mdp = random_mdp(20, 3, seed=seed, props=("bad",), label_density=0.25)
    labels = {s: set(mdp.label_sets[k]) for s, k in zip(mdp.states, mdp.label_of.tolist(),
                                                       strict=True)}  # fmt: skip
    shield = Diffed(SPEC, actions=list(mdp.actions), labels=labels.__getitem__,
                    min_new_samples=2, mode="threshold", lam=0.8, horizon=3,
                    skip_unchanged=False)  # fmt: skip
    walk(shield, mdp, rng, 800)
    assert shield.compared > 3
    assert shield.in_place > 0  # the path of tables keeping the old states in place


@pytest.mark.parametrize("seed", range(3))
def test_table_changes_of_renumbered_tables_equal_the_entry_by_entry_diff(seed: int) -> None:
    """Tables numbering the same product states differently (other start-state orders) take
    the general path of the vectorized diff, with the entry-by-entry answer."""
    from ltlshield.shield.synthesis import Synthesizer

    mdp = random_mdp(30, 3, seed=seed, props=("bad",), label_density=0.25)
    tables: list[Any] = []
    for starts in (mdp.states[:6], mdp.states[:6][::-1]):
        synth = Synthesizer(SPEC, Rule.max_risk(0.1 * (1 + len(tables)), horizon=3))
        synth.initial_states = tuple(starts)
        tables.append(synth.run(mdp))
    old, new = tables
    assert not _kept_in_place(old.data.arrays, new.data.arrays)
    assert table_changes(old, new) == _entry_changes(old, new)


def test_growing_coo_keeps_what_it_handed_out() -> None:
    """Views handed out by GrowingCoo never change: appends write past them (in place while
    there is room), a replacement from inside them makes new buffers."""
    from ltlshield.shield.online_arrays import GrowingCoo

    def chunk(rows: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = np.array(rows, dtype=np.int64)
        return r, (r % 7).astype(np.int32), r * 0.5

    grown = GrowingCoo()
    kept = []
    rows: list[int] = []
    rng = np.random.default_rng(3)
    for _ in range(40):
        cut = len(rows) if rng.random() < 0.8 else int(rng.integers(len(rows) + 1))
        new = [int(x) for x in rng.integers(100, size=int(rng.integers(0, 30)))]
        rows = rows[:cut] + new
        got = grown.replace_from(cut, chunk(new))
        assert [a.tolist() for a in got] == [a.tolist() for a in chunk(rows)]
        assert not any(a.flags.writeable for a in got)
        kept.append((got, [a.copy() for a in got]))
    for got, copy in kept:  # every value handed out is as it was
        assert all(np.array_equal(a, b) for a, b in zip(got, copy, strict=True))
