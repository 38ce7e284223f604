"""The ready adapters: FrozenLake, MiniGrid (skipped without minigrid), the grid world."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from ltlshield.envs.adapter import Adapter
from ltlshield.envs.frozenlake import frozenlake_adapter, lake_map


@pytest.mark.parametrize("map_name", ["4x4", "8x8"])
def test_frozenlake_labels_prior_and_true_model(map_name):
    env = gym.make("FrozenLake-v1", map_name=map_name, is_slippery=True)
    lake = frozenlake_adapter(env)
    rows = lake_map(env)
    ncol = len(rows[0])
    assert len(lake.states) == len(rows) * ncol and lake.initial == "0"
    for s in lake.states:
        letter = rows[int(s) // ncol][int(s) % ncol]
        assert set(lake.labels(s)) == ({"hole"} if letter == "H" else
                                       {"goal"} if letter == "G" else set())  # fmt: skip
        assert lake.is_unsafe(s) == (letter == "H")
        for a in lake.actions:
            truth = lake.true_model(s, a)
            assert abs(sum(truth.values()) - 1.0) < 1e-12
            ((nominal, w),) = lake.prior(s, a).items()
            assert w == 1.0 and nominal in truth  # the intended move is one of the outcomes
            if letter not in "HG":  # pooled effects explain exactly the true support
                assert set(lake.outcomes(s, a).values()) == set(truth)
                assert lake.outcome_class(s, a) == "move"
    obs, info = env.reset(seed=0)
    assert lake.state_fn(obs, info) == "0" and lake.state_fn(np.int64(5), {}) == "5"


def test_frozenlake_custom_desc_and_not_a_lake():
    env = gym.make("FrozenLake-v1", desc=["SH", "FG"], is_slippery=False)
    lake = frozenlake_adapter(env)
    assert lake.name == "frozenlake-2x2" and lake.true_model("0", "down") == {"2": 1.0}
    assert sorted(lake.labels("3")) == ["goal"]
    with pytest.raises(TypeError, match="FrozenLake"):
        frozenlake_adapter(gym.make("CartPole-v1"))


def test_adapter_checks_its_fields():
    fields = dict(name="x", state_fn=lambda o, i: o, labels=lambda s: (), spec="G !p")
    with pytest.raises(ValueError, match="named twice"):
        Adapter(actions=("a", "a"), **fields)
    with pytest.raises(ValueError, match="no action"):
        Adapter(actions=(None,), **fields)
    with pytest.raises(TypeError, match="prior"):
        Adapter(actions=("a",), prior=3, **fields)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="both"):
        Adapter(actions=("a",), outcome_class=lambda s, a: "c", **fields)
    with pytest.raises(ValueError, match="no outcome classes"):
        Adapter(actions=("a", None), **fields).pooled_counts()
    assert Adapter(actions=("a", None), **fields).spec_actions == ("a",)


def test_gridworld_adapter_is_the_map_abstraction(fig2):
    from ltlshield.envs.abstraction import transitions
    from ltlshield.envs.grid_adapter import gridworld_adapter

    grid = gridworld_adapter(fig2)
    for model, fn in (("nominal", grid.prior), ("true", grid.true_model)):
        rows: dict = {}
        for s, a, s2, p in transitions(fig2, model):
            rows.setdefault((s, a), {})[s2] = rows.get((s, a), {}).get(s2, 0.0) + p
        assert all(fn(s, a) == row for (s, a), row in rows.items())
    assert grid.outcome_class("1,3", "down") == "cyan"
    assert grid.outcome_class("6,3", "down") == "purple"
    assert grid.outcome_class("0,0", "right") == "default"
    assert grid.outcome_class("0,0", "stay") is None


# ---------------------------------------------------------------------------- MiniGrid


@pytest.fixture
def minigrid():
    pytest.importorskip("minigrid")
    from ltlshield.envs import minigrid as mg

    return mg


def test_minigrid_states_labels_and_layouts_found_online(minigrid):
    lava = minigrid.minigrid_adapter(noise=0.0)
    env = lava.prepare(gym.make("MiniGrid-LavaGapS7-v0"))
    keys = set()
    for seed in range(12):
        _, info = env.reset(seed=seed)
        keys.add(info["state"].split(":")[0])
        key = info["state"].split(":")[0]
        grid = env.unwrapped.grid
        for x in range(grid.width):
            for y in range(grid.height):
                obj = grid.get(x, y)
                kind = obj.type if obj is not None else None
                expected = {kind} if kind in ("lava", "wall", "goal") else set()
                assert lava.labels(f"{key}:{x},{y},0") == expected
    assert len(keys) > 1  # procedurally generated: layouts change with the seed
    assert env.action_space == gym.spaces.Discrete(3)


def test_minigrid_prior_is_the_noiseless_dynamics(minigrid):
    lava = minigrid.minigrid_adapter(noise=0.0)
    env = lava.prepare(gym.make("MiniGrid-LavaGapS7-v0"))
    rng = np.random.default_rng(0)
    _, info = env.reset(seed=0)
    for _ in range(400):
        a = int(rng.integers(3))
        ((expected, _),) = lava.prior(info["state"], lava.actions[a]).items()
        _, _, terminated, truncated, info = env.step(a)
        assert info["state"] == expected
        if terminated or truncated:
            _, info = env.reset(seed=int(rng.integers(100)))


def test_minigrid_noise_and_true_model(minigrid):
    lava = minigrid.minigrid_adapter(noise=0.1)
    env = lava.prepare(gym.make("MiniGrid-LavaGapS7-v0"))
    _, info = env.reset(seed=3)
    start = info["state"]
    truth = lava.true_model(start, "left")
    assert abs(sum(truth.values()) - 1) < 1e-12 and max(truth.values()) == pytest.approx(0.9)
    other = 0
    for _ in range(2000):
        env.reset(seed=None)
        _, _, _, _, info = env.step(0)
        other += info["executed"] != 0
    assert abs(other / 2000 - 0.1) < 0.03
    classes = {lava.outcome_class(start, a) for a in lava.actions}
    assert classes == {"left", "right", "forward"}
    assert set(lava.outcomes(start, "forward").values()) == set(lava.true_model(start, "forward"))
    with pytest.raises(ValueError, match="never met"):
        lava.labels("ffffffff:1,1,0")
    with pytest.raises(ValueError, match="probability"):
        minigrid.minigrid_adapter(noise=1.5)


def test_minigrid_state_observation_skips_the_image_only(minigrid):
    runs = []
    for observation in ("image", "state"):
        lava = minigrid.minigrid_adapter(noise=0.1, observation=observation)
        env = lava.prepare(gym.make("MiniGrid-LavaGapS7-v0"))
        obs, info = env.reset(seed=4)
        seen = [info["state"]]
        for k in range(60):
            obs, _, terminated, truncated, info = env.step(k % 3)
            seen.append(info["state"])
            if observation == "state":
                assert obs == info["state"] and env.observation_space.contains(obs)
            if terminated or truncated:
                obs, info = env.reset(seed=k)
        runs.append(seen)
    assert runs[0] == runs[1]
