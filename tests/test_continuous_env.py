"""The continuous Grid-world (envs/continuous.py), its training runs and ``--continuous``."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from ltlshield.cli import main
from ltlshield.envs.abstraction import nominal_prior as grid_prior
from ltlshield.envs.continuous import ContinuousGridWorld, nominal_mdp, nominal_prior
from ltlshield.envs.gridmap import load_map, parse_map
from ltlshield.experiments.continuous import ContinuousConfig, train_run
from ltlshield.logic.parser import load_spec_or_formula
from ltlshield.mdp.estimate import estimate

SPECS = Path(__file__).resolve().parents[1] / "specs"
FIG2 = SPECS / "gridworld-fig2.map"


def test_passes_gymnasiums_checker() -> None:
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checker's note about render modes without a spec
        check_env(ContinuousGridWorld(FIG2))


def test_moves_noise_and_failures_follow_the_map() -> None:
    env = ContinuousGridWorld(FIG2, noise=0.0)
    obs, info = env.reset(seed=1)
    assert info["cell"] == "0,0" and obs["goal"] == 0
    _, _, _, _, info = env.step(0)  # right, no noise, no failure region at (0, 0)
    assert info["cell"] == "1,0" and np.allclose(env.pos, [1.5, 0.5])
    env.step(0)
    _, _, _, _, info = env.step(1)  # down from (2, 0) into the wall (2, 1): blocked
    assert info["wall_hit"] and info["cell"] == "2,0"
    _, _, _, _, info = env.step(3)  # up, off the map: blocked
    assert info["wall_hit"]
    # in the cyan region moves fail with probability 0.4
    env.pos = np.array([1.5, 3.5])
    fails = 0
    for _ in range(2000):
        env.pos = np.array([1.5, 3.5])
        env.streak = 0
        env.step(0)
        fails += env.last["move_failed"]
    assert 0.36 < fails / 2000 < 0.44


def test_bombs_cannot_be_hopped_and_walls_not_tunnelled() -> None:
    env = ContinuousGridWorld(FIG2, noise=0.0, step_length=1.0)
    env.reset(seed=0)
    end = env.move_end(np.array([1.5, 3.95]), np.array([1.5, 4.95 + 0.1]))
    assert end is not None and env.map_cell(end) == (1, 4)  # stops in the bomb cell
    assert env.move_end(np.array([2.5, 3.95]), np.array([2.5, 5.05])) is None  # wall (2,4)
    assert env.move_end(np.array([1.5, 3.5]), np.array([1.5, 4.5])).tolist() == [1.5, 4.5]


def test_three_steps_on_a_bomb_violate() -> None:
    env = ContinuousGridWorld(FIG2, noise=0.0)
    env.reset(seed=0)
    env.pos = np.array([1.5, 3.5])
    env._fail[:] = 0.0
    _, _, term, _, info = env.step(1)  # onto the bomb (1, 4)
    assert info["map_cell"] == "1,4" and info["bomb_streak"] == 1 and not term
    env.step(4)  # stay
    _, _, term, _, info = env.step(4)
    assert term and info["violation"]


def test_abstraction_matches_the_tabular_grid_with_one_cell_per_unit() -> None:
    env = ContinuousGridWorld(FIG2)
    a, b = estimate(nominal_prior(env)), estimate(grid_prior(env.gmap, goal_labels=False))
    assert a.states == b.states
    assert np.array_equal(a.succ, b.succ) and np.allclose(a.prob, b.prob)
    fine = ContinuousGridWorld(FIG2, cells_per_unit=2)
    mdp = nominal_mdp(fine)
    assert len(mdp.states) == 18 * 18 + 1
    assert "bomb" in fine.labels("3,9") and "bomb" not in fine.labels("3,7")  # bomb (1, 4)


def test_goals_in_order_give_the_reward() -> None:
    text = "name: tiny\norder: pink, blue\ngrid:\n  S P\n  . B\n"
    gmap = parse_map(text)
    env = ContinuousGridWorld(gmap, noise=0.0)
    env.reset(seed=0)
    _, r1, *_ = env.step(0)  # right: pink
    _, r2, *_ = env.step(1)  # down: blue, cycle complete
    assert (r1, r2) == (0.0, 1.0) and env.cycles == 1
    per_goal = ContinuousGridWorld(gmap, noise=0.0, per_goal_reward=True)
    per_goal.reset(seed=0)
    assert per_goal.step(0)[1] == 0.5


def test_bad_parameters() -> None:
    with pytest.raises(ValueError, match="noise"):
        ContinuousGridWorld(FIG2, noise=-1.0)
    with pytest.raises(ValueError, match="step_length"):
        ContinuousGridWorld(FIG2, step_length=0.0)
    with pytest.raises(ValueError, match="invalid action"):
        ContinuousGridWorld(FIG2).step(7)


@pytest.mark.parametrize("kind", ["none", "offline", "online", "pseudo"])
def test_short_training_runs_through_the_wrapper(kind: str) -> None:
    gmap = load_map(FIG2)
    spec = load_spec_or_formula(str(SPECS / "gridworld.ltl"))
    cfg = ContinuousConfig(shield=kind, steps=1500, seed=3, curve_points=10, eval_episodes=2)
    result, shield, recorder = train_run(gmap, spec, cfg)
    assert result.steps == 1500 and len(result.curve_steps) == 10
    assert sum(result.visits) == 1500
    assert result.violations == sum(result.violations_by_region.values())
    if kind == "none":
        assert shield is None and result.interventions == 0
    else:
        assert result.interventions > 0
        assert result.wall_hits < 200  # the shields block moves into walls and off the map
    if kind in ("online", "pseudo"):
        assert shield.observations == 1500
    assert result.eval_episodes == 2 and 0 < result.eval_steps <= 2 * cfg.max_episode_steps
    snaps = recorder.same_data.snapshots
    assert [snap["step"] for snap in snaps] == [150, 375, 750, 1500]
    assert recorder.same_data.plain.n == 1500 == recorder.same_data.kernel.n


def test_cli_run_continuous_smoke(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = main(
        [
            "gridworld",
            "run",
            "--continuous",
            "--map",
            str(FIG2),
            "--steps",
            "400",
            "--seeds",
            "1",
            "--jobs",
            "1",
            "--eval-episodes",
            "1",
            "--shield",
            "none,pseudo",
            "--out",
            str(out),
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["format"] == "ltlshield.continuous-metrics/1"
    assert set(doc["summary"]) == {"none", "pseudo"}
    assert (out / "curves.png").stat().st_size > 0 and (out / "heatmaps.png").exists()
    assert "P(stay | cyan 1,4, down)" in captured.out


def test_cli_compare_continuous_writes_its_section(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    page = tmp_path / "results.md"
    page.write_text("# Results\n\nkept\n")
    args = [
        "gridworld",
        "compare",
        "--continuous",
        "--steps",
        "300",
        "--seeds",
        "1",
        "--jobs",
        "1",
        "--eval-episodes",
        "1",
        "--results",
        str(page),
        "--out",
        str(tmp_path / "o"),
    ]
    code = main(args)
    assert code == 0, capsys.readouterr().err
    text = page.read_text()
    assert text.startswith("# Results\n\nkept\n") and "<!-- section:continuous-q -->" in text
    assert "| pseudo |" in text and (tmp_path / "img").is_dir()
    assert main(args) == 0  # again: the section is replaced, not repeated
    assert page.read_text().count("<!-- section:continuous-q -->") == 1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["run", "--noise", "0.2"], "only with --continuous"),
        (["run", "--continuous", "--shield", "oracle"], "no oracle"),
        (["run", "--continuous", "--agent-sees-q"], "not available"),
    ],
)
def test_cli_usage_errors(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["gridworld", *args, "--steps", "10", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_cartpole_docs_example(capsys: pytest.CaptureFixture[str]) -> None:
    """docs/examples/cartpole_shield.py: a Box-observation env shielded over discretized cells;
    the shield learned from random exploration keeps a random agent's pole up far longer."""
    import runpy

    example = Path(__file__).resolve().parents[1] / "docs" / "examples" / "cartpole_shield.py"
    module = runpy.run_path(str(example), run_name="example")
    alone, shielded = module["main"](6000, 2000)
    assert shielded > 2 * alone
    assert "under the shield" in capsys.readouterr().out
