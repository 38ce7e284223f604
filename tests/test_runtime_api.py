"""The runtime Shield: stepping, choosing, counters, errors, fail-safe, JSON round trip."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from test_shield_support import bomb_monitor, random_mdp

from ltlshield.automata.safety import SINK
from ltlshield.errors import RuntimeShieldError, UserError
from ltlshield.shield.runtime import Shield
from ltlshield.shield.synthesis import synthesize


def hand_doc() -> dict:
    """Two cells: 'a' (plain) and 'b' (bomb); 'go' toggles, 'stay' stays."""
    v_ok = {"go": 1.0, "stay": 1.0}
    return {
        "format": "ltlshield.shield/1",
        "spec": "G !(bomb & X bomb & X X bomb)",
        "mode": {"kind": "almost-sure", "delta": None, "lambda": None, "horizon": 3,
                 "confidence": None},
        "actions": ["go", "stay"],
        "states": ["a", "b"],
        "labels": {"b": ["bomb"]},
        "automaton": bomb_monitor().to_json_obj(),
        "initial": {"state": "a", "q": 0},
        "table": {
            "0": {"a": {"allowed": ["go", "stay"], "values": v_ok},
                  "b": {"allowed": ["go", "stay"], "values": v_ok}},
            "1": {"b": {"allowed": ["go"], "values": {"go": 1.0, "stay": 0.0}}},
            "2": {"a": {"allowed": ["go", "stay"], "values": v_ok}},
        },
    }  # fmt: skip


def test_stepping_follows_the_automaton():
    sh = Shield.from_dict(hand_doc())
    assert (sh.state, sh.q) == ("a", 0)
    assert sh.allowed() == ["go", "stay"]
    sh.step("go", "b")
    assert (sh.state, sh.q) == ("b", 0)  # q is the state after reading L(a) ∪ {go}
    sh.step("stay", "b")
    assert (sh.state, sh.q) == ("b", 1)
    assert sh.allowed() == ["go"]
    assert sh.value("stay") == 0.0 and sh.value("go") == 1.0
    assert sh.choose(["stay", "go"]) == "go"
    assert (sh.decisions, sh.interventions) == (1, 1)
    sh.step("go", "a")
    assert (sh.state, sh.q) == ("a", 2)
    assert sh.violations == 0


def test_choose_prefers_the_agents_order_then_the_safest():
    sh = Shield.from_dict(hand_doc())
    sh.reset("b", 1)
    assert sh.choose(["go"]) == "go"
    assert sh.choose(["stay"]) == "go"  # substitution: the safest allowed action
    assert sh.choose([]) == "go"
    assert sh.decisions == 3 and sh.interventions == 1  # empty proposals are not interventions
    sh.reset_counters()
    assert sh.decisions == sh.interventions == 0


def test_violating_step_is_counted_and_the_monitor_restarts():
    sh = Shield.from_dict(hand_doc(), on_unknown="monitor")
    sh.reset("b", 1)
    sh.step("stay", "b")  # not allowed, but the agent did it anyway: (b, 2) is doomed
    # issue 9, defect 4: the violation is counted at the step that makes it (reaching the
    # third bomb letter, whatever comes next); it was 0 here before, so an episode ending on
    # the bomb counted nothing
    assert (sh.state, sh.q, sh.violations) == ("b", 2, 1)
    sh.step("go", "a")  # the third bomb letter read: the same violation, not counted again
    assert sh.violations == 1
    assert (sh.state, sh.q) == ("a", 0)


def test_unknown_names_raise_clear_errors():
    sh = Shield.from_dict(hand_doc())
    for call in (lambda: sh.choose(["jump"]), lambda: sh.step("jump", "a"),
                 lambda: sh.value("jump")):  # fmt: skip
        with pytest.raises(RuntimeShieldError, match="unknown action 'jump'"):
            call()
    with pytest.raises(RuntimeShieldError, match="unknown MDP state"):
        sh.reset("zzz")
    with pytest.raises(RuntimeShieldError, match="product state"):
        sh.reset("a", 1)  # (a, 1) is not in the table
    with pytest.raises(RuntimeShieldError, match="automaton state"):
        sh.allowed_in("a", 7)
    assert issubclass(RuntimeShieldError, UserError)


def test_monitor_fail_safe_for_unknown_states():
    sh = Shield.from_dict(hand_doc(), on_unknown="monitor")
    sh.reset("b", 2)  # (b, 2) not covered: every action reads 'bomb' in q2 and violates
    assert not sh.known and sh.fallback
    assert sh.allowed() == ["go", "stay"]  # nothing avoids the violation: all allowed
    sh.reset("zzz", 1)  # unknown state: empty label, no action violates at once
    assert sh.allowed() == ["go", "stay"] and sh.values() == {"go": 0.0, "stay": 0.0}
    sh.step("go", "a")
    assert sh.known and (sh.state, sh.q) == ("a", 0)
    assert sh.unknown_visits == 2
    with pytest.raises(ValueError):
        Shield.from_dict(hand_doc(), on_unknown="ignore")


def test_next_q_and_product_states():
    sh = Shield.from_dict(hand_doc())
    aut = bomb_monitor()
    assert sh.next_q("b", 1, "stay") == aut.step(1, {"bomb", "stay"}) == 2
    assert sh.next_q("b", 2, "go") == SINK
    assert sorted(sh.product_states()) == [("a", 0), ("a", 2), ("b", 0), ("b", 1)]
    assert sh.n_product_states == 4


def test_json_round_trip(tmp_path):
    mdp = random_mdp(np.random.default_rng(7), n_states=15)
    sh = synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.15, horizon=6)
    path = tmp_path / "shield.json"
    sh.save(path)
    loaded = Shield.load(path)
    assert json.loads(path.read_text()) == json.loads(json.dumps(sh.to_dict()))
    assert loaded.to_dict() == json.loads(sh.to_json())
    assert loaded.product_states() == sh.product_states()
    for s, q in sh.product_states():
        assert loaded.allowed_in(s, q) == sh.allowed_in(s, q)
        assert loaded.values_in(s, q) == sh.values_in(s, q)
        assert loaded.fallback_in(s, q) == sh.fallback_in(s, q)
    assert loaded.mode == sh.mode and loaded.stats == json.loads(json.dumps(sh.stats))
    assert not list(tmp_path.glob(".*tmp"))  # atomic write left no temporary file


def test_runtime_choices_equal_the_table(tmp_path):
    rng = np.random.default_rng(3)
    mdp = random_mdp(rng, n_states=10, actions=("a", "b", "c", "d"))
    sh = synthesize(bomb_monitor(), mdp, mode="threshold", lam=0.9, horizon=5)
    sh.save(tmp_path / "s.json")
    doc = json.loads((tmp_path / "s.json").read_text())
    loaded = Shield.load(tmp_path / "s.json")
    proposals = [list(p) for k in range(3) for p in itertools.permutations(sh.actions, k)]
    for q_key, row in doc["table"].items():
        for s, entry in row.items():
            loaded.reset(s, int(q_key))
            assert loaded.allowed() == entry["allowed"]
            for cand in proposals:
                expected = next((c for c in cand if c in entry["allowed"]), entry["allowed"][0])
                assert loaded.choose(cand) == expected
            for a in sh.actions:
                assert loaded.value(a) == entry["values"][a]
                q2 = loaded.next_q(s, int(q_key), a)
                assert q2 == bomb_monitor().step(int(q_key), set(doc["labels"].get(s, [])) | {a})


def test_failed_calls_change_nothing():
    """QA regressions: a call that raises leaves state and counters as they were."""
    sh = Shield.from_dict(hand_doc())
    sh.reset("b", 1)
    with pytest.raises(RuntimeShieldError, match="unknown MDP state"):
        sh.reset("zzz")
    assert (sh.state, sh.q, sh.allowed()) == ("b", 1, ["go"])
    with pytest.raises(RuntimeShieldError, match="unknown action"):
        sh.choose(["jump"])
    assert sh.decisions == sh.interventions == 0
    sh.reset("a", 2)
    with pytest.raises(RuntimeShieldError, match="unknown MDP state"):
        sh.step("go", "zzz")
    assert (sh.state, sh.q) == ("a", 2)
    doc = hand_doc()
    doc["table"]["2"]["b"] = {"allowed": ["go", "stay"], "values": {"go": 0.0, "stay": 0.0},
                              "fallback": True}  # fmt: skip
    sh = Shield.from_dict(doc)
    sh.reset("b", 2)
    with pytest.raises(RuntimeShieldError, match="unknown"):
        sh.step("go", "zzz")  # violates (third bomb step) into an uncovered state
    assert (sh.state, sh.q, sh.violations) == ("b", 2, 0)


def test_choose_refuses_a_bare_string():
    """choose("go") would iterate letters; say what was meant instead."""
    sh = Shield.from_dict(hand_doc())
    with pytest.raises(RuntimeShieldError, match=r"list of action names.*choose\(\['go'\]\)"):
        sh.choose("go")
    assert sh.decisions == 0


def test_atomic_write_errors_are_one_line_user_errors(tmp_path, monkeypatch):
    """QA regression: a missing output folder was an internal error (exit 1, no file name)."""
    import os

    from ltlshield import atomic

    with pytest.raises(atomic.OutputError, match=r"x\.json: cannot write") as bad_path:
        atomic.write_text_atomic(tmp_path / "no" / "x.json", "{}")
    assert bad_path.value.exit_code == 2 and not list(tmp_path.iterdir())

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(atomic.OutputError, match="No space left on device") as full:
        atomic.write_text_atomic(tmp_path / "y.json", "{}")
    assert full.value.exit_code == 1  # a runtime failure, not bad usage
    assert not list(tmp_path.iterdir())  # the temporary file is gone
    with pytest.raises(atomic.OutputError, match="is a directory"):
        atomic.check_writable(tmp_path)
