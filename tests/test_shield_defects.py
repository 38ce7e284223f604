"""Regression tests for the shield layer's defects of issue 9 (1-8) and issue 12 (9, 10)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from test_runtime_api import hand_doc

from ltlshield.errors import ModelError, RuntimeShieldError
from ltlshield.mdp.counts import counts_from_transitions
from ltlshield.product import build_product
from ltlshield.shield.online import OnlineShield
from ltlshield.shield.runtime import MONITOR_CACHE_MAX, Shield, ShieldWarning
from ltlshield.shield.synthesis import synthesize

LAKE = "state hole\naction left, right\nsafety no_hole: G !hole"


def lake_counts(names=("s0", "s1", "h")):
    """s0 -right-> s1 (or the hole h with 0.1); s1 -right-> s1; left goes back; h absorbing."""
    s0, s1, h = names
    return counts_from_transitions(
        list(names), ["left", "right"], s0, {h: ["hole"]},
        [(s0, "right", s1, 9), (s0, "right", h, 1), (s0, "left", s0, 10),
         (s1, "right", s1, 10), (s1, "left", s0, 10), (h, "left", h, 1), (h, "right", h, 1)],
    )  # fmt: skip


def test_1_restart_after_a_let_through_violation_is_covered():
    """max-risk lets s0 -right-> (risk 0.1) through; falling into h and stepping on violates,
    and the runtime restarts in the state reached: that product state is in the table."""
    shield = synthesize(LAKE, lake_counts(), mode="max-risk", delta=0.2, horizon=3)
    assert shield.choose(["right"]) == "right"
    shield.step("right", "h")  # the hole: doomed, the violation counts here
    assert shield.violations == 1
    shield.step("left", "h")  # violates at once: restart at (h, q0), covered (no crash)
    assert shield.known and (shield.state, shield.q) == ("h", shield.automaton.initial)
    assert shield.violations == 2  # still in the hole: the restarted monitor is violated too


def test_2_monitor_fail_safe_blocks_known_successors_into_a_hole():
    """An uncovered state whose successors the model knows: the monitor blocks the move that
    may reach a hole (``G !hole`` would only block the step *in* the hole at once)."""
    counts = lake_counts()
    shield = synthesize(LAKE, counts, mode="max-risk", delta=0.2, horizon=3,
                        on_unknown="monitor")  # fmt: skip
    doc = shield.to_dict()
    del doc["table"]["0"]["s0"]  # make (s0, q0) uncovered but keep the model's support
    doc["initial"] = {"state": "s1", "q": 0}
    loaded = Shield.from_dict(doc, on_unknown="monitor")
    loaded.reset("s0")
    assert not loaded.known
    assert loaded.allowed() == ["left"]  # right may reach the hole: blocked
    # with no successor information the monitor can only block immediate violations
    loaded.reset("nowhere")
    assert loaded.allowed() == ["left", "right"]


def test_3_integer_state_names_are_named_by_str_everywhere(tmp_path):
    counts = lake_counts(names=(0, 1, 2))  # ints, as a state_fn returning obs would give
    shield = synthesize(LAKE, counts, mode="max-risk", delta=0.2, horizon=3, initial_states=[0])
    assert shield.states == ("0", "1", "2")
    path = tmp_path / "shield.json"
    shield.save(path)
    loaded = Shield.load(path)
    loaded.reset(0)  # an int at run time names the same state as "0"
    loaded.step(loaded.choose(["right"]), 1)
    assert (loaded.state, loaded.q) == ("1", 0)
    with pytest.raises(RuntimeShieldError, match="hashable"):
        loaded.step("left", [0])
    with pytest.raises(ModelError, match="same name"):
        synthesize(LAKE, lake_counts(names=(0, "0", 2)), mode="max-risk", delta=0.2)


def test_4_a_violation_is_counted_when_the_episode_ends_there():
    shield = synthesize(LAKE, lake_counts(), mode="max-risk", delta=0.2, horizon=3)
    shield.step("right", "h")  # the episode ends in the hole: no further step
    assert shield.violations == 1
    shield.reset()  # the next episode starts; the violation stays counted
    assert shield.violations == 1


def test_5_online_counters_and_a_stable_reference_across_resynthesis():
    online = OnlineShield(LAKE, lake_counts(), mode="max-risk", delta=0.05, horizon=3,
                          min_new_samples=1)  # fmt: skip
    inner = online.shield
    online.reset("s0")
    online.choose(["right"])
    for _ in range(5):
        online.record("s0", "right", "h")
    assert online.step("right", "h") is True  # the hole: a violation, re-synthesized
    assert online.shield is inner  # the held reference follows the new table
    assert online.decisions == 1 and online.violations == 1
    assert online.counters()["violations"] == 1


def test_6_build_product_takes_state_names_like_synthesize():
    from ltlshield.mdp.estimate import estimate
    from ltlshield.shield.synthesis import load_spec_parts

    mdp = estimate(lake_counts())
    aut = load_spec_parts(LAKE).automaton
    by_name = build_product(aut, mdp, initial_states=["s1"])
    by_index = build_product(aut, mdp, initial_states=[1])
    assert by_name.s_of.tolist() == by_index.s_of.tolist()
    assert mdp.states[int(by_name.s_of[by_name.initial])] == "s1"
    with pytest.raises(ModelError, match="unknown MDP state 'zz'"):
        build_product(aut, mdp, initial_states=["zz"])


@pytest.mark.parametrize("kind", ["text", "path", "spec", "formula", "automaton"])
def test_7_spec_text_path_spec_formula_and_automaton_all_work(kind, tmp_path):
    from ltlshield.logic.parser import parse_formula, parse_spec
    from ltlshield.shield.synthesis import load_spec_parts

    path = tmp_path / "lake.ltl"
    path.write_text(LAKE + "\n")
    spec = {
        "text": LAKE,
        "path": str(path),
        "spec": parse_spec(LAKE),
        "formula": parse_formula("G !hole"),
        "automaton": load_spec_parts(LAKE).automaton,
    }[kind]
    shield = synthesize(spec, lake_counts(), mode="max-risk", delta=0.05, horizon=3)
    assert shield.allowed() == ["left"]  # right risks the hole with 0.1 > 0.05
    online = OnlineShield(spec, lake_counts(), mode="max-risk", delta=0.05, horizon=3)
    assert online.allowed() == ["left"]


def test_8_cursors_of_one_shield_do_not_mix_their_states():
    online = OnlineShield(LAKE, actions=["left", "right"],
                          labels=lambda s: {"hole"} if s == "h" else set(),
                          mode="max-risk", delta=0.1, horizon=3)  # fmt: skip
    a, b = online.cursor(), online.cursor()
    a.reset("s0")
    b.reset("s1")
    a.record("s0", "right", "s1")
    a.step("right", "s1")
    b.record("s1", "left", "s0")
    b.step("left", "s0")
    assert (a.state, b.state) == ("s1", "s0")
    b.record("s0", "right", "h")
    assert b.step("right", "h") is True  # b re-synthesizes; a keeps its place
    assert a.state == "s1" and a.shield.table is b.shield.table is online.table
    assert (a.violations, b.violations) == (0, 1)


def test_12_9_monitor_caches_are_bounded():
    shield = Shield.from_dict(hand_doc(), on_unknown="monitor")
    for i in range(MONITOR_CACHE_MAX + 10):
        shield.reset(f"unknown{i}")
    assert len(shield.table._monitor_cache) <= MONITOR_CACHE_MAX
    online = OnlineShield("G !hot", actions=["go"], labels=lambda s: set(), delta=0.1)
    online.reset(0)
    for i in range(2000):
        online.step("go", i + 1)  # every state new: online caches grow with labels, not states
    assert len(online._doomed) <= 2 * online.automaton.n_states
    assert len(online._nexts) <= 2 * online.automaton.n_states


def test_12_10_a_failed_call_changes_nothing():
    online = OnlineShield(LAKE, lake_counts(), mode="max-risk", delta=0.2, horizon=3)
    online.reset("s0")
    before = (online.t, online.state, online.q, online.observations)
    for bad in (lambda: online.step("jump", "s1"), lambda: online.step(3.9, "s1"),
                lambda: online.step("right", None), lambda: online.step("right", ["s1"]),
                lambda: online.step(None, "s1")):  # fmt: skip
        with pytest.raises(RuntimeShieldError):
            bad()
    assert (online.t, online.state, online.q, online.observations) == before
    shield = Shield.from_dict(hand_doc())
    for bad in (lambda: shield.step(3.9, "a"), lambda: shield.choose([3.9]),
                lambda: shield.reset(None, 7), lambda: shield.value(["go"]),
                lambda: shield.step("go", {"a": 1})):  # fmt: skip
        with pytest.raises(RuntimeShieldError):
            bad()
    assert (shield.state, shield.q, shield.decisions) == ("a", 0, 0)
    assert not shield.is_allowed(["go"])  # type: ignore[arg-type]


def test_warnings_vacuous_almost_sure_and_overriding():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        shield = synthesize(LAKE, lake_counts(), mode="almost-sure", horizon=3,
                            initial_states=["h"])  # fmt: skip
    messages = [str(w.message) for w in caught if issubclass(w.category, ShieldWarning)]
    assert any("vacuous" in m and "--max-risk" in m for m in messages)
    assert shield.stats["warnings"]
    from ltlshield.commands.show import describe

    assert "warning: almost-sure shield is vacuous" in describe(shield, "shield.json")
    quiet = synthesize(LAKE, lake_counts(), mode="max-risk", delta=0.2, horizon=3)
    assert quiet.stats["warnings"] == []
    runtime = synthesize(LAKE, lake_counts(), mode="max-risk", delta=0.05, horizon=3)
    with pytest.warns(ShieldWarning, match="overrode"):
        for _ in range(3):
            for _ in range(600):
                runtime.choose(["right"])  # always replaced by left
            runtime.reset()
    assert np.isclose(runtime.interventions / runtime.decisions, 1.0)
