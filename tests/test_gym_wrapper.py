"""ShieldWrapper on a tiny Gymnasium env written here, and on the case study's GridWorld."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from ltlshield.errors import ModelError
from ltlshield.gym import ShieldWrapper
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.shield.synthesis import synthesize

SPEC = "G !pit & G !(bomb & X bomb & X X bomb)"
CELLS = 6  # cells 0..5 on a line; 2 and 3 are bombs, 5 is a pit
LABELS = {"c2": ["bomb"], "c3": ["bomb"], "c5": ["pit"]}
SLIP = 0.3  # a move out of a bomb cell fails with this probability


class Line(gym.Env[int, int]):
    """Actions 0 = left, 1 = right, 2 = stay. Terminates on a violation of SPEC."""

    def __init__(self) -> None:
        self.action_space = gym.spaces.Discrete(3)
        self.observation_space = gym.spaces.Discrete(CELLS)
        self.pos = 0
        self.streak = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.pos, self.streak = 0, 0
        return self.pos, {}

    def step(self, action: int):
        move = (-1, 1, 0)[int(action)]
        if self.pos in (2, 3) and move and self.np_random.random() < SLIP:
            move = 0
        self.pos = min(max(self.pos + move, 0), CELLS - 1)
        self.streak = self.streak + 1 if self.pos in (2, 3) else 0
        violation = self.pos == CELLS - 1 or self.streak >= 3
        return self.pos, 0.0, violation, False, {"violation": violation}


def line_mdp():
    states = [f"c{i}" for i in range(CELLS)]
    transitions = []
    for i in range(CELLS):
        for a, move in (("left", -1), ("right", 1), ("stay", 0)):
            j = min(max(i + move, 0), CELLS - 1)
            if i in (2, 3) and move:
                transitions += [(f"c{i}", a, f"c{j}", 1 - SLIP), (f"c{i}", a, f"c{i}", SLIP)]
            else:
                transitions.append((f"c{i}", a, f"c{j}", 1.0))
    return mdp_from_transitions(states, ["left", "right", "stay"], "c0", LABELS, transitions)


def state_fn(obs: int, info: dict) -> str:
    return f"c{obs}"


@pytest.fixture(scope="module")
def shield():
    return synthesize(SPEC, line_mdp(), mode="max-risk", delta=0.0, horizon=6)


def test_mask_substitution_and_report(shield):
    env = ShieldWrapper(Line(), shield, state_fn)
    obs, info = env.reset(seed=0)
    assert info["action_mask"].dtype == bool
    assert info["action_mask"].tolist() == [a in shield.allowed() for a in shield.actions]
    env.unwrapped.pos = 4  # teleport next to the pit
    env.shield.reset("c4")
    # right falls into the pit; left enters the bombs, where slipping twice risks a third step
    assert env.action_masks().tolist() == [False, False, True]
    obs, _, terminated, _, info = env.step(1)
    assert info["shield"]["proposed"] == 1 and info["shield"]["executed"] == 2
    assert info["shield"]["intervened"] is True and not terminated and obs == 4
    obs, _, _, _, info = env.step([1, 0, 2])  # ranked candidates: the first allowed one
    assert info["shield"]["executed"] == 2 and info["shield"]["intervened"]
    obs, _, _, _, info = env.step(np.int64(2))
    assert info["shield"] == {"proposed": 2, "executed": 2, "proposed_name": "stay",
                              "executed_name": "stay", "intervened": False}  # fmt: skip
    np.testing.assert_array_equal(env.action_masks(), info["action_mask"])
    before = shield.interventions
    obs, _, _, _, info = env.step([])  # no proposal: the safest action, not an intervention
    assert info["shield"]["proposed"] is None and info["shield"]["intervened"] is False
    assert shield.interventions == before


def test_equal_proposals_of_any_type_step_alike_and_bad_ones_still_raise(shield):
    """The wrapper caches checked proposals (ints, lists/tuples of ints): an equal proposal of
    another type (np.int64, float, bool, tuple, ndarray) reports the same, and the cache never
    lets a bad proposal through."""
    env = ShieldWrapper(Line(), shield, state_fn)
    env.reset(seed=0)
    reports = []
    for proposal in ([1, 0], (1, 0), [np.int64(1), 0], [1.0, 0], np.array([1, 0]), [True, 0]):
        env.unwrapped.pos = 4
        env.shield.reset("c4")
        reports.append(env.step(proposal)[-1]["shield"])
    assert all(r == reports[0] for r in reports), reports
    assert reports[0]["proposed"] == 1 and reports[0]["executed"] == 2
    for proposal in (1, np.int64(1), 1.0, True):
        env.unwrapped.pos = 4
        env.shield.reset("c4")
        assert env.step(proposal)[-1]["shield"]["executed"] == 2
    for bad in (3, [3], [0, 3], (0, 3), -1, [[0]], {0: 1}, range(2), "x"):
        with pytest.raises(ModelError):
            env.step(bad)


def test_random_agent_never_violates(shield):
    env = ShieldWrapper(Line(), shield, state_fn)
    rng = np.random.default_rng(0)
    violations = interventions = steps = 0
    for episode in range(200):
        env.reset(seed=episode)
        assert (env.shield.state, env.shield.q) == ("c0", shield.automaton.initial)
        for _ in range(50):
            _, _, terminated, _, info = env.step(int(rng.integers(3)))
            violations += info["violation"]
            interventions += info["shield"]["intervened"]
            steps += 1
            assert info["action_mask"].any()
            if terminated:
                break
    assert violations == 0 and interventions > 0 and steps == 200 * 50


def test_action_order_mapping(shield):
    class Reordered(Line):  # env actions 0 = stay, 1 = left, 2 = right
        def step(self, action: int):
            return super().step((2, 0, 1)[int(action)])

    env = ShieldWrapper(Reordered(), shield, state_fn, actions=["stay", "left", "right"])
    env.reset(seed=0)
    env.unwrapped.pos = 4
    env.shield.reset("c4")
    assert env.action_masks().tolist() == [True, False, False]
    info = env.step(2)[-1]
    assert info["shield"]["executed_name"] == "stay" and info["shield"]["executed"] == 0


def test_bad_setups(shield):
    with pytest.raises(ModelError, match="3 actions but 2 action names"):
        ShieldWrapper(Line(), shield, state_fn, actions=["left", "right"])
    with pytest.raises(ModelError, match="distinct shield actions"):
        ShieldWrapper(Line(), shield, state_fn, actions=["left", "left", "jump"])

    class Box(Line):
        def __init__(self) -> None:
            super().__init__()
            self.action_space = gym.spaces.Box(0, 1, (1,))

    with pytest.raises(ModelError, match="Discrete"):
        ShieldWrapper(Box(), shield, state_fn)
    env = ShieldWrapper(Line(), shield, state_fn)
    env.reset()
    with pytest.raises(ModelError, match="outside the env's action space"):
        env.step(3)
    with pytest.raises(ModelError, match="outside the env's action space"):
        env.step(-1)


def test_case_study_gridworld_random_agent():
    gw = pytest.importorskip("ltlshield.envs.gridworld")
    from pathlib import Path

    specs = Path(__file__).resolve().parent.parent / "specs"
    if not (specs / "gridworld.ltl").exists() or not (specs / "gridworld.counts.json").exists():
        pytest.skip("grid-world spec or counts not written yet")
    shield = synthesize(specs / "gridworld.ltl", specs / "gridworld.counts.json")
    env = ShieldWrapper(gw.GridWorld(max_steps=10_000), shield, lambda obs, info: info["state"])
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(5000):
        _, _, terminated, truncated, info = env.step(int(rng.integers(5)))
        assert not info["violation"] and not info["wall_hit"]
        assert not terminated and not truncated
    assert env.unwrapped.wall_hits == 0
    assert env.shield.interventions > 0


def test_online_shield_learns_through_the_wrapper():
    """QA regression: wrapping an OnlineShield never recorded a transition, so it never learned."""
    from ltlshield.mdp.counts import counts_from_transitions
    from ltlshield.online import OnlineShield

    mdp = line_mdp()
    prior = counts_from_transitions(
        mdp.states, mdp.actions, "c0", LABELS,
        [(s, a, s2, 1) for s in mdp.states for a in mdp.actions
         for s2 in [mdp.states[min(max(int(s[1:]) + {"left": -1, "right": 1, "stay": 0}[a], 0),
                                   CELLS - 1)]]],
    )  # fmt: skip
    online = OnlineShield(SPEC, prior, mode="max-risk", delta=0.1, horizon=6)
    env = ShieldWrapper(Line(), online, state_fn)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(200):
        _, _, terminated, truncated, info = env.step(int(rng.integers(3)))
        assert isinstance(info["shield"]["resynthesized"], bool)
        if terminated or truncated:
            env.reset()
    assert online.observations == 200
