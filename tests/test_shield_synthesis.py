"""synthesize() against an independent reference: brute-force product, dense numpy values."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from test_shield_support import GRID_SPEC, Reference, bomb_monitor, grid_monitor, random_mdp

from ltlshield.automata.safety import SINK
from ltlshield.errors import ModelError, UserError
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.shield.synthesis import PropositionWarning, solver_state, synthesize


def expected_allowed(ref: Reference, q: np.ndarray, p: int, mode: str, x: float | None) -> set[int]:
    n_a = q.shape[1]
    if mode == "almost-sure":
        w = ref.almost_sure()
        ok = {
            a
            for a in range(n_a)
            if ref.next_q[p][a] != SINK and ref.succ[p][a] and all(w[k] for k in ref.succ[p][a])
        }
    elif mode == "max-risk":
        ok = {a for a in range(n_a) if 1.0 - q[p, a] <= x + 1e-12}
    else:
        ok = {a for a in range(n_a) if q[p, a] >= x * q[p].max() - 1e-12}
    return ok or {a for a in range(n_a) if q[p, a] >= q[p].max() - 1e-12}


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(("mode", "x"), [("almost-sure", None), ("max-risk", 0.2),
                                         ("threshold", 0.8)])  # fmt: skip
def test_tables_match_the_reference(seed, mode, x):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(rng, n_states=int(rng.integers(4, 16)), p_bomb=0.5)
    horizon = int(rng.integers(1, 7))
    aut = bomb_monitor()
    kwargs = {"delta": x} if mode == "max-risk" else {"lam": x} if mode == "threshold" else {}
    sh = synthesize(aut, mdp, mode=mode, horizon=horizon, **kwargs)
    ref = Reference(aut, mdp)
    q = ref.q_values(horizon)
    assert sorted(sh.product_states()) == sorted(ref.name(p) for p in range(len(ref.nodes)))
    fallbacks = 0
    for p in range(len(ref.nodes)):
        s, qq = ref.name(p)
        values = sh.values_in(s, qq)
        np.testing.assert_allclose([values[a] for a in mdp.actions], q[p], atol=1e-12)
        allowed = sh.allowed_in(s, qq)
        assert allowed, "never an empty allowed set"
        want = expected_allowed(ref, q, p, mode, x)
        assert {mdp.actions.index(a) for a in allowed} == want
        ranks = [values[a] for a in allowed]
        assert ranks == sorted(ranks, reverse=True)
        fallbacks += sh.fallback_in(s, qq)
    assert sh.stats["fallback_states"] == fallbacks
    assert sh.stats["unsafe_states"] == int((~ref.almost_sure()).sum())
    assert sh.stats["product_states"] == len(ref.nodes)


@pytest.mark.parametrize("seed", range(3))
def test_unbounded_values_are_the_limit(seed):
    mdp = random_mdp(np.random.default_rng(100 + seed), n_states=10, p_bomb=0.5)
    sh = synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.05, horizon=None)
    ref = Reference(bomb_monitor(), mdp)
    q = ref.q_values(3000)
    for p in range(len(ref.nodes)):
        values = sh.values_in(*ref.name(p))
        np.testing.assert_allclose([values[a] for a in mdp.actions], q[p], atol=1e-7)
    assert sh.mode.horizon is None


def test_fallback_allows_the_safest_and_is_marked():
    # one state on a bomb that every action keeps: at q2 every action violates at once
    mdp = mdp_from_transitions(
        ["b"], ["x", "y"], "b", {"b": ["bomb"]}, [("b", "x", "b", 1.0), ("b", "y", "b", 1.0)]
    )
    sh = synthesize(bomb_monitor(), mdp, mode="almost-sure", horizon=4)
    for q in range(3):
        assert sh.allowed_in("b", q) == ["x", "y"]
        assert sh.fallback_in("b", q)
    assert sh.stats["fallback_states"] == 3 and sh.stats["shielded_fallback_states"] == 3
    assert sh.to_dict()["table"]["0"]["b"]["fallback"] is True


def test_fallback_ties_within_tolerance():
    mdp = mdp_from_transitions(
        ["a", "b", "c"], ["x", "y", "z"], "a", {"b": ["bomb"], "c": ["bomb"]},
        [("a", "x", "b", 0.5), ("a", "x", "a", 0.5), ("a", "y", "b", 0.5), ("a", "y", "a", 0.5),
         ("a", "z", "c", 1.0), ("b", "x", "b", 1.0), ("b", "y", "b", 1.0), ("b", "z", "b", 1.0),
         ("c", "x", "c", 1.0), ("c", "y", "c", 1.0), ("c", "z", "c", 1.0)],
    )  # fmt: skip
    sh = synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.0, horizon=3)
    assert sh.fallback_in("a", 0)
    assert sh.allowed_in("a", 0) == ["x", "y"]  # equal values: both safest, in action order


def test_spec_inputs_are_accepted(tmp_path):
    from ltlshield.logic.parser import load_spec_or_formula

    mdp = random_mdp(np.random.default_rng(5), n_states=9, actions=("right", "down"), p_bomb=0.4)
    path = tmp_path / "bombs.ltl"
    path.write_text("state bomb\naction right, down\nsafety b: G !(bomb & X bomb & X X bomb)\n")
    formula = "G !(bomb & X bomb & X X bomb)"
    shields = [
        synthesize(x, mdp, horizon=4)
        for x in (path, str(path), formula, load_spec_or_formula(formula),
                  load_spec_or_formula(formula).formula, bomb_monitor())
    ]  # fmt: skip
    reference = shields[-1]
    for sh in shields:
        assert sh.product_states() == reference.product_states()
        for s, q in sh.product_states():
            assert sh.allowed_in(s, q) == reference.allowed_in(s, q)
    assert shields[0].spec == "G !(bomb & X bomb & X X bomb)"


def test_counts_and_paths_as_mdp(tmp_path):
    from ltlshield.mdp.counts import counts_from_dict, save_counts

    counts = counts_from_dict({
        "format": "ltlshield.counts/1", "actions": ["go", "stay"], "states": ["a", "b"],
        "initial": "a", "labels": {"b": ["bomb"]},
        "counts": {"a": {"go": {"b": 9, "a": 1}, "stay": {"a": 3}},
                   "b": {"go": {"a": 4, "b": 6}, "stay": {"b": 2}}},
    })  # fmt: skip
    save_counts(counts, tmp_path / "c.json")
    a = synthesize(bomb_monitor(), counts, mode="max-risk", delta=0.3, horizon=3)
    b = synthesize(bomb_monitor(), tmp_path / "c.json", mode="max-risk", delta=0.3, horizon=3)
    assert a.to_dict()["table"] == b.to_dict()["table"]
    # from b at q1, go fails with 0.6 and then q2 on the bomb is doomed
    assert a.values_in("b", 1)["go"] == pytest.approx(0.4)
    robust = synthesize(bomb_monitor(), counts, mode="max-risk", delta=0.3, horizon=3,
                        confidence=0.9)  # fmt: skip
    for s, q in a.product_states():
        for act, v in robust.values_in(s, q).items():
            assert v <= a.values_in(s, q)[act] + 1e-12  # a robust value is a lower bound
    assert robust.mode.confidence == 0.9
    with pytest.raises(ModelError, match="confidence needs counts"):
        synthesize(bomb_monitor(), mdp_from_transitions(
            ["a"], ["go"], "a", {}, [("a", "go", "a", 1.0)]), confidence=0.9)  # fmt: skip


def test_actions_must_match_the_spec(tmp_path):
    mdp = random_mdp(np.random.default_rng(2), n_states=5, actions=("left", "right"))
    path = tmp_path / "s.ltl"
    path.write_text("state bomb\naction left, right, jump\nsafety s: G !(bomb & jump)\n")
    with pytest.raises(ModelError, match="not in the MDP: jump"):
        synthesize(path, mdp)
    path.write_text("state bomb\naction left\nsafety s: G !(bomb & left)\n")
    with pytest.raises(ModelError, match="not declared in the spec: right"):
        synthesize(path, mdp)


def test_missing_state_propositions_warn_or_refuse():
    mdp = random_mdp(np.random.default_rng(2), n_states=5)
    with pytest.warns(PropositionWarning, match="outside, wall appear in no MDP label"):
        synthesize(grid_monitor(), mdp)
    with pytest.raises(ModelError, match="outside, wall appear in no MDP label"):
        synthesize(grid_monitor(), mdp, strict=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        synthesize(bomb_monitor(), mdp)  # every proposition is a label: no warning


@pytest.mark.parametrize(
    "kwargs",
    [{"mode": "max-risk"}, {"mode": "threshold"}, {"mode": "almost-sure", "delta": 0.1},
     {"mode": "max-risk", "delta": 1.5}, {"mode": "threshold", "lam": -0.1},
     {"horizon": -1}, {"mode": "paranoid"}, {"confidence": 1.0}, {"mode": "max-risk", "lam": 0.5,
                                                                  "delta": 0.1},
     # QA regressions: a bool is not a probability; a string confidence was a TypeError;
     # a string of initial states was read letter by letter
     {"mode": "max-risk", "delta": True}, {"confidence": "0.9"},
     {"confidence": float("nan")}, {"initial_states": "s0"}],
)  # fmt: skip
def test_bad_parameters(kwargs):
    with pytest.raises(UserError):
        synthesize(bomb_monitor(), random_mdp(np.random.default_rng(0), n_states=3), **kwargs)


def test_warm_start_gives_the_same_shield():
    mdp = random_mdp(np.random.default_rng(9), n_states=12, p_bomb=0.5)
    cold = synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.1, horizon=None)
    warm = synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.1, horizon=None,
                      warm_start=cold)  # fmt: skip
    assert solver_state(warm) is not None
    for s, q in cold.product_states():
        assert warm.allowed_in(s, q) == cold.allowed_in(s, q)
        for a, v in cold.values_in(s, q).items():
            assert warm.values_in(s, q)[a] == pytest.approx(v, abs=1e-8)


def test_initial_states_cover_every_start():
    mdp = random_mdp(np.random.default_rng(4), n_states=12)
    sh = synthesize(bomb_monitor(), mdp, initial_states=["s3", "s5"])
    assert sh.data.initial_state == "s3"
    for s in ("s3", "s5"):
        sh.reset(s)
        assert sh.allowed()
    with pytest.raises(ModelError, match="unknown MDP state 'zz'"):
        synthesize(bomb_monitor(), mdp, initial_states=["zz"])


def test_grid_spec_text_round_trips_through_the_translator():
    from ltlshield.automata.translate import translate
    from ltlshield.logic.parser import parse_formula

    aut = translate(parse_formula(GRID_SPEC))
    hand = grid_monitor()
    words = [frozenset(w) for w in ([], ["bomb"], ["wall"], ["outside"], ["bomb", "wall"])]
    # same language on all words of length <= 4 over these letters
    import itertools

    for n in range(1, 5):
        for word in itertools.product(words, repeat=n):
            qa, qh = aut.initial, hand.initial
            for letter in word:
                qa, qh = aut.step(qa, letter), hand.step(qh, letter)
            assert (qa == SINK) == (qh == SINK)


@pytest.mark.parametrize("n_actions", [1, 2, 17])  # 17 actions: the 2-D pattern grouping path
def test_ranking_with_few_and_many_actions(n_actions):
    actions = tuple(f"a{i}" for i in range(n_actions))
    mdp = random_mdp(np.random.default_rng(n_actions), n_states=8, actions=actions, p_bomb=0.5)
    sh = synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.3, horizon=4)
    ref = Reference(bomb_monitor(), mdp)
    q = ref.q_values(4)
    for p in range(len(ref.nodes)):
        # ties: values equal to 12 decimals rank in action order (the file rounds them)
        key = lambda a, p=p: (-round(q[p, a], 12), a)  # noqa: E731
        want = sorted(expected_allowed(ref, q, p, "max-risk", 0.3), key=key)
        assert sh.allowed_in(*ref.name(p)) == [actions[a] for a in want]


def test_a_state_proposition_named_like_an_action_is_refused():
    """QA regression: `state go` with an MDP action `go` was silently read as the action."""
    from ltlshield.logic.parser import parse_spec

    mdp = random_mdp(np.random.default_rng(2), n_states=3, actions=("go", "stay"))
    spec = parse_spec("state go\nsafety G !go\n")
    with pytest.raises(ModelError, match="declares go as state proposition"):
        synthesize(spec, mdp)
