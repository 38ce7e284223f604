"""Vector environments: one table (and one count store) shared, one cursor per sub-env.

Regression for issue 9, defect 8: one shield shared by the sub-environments of
``gym.make_vec(...)`` silently mixed their states.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from ltlshield.gym import ShieldVectorWrapper, ShieldWrapper
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.shield.synthesis import synthesize

CELLS = 8  # a line; cell 0 is a pit (violation, episode ends), cell 7 the goal (ends)
ACTIONS = ("left", "right", "stay")
LIMIT = 12  # truncation


class Line(gym.Env[int, int]):
    def __init__(self) -> None:
        self.action_space = gym.spaces.Discrete(3)
        self.observation_space = gym.spaces.Discrete(CELLS)
        self.pos = self.t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.pos, self.t = int(self.np_random.integers(2, 6)), 0
        return self.pos, {"cell": self.pos}

    def step(self, action: int):
        self.pos = min(max(self.pos + (-1, 1, 0)[int(action)], 0), CELLS - 1)
        self.t += 1
        done = self.pos in (0, CELLS - 1)
        return self.pos, float(self.pos == CELLS - 1), done, self.t >= LIMIT, {"cell": self.pos}


def state_fn(obs: Any, info: dict[str, Any]) -> str:
    return f"c{int(obs)}"


@pytest.fixture(scope="module")
def shield():
    states = [f"c{i}" for i in range(CELLS)]
    trans = [(f"c{i}", a, f"c{min(max(i + d, 0), CELLS - 1)}", 1.0)
             for i in range(CELLS) for a, d in zip(ACTIONS, (-1, 1, 0), strict=True)]  # fmt: skip
    mdp = mdp_from_transitions(states, ACTIONS, "c3", {"c0": ["pit"]}, trans)
    return synthesize("G !pit", mdp, mode="max-risk", delta=0.0, horizon=3,
                      initial_states=states)  # fmt: skip


def test_per_env_wrappers_over_one_shield_do_not_mix_states(shield):
    """gym.make_vec(..., wrappers=[...]) builds one ShieldWrapper per sub-env over the SAME
    shield: each must follow its own sub-env."""
    gym.register("ltlshield-test/Line-v0", entry_point=Line, disable_env_checker=True)
    try:
        envs = gym.make_vec("ltlshield-test/Line-v0", num_envs=3, vectorization_mode="sync",
                            wrappers=[lambda e: ShieldWrapper(e, shield, state_fn)])  # fmt: skip
    finally:
        gym.registry.pop("ltlshield-test/Line-v0")
    wrappers = [e for e in envs.envs]
    cursors = [w.shield for w in wrappers]
    assert cursors[0] is shield and len({id(c) for c in cursors}) == 3
    obs, _ = envs.reset(seed=0)
    rng = np.random.default_rng(0)
    pits = 0
    for _ in range(300):
        obs, *_ = envs.step(rng.integers(0, 3, 3))
        for i, w in enumerate(wrappers):
            # NextStep autoreset: after a done step the sub-env reset (its wrapper too)
            assert w.shield.state == state_fn(w.unwrapped.pos, {}), i
        pits += int(np.sum(obs == 0))
    assert pits == 0  # every sub-env stayed shielded


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_vector_wrapper_in_every_autoreset_mode(shield, mode):
    envs = gym.vector.SyncVectorEnv([Line for _ in range(4)], autoreset_mode=mode)
    wrapped = ShieldVectorWrapper(envs, shield, state_fn)
    assert wrapped.action_masks().shape == (4, 3)
    obs, info = wrapped.reset(seed=1)
    assert info["action_mask"].shape == (4, 3)
    rng = np.random.default_rng(1)
    pits = steps = 0
    for _ in range(200):
        masks = wrapped.action_masks()
        proposals = rng.integers(0, 3, (4, 2))  # ranked: two proposals per sub-env
        obs, _, term, trunc, info = wrapped.step(proposals)
        ex = info["shield"]["executed"]
        stepped = info["_shield"]
        assert all(masks[i, ex[i]] for i in range(4) if stepped[i])
        assert np.array_equal(info["shield"]["intervened"],
                              stepped & (proposals[:, 0] != ex))  # fmt: skip
        steps += int(stepped.sum())
        for i, cursor in enumerate(wrapped.cursors):
            assert cursor.state == state_fn(envs.envs[i].pos, {}), (mode, i)
        pits += int(np.sum(obs == 0))
        if mode == AutoresetMode.SAME_STEP and (term | trunc).any():
            assert all(info["final_obs"][i] != 0 for i in np.flatnonzero(term | trunc))
        if mode == AutoresetMode.DISABLED and (term | trunc).any():
            done = term | trunc
            obs, _ = wrapped.reset(options={"reset_mask": done})
    assert pits == 0 and steps > 0


def test_online_shield_shares_one_count_store_across_sub_envs():
    from ltlshield import OnlineShield

    online = OnlineShield("G !pit", actions=list(ACTIONS), mode="max-risk", delta=0.1,
                          horizon=3, labels=lambda s: {"pit"} if s == "c0" else set())  # fmt: skip
    envs = ShieldVectorWrapper(gym.vector.SyncVectorEnv([Line for _ in range(3)]), online,
                               state_fn)  # fmt: skip
    envs.reset(seed=2)
    rng = np.random.default_rng(2)
    executed = 0
    for _ in range(100):
        _, _, _, _, info = envs.step(rng.integers(0, 3, 3))
        executed += int(info["_shield"].sum())
    assert online.observations == executed  # every sub-env's transitions, in one store
    assert len({id(c) for c in envs.cursors}) == 3


def test_vector_wrapper_rejects_before_stepping(shield):
    envs = gym.vector.SyncVectorEnv([Line for _ in range(2)])
    wrapped = ShieldVectorWrapper(envs, shield, state_fn)
    wrapped.reset(seed=0)
    before = [e.pos for e in envs.envs], [c.state for c in wrapped.cursors]
    from ltlshield.gym import WrapperError

    with pytest.raises(WrapperError, match="outside the env's action space"):
        wrapped.step([0, 7])
    with pytest.raises(ValueError, match="one per sub-env"):
        wrapped.step([0, 1, 2])
    assert ([e.pos for e in envs.envs], [c.state for c in wrapped.cursors]) == before


def test_sb3_vec_env_reads_action_masks():
    """sb3's DummyVecEnv (what MaskablePPO trains on) builds one wrapper per sub-env."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ltlshield import OnlineShield

    online = OnlineShield("G !pit", actions=list(ACTIONS), mode="max-risk", delta=0.1,
                          horizon=3, labels=lambda s: {"pit"} if s == "c0" else set())  # fmt: skip
    vec = DummyVecEnv([lambda: ShieldWrapper(Line(), online, state_fn)] * 3)
    vec.seed(0)
    vec.reset()
    masks = vec.env_method("action_masks")
    assert len(masks) == 3 and all(m.shape == (3,) for m in masks)
    rng = np.random.default_rng(0)
    for _ in range(50):
        vec.step(rng.integers(0, 3, 3))
        for w in vec.envs:
            assert w.shield.state == state_fn(w.unwrapped.pos, {})
    assert online.observations == 150
