"""ShieldWrapper details: env actions the spec does not name, rebuilding from an env spec,
checks before the env steps, the learner protocol."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from ltlshield.gym import ShieldWrapper, WrapperError
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.shield.synthesis import synthesize

CELLS = 5  # cell 0 is a pit; env actions: 0 left, 1 right, 2 "noop" the spec does not name


class Line(gym.Env[int, int]):
    def __init__(self) -> None:
        self.action_space = gym.spaces.Discrete(3)
        self.observation_space = gym.spaces.Discrete(CELLS)
        self.pos, self.steps = 2, 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.pos, self.steps = 2, 0
        return self.pos, {}

    def step(self, action: int):
        self.steps += 1
        self.pos = min(max(self.pos + (-1, 1, 0)[int(action)], 0), CELLS - 1)
        return self.pos, 0.0, self.pos == 0, False, {}


def state_fn(obs: Any, info: dict[str, Any]) -> str:
    return f"c{int(obs)}"


@pytest.fixture(scope="module")
def shield():
    states = [f"c{i}" for i in range(CELLS)]
    trans = [(f"c{i}", a, f"c{min(max(i + d, 0), CELLS - 1)}", 1.0)
             for i in range(CELLS) for a, d in (("left", -1), ("right", 1))]  # fmt: skip
    mdp = mdp_from_transitions(states, ["left", "right"], "c2", {"c0": ["pit"]}, trans)
    return synthesize("G !pit", mdp, mode="max-risk", delta=0.0, horizon=2,
                      initial_states=states)  # fmt: skip


def test_unnamed_env_actions_are_blocked_by_default(shield):
    env = ShieldWrapper(Line(), shield.cursor(), state_fn, actions=["left", "right", None])
    _, info = env.reset(seed=0)
    assert info["action_mask"].tolist() == [True, True, False]
    _, _, _, _, info = env.step(2)  # the noop is replaced by an allowed action
    assert info["shield"]["intervened"] and info["shield"]["executed"] in (0, 1)
    _, _, _, _, info = env.step([2, 1])  # ranked: the noop is skipped, "right" runs
    assert info["shield"]["executed"] == 1


def test_unnamed_env_actions_pass_through_unshielded(shield):
    env = ShieldWrapper(Line(), shield.cursor(), state_fn, actions=["left", "right", None],
                        unnamed="pass")  # fmt: skip
    env.reset(seed=0)
    env.step(0)  # c1: "left" would fall into the pit
    assert env.action_masks().tolist() == [False, True, True]
    q = env.shield.q
    obs, _, _, _, info = env.step(2)
    assert info["shield"]["passed"] and info["shield"]["executed"] == 2
    assert obs == 1 and env.shield.state == "c1" and env.shield.q == q
    with pytest.raises(WrapperError, match="'block' or 'pass'"):
        ShieldWrapper(Line(), shield.cursor(), state_fn, actions=["left", "right", None],
                      unnamed="maybe")  # fmt: skip


def test_gym_make_rebuilds_the_wrapper_from_its_spec(shield):
    gym.register("ltlshield-test/Line5-v0", entry_point=Line, disable_env_checker=True)
    try:
        env = gym.make("ltlshield-test/Line5-v0")
        wrapped = ShieldWrapper(env, shield.cursor(), state_fn, actions=["left", "right", None])
        spec = wrapped.spec
        assert spec is not None and spec.additional_wrappers[-1].name == "ShieldWrapper"
        kwargs = spec.additional_wrappers[-1].kwargs
        assert kwargs["actions"] == ["left", "right", None] and kwargs["unnamed"] == "block"
        again = gym.make(spec)  # a second wrapper over the same shield: its own cursor
        assert isinstance(again, ShieldWrapper) and again.shield is not wrapped.shield
        _, info = again.reset(seed=0)
        assert info["action_mask"].tolist() == [True, True, False]
    finally:
        gym.registry.pop("ltlshield-test/Line5-v0")


def test_a_rejected_call_changes_neither_env_nor_shield(shield):
    env = ShieldWrapper(Line(), shield.cursor(), state_fn, actions=["left", "right", None])
    env.reset(seed=0)
    before = (env.unwrapped.pos, env.unwrapped.steps, env.shield.state, env.shield.decisions)
    for bad in (3, [1, 9], "right", None, 1.5j):
        with pytest.raises(WrapperError):
            env.step(bad)
    assert (env.unwrapped.pos, env.unwrapped.steps, env.shield.state,
            env.shield.decisions) == before  # fmt: skip
    assert issubclass(WrapperError, ValueError)
    with pytest.raises(TypeError, match="expected a shield"):
        ShieldWrapper(Line(), object(), state_fn)
    with pytest.raises(TypeError, match="state_fn"):
        ShieldWrapper(Line(), shield.cursor(), "c0")  # type: ignore[arg-type]


def test_learners_get_every_executed_transition():
    from ltlshield import OnlineShield

    online = OnlineShield("G !pit", actions=["left", "right"], delta=0.1, horizon=2,
                          labels=lambda s: {"pit"} if s == "c0" else set())  # fmt: skip
    seen: list[tuple[str, str, str]] = []
    record = online.record

    def spy(s: Any, a: str, s2: Any) -> None:
        seen.append((s, a, s2))
        record(s, a, s2)

    online.record = spy  # type: ignore[method-assign]
    env = ShieldWrapper(Line(), online, state_fn, actions=["left", "right", None])
    env.reset(seed=0)
    for a in np.random.default_rng(0).integers(0, 2, 20).tolist():
        _, _, terminated, _, info = env.step(a)
        assert seen[-1][1:] == (info["shield"]["executed_name"], env.shield.state)
        if terminated:
            env.reset()
    assert len(seen) == 20 == online.observations
