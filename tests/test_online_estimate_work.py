"""The skip test's row estimates in one compiled call (shield/online_arrays.EstimateWork,
``_online.estimate_pairs``): on random online runs they equal, bit for bit, the path of
``_recorded_rows`` + ``grouped_estimates`` (``OnlineModel._estimating = False``) and the
pairs' reference (every recorded pair added to the kept arrays, then ``numpy_estimates``),
with prior functions (fractional pseudo-counts), both unknown-row rules, folds of the groups
past ``MAX_GROUPS`` and estimate work arrays too small; bad input to the kernel is a
ValueError or TypeError, never a crash."""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
import pytest
from test_online_groups import coo, flat
from test_online_kept_arrays import assert_same, rebuilt
from test_online_skip import random_walk

from ltlshield.mdp.generate import random_mdp
from ltlshield.shield import online as online_module
from ltlshield.shield import online_arrays, online_model
from ltlshield.shield.online import OnlineShield
from ltlshield.shield.online_arrays import EMPTY_GROUPS, EstimateWork
from ltlshield.shield.skipbound import NewRows
from ltlshield.solve import native

SPEC = "state bad\nsafety s: G !(bad & X bad)"


def kernel() -> Any:
    k = native.online()
    if k is None or not hasattr(k, "estimate_pairs"):
        pytest.skip("compiled kernels not built")
    return k


@pytest.fixture(autouse=True)
def _skip_test_on_small_products(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)


def reference(shield: OnlineShield, want: np.ndarray) -> NewRows | None:
    """The estimates of ``want`` from the kept arrays and every pair recorded since the last
    fold (``rows_with_pairs`` + ``numpy_estimates``), read without changing the model; None
    when the recorded pairs do not hold the observations (no mark)."""
    if shield._obs is None or shield._obs_new is None or not want.size:
        return None
    if shield._obs_mark != shield._mark_now():
        return None
    n = max(len(shield._states), 1)
    pairs = np.array(shield._obs_new, dtype=np.int64)
    with native.disabled():
        observed = online_arrays.rows_with_pairs(shield._obs, pairs, want, n)
        return online_arrays.numpy_estimates(want, shield._prior_coo(), observed, n)


def same_rows(a: NewRows, b: NewRows) -> bool:
    return (
        a.rows.tolist() == b.rows.tolist() and a.owner.tolist() == b.owner.tolist()
        and a.succ.tolist() == b.succ.tolist() and a.owner.dtype == b.owner.dtype == np.int64
        and a.succ.dtype == b.succ.dtype == np.int64
        and a.prob.view(np.int64).tolist() == b.prob.view(np.int64).tolist()
    )  # fmt: skip


