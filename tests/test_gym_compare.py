"""``ltlshield gym compare``: a smoke run with tiny steps, the page section, bad input."""

from __future__ import annotations

import json

import pytest

from ltlshield.cli import main
from ltlshield.experiments.gym_setup import GymConfig
from ltlshield.experiments.gym_train import GymRun, train_gym

KINDS = "none,online,oracle"


def test_compare_smoke_run_writes_metrics_plot_and_section(tmp_path, capsys):
    out, page = tmp_path / "out", tmp_path / "results.md"
    page.write_text("# Results\n\nkept as it is\n", encoding="utf-8")
    args = ["gym", "compare", "frozenlake", "--map", "4x4", "--steps", "400", "--seeds", "2",
            "--shield", KINDS, "--eval-episodes", "3", "--jobs", "1", "--out", str(out),
            "--update-docs", str(page)]  # fmt: skip
    assert main(args) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["format"] == "ltlshield.gym-metrics/1"
    assert [r["shield"] for r in doc["runs"]] == ["none"] * 2 + ["online"] * 2 + ["oracle"] * 2
    for run in doc["runs"]:
        assert run["steps"] == 400 and run["curve_steps"][-1] == 400
        assert run["curve_violations"][-1] == run["violations"]
        assert run["eval_episodes"] == 3 and run["eval_steps"] >= 3
        assert (out / "runs" / f"{run['shield']}-seed{run['seed']}" / "qtable.npz").exists()
    assert set(doc["summary"]) == {"none", "online", "oracle"}
    assert (out / "curves.png").stat().st_size > 1000
    text = page.read_text()
    assert text.startswith("# Results\n\nkept as it is\n")
    assert text.count("<!-- section:gym-frozenlake-4x4 -->") == 1
    assert "| learner alone |" in text and "img/gym-frozenlake-4x4-curves.png" in text
    assert (tmp_path / "img" / "gym-frozenlake-4x4-curves.png").exists()
    assert main(args) == 0  # a second run replaces the section, once
    assert page.read_text().count("<!-- section:gym-frozenlake-4x4 -->") == 1
    assert "none " in capsys.readouterr().out


def test_runs_are_seeded():
    cfg = GymConfig(adapter="frozenlake", map="4x4", shield="online", steps=500, seed=1,
                    eval_episodes=2)  # fmt: skip
    first, again = train_gym(cfg).to_dict(), train_gym(cfg).to_dict()
    for d in (first, again):
        d.pop("seconds"), d.pop("resynthesis_seconds")
    assert first == again


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--map", "9x9"], "9x9: cannot read"),
        (["--shield", "offline"], "unknown configuration offline"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, args, message):
    code = main(["gym", "compare", "frozenlake", "--steps", "10", "--out", str(tmp_path / "o"),
                 *args])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_a_lake_file(tmp_path):
    lake = tmp_path / "lake.txt"
    lake.write_text("# a tiny lake\nSFF\nFHF\nFFG\n", encoding="utf-8")
    run = train_gym(GymConfig(adapter="frozenlake", map=str(lake), shield="oracle", steps=200,
                              eval_episodes=1))  # fmt: skip
    assert run.steps == 200
    bad = tmp_path / "bad.txt"
    bad.write_text("SFX\n", encoding="utf-8")
    from ltlshield.errors import UserError

    with pytest.raises(UserError, match=r"bad.txt:1: expected a row of S, F, H, G"):
        train_gym(GymConfig(adapter="frozenlake", map=str(bad), steps=10))


def test_minigrid_compare_finds_layouts_online(tmp_path):
    pytest.importorskip("minigrid")
    from ltlshield.experiments.gym_compare import run_configs, summarize_gym

    base = GymConfig(adapter="minigrid", map="LavaGapS5", steps=300, eval_episodes=2)
    runs = run_configs([GymConfig(**{**base.to_dict(), "shield": k})
                        for k in ("none", "online-pooled", "oracle")])  # fmt: skip
    assert [r.shield for r in runs] == ["none", "online-pooled", "oracle"]
    assert all(r.states_found > 10 and r.curve_steps[-1] == 300 for r in runs)
    assert runs[1].pooled_observations > 0  # the noise is learned by class
    assert {s.shield for s in summarize_gym(runs)} == {"none", "online-pooled", "oracle"}
    again = GymRun.from_dict(runs[1].to_dict())
    assert again == runs[1]
