"""The skip test's recorded pairs grouped per (row, successor) (shield/online_arrays:
``group_pairs``, ``grouped_estimates``): the compiled ``_online.group_pairs`` and
``_online.pair_estimates`` give the numpy paths' arrays bit for bit, and the estimates equal
the pairs' reference path (``rows_with_pairs`` on every pair, then ``numpy_estimates``); bad
input is a ValueError or TypeError, never a crash."""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
import pytest

from ltlshield.mdp.counts import canonical_coo
from ltlshield.shield import online_arrays
from ltlshield.shield.online_arrays import EMPTY_GROUPS
from ltlshield.solve import native


def kernel() -> Any:
    k = native.online()
    if k is None or not hasattr(k, "pair_estimates"):
        pytest.skip("compiled kernels not built")
    return k


def coo(rng: np.random.Generator, n: int, n_rows: int, size: int, zeros: bool = False) -> Any:
    r = rng.integers(n_rows, size=size)
    j = rng.integers(n, size=size)
    w = rng.integers(1, 9, size=size).astype(np.float64)
    rr, jj, ww = canonical_coo(r, j, w, n, np.float64)
    if zeros and ww.size:  # (kept entries may hold a weight of 0: dropped by the estimate)
        ww = ww.copy()
        ww[::3] = 0.0
    return rr, jj.astype(np.int32), ww


def flat(rng: np.random.Generator, n: int, n_rows: int, size: int) -> list[int]:
    both = np.empty(2 * size, dtype=np.int64)
    both[0::2] = rng.integers(n_rows, size=size)
    both[1::2] = rng.integers(n, size=size)
    return both.tolist()


def same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.tobytes() == b.tobytes()


