"""Robust values: the inner minimization against an LP, monotonicity, convergence to the point."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog
from test_product_build import action_monitor, bomb_monitor

from ltlshield.errors import ModelError
from ltlshield.mdp.counts import Counts
from ltlshield.mdp.estimate import estimate
from ltlshield.mdp.generate import random_mdp
from ltlshield.product import build_product
from ltlshield.solve import safety_values
from ltlshield.solve.robust import RobustRows


def lp_min(p_hat: np.ndarray, v: np.ndarray, eps: float) -> float:
    """min p·v s.t. p >= 0, Σp = 1, ||p - p_hat||_1 <= eps (variables p and t >= |p - p_hat|)."""
    k = p_hat.size
    c = np.concatenate([v, np.zeros(k)])
    eye = np.eye(k)
    a_ub = np.block([[eye, -eye], [-eye, -eye], [np.zeros((1, k)), np.ones((1, k))]])
    b_ub = np.concatenate([p_hat, -p_hat, [eps]])
    a_eq = np.concatenate([np.ones(k), np.zeros(k)])[None, :]
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[1.0], bounds=[(0, None)] * (2 * k))
    assert res.success
    return float(res.fun)


def test_robust_backup_matches_lp() -> None:
    rng = np.random.default_rng(5)
    lengths = rng.integers(0, 6, size=60)
    ptr = np.concatenate([[0], np.cumsum(lengths)])
    n_states = 20
    succ = rng.integers(0, n_states, size=int(ptr[-1])).astype(np.int32)
    prob = np.zeros(int(ptr[-1]))
    for r in range(60):
        w = rng.random(lengths[r]) + 0.01
        prob[ptr[r] : ptr[r + 1]] = w / w.sum()
    radius = rng.choice([0.0, 0.05, 0.3, 1.0, 2.0], size=60)
    values = rng.random(n_states)
    values[rng.random(n_states) < 0.3] = 1.0  # ties
    block = RobustRows.select(ptr, succ, prob, radius, np.arange(60))
    got = block.backup(values)
    for r in range(60):
        lo, hi = ptr[r], ptr[r + 1]
        if lo == hi:
            assert got[r] == 0.0
            continue
        # duplicate successors are separate outcomes with the same value: fine for the LP
        assert got[r] == pytest.approx(
            lp_min(prob[lo:hi], values[succ[lo:hi]], radius[r]), abs=1e-9
        )


def _scaled(counts: Counts, factor: int) -> Counts:
    return counts.with_counts(counts.row, counts.succ, counts.count * factor)


def _counts_of(seed: int) -> Counts:
    """Counts of about 20 samples per row with the proportions of a random MDP."""
    mdp = random_mdp(20, 3, seed=seed, label_density=0.4)
    rows = np.repeat(np.arange(60), np.diff(mdp.row_ptr))
    n = np.maximum(np.round(mdp.prob * 20), 1).astype(np.int64)
    return Counts(
        mdp.states, mdp.actions, 0, mdp.label_sets, mdp.label_of,
        rows.astype(np.int64), mdp.succ, n,
        np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0),
    )  # fmt: skip


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("horizon", [5, None])
def test_more_confidence_never_raises_values(seed: int, horizon: int | None) -> None:
    counts = _counts_of(seed)
    aut = bomb_monitor() if seed % 2 else action_monitor()
    point = safety_values(build_product(aut, estimate(counts)), horizon).V
    prev = point
    for c in (0.5, 0.9, 0.99, 0.999):
        prod = build_product(aut, estimate(counts, confidence=c))
        r = safety_values(prod, horizon, robust=True)
        assert (prev + 1e-9 >= r.V).all()
        prev = r.V


@pytest.mark.parametrize("horizon", [6, None])
def test_tighter_counts_converge_to_point_estimate(horizon: int | None) -> None:
    counts = _counts_of(7)
    aut = action_monitor()
    point = safety_values(build_product(aut, estimate(counts)), horizon).V
    gaps = []
    for factor in (1, 10, 100, 10_000, 1_000_000):
        prod = build_product(aut, estimate(_scaled(counts, factor), confidence=0.95))
        robust = safety_values(prod, horizon, robust=True).V
        assert (robust <= point + 1e-9).all()
        gaps.append(float((point - robust).max()))
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(gaps))
    assert gaps[-1] < 0.02


def test_robust_needs_confidence() -> None:
    prod = build_product(bomb_monitor(), estimate(_counts_of(1)))
    with pytest.raises(ModelError, match="confidence"):
        safety_values(prod, 3, robust=True)


def test_robust_warm_start_is_sound() -> None:
    counts = _counts_of(3)
    prod = build_product(action_monitor(), estimate(counts, confidence=0.9))
    cold = safety_values(prod, None, robust=True)
    for init in (cold.V, np.ones(prod.n_states), np.random.default_rng(1).random(prod.n_states)):
        warm = safety_values(prod, None, robust=True, init=init)
        np.testing.assert_allclose(warm.V, cold.V, atol=3e-10)
