"""The prior's pseudo-counts read by the compiled ``_online.prior_rows``
(shield/online_arrays.prior_arrays, the new-state trigger's ``counts()``): the arrays of the
numpy path bit for bit on random prior dictionaries (rows without a dict, empty dicts, zero
and fractional weights, int weights, both unknown-row rules, any first state), and equal
``counts()`` along online runs with a prior function; bad input is a ValueError or
TypeError, never a crash."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_online_kept_arrays import assert_same, rebuilt
from test_online_skip import random_walk

from ltlshield.mdp.generate import random_mdp
from ltlshield.shield import online as online_module
from ltlshield.shield import online_arrays
from ltlshield.shield.online import OnlineShield
from ltlshield.solve import native


def kernel() -> Any:
    k = native.online()
    if k is None or not hasattr(k, "prior_rows"):
        pytest.skip("compiled kernels not built")
    return k


def random_prior(rng: np.random.Generator, n: int, n_a: int) -> dict[int, dict[int, float]]:
    rows: dict[int, dict[int, float]] = {}
    for r in range(n * n_a):
        kind = rng.integers(5)
        if kind == 0:
            continue  # no dict: the unknown-row rule
        if kind == 1:
            rows[r] = {}  # an empty dict: the rule too
            continue
        succ = rng.choice(n, size=int(rng.integers(1, min(n, 6) + 1)), replace=False)
        weights = rng.choice([0.0, 0.5, 1.0, 2.5, 1e-300, 3.0], size=succ.size)
        row: dict[int, Any] = {int(j): float(w) for j, w in zip(succ, weights, strict=True)}
        if kind == 4 and row:  # (int weights: read as floats, as np.fromiter does)
            row[next(iter(row))] = 2
        rows[r] = row
    return rows


def same(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> bool:
    return all(x.dtype == y.dtype and x.tobytes() == y.tobytes() for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("seed", range(40))
def test_compiled_prior_rows_equal_the_numpy_path(seed: int) -> None:
    kernel()
    rng = np.random.default_rng(seed)
    n, n_a = int(rng.integers(1, 40)), int(rng.integers(1, 5))
    rows = random_prior(rng, n, n_a)
    for stay in (None, 0.5, 10.0):
        for first in (0, int(rng.integers(0, n + 1)), n):
            got = online_arrays.prior_arrays(rows, first, n, n_a, stay)
            with native.disabled():
                want = online_arrays.prior_arrays(rows, first, n, n_a, stay)
            assert same(got, want), (stay, first)
            assert got[0].dtype == np.int64 and got[1].dtype == np.int32


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("unknown", ["stay", "unsafe"])
def test_counts_with_a_prior_function_equal_a_rebuild(
    seed: int, unknown: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Along an online run with a prior function (new states named by the prior's rows),
    ``counts()`` with the kernel equals the rebuild and the numpy path's counts."""
    kernel()
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)
    rng = np.random.default_rng(seed)
    mdp = random_mdp(int(rng.integers(10, 30)), 3, seed=seed, props=("bad",), label_density=0.2)
    labels = {s: set(mdp.label_sets[k]) for s, k in zip(mdp.states, mdp.label_of.tolist(),
                                                       strict=True)}  # fmt: skip
    known = set(mdp.states[::3])

    def prior(s: Any, a: str) -> dict[str, float] | None:
        if s not in known:
            return None
        r = mdp.states.index(s) * mdp.n_actions + mdp.actions.index(a)
        lo, hi = int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])
        return {mdp.states[int(mdp.succ[k])]: float(mdp.prob[k]) for k in range(lo, hi)}

    shield = OnlineShield("state bad\nsafety s: G !(bad & X bad)", prior,
                          actions=list(mdp.actions), labels=labels.__getitem__,
                          min_new_samples=2, mode="max-risk", delta=0.2, horizon=3,
                          unknown=unknown, prior_weight=0.7)  # fmt: skip

    def check(t: int) -> None:
        if t % 53 == 0:
            got = shield.counts()
            assert_same(got, rebuilt(shield))
            with native.disabled():
                plain = shield._prior_arrays(0)
            assert same((got.prior_row, got.prior_succ, got.prior_value), plain)

    random_walk(shield, mdp, rng, 600, after_step=check)


def test_prior_rows_refuses_bad_input() -> None:
    k = kernel()
    ok = {0: {1: 1.0}, 1: {}, 3: {0: 2.0, 2: 0.5}}
    r, j, w = k.prior_rows(ok, 0, 4, 2, 1.0, 3)
    assert np.frombuffer(r, np.int64).tolist() == [0, 1, 2, 3, 3]
    assert np.frombuffer(j, np.int32).tolist() == [1, 0, 1, 0, 2]
    assert np.frombuffer(w, np.float64).tolist() == [1.0, 1.0, 1.0, 2.0, 0.5]
    for args in [
        ({0: {5: 1.0}}, 0, 1, 1, None, 3),  # successor past n
        ({0: {-1: 1.0}}, 0, 1, 1, None, 3),  # negative successor
        ({0: {"x": 1.0}}, 0, 1, 1, None, 3),  # not an int
        ({0: {2**70: 1.0}}, 0, 1, 1, None, 3),  # too large
        (ok, 3, 1, 2, None, 3),  # hi < lo
        (ok, -1, 1, 2, None, 3),
        (ok, 0, 1, 0, None, 3),  # n_actions 0
        (ok, 0, 1, 1, None, 0),  # n 0
        (ok, 0, 1, 1, None, 2**40),  # n past int32
    ]:
        with pytest.raises(ValueError):
            k.prior_rows(*args)
    for args in [
        ({0: [1, 2]}, 0, 1, 1, None, 3),  # a row's value not a dict
        ({0: {1: "w"}}, 0, 1, 1, None, 3),  # a weight not a number
        ([1], 0, 1, 1, None, 3),  # not a dict
        (ok, 0, 1, 1, "stay", 3),  # stay not a number
    ]:
        with pytest.raises(TypeError):
            k.prior_rows(*args)
