"""Short training runs of every configuration, metrics consistency, reproducibility, the CLI."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from ltlshield.cli import main
from ltlshield.experiments.config import SHIELDS, TrainConfig
from ltlshield.experiments.summary import summarize
from ltlshield.experiments.train import train

SPECS = Path(__file__).resolve().parents[1] / "specs"
FIG2 = SPECS / "gridworld-fig2.map"
SHORT = 4000


@pytest.fixture(scope="module")
def short_runs(spec, fig2):
    return {k: train(fig2, spec, TrainConfig(shield=k, steps=SHORT, seed=1)) for k in SHIELDS}


@pytest.mark.parametrize("kind", SHIELDS)
def test_a_short_run_of_every_configuration(short_runs, kind):
    r = short_runs[kind]
    assert r.shield == kind and r.steps == SHORT
    assert sum(r.visits) == SHORT
    assert sum(r.episode_lengths) == SHORT and r.episodes == len(r.episode_lengths)
    assert r.curve_steps[-1] == SHORT and len(r.curve_steps) == len(r.curve_violations)
    assert r.curve_violations[-1] == r.violations == sum(r.violations_by_region.values())
    assert r.reward == r.cycles == r.curve_cycles[-1]
    assert all(n >= 0 for n in r.trips.values())
    if kind == "none":
        assert r.interventions == 0
    else:
        assert r.interventions > 0  # wall moves at least are blocked
        assert r.wall_hits == 0  # shields never let the agent bump into a wall
    if kind == "online":
        assert r.resyntheses == len(r.resynthesis_log) >= 0
        assert r.resynthesis_seconds >= 0
    else:
        assert r.resyntheses == 0


def test_runs_are_reproducible(spec, fig2, short_runs):
    again = train(fig2, spec, TrainConfig(shield="online", steps=SHORT, seed=1))
    first = short_runs["online"].to_dict()
    second = again.to_dict()
    for d in (first, second):
        for key in ("seconds", "setup_seconds", "resynthesis_seconds", "resynthesis_log"):
            d.pop(key)
    assert first == second
    other = train(fig2, spec, TrainConfig(shield="online", steps=SHORT, seed=2))
    assert other.visits != again.visits


def test_the_agent_can_see_the_automaton_state(spec, fig2):
    cfg = TrainConfig(shield="none", steps=2000, seed=0, observe_q=True)
    r = train(fig2, spec, cfg)
    assert r.interventions == 0 and sum(r.visits) == 2000
    r2 = train(fig2, spec, replace(cfg, shield="offline"))
    assert sum(r2.visits) == 2000


def test_summary_shares(short_runs):
    summaries = {s.shield: s for s in summarize(list(short_runs.values()))}
    assert set(summaries) == set(SHIELDS)
    for s in summaries.values():
        assert s.seeds == 1
        share = s.purple_share_pooled
        assert share != share or 0.0 <= share <= 1.0  # NaN when no trip completed


def test_cli_run_writes_metrics_and_plots(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["gridworld", "run", "--map", str(FIG2), "--shield", "none,online",
                 "--steps", "3000", "--seeds", "2", "--jobs", "1", "--out", str(out)])  # fmt: skip
    assert code == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["format"] == "ltlshield.gridworld-metrics/1"
    assert [(r["shield"], r["seed"]) for r in doc["runs"]] == [
        ("none", 0), ("none", 1), ("online", 0), ("online", 1)
    ]  # fmt: skip
    assert set(doc["summary"]) == {"none", "online"}
    for png in ("curves.png", "heatmaps.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    assert (out / "runs" / "online-seed0" / "shield.json").exists()
    assert (out / "runs" / "online-seed1" / "qtable.npz").exists()
    printed = capsys.readouterr().out
    assert "online" in printed and "violations" in printed


def test_cli_compare_runs_both_fig2_maps_by_default(tmp_path, capsys):
    results = tmp_path / "docs" / "results.md"
    code = main(["gridworld", "compare", "--steps", "2000", "--seeds", "1", "--jobs", "2",
                 "--results", str(results), "--out", str(tmp_path / "m")])  # fmt: skip
    assert code == 0
    text = results.read_text()
    assert "## Map `gridworld-fig2`" in text and "## Map `gridworld-fig2-long`" in text
    assert text.count("| online |") == 2
    for name in ("gridworld-fig2", "gridworld-fig2-long"):
        for kind in ("curves", "heatmaps"):
            assert f"img/results-{name}-{kind}.png" in text
            assert (tmp_path / "docs" / "img" / f"results-{name}-{kind}.png").exists()
        doc = json.loads((tmp_path / "m" / name / "metrics.json").read_text())
        assert doc["map"].endswith(f"{name}.map")
        assert [r["shield"] for r in doc["runs"]] == ["none", "offline", "online", "oracle"]
    printed = capsys.readouterr().out
    assert "risk of down from 1,3 onto the cyan bomb 1,4: 0.096 (true model)" in printed
    assert "risk of down from 6,3 onto the purple bomb 6,4: 0.032 (true model)" in printed
    assert "risk of down from 18,3 onto the purple bomb 18,4: 0.032 (true model)" in printed
    assert "runs on 2 map(s) in" in printed and "s wall" in printed


def test_cli_compare_one_map_and_per_map_default_steps(tmp_path, monkeypatch):
    from ltlshield.commands import gridworld as cmd

    monkeypatch.setitem(cmd.COMPARE_STEPS, "gridworld-fig2", 1500)
    results = tmp_path / "r.md"
    code = main(["gridworld", "compare", "--map", str(FIG2), "--seeds", "1", "--jobs", "1",
                 "--results", str(results), "--out", str(tmp_path / "m")])  # fmt: skip
    assert code == 0
    text = results.read_text()
    assert "## Map `gridworld-fig2`" in text and "gridworld-fig2-long" not in text
    doc = json.loads((tmp_path / "m" / "gridworld-fig2" / "metrics.json").read_text())
    assert doc["settings"]["steps"] == 1500


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--shield", "bogus"], "unknown configuration bogus"),
        (["--order", "pink,red"], "invalid goal order"),
        (["--map", "/nonexistent.map"], "cannot read map file"),
    ],
)
def test_cli_bad_options_exit_2(tmp_path, capsys, args, message):
    code = main(["gridworld", "run", "--steps", "10", "--seeds", "1", "--out",
                 str(tmp_path), *args])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_cli_original_goal_order(tmp_path):
    out = tmp_path / "o"
    code = main(["gridworld", "run", "--map", str(SPECS / "gridworld.map"), "--shield",
                 "offline", "--order", "original", "--steps", "500", "--seeds", "1",
                 "--jobs", "1", "--out", str(out)])  # fmt: skip
    assert code == 0
    assert (out / "gridworld-order.map").read_text().startswith("order: pink, yellow, green, blue")
