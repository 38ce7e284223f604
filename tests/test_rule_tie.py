"""Ties within the solver's error: every solve path decides them alike (shield/rule.py, ``tie``).

Unbounded values are within ``error`` (<= 1e-10) of the true ones, so two solves of the same
model (cold, warm, incremental, the cone's policy runner) return different floats for the
same true value. With the finite horizons' tolerance (``TIE`` = 1e-12) a true tie -- two
actions of equal value, or a Q exactly on the max-risk boundary 1 - δ -- was decided by that
noise, and an online shield's incremental re-synthesis could allow a different set than a
full synthesis from the same counts. The model below has such a tie: from ``s`` action ``a``
leads to ``x``, which loops on itself and then reaches ``home`` (safe) or ``pit`` 3 : 1, action
``b`` to ``y``, which goes there 3 : 1 at once; both are worth exactly 0.75 (the loop's weight
does not matter), one by an iteration, the other by one backup."""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
import pytest

import ltlshield.shield.online as online_module
import ltlshield.solve.incremental as incremental
from ltlshield.mdp.counts_value import counts_from_transitions
from ltlshield.shield import resynth
from ltlshield.shield.rule import TIE, UNBOUNDED_TIE, Rule
from ltlshield.shield.skipbound import EPS
from ltlshield.shield.skipunbounded import UNBOUNDED_TOL, is_tolerance_safe
from ltlshield.shield.synthesis import Synthesizer
from ltlshield.shield.table import decide
from ltlshield.solve.values import safety_values

pytestmark = pytest.mark.filterwarnings("ignore::ltlshield.shield.runtime.ShieldWarning")


def tied_counts(stay: int) -> Any:
    """s: a -> x, b -> y, c -> pit; x loops (weight ``stay``), then home : pit = 3 : 1; y goes
    home : pit = 3 : 1 at once. V(x) = V(y) = 0.75 for every ``stay``."""
    transitions = [
        ("s", "a", "x", 1), ("s", "b", "y", 1), ("s", "c", "pit", 1),
        ("x", "a", "x", stay), ("x", "a", "home", 3), ("x", "a", "pit", 1),
        ("y", "a", "home", 3), ("y", "a", "pit", 1),
        ("home", "a", "home", 1), ("pit", "a", "pit", 1),
    ]  # fmt: skip
    states = ["s", "x", "y", "home", "pit"]
    return counts_from_transitions(states, ["a", "b", "c"], "s", {"pit": ["hot"]}, transitions)


def q_of_start(synth: Synthesizer) -> np.ndarray:
    st = synth.state
    assert st is not None and st.product is not None
    p = st.product
    at = int(np.flatnonzero((p.s_of == 0) & (p.q_of == 0))[0])  # ("s", 0): MDP state 0
    return np.asarray(st.Q, dtype=np.float64).reshape(p.n_states, -1)[at]


def test_the_unbounded_tolerance_is_above_what_two_solves_may_differ_by() -> None:
    assert Rule.max_risk(0.1, horizon=5).tie == TIE == 1e-12
    assert Rule.max_risk(0.1, horizon=None).tie == UNBOUNDED_TIE
    assert Rule.almost_sure(horizon=None, confidence=0.9).tie == UNBOUNDED_TIE
    for solver in (safety_values, incremental.incremental_unbounded):
        tol = inspect.signature(solver).parameters["tol"].default
        assert tol <= UNBOUNDED_TOL
    # a true tie computed by two solves (each within UNBOUNDED_TOL) stays a tie, and stays
    # farther from the moved boundary than the skip tests' widths (error + UNBOUNDED_TOL +
    # EPS per value, two values): such ties do not make every skip test give up
    width = 2.0 * (2.0 * UNBOUNDED_TOL + EPS)
    assert width < UNBOUNDED_TIE - 2.0 * UNBOUNDED_TOL


UNBOUNDED_RULES = [Rule.almost_sure(horizon=None), Rule.max_risk(0.25, horizon=None)]


@pytest.mark.parametrize("rule", UNBOUNDED_RULES)
def test_a_true_tie_is_decided_alike_by_the_incremental_and_a_full_synthesis(
    rule: Rule, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(resynth, "MIN_PRODUCT_STATES", 0)  # the incremental path, small model
    synth = Synthesizer("G !hot", rule)
    synth.run(tied_counts(4))
    hazards = 0
    for stay in (8, 12, 2):
        counts = tied_counts(stay)
        table = synth.run(counts, changed_rows=[3])  # x's row ("x", "a")
        assert table.stats["warm_start"].get("incremental") is True
        fresh = Synthesizer("G !hot", rule)
        ref = fresh.run(counts, warm=False)
        q_inc, q_full = q_of_start(synth), q_of_start(fresh)
        assert np.abs(q_inc - q_full).max() <= 2 * UNBOUNDED_TOL  # both within the error
        assert set(table.allowed_in("s", 0)) == set(ref.allowed_in("s", 0)) == {"a", "b"}
        # the tie is real: the two paths' floats differ by more than the finite tolerance,
        # and with it the two would not allow the same actions
        finite = rule.replace(horizon=10)
        old = [decide(finite, q[None, :2], np.zeros((1, 2), dtype=bool)).allowed for q in
               (q_inc, q_full)]  # fmt: skip
        hazards += not np.array_equal(*old)
    assert hazards > 0


def test_the_online_shield_agrees_with_full_syntheses_when_the_cone_solves_early(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The case that lost a decision last session: the cone's policy runner (exact values)
    answering without waiting, on a random walk whose fallback states have true ties; every
    skip and every re-synthesis is audited against a full synthesis."""
    from test_online_skip import audited_walk

    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)
    monkeypatch.setattr(incremental, "POLICY_WAIT", 0)
    for seed in range(3):
        shield = audited_walk(seed, "almost-sure", finite=False, steps=1500,
                              audit_resyntheses=True)  # fmt: skip
        assert shield.resyntheses_checked > 0
        assert shield.lost == 0 and shield.resyntheses_lost == 0


def test_fallback_comparisons_within_the_solver_error_are_uncertain_to_the_skip_test() -> None:
    """The skip tests' certainty check (``is_tolerance_safe``, ``_same_decisions``): a
    fallback comparison Q_a >= Q_b - tie that a re-solve (values within the stated error +
    ``UNBOUNDED_TOL``) could flip is uncertain, so the test gives up; one farther away is
    certain. The true tie itself (both 0.75) is certain with the unbounded tolerance."""
    rule = Rule.almost_sure(horizon=None)
    synth = Synthesizer("G !hot", rule)
    synth.run(tied_counts(4))
    st = synth.state
    assert st is not None and st.product is not None
    p = st.product
    at = int(np.flatnonzero((p.s_of == 0) & (p.q_of == 0))[0])
    assert not st.almost_sure[at]  # a fallback state: no action keeps W
    assert is_tolerance_safe(p, st.Q, rule, st.almost_sure, st.error)  # the true tie
    q = np.asarray(st.Q, dtype=np.float64).reshape(p.n_states, -1)
    for gap, safe in ((UNBOUNDED_TOL, False), (-UNBOUNDED_TOL, False), (1e-8, True)):
        moved = q.copy()  # Q_a on the boundary of "ties with b", moved by gap
        moved[at, 0] = moved[at, 1] - UNBOUNDED_TIE + gap
        assert is_tolerance_safe(p, moved.ravel(), rule, st.almost_sure, st.error) == safe