def run(seed: int, unknown: str, fused: bool, tiny: bool) -> tuple[OnlineShield, list[NewRows]]:
    """A random walk under an online shield with a prior function on every other state
    (fractional weights); every row estimate it made (checked against ``reference``)."""
    rng = np.random.default_rng(seed)
    mdp = random_mdp(int(rng.integers(8, 30)), 3, seed=seed, props=("bad",), label_density=0.2)
    labels = {s: set(mdp.label_sets[k]) for s, k in zip(mdp.states, mdp.label_of.tolist(),
                                                       strict=True)}  # fmt: skip
    half = set(mdp.states[::2])

    def prior(s: Any, a: str) -> dict[str, float] | None:
        if s not in half:
            return None
        r = mdp.states.index(s) * mdp.n_actions + mdp.actions.index(a)
        lo, hi = int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])
        return {mdp.states[int(mdp.succ[k])]: 0.3 * float(mdp.prob[k]) for k in range(lo, hi)}

    shield = OnlineShield(SPEC, prior, actions=list(mdp.actions), labels=labels.__getitem__,
                          min_new_samples=2, mode="max-risk", delta=0.2, horizon=3,
                          unknown=unknown, prior_weight=1.5)  # fmt: skip
    shield._estimating = fused
    if tiny:  # (estimates past the work arrays' room: grown, that test estimated apart)
        shield._estimate_work._est = (np.empty(1, np.int64), np.empty(1, np.int64), np.empty(1))
    made: list[NewRows] = []
    plain = shield.skip_estimates

    def recorded(rows: Any) -> NewRows:  # (an Estimated made here: the fused test reads it)
        want = np.asarray(rows, dtype=np.int64)
        ref = reference(shield, want)
        got = online_arrays.made(plain(rows))
        assert ref is None or same_rows(got, ref)
        made.append(got)
        return got

    shield.skip_estimates = recorded  # type: ignore[method-assign]
    random_walk(shield, mdp, rng, 900)
    return shield, made


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("unknown", ["stay", "unsafe"])
@pytest.mark.parametrize("max_groups", [4096, 6])
def test_fused_estimates_equal_the_grouped_path(
    seed: int, unknown: str, max_groups: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    kernel()
    monkeypatch.setattr(online_model, "MAX_GROUPS", max_groups)
    fused, got = run(seed, unknown, True, tiny=seed % 2 == 1)
    plain, want = run(seed, unknown, False, tiny=False)
    assert len(got) == len(want) > 0  # the same tests, the same estimates
    assert all(same_rows(a, b) for a, b in zip(got, want, strict=True))
    assert [e.kind for e in fused.log] == [e.kind for e in plain.log]
    assert_same(fused.counts(), plain.counts())
    assert_same(fused.counts(), rebuilt(fused))


def test_work_groups_stay_valid_until_the_second_estimate() -> None:
    """The groups handed out lie in one of two buffer triples in turn; what a call returns
    is left alone by the next one."""
    k = kernel()
    rng = np.random.default_rng(3)
    n, n_rows = 40, 60
    prior, observed = coo(rng, n, n_rows, 80), coo(rng, n, n_rows, 120, zeros=True)
    work = EstimateWork()
    pairs: list[int] = []
    kept = None
    for step in range(12):
        before = None if kept is None else [x.copy() for x in kept[2]]
        pairs += flat(rng, n, n_rows, int(rng.integers(0, 30)))
        want = np.unique(rng.integers(n_rows, size=int(rng.integers(1, 20))))
        old = kept
        args = work.inputs(kept, pairs, want, prior, observed)
        m, e = k.estimate_pairs(*args)
        kept, apart = work.taken(args, m, e, n)
        new = online_arrays.copied_estimates(args, e) if apart is None else apart
        if old is not None and before is not None:  # (the previous groups: unchanged)
            assert all(x.tolist() == y.tolist() for x, y in zip(old[2], before, strict=True))
        with native.disabled():
            groups = online_arrays.group_pairs(EMPTY_GROUPS, pairs, 0)
            ref = online_arrays.grouped_estimates(want, prior, observed, groups, n)
        assert all(x.tolist() == y.tolist() for x, y in zip(kept[2], groups, strict=True))
        assert same_rows(new, ref), step
        assert not kept[2][0].flags.writeable


def test_estimate_pairs_refuses_bad_input() -> None:
    k = kernel()
    rng = np.random.default_rng(1)
    prior, observed = coo(rng, 10, 20, 30), coo(rng, 10, 20, 30)
    groups = online_arrays.group_pairs(EMPTY_GROUPS, flat(rng, 10, 20, 8), 0)
    want = np.array([1, 4, 7], np.int64)

    def outs(room: int = 64, est: int = 64) -> list[np.ndarray]:
        return [np.empty(room, np.int64), np.empty(room, np.int64), np.empty(room),
                np.empty(est, np.int64), np.empty(est, np.int64), np.empty(est)]  # fmt: skip

    m, e = k.estimate_pairs(*prior, *observed, *groups, [3, 2, 3, 2], 0, want, *outs())
    assert m == groups[0].size + (0 if ((groups[0] == 3) & (groups[1] == 2)).any() else 1)
    assert e >= 0
    m2, e2 = k.estimate_pairs(*prior, *observed, *groups, [3, 2], 0, want, *outs(est=0))
    assert e2 == (-e if e else 0) and m2 == m  # (too little room: the entries needed)
    unsorted = (groups[0][::-1].copy(), groups[1], groups[2])
    out = outs()
    bad: list[tuple[Any, ...]] = [
        (*prior, *observed, *groups, [1, 2, 3], 0, want, *outs()),  # odd number of items
        (*prior, *observed, *groups, [1, -2], 0, want, *outs()),  # negative item
        (*prior, *observed, *groups, [1, "x"], 0, want, *outs()),  # not an int
        (*prior, *observed, *groups, [], 5, want, *outs()),  # start past the end
        (*prior, *observed, *groups, [], -1, want, *outs()),
        (*prior, *observed, *unsorted, [], 0, want, *outs()),  # groups not canonical
        (*prior, *observed, *groups, [], 0, want[::-1].copy(), *outs()),  # want descending
        (*prior, *observed, *groups, [], 0, np.array([-1], np.int64), *outs()),
        (*prior, *observed, *groups, [1, 1] * 40, 0, want, *outs(room=2)),  # no room
        (*prior, *observed, *groups, [], 0, want, *outs()[:5], np.empty(3)),  # est lengths
        (*prior, *observed, *groups, [], 0, want, out[0], out[0], *out[2:]),  # aliased
        (*prior, *observed, *groups, [], 0, want, *out[:3], groups[0], *out[4:]),  # input
        (prior[0][:-1], *prior[1:], *observed, *groups, [], 0, want, *outs()),  # lengths
        (*prior, *observed, *groups, [], 0, want.astype(np.int32), *outs()),  # want int32
    ]
    for args in bad:
        with pytest.raises(ValueError):
            k.estimate_pairs(*args)
    types: list[tuple[Any, ...]] = [
        (*prior, *observed, *groups, (1, 2), 0, want, *outs()),  # a tuple, not a list
        (*prior, *observed, *groups, [], 0, want, *outs()[:5], np.empty(64, np.float32)),
        (prior[0].astype(np.float64), *prior[1:], *observed, *groups, [], 0, want, *outs()),
    ]
    read_only = outs()
    read_only[0].flags.writeable = False
    types.append((*prior, *observed, *groups, [], 0, want, *read_only))
    for args in types:
        with pytest.raises(TypeError):
            k.estimate_pairs(*args)
    with contextlib.suppress(ValueError):  # (successors out of order in a row)
        swapped = (observed[0], observed[1][::-1].copy(), observed[2])
        k.estimate_pairs(*prior, *swapped, *groups, [], 0, np.arange(20), *outs(est=4096))
