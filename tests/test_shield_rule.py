"""The rule as a value (issue 10): one definition of "allowed" for synthesis, table and the
online re-check; ``synthesize(spec, model, rule=...)`` and the old keywords agree."""

from __future__ import annotations

import numpy as np
import pytest
from test_shield_support import bomb_monitor, random_mdp

from ltlshield import Rule
from ltlshield.errors import UserError
from ltlshield.mdp.counts import counts_from_transitions
from ltlshield.shield.online import OnlineShield
from ltlshield.shield.rule import TIE
from ltlshield.shield.synthesis import Synthesizer, make_rule, solver_state, synthesize
from ltlshield.shield.table import decide


def test_constructors_validate_and_compare_as_values():
    assert Rule.max_risk(0.1, horizon=5) == Rule("max-risk", 0.1, None, 5, None)
    assert Rule.threshold(1) == Rule.from_options("threshold", lam=1.0)
    assert Rule.almost_sure(horizon=None).describe() == "almost-sure, unbounded horizon"
    assert Rule.max_risk(0.2).replace(horizon=3).horizon == 3
    assert hash(Rule.max_risk(0.1)) == hash(Rule.max_risk(0.1))
    for bad in (
        lambda: Rule("paranoid"),
        lambda: Rule.max_risk(1.5),
        lambda: Rule.max_risk(True),  # a bool is not a probability
        lambda: Rule("max-risk"),
        lambda: Rule("almost-sure", delta=0.1),
        lambda: Rule.threshold(0.5, horizon=-1),
        lambda: Rule.almost_sure(confidence=1.0),
    ):
        with pytest.raises(UserError):
            bad()


def test_one_definition_for_arrays_and_for_one_action():
    rng = np.random.default_rng(0)
    q = rng.random((50, 4))
    q[3] = 0.9 - TIE / 2  # ties within the tolerance count as meeting the rule
    region = rng.random((50, 4)) < 0.5
    for rule in (Rule.max_risk(0.1), Rule.threshold(0.8), Rule.almost_sure()):
        mask = rule.mask(q, region)
        best = q.max(axis=1)
        one = [[rule.allows(q[i, a], best[i], region[i, a]) for a in range(4)] for i in range(50)]
        assert mask.tolist() == one
    assert Rule.max_risk(0.1).mask(q)[3].all()


def test_rule_keyword_equals_the_old_keywords():
    mdp = random_mdp(np.random.default_rng(3), n_states=15)
    old = synthesize(bomb_monitor(), mdp, mode="threshold", lam=0.9, horizon=4)
    new = synthesize(bomb_monitor(), mdp, rule=Rule.threshold(0.9), horizon=4)
    assert new.rule == old.rule == Rule.threshold(0.9, horizon=4)
    assert new.to_dict()["table"] == old.to_dict()["table"]
    assert synthesize(bomb_monitor(), mdp=mdp).rule == Rule.almost_sure()  # old keyword
    with pytest.raises(UserError, match="not both"):
        synthesize(bomb_monitor(), mdp, rule=Rule.max_risk(0.1), delta=0.2)
    with pytest.raises(UserError, match="must be a Rule"):
        make_rule("max-risk")  # type: ignore[arg-type]


def test_decide_uses_the_rule_and_never_leaves_a_row_empty():
    q = np.array([[0.5, 0.2], [0.95, 0.99]])
    d = decide(Rule.max_risk(0.1), q)
    assert d.allowed.tolist() == [[True, False], [True, True]]
    assert d.fallback.tolist() == [True, False]


def test_synthesizer_owns_the_solver_state_not_the_runtime():
    mdp = random_mdp(np.random.default_rng(5), n_states=12)
    synth = Synthesizer(bomb_monitor(), Rule.max_risk(0.1, horizon=None))
    first = synth.run(mdp)
    state = synth.state
    assert state is not None and solver_state(first) is state
    second = synth.run(mdp)  # warm-started from the first run's values
    assert second.product_states() == first.product_states()
    for s, q in first.product_states():
        assert second.allowed_in(s, q) == first.allowed_in(s, q)
    shield = synthesize(bomb_monitor(), mdp, rule=Rule.max_risk(0.1))
    assert not hasattr(shield, "solver") and not hasattr(shield.table, "solver")
    assert "solver" not in type(shield).__slots__ and "solver" not in type(shield.table).__slots__


def test_online_recheck_uses_the_tables_rule():
    """A row observed to reach the hot state fails the max-risk rule exactly when the
    synthesized table would block it: the same Rule decides both."""
    prior = counts_from_transitions(
        ["a", "b", "h"], ["go", "stay"], "a", {"h": ["hot"]}, (),
        prior=[(s, act, s2, 1.0) for s, s2 in (("a", "b"), ("b", "b"), ("h", "h"))
               for act in ("go", "stay")],
    )  # fmt: skip
    online = OnlineShield("G !hot", prior, rule=Rule.max_risk(0.3, horizon=2), min_new_samples=1)
    online.reset("a")
    online.record("a", "go", "h")  # P(h | a, go) = 1/2 > 0.3: no longer allowed
    assert online.step("go", "b") is True
    assert online.log[-1].reason == "value"
    assert "go" not in online.allowed_in("a", 0)
    assert online.rule == Rule.max_risk(0.3, horizon=2)
    assert online.options == {"mode": "max-risk", "delta": 0.3, "lam": None, "horizon": 2,
                              "confidence": None, "support": None}  # fmt: skip
