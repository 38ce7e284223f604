"""The skip bound (shield/skipbound.py) is sound: whenever it says no decision can change, a
full synthesis from the new counts gives the same allowed set in every product state; and its
Q bound really bounds |Q'_H - Q_H| (random MDPs x two monitors x the three rules)."""

from __future__ import annotations

import numpy as np
import pytest
from test_product_build import action_monitor, bomb_monitor
from test_solve_warm import add_counts, base_counts

from ltlshield.mdp.estimate import estimate
from ltlshield.shield.rule import Rule
from ltlshield.shield.skipbound import decisions_fixed, q_change_bound, rows_of
from ltlshield.shield.synthesis import SolverState, Synthesizer
from ltlshield.shield.table import decide
from ltlshield.solve import almost_sure_actions
from ltlshield.solve.rows import reverse_graph

# random models often make almost-sure shields vacuous: that warning is not what is tested
pytestmark = pytest.mark.filterwarnings("ignore::ltlshield.shield.runtime.ShieldWarning")


def allowed(state: SolverState, rule: Rule) -> dict[tuple[int, int], frozenset[int]]:
    """(s, q) -> allowed action indices, as the table holds them."""
    p = state.product
    assert p is not None
    mask = np.asarray(almost_sure_actions(p, state.almost_sure)).reshape(p.n_states, -1)
    got = decide(rule, state.Q.reshape(p.n_states, -1), mask).allowed
    return {
        (int(s), int(q)): frozenset(np.flatnonzero(row).tolist())
        for s, q, row in zip(p.s_of, p.q_of, got, strict=True)
    }


def rule_of(rng: np.random.Generator, kind: int, horizon: int) -> Rule:
    if kind == 0:
        return Rule.max_risk(float(rng.choice([0.02, 0.1, 0.3, 0.6])), horizon=horizon)
    if kind == 1:
        return Rule.threshold(float(rng.choice([0.5, 0.9, 0.99])), horizon=horizon)
    return Rule.almost_sure(horizon=horizon)


def run_case(seed: int, bound_first: bool = True) -> tuple[bool, bool]:
    """One random model and chain of count updates; returns (some skip, some non-skip).
    ``bound_first=False``: the exact check at once (one compiled call when built)."""
    rng = np.random.default_rng(seed)
    n, n_a = int(rng.integers(3, 30)), int(rng.integers(1, 4))
    aut = bomb_monitor() if seed % 2 else action_monitor()
    horizon = int(rng.integers(1, 7))
    rule = rule_of(rng, seed % 3, horizon)
    counts = base_counts(n, n_a, seed, float(rng.choice([0.0, 0.1])))
    counts = type(counts)(*[getattr(counts, f) for f in counts.__dataclass_fields__])
    starts = list(counts.states)
    synth = Synthesizer(aut, rule, initial_states=starts, warn_unlabelled=False)
    synth.run(counts)
    skipped = not_skipped = False
    for _ in range(4):
        old = synth.state
        assert old is not None and old.product is not None
        counts, rows = add_counts(counts, rng, int(rng.integers(1, 4)))
        new_mdp = estimate(counts)
        new = rows_of(new_mdp, np.array(rows))
        rev = reverse_graph(old.product)
        check = decisions_fixed(old.product, old.V, old.Q, old.almost_sure, rule, new, rev,
                                bound_first=bound_first)  # fmt: skip
        bound = q_change_bound(old.product, old.V, horizon, new, rev)
        before = allowed(old, rule)
        fresh = Synthesizer(aut, rule, initial_states=starts, warn_unlabelled=False)
        fresh.run(counts)
        assert fresh.state is not None and fresh.state.product is not None
        if not isinstance(bound, str):  # the bound bounds the change of every Q
            bq, cone = bound
            p_new = fresh.state.product
            idx = p_new.index_of(old.product.s_of, old.product.q_of)
            assert (idx >= 0).all()
            q_new = fresh.state.Q.reshape(p_new.n_states, -1)[idx]
            q_old = old.Q.reshape(old.product.n_states, -1)
            limit = np.zeros_like(q_old)
            limit[cone] = bq
            assert (np.abs(q_new - q_old) <= limit + 1e-12).all()
        if check.fixed:
            skipped = True
            after = allowed(fresh.state, rule)
            assert after == before  # same product states, same allowed sets
        else:
            not_skipped = True
        synth = fresh
    return skipped, not_skipped


@pytest.mark.parametrize("bound_first", [True, False])
def test_skip_is_sound_on_random_models(bound_first: bool) -> None:
    outcomes = [run_case(seed, bound_first) for seed in range(120)]
    assert any(s for s, _ in outcomes) and any(n for _, n in outcomes)


def test_nothing_changed_is_fixed() -> None:
    counts = base_counts(10, 2, 3, 0.0)
    rule = Rule.max_risk(0.1, horizon=4)
    synth = Synthesizer(bomb_monitor(), rule, initial_states=list(counts.states))
    synth.run(counts)
    st = synth.state
    assert st is not None and st.product is not None
    same = rows_of(st.product.mdp, np.array([0, 3]))
    check = decisions_fixed(st.product, st.V, st.Q, st.almost_sure, rule, same,
                            reverse_graph(st.product))  # fmt: skip
    assert check.fixed and check.bound == 0.0


@pytest.mark.parametrize("kind", [None, 0])
def test_unbounded_and_robust_give_up(kind: int | None) -> None:
    counts = base_counts(6, 2, 1, 0.0)
    synth = Synthesizer(bomb_monitor(), Rule.max_risk(0.1, horizon=3),
                        initial_states=list(counts.states))  # fmt: skip
    synth.run(counts)
    st = synth.state
    assert st is not None and st.product is not None
    rule = (
        Rule.max_risk(0.1, horizon=None)
        if kind is None
        else Rule.max_risk(0.1, horizon=3, confidence=0.9)
    )
    new = rows_of(st.product.mdp, np.array([1]))
    check = decisions_fixed(st.product, st.V, st.Q, st.almost_sure, rule, new,
                            reverse_graph(st.product))  # fmt: skip
    assert not check.fixed and check.reason


def test_skip_is_sound_when_a_region_state_may_leave_w() -> None:
    # seed 427: a W state's W-keeping row gains a successor outside W; the exact check kept
    # that state at value 1 and skipped a re-synthesis that changes a decision (fixed: W
    # states within H - 1 steps of such a state inside W are iterated)
    run_case(427)
    run_case(427, bound_first=False)
