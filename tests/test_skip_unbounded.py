"""The unbounded skip test (shield/skipunbounded.py) is sound: whenever it says no decision can
change, a full synthesis from the new counts gives the same allowed set in every product
state; and its bound bQ bounds |Q' - Q| of a full solve on the cone (within the solvers'
tolerance; unchanged off the cone). Random MDPs x two monitors x the three rules, and online
random walks with the skip test on."""

from __future__ import annotations

import numpy as np
import pytest
from test_online_skip import audited_walk
from test_product_build import action_monitor, bomb_monitor
from test_skipbound import allowed
from test_solve_warm import add_counts, base_counts

import ltlshield.shield.online as online_module
from ltlshield.mdp.estimate import estimate
from ltlshield.shield.rule import UNBOUNDED_TIE, Rule
from ltlshield.shield.skipbound import _changed_product_rows, rows_of
from ltlshield.shield.skipunbounded import UNBOUNDED_TOL, is_tolerance_safe, unbounded_fixed
from ltlshield.shield.synthesis import Synthesizer
from ltlshield.solve.rows import reverse_graph

pytestmark = pytest.mark.filterwarnings("ignore::ltlshield.shield.runtime.ShieldWarning")


def rule_of(rng: np.random.Generator, kind: int) -> Rule:
    if kind == 0:
        return Rule.max_risk(float(rng.choice([0.02, 0.1, 0.3, 0.6])), horizon=None)
    if kind == 1:
        return Rule.threshold(float(rng.choice([0.5, 0.9, 0.99])), horizon=None)
    return Rule.almost_sure(horizon=None)


def run_case(seed: int) -> tuple[int, int]:
    """One random model and chain of count updates; returns (skips, bounds checked)."""
    rng = np.random.default_rng(seed)
    n, n_a = int(rng.integers(3, 30)), int(rng.integers(1, 4))
    aut = bomb_monitor() if seed % 2 else action_monitor()
    rule = rule_of(rng, seed % 3)
    counts = base_counts(n, n_a, seed, float(rng.choice([0.0, 0.1])))
    starts = list(counts.states)
    synth = Synthesizer(aut, rule, initial_states=starts, warn_unlabelled=False)
    synth.run(counts)
    skips = bounds = 0
    for _ in range(4):
        old = synth.state
        assert old is not None and old.product is not None
        counts, rows = add_counts(counts, rng, int(rng.integers(1, 4)))
        new = rows_of(estimate(counts), np.array(rows))
        rev = reverse_graph(old.product)
        check = unbounded_fixed(old.product, old.V, old.Q, old.almost_sure, rule, new, rev,
                                old.error)  # fmt: skip
        fresh = Synthesizer(aut, rule, initial_states=starts, warn_unlabelled=False)
        fresh.run(counts)
        assert fresh.state is not None and fresh.state.product is not None
        if check.fixed:
            skips += 1
            assert allowed(fresh.state, rule) == allowed(old, rule)
        if check.cone and np.isfinite(check.bound):  # |Q'' - Q| <= bQ + both errors
            p_new = fresh.state.product
            idx = p_new.index_of(old.product.s_of, old.product.q_of)
            if (idx >= 0).all():
                q_new = fresh.state.Q.reshape(p_new.n_states, -1)[idx]
                q_old = old.Q.reshape(old.product.n_states, -1)
                slack = old.error + fresh.state.error + 1e-12
                assert np.abs(q_new - q_old).max() <= check.bound + slack
                bounds += 1
        synth = fresh
    return skips, bounds


@pytest.fixture(autouse=True)
def _skip_test_on_small_products(monkeypatch: pytest.MonkeyPatch) -> None:
    """These products are small: run the skip test anyway (online.SKIP_MIN_PRODUCT_STATES)."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)


def test_unbounded_skip_is_sound_on_random_models() -> None:
    outcomes = [run_case(seed) for seed in range(90)]
    assert sum(s for s, _ in outcomes) > 10 and sum(b for _, b in outcomes) > 10


def test_the_tolerance_check_sees_decisions_at_the_boundary() -> None:
    for seed in range(40):  # a model with a value strictly between 0 and 1
        counts = base_counts(12, 2, seed, 0.0)
        synth = Synthesizer(bomb_monitor(), Rule.max_risk(0.1, horizon=None),
                            initial_states=list(counts.states), warn_unlabelled=False)  # fmt: skip
        synth.run(counts)
        st = synth.state
        assert st is not None and st.product is not None
        q = st.Q.reshape(st.product.n_states, -1)
        loose = np.argwhere((q > 1e-6) & (q < 1 - 1e-6))
        if loose.size:
            break
    else:
        pytest.fail("no random model with a value strictly between 0 and 1")
    p, a = map(int, loose[0])
    # a rule whose boundary (1 - δ - its tie tolerance) is this Q, within the solvers'
    # tolerance: not safe to skip
    delta = 1.0 - float(q[p, a]) - UNBOUNDED_TIE + UNBOUNDED_TOL / 2
    rule = Rule.max_risk(delta, horizon=None)
    assert rule.tie == UNBOUNDED_TIE
    assert not is_tolerance_safe(st.product, st.Q, rule, st.almost_sure, st.error)


def test_unchanged_rows_are_fixed_and_a_changed_row_is_costed() -> None:
    counts = base_counts(10, 2, 5, 0.0)
    rule = Rule.max_risk(0.2, horizon=None)
    synth = Synthesizer(bomb_monitor(), rule, initial_states=list(counts.states),
                        warn_unlabelled=False)  # fmt: skip
    synth.run(counts)
    st = synth.state
    assert st is not None and st.product is not None
    same = rows_of(st.product.mdp, np.array([0, 3]))
    rev = reverse_graph(st.product)
    check = unbounded_fixed(st.product, st.V, st.Q, st.almost_sure, rule, same, rev, st.error)
    assert check.fixed or "tolerance" in check.reason
    rows = _changed_product_rows(st.product, st.V, same)
    assert not isinstance(rows, str) and (rows.half_d < 1e-12).all()


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("mode", ["max-risk", "threshold", "almost-sure"])
def test_online_unbounded_skips_lose_no_decision(seed: int, mode: str) -> None:
    shield = audited_walk(seed, mode, finite=False, steps=1000)  # a full synthesis at every skip
    assert shield.lost == 0
    assert {e.kind for e in shield.log} <= {"skipped", "incremental", "full"}
    assert all(e.decisions == 0 for e in shield.log if e.kind == "skipped")


def test_online_unbounded_runs_do_skip() -> None:
    seed = 5  # a random model where most unsafe states change no decision
    shield = audited_walk(seed, "max-risk", finite=False, steps=1500)
    assert shield.checked > 20 and shield.lost == 0  # skips, each checked by a full synthesis
