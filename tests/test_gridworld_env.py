"""GridWorld: Gymnasium conformance, dynamics, rewards, violations, failures, rendering."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from ltlshield.envs.gridmap import parse_map
from ltlshield.envs.gridworld import GridWorld, default_map_path

R, D, L, U, STAY = range(5)


def env_of(text: str, **kw) -> GridWorld:
    env = GridWorld(parse_map(text, "hand.map"), **kw)
    env.reset(seed=0)
    return env


def test_check_env_passes_on_all_maps():
    for name in ("gridworld.map", "gridworld-fig2.map", "gridworld-fig2-long.map"):
        env = GridWorld(default_map_path(name), render_mode="rgb_array")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no spec" notice about render modes
            check_env(env, skip_render_check=False)


def test_spaces_observation_and_info():
    env = GridWorld()
    obs, info = env.reset(seed=3)
    assert env.action_space.n == 5
    assert list(env.observation_space.nvec) == [9, 9, 4]
    assert obs.tolist() == [0, 0, 0] and info["state"] == "0,0"
    obs, reward, terminated, truncated, info = env.step(R)
    assert obs.tolist() == [1, 0, 0] and info["state"] == "1,0"
    assert (reward, terminated, truncated) == (0.0, False, False)
    with pytest.raises(ValueError):
        env.step(5)


def test_walls_and_border_cannot_be_entered():
    env = env_of("grid:\n S # P\n")
    _, _, _, _, info = env.step(R)  # into the wall
    assert info["state"] == "0,0" and info["wall_hit"] and info["wall_hits"] == 1
    _, _, _, _, info = env.step(U)  # off the grid
    assert info["state"] == "0,0" and info["wall_hit"] and info["wall_hits"] == 2
    _, _, _, _, info = env.step(STAY)
    assert not info["wall_hit"] and info["wall_hits"] == 2


def test_goals_in_order_reward_once_per_cycle_then_the_order_restarts():
    env = env_of("order: pink, blue\ngrid:\n B S P\n")
    # blue first is not the next goal: no progress
    _, r, *_ = env.step(L)
    assert r == 0.0 and env.goal == 0
    _, r, *_ = env.step(R)
    _, r, _, _, info = env.step(R)  # pink
    assert r == 0.0 and info["next_goal"] == "blue"
    env.step(L)
    _, r, _, _, info = env.step(L)  # blue: the last goal -> reward, back to pink
    assert r == 1.0 and info["next_goal"] == "pink" and info["cycles"] == 1
    _, r, *_ = env.step(STAY)  # staying on the last goal gives nothing more
    assert r == 0.0


def test_three_consecutive_steps_on_a_bomb_terminate():
    env = env_of("grid:\n S * P\n")
    _, _, term, _, info = env.step(R)
    assert not term and info["bomb_streak"] == 1
    _, _, term, _, info = env.step(STAY)
    assert not term and info["bomb_streak"] == 2
    _, _, term, _, info = env.step(STAY)
    assert term and info["violation"]
    env.reset()
    env.step(R)
    env.step(STAY)
    _, _, term, _, info = env.step(R)  # leaving in time resets the streak
    assert not term and info["bomb_streak"] == 0


def test_step_limit_truncates():
    env = env_of("grid:\n S . P\n", max_steps=3)
    results = [env.step(STAY)[3] for _ in range(3)]
    assert results == [False, False, True]


def test_moves_fail_with_the_cells_probability():
    env = env_of("region f: fog 0.3\ngrid:\n S . P\nregions:\n f . .\n")
    fails = 0
    n = 4000
    for _ in range(n):
        env.restart()
        _, _, _, _, info = env.step(R)
        fails += info["move_failed"]
        assert info["state"] == ("0,0" if info["move_failed"] else "1,0")
    assert abs(fails / n - 0.3) < 0.03
    for _ in range(200):  # cell (1, 0) is outside the region: its moves always succeed
        env.restart()
        env.step(R)  # may fail; repeat until on (1, 0)
        while env.state_name != "1,0":
            env.step(R)
        _, _, _, _, info = env.step(L)
        assert not info["move_failed"] and info["state"] == "0,0"


def test_stay_never_fails_and_wall_hits_do_not_draw_failures():
    env = env_of("region f: fog 0.9\ngrid:\n S # P\nregions:\n f . .\n")
    for _ in range(50):
        _, _, _, _, info = env.step(STAY)
        assert not info["move_failed"] and info["state"] == "0,0"
        _, _, _, _, info = env.step(R)
        assert info["wall_hit"] and not info["move_failed"]


def test_seeds_make_runs_reproducible():
    def trajectory(seed: int) -> list[str]:
        env = GridWorld(default_map_path("gridworld-fig2.map"))
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        out = []
        for a in rng.integers(0, 5, 300).tolist():
            _, _, term, trunc, info = env.step(a)
            out.append(info["state"])
            if term or trunc:
                env.reset()
        return out

    assert trajectory(4) == trajectory(4)
    assert trajectory(4) != trajectory(5)


def test_render_rgb_and_png(tmp_path):
    from ltlshield.envs.render import save_map_png

    env = GridWorld(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.dtype == np.uint8 and frame.std() > 0
    heat = np.arange(81).reshape(9, 9)
    path = tmp_path / "map.png"
    save_map_png(env.gmap, path, heat=heat, agent=(0, 0), title="t")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert GridWorld().render() is None  # no render mode


def test_automaton_state_in_the_observation():
    from ltlshield.envs.abstraction import map_mdp
    from ltlshield.envs.observe_q import AutomatonObservation
    from ltlshield.gym import ShieldWrapper
    from ltlshield.logic.parser import load_spec_or_formula
    from ltlshield.shield.synthesis import synthesize

    gmap = parse_map("grid:\n S * P #\n", "hand.map")
    spec = load_spec_or_formula(str(default_map_path("gridworld.ltl")))
    shield = synthesize(spec, map_mdp(gmap, "nominal"), mode="max-risk", delta=0.1, horizon=3)
    env = AutomatonObservation(
        ShieldWrapper(GridWorld(gmap), shield, lambda obs, info: info["state"]), shield
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert list(env.observation_space.nvec) == [4, 1, 1, shield.automaton.n_states]
    q_start = int(obs[3])
    obs, *_ = env.step(R)  # onto the bomb: the automaton state changes only afterwards
    obs, *_ = env.step(STAY)
    assert obs[:2].tolist() == [1, 0] and int(obs[3]) != q_start
    assert int(obs[3]) == shield.q