def grouped(pairs: list[int], cuts: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``pairs`` grouped in steps ending at ``cuts`` (as the skip tests take them)."""
    groups, start = EMPTY_GROUPS, 0
    for end in [*cuts, len(pairs)]:
        groups = online_arrays.group_pairs(groups, pairs[:end], start)
        start = end
    return groups


@pytest.mark.parametrize("seed", range(30))
def test_grouping_in_steps_equals_the_numpy_grouping_at_once(seed: int) -> None:
    kernel()
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 20))
    n_rows = n * int(rng.integers(1, 4))
    pairs = flat(rng, n, n_rows, int(rng.integers(0, 120)))
    cuts = sorted(2 * rng.integers(0, len(pairs) // 2 + 1, size=3))
    got = grouped(pairs, [int(c) for c in cuts])
    with native.disabled():
        at_once = online_arrays.group_pairs(EMPTY_GROUPS, pairs, 0)
        in_steps = grouped(pairs, [int(c) for c in cuts])
    for x, y, z in zip(got, at_once, in_steps, strict=True):
        assert same(x, y) and same(x, z)
    key = [(a, b) for a, b in zip(pairs[0::2], pairs[1::2], strict=True)]
    assert got[2].sum() == len(key) and len(got[0]) == len(set(key))
    back = online_arrays.expanded_pairs(got)
    assert sorted(key) == list(zip(back[0::2].tolist(), back[1::2].tolist(), strict=True))


def test_wide_rows_and_successors_are_grouped_too() -> None:
    """Rows past 2^31 or successors past 2^32 (no 64-bit radix key): the comparison sort."""
    kernel()
    pairs = [2**40, 3, 5, 2**33, 2**40, 3, 0, 0, 5, 1]
    got = online_arrays.group_pairs(EMPTY_GROUPS, pairs, 0)
    with native.disabled():
        want = online_arrays.group_pairs(EMPTY_GROUPS, pairs, 0)
    for x, y in zip(got, want, strict=True):
        assert same(x, y)
    assert got[0].tolist() == [0, 5, 5, 2**40] and got[2].tolist() == [1.0, 1.0, 1.0, 2.0]


@pytest.mark.parametrize("seed", range(40))
def test_compiled_estimates_equal_the_numpy_and_the_reference_ones(seed: int) -> None:
    kernel()
    rng = np.random.default_rng(50 + seed)
    n = int(rng.integers(1, 25))
    n_rows = n * int(rng.integers(1, 4))
    prior = coo(rng, n, n_rows, int(rng.integers(0, 60)))
    obs = coo(rng, n, n_rows, int(rng.integers(0, 80)), zeros=seed % 3 == 0)
    pairs = flat(rng, n, n_rows, int(rng.integers(0, 60)))
    groups = online_arrays.group_pairs(EMPTY_GROUPS, pairs, 0)
    want = np.unique(rng.integers(n_rows, size=int(rng.integers(1, 12))))
    if seed % 4 == 1 and pairs:  # (rows with pairs for sure)
        want = np.union1d(want, pairs[0::2][:3])
    if seed % 5 == 4:
        prior = (prior[0], prior[1].astype(np.int64), prior[2])
    got = online_arrays.grouped_estimates(want, prior, obs, groups, n)
    with native.disabled():
        numpy = online_arrays.grouped_estimates(want, prior, obs, groups, n)
        add = np.array(pairs, dtype=np.int64)
        rows = online_arrays.rows_with_pairs(obs, add, want, n) if add.size else obs
        reference = online_arrays.numpy_estimates(want, prior, rows, n)
    for name in ("rows", "owner", "succ", "prob"):
        x, y, z = getattr(got, name), getattr(numpy, name), getattr(reference, name)
        assert same(x, y) and same(x, z), name


def outputs(room: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.empty(room, np.int64), np.empty(room, np.int64), np.empty(room)


def test_group_pairs_refuses_bad_input() -> None:
    k = kernel()
    e, ef = np.zeros(0, np.int64), np.zeros(0)
    r, j, c = np.array([0, 1], np.int64), np.array([2, 0], np.int64), np.array([1.0, 2.0])
    out = outputs(4)
    m = k.group_pairs(r, j, c, [1, 0, 0, 2, 7, 7], 2, *out)
    assert out[0][:m].tolist() == [0, 1, 7]
    assert out[2][:m].tolist() == [2.0, 2.0, 1.0]  # (0, 2) twice
    bad_values = [
        (r, j, c, [0, 1, 2], 0),  # odd number of new items
        (r, j, c, [0, 1], 3),  # start past the end
        (r, j, c, [0, 1], -1),  # negative start
        (r, j, c, [0, -1], 0),  # negative successor
        (r, j, c, [0, "x"], 0),  # not an int
        (r, j, c, [0, 2**70], 0),  # not an int64
        (r[::-1].copy(), j, c, [], 0),  # groups out of order
        (r, j, np.array([1.0, 0.0]), [], 0),  # a count of 0
        (r, j[:1], c, [], 0),  # lengths differ
        (r.astype(np.int32), j, c, [], 0),  # int32 rows
    ]
    for args in bad_values:
        with pytest.raises(ValueError):
            k.group_pairs(*args, *outputs(8))
    with pytest.raises(ValueError):  # no room for both
        k.group_pairs(r, j, c, [5, 5, 6, 6], 0, *outputs(3))
    with pytest.raises(ValueError):  # an output over an input
        k.group_pairs(r, j, c, [5, 5], 0, out[0], r, out[2])
    with pytest.raises(ValueError):  # int32 outputs
        k.group_pairs(r, j, c, [], 0, np.empty(4, np.int32), out[1], out[2])
    with pytest.raises(TypeError):
        k.group_pairs(r, j, c, np.array([0, 1]), 0, *outputs(4))  # (a list, not an array)
    with pytest.raises(TypeError):
        k.group_pairs(r, j, c.astype(np.float32), [], 0, *outputs(4))
    read_only = outputs(4)
    read_only[2].flags.writeable = False
    with pytest.raises(TypeError):
        k.group_pairs(r, j, c, [], 0, *read_only)
    assert k.group_pairs(e, e, ef, [], 0, *outputs(0)) == 0


def test_pair_estimates_refuses_bad_input() -> None:
    k = kernel()
    pr, pj, pv = np.array([0, 1], np.int64), np.array([0, 1], np.int32), np.array([1.0, 1.0])
    r, j, w = np.array([0, 0], np.int64), np.array([0, 1], np.int32), np.array([1.0, 3.0])
    dr, dj, dc = np.array([1], np.int64), np.array([0], np.int64), np.array([2.0])
    want = np.array([0, 1], np.int64)
    owner, succ, prob = k.pair_estimates(pr, pj, pv, r, j, w, dr, dj, dc, want)
    assert np.frombuffer(owner, np.int64).tolist() == [0, 0, 1, 1]
    assert np.frombuffer(succ, np.int64).tolist() == [0, 1, 0, 1]
    assert np.frombuffer(prob).tolist() == [2 / 5, 3 / 5, 2 / 3, 1 / 3]
    ok = [pr, pj, pv, r, j, w, dr, dj, dc, want]
    changes: list[tuple[int, Any]] = [
        (9, np.array([1, 0], np.int64)),  # want not ascending
        (9, np.array([-1], np.int64)),  # negative row
        (9, np.array([2**63 - 1], np.int64)),  # (row + 1 would overflow)
        (9, np.array([0], np.int32)),  # int32 want
        (4, np.array([1, 0], np.int32)),  # successors not ascending
        (4, np.array([-2, 0], np.int32)),  # negative successor
        (7, np.array([-1], np.int64)),  # negative grouped successor
        (3, np.array([1, 0], np.int64)),  # rows not sorted
        (1, pj[:1]),  # lengths differ
        (6, dr.astype(np.int32)),  # int32 grouped rows
    ]
    for at, value in changes:
        args = list(ok)
        args[at] = value
        with pytest.raises(ValueError):
            k.pair_estimates(*args)
    args = list(ok)
    args[2] = pv.astype(np.float32)
    with pytest.raises(TypeError):
        k.pair_estimates(*args)


@pytest.mark.parametrize("seed", range(20))
def test_folding_the_groups_equals_folding_the_pairs(seed: int) -> None:
    """``fold_groups`` (the kernel fed the groups' sorted keys) gives ``fold_pairs``' arrays,
    rows and count array on the same pairs, bit for bit, kernels on and off."""
    kernel()
    rng = np.random.default_rng(300 + seed)
    n = int(rng.integers(1, 20))
    n_rows = n * int(rng.integers(1, 4))
    obs = coo(rng, n, n_rows, int(rng.integers(0, 80)))
    pairs = flat(rng, n, n_rows, int(rng.integers(1, 60)))
    groups = online_arrays.group_pairs(EMPTY_GROUPS, pairs, 0)
    want = online_arrays.fold_pairs(obs, np.array(pairs, dtype=np.int64), n)
    for off in (False, True):
        with native.disabled() if off else contextlib.nullcontext():
            got = online_arrays.fold_groups(obs, groups, n)
        for x, y in zip(got[0], want[0], strict=True):
            assert same(x, y)
        assert same(got[1], want[1])
        assert (got[2] is None) == off and (off or same(got[2], want[2]))
