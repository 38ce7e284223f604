"""resynth.decide_update's compiled path (``_growth.decide_rows``: the previous decision
copied, the rule and its fallback on the redone states in one call) gives the numpy path's
allowed and fallback arrays exactly, for the max-risk and threshold rules (values on the
rule's bar, ties within the fallback's tolerance, NaN, rows past the previous decision);
bad input is a ValueError or TypeError."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from ltlshield.shield.resynth import decide_update
from ltlshield.shield.rule import Rule
from ltlshield.solve import native

RULES = (
    Rule("max-risk", delta=0.1, horizon=5),
    Rule("max-risk", delta=0.3, horizon=None),
    Rule("threshold", lam=0.9, horizon=5),
    Rule("threshold", lam=0.5, horizon=None),
)


def random_case(seed: int) -> tuple[SimpleNamespace, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n_a = int(rng.integers(1, 6))
    n_old = int(rng.integers(1, 60))
    n = n_old + int(rng.integers(0, 10))
    Q = rng.random((n, n_a))
    pick = rng.random((n, n_a))
    Q[pick < 0.15] = 0.9 - Rule("max-risk", delta=0.1, horizon=5).tie  # (on the bar)
    Q[(pick > 0.15) & (pick < 0.25)] = rng.choice([0.0, 1.0, 0.5, -0.0])
    Q[(pick > 0.25) & (pick < 0.27)] = np.nan
    low = rng.random(n) < 0.3  # rows admitting nothing: the fallback, ties within its tolerance
    Q[low] = rng.random((int(low.sum()), n_a)) * 0.01
    prev = SimpleNamespace(
        allowed=rng.random((n_old, n_a)) < 0.5, fallback=rng.random(n_old) < 0.2
    )  # fmt: skip
    redo = rng.random(n) < rng.random()
    redo[n_old:] = True
    return prev, Q, np.zeros((n, n_a), bool), redo


@pytest.mark.parametrize("seed", range(80))
def test_decide_rows_compiled_equal_numpy(seed: int) -> None:
    if native.growth() is None:
        pytest.skip("compiled kernels not built")
    prev, Q, mask, redo = random_case(seed)
    for rule in RULES:
        got, got_states = decide_update(rule, prev, Q, mask, redo)
        with native.disabled():
            want, want_states = decide_update(rule, prev, Q, mask, redo)
        assert got.allowed.shape == want.allowed.shape and got.allowed.dtype == bool
        assert np.array_equal(got.allowed, want.allowed)
        assert np.array_equal(got.fallback, want.fallback) and got.fallback.dtype == bool
        assert np.array_equal(got_states, want_states)


def test_decide_rows_almost_sure_runs_numpy() -> None:
    prev, Q, mask, redo = random_case(3)
    mask[:] = np.random.default_rng(0).random(mask.shape) < 0.5
    rule = Rule("almost-sure", horizon=None)
    got, _ = decide_update(rule, prev, Q, mask, redo)
    assert np.array_equal(got.allowed[redo & ~got.fallback], mask[redo & ~got.fallback])


def test_decide_rows_refuses_bad_input() -> None:
    kernel = native.growth()
    if kernel is None:
        pytest.skip("compiled kernels not built")
    pa, pf = np.ones(3, bool), np.zeros(1, bool)
    q, s = np.zeros(6), np.array([0, 1], np.int64)
    al, fb = np.zeros(6, bool), np.zeros(2, bool)
    kernel.decide_rows(pa, pf, q, s, 3, 0, 0.9, 0.0, 1e-9, al, fb)  # (fine)
    for bad in (
        (pa, pf, q, np.array([0, 2]), 3, 0, 0.9, 0.0, 1e-9, al, fb),  # a state out of range
        (pa, pf, q, np.array([-1]), 3, 0, 0.9, 0.0, 1e-9, al, fb),
        (pa, pf, q, s, 3, 2, 0.9, 0.0, 1e-9, al, fb),  # almost-sure: not this kernel's
        (pa, pf, q, s, 0, 0, 0.9, 0.0, 1e-9, al, fb),  # no actions
        (pa, pf, q[:5], s, 3, 0, 0.9, 0.0, 1e-9, al, fb),  # not whole rows
        (pa[:2], pf, q, s, 3, 0, 0.9, 0.0, 1e-9, al, fb),  # previous rows not whole
        (np.ones(9, bool), np.zeros(3, bool), q, s, 3, 0, 0.9, 0.0, 1e-9, al, fb),  # n_old > n
        (pa, pf, q, s, 3, 0, 0.9, 0.0, 1e-9, al[:3], fb),  # allowed too short
        (pa, pf, q, s, 3, 0, 0.9, 0.0, 1e-9, al, fb[:1]),  # fallback too short
    ):
        with pytest.raises(ValueError):
            kernel.decide_rows(*bad)
    wrong: tuple[tuple[Any, ...], ...] = (
        (pa, pf, q.astype(np.float32), s, 3, 0, 0.9, 0.0, 1e-9, al, fb),
        (pa, pf, q, s.astype(float), 3, 0, 0.9, 0.0, 1e-9, al, fb),
        (pa, pf, q, s, 3, 0, 0.9, 0.0, 1e-9, al.astype(np.int64), fb),
        (pa, pf, q, s, 3, 0, 0.9, 0.0, 1e-9, al, np.zeros(2, bool)[::-1]),  # not writable-C
        (pa, pf, q.reshape(2, 3), s, 3, 0, 0.9, 0.0, 1e-9, al, fb),  # two-dimensional
    )
    for bad in wrong:
        with pytest.raises((TypeError, ValueError)):
            kernel.decide_rows(*bad)
    ro = np.zeros(6, bool)
    ro.flags.writeable = False
    with pytest.raises(TypeError):
        kernel.decide_rows(pa, pf, q, s, 3, 0, 0.9, 0.0, 1e-9, ro, fb)
