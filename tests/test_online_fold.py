"""The fold of the recorded (row, successor) pairs into the kept observation arrays
(shield/online_arrays.fold_pairs): the compiled ``_online.fold_pairs`` pass gives the numpy
path's arrays and touched rows bit for bit, plus the int64 count array ``counts()`` uses;
bad input is a ValueError or TypeError, never a crash."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from ltlshield.mdp.counts import canonical_coo
from ltlshield.shield import online_arrays
from ltlshield.solve import native


def kernel() -> Any:
    k = native.online()
    if k is None or not hasattr(k, "fold_pairs"):
        pytest.skip("compiled kernels not built")
    return k


def observed(rng: np.random.Generator, n: int, n_rows: int, size: int, frac: bool = False) -> Any:
    r = rng.integers(n_rows, size=size)
    j = rng.integers(n, size=size)
    w = rng.integers(1, 9, size=size).astype(np.float64) + (0.5 if frac else 0.0)
    rr, jj, ww = canonical_coo(r, j, w, n, np.float64)
    return rr, jj.astype(np.int32), ww


def pairs(rng: np.random.Generator, n: int, n_rows: int, size: int) -> np.ndarray:
    both = np.empty(2 * size, dtype=np.int64)
    both[0::2] = rng.integers(n_rows, size=size)
    both[1::2] = rng.integers(n, size=size)
    return both


def same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("seed", range(40))
def test_compiled_fold_equals_the_numpy_fold(seed: int) -> None:
    kernel()
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 30))
    n_rows = n * int(rng.integers(1, 4))
    obs = observed(rng, n, n_rows, int(rng.integers(0, 80)), frac=seed % 7 == 3)
    add = pairs(rng, n, n_rows, int(rng.integers(1, 60)))
    got, rows, c = online_arrays.fold_pairs(obs, add, n)
    with native.disabled():
        want, want_rows, none = online_arrays.fold_pairs(obs, add, n)
    assert none is None
    for x, y in zip(got, want, strict=True):
        assert same(x, y)
    assert rows.tolist() == want_rows.tolist()
    if seed % 7 == 3:  # (fractional weights: no count array)
        assert c is None
    else:
        assert c is not None and c.dtype == np.int64 and c.tolist() == want[2].tolist()


def test_fold_into_empty_arrays_and_repeated_pairs() -> None:
    kernel()
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0))
    add = np.array([3, 1, 3, 1, 0, 2, 3, 0], dtype=np.int64)
    (r, j, w), rows, c = online_arrays.fold_pairs(empty, add, 4)
    assert r.tolist() == [0, 3, 3] and j.tolist() == [2, 0, 1] and w.tolist() == [1, 1, 2]
    assert rows.tolist() == [0, 3] and c is not None and c.tolist() == [1, 1, 2]


def call(k: Any, r: Any, j: Any, w: Any, keys: Any, n: int, room: int | None = None) -> Any:
    size = len(r) + len(keys) if room is None else room
    return k.fold_pairs(
        r, j, w, keys, n, np.empty(size, np.int64), np.empty(size, np.asarray(j).dtype),
        np.empty(size), np.empty(size, np.int64), np.empty(max(len(keys), 0), np.int64),
    )  # fmt: skip


def test_fold_refuses_bad_input() -> None:
    k = kernel()
    r = np.array([0, 0, 2], np.int64)
    j = np.array([0, 1, 1], np.int32)
    w = np.array([1.0, 2.0, 3.0])
    keys = np.array([1, 4, 4], np.int64)
    assert call(k, r, j, w, keys, 2)[:2] == (4, 2)
    bad = [
        (r, j, w, keys[::-1].copy(), 2),  # keys not ascending
        (r, j, w, np.array([-1], np.int64), 2),  # negative key
        (r, np.array([0, 2, 1], np.int32), w, keys, 2),  # successor >= n
        (r, np.array([1, 0, 1], np.int32), w, keys, 2),  # (r, j) not ascending
        (np.array([0, 0, 0], np.int64), np.array([1, 1, 1], np.int32), w, keys, 2),  # repeats
        (np.array([-1, 0, 2], np.int64), j, w, keys, 2),  # negative row
        (r, j, w, keys, 0),  # n < 1
    ]
    for args in bad:
        with pytest.raises(ValueError):
            call(k, *args)
    with pytest.raises(ValueError):
        call(k, r, j, w, keys, 2, room=5)  # outputs too small
    with pytest.raises(ValueError):
        call(k, r, j[:2], w, keys, 2)  # lengths differ
    with pytest.raises(TypeError):
        call(k, r, j, w.astype(np.float32), keys, 2)
    with pytest.raises(ValueError):
        call(k, r.astype(np.int32), j, w, keys, 2)  # r must be int64
    with pytest.raises(TypeError):
        k.fold_pairs(r, j, w, keys, 2, None, None, None, None, None)
    out = [np.empty(6, np.int64), np.empty(6, np.int32), np.empty(6), np.empty(6, np.int64)]
    out[1].flags.writeable = False
    with pytest.raises(TypeError):
        k.fold_pairs(r, j, w, keys, 2, *out, np.empty(3, np.int64))


@pytest.mark.parametrize("seed", range(40))
def test_compiled_pair_rows_equal_the_numpy_ones(seed: int) -> None:
    """``rows_with_pairs`` (the skip test's observations: some rows with the pairs added,
    nothing folded) by ``_online.pair_rows`` and by numpy: the same arrays, bit for bit."""
    kernel()
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(1, 30))
    n_rows = n * int(rng.integers(1, 4))
    obs = observed(rng, n, n_rows, int(rng.integers(0, 80)), frac=seed % 5 == 2)
    add = pairs(rng, n, n_rows, int(rng.integers(1, 60)))
    want = np.unique(rng.integers(n_rows, size=int(rng.integers(1, 12))))
    if seed % 4 == 1:  # (rows with pairs for sure)
        want = np.union1d(want, add[0::2][:3])
    got = online_arrays.rows_with_pairs(obs, add, want, n)
    with native.disabled():
        want_arrays = online_arrays.rows_with_pairs(obs, add, want, n)
    for x, y in zip(got, want_arrays, strict=True):
        assert same(x, y)


def test_pair_rows_refuses_bad_input() -> None:
    k = kernel()
    r = np.array([0, 0, 2], np.int64)
    j = np.array([0, 1, 1], np.int32)
    w = np.array([1.0, 2.0, 3.0])
    add = np.array([0, 1, 2, 0, 0, 1], np.int64)
    rows, succ, weight = k.pair_rows(r, j, w, add, np.array([0, 2], np.int64), 2)
    assert np.frombuffer(rows, np.int64).tolist() == [0, 0, 2, 2]
    assert np.frombuffer(succ, np.int32).tolist() == [0, 1, 0, 1]
    assert np.frombuffer(weight).tolist() == [1.0, 4.0, 1.0, 3.0]
    bad = [
        (r, j, w, add, np.array([2, 0], np.int64), 2),  # want not ascending
        (r, j, w, add, np.array([-1], np.int64), 2),  # negative row
        (r, j, w, add, np.array([2**63 - 1], np.int64), 2),  # (row + 1 would overflow)
        (r, np.array([1, 0, 1], np.int32), w, add, np.array([0], np.int64), 2),  # unsorted
        (r, np.array([0, 3, 1], np.int32), w, add, np.array([0], np.int64), 2),  # j >= n
        (r, j, w, np.array([0, 5], np.int64), np.array([0], np.int64), 2),  # pair succ >= n
        (r, j, w, np.array([-3, 0], np.int64), np.array([0], np.int64), 2),  # negative pair
        (r, j, w, add[:3], np.array([0], np.int64), 2),  # odd pairs length
        (r, j[:2], w, add, np.array([0], np.int64), 2),  # lengths differ
        (r, j, w, add, np.array([0], np.int64), 0),  # n < 1
        (r.astype(np.int32), j, w, add, np.array([0], np.int64), 2),  # r must be int64
    ]
    for args in bad:
        with pytest.raises(ValueError):
            k.pair_rows(*args)
    with pytest.raises(TypeError):
        k.pair_rows(r, j, w.astype(np.float32), add, np.array([0], np.int64), 2)
    with pytest.raises(TypeError):
        k.pair_rows(r, j, w, [0, 1], np.array([0], np.int64), 2)


@pytest.mark.parametrize("seed", range(6))
def test_pair_rows_over_a_wide_span_of_rows(seed: int) -> None:
    """Wanted rows far apart (the kernel finds a pair's row by binary search instead of its
    dense table): still the numpy path's arrays."""
    kernel()
    rng = np.random.default_rng(200 + seed)
    n, n_rows = 7, 300_000
    obs = observed(rng, n, n_rows, 400)
    add = pairs(rng, n, n_rows, 50)
    add[0::2][:10] = obs[0][:10]  # (pairs on rows with entries)
    want = np.unique(np.concatenate([[0, n_rows - 1], obs[0][:6], add[0::2][:8]]))
    got = online_arrays.rows_with_pairs(obs, add, want, n)
    with native.disabled():
        expected = online_arrays.rows_with_pairs(obs, add, want, n)
    for x, y in zip(got, expected, strict=True):
        assert same(x, y)
