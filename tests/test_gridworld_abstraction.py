"""The map -> MDP abstraction and ``ltlshield gridworld export-mdp``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ltlshield.cli import main
from ltlshield.envs.abstraction import (
    ACTIONS,
    OUTSIDE,
    labels,
    map_mdp,
    nominal_counts,
    state_names,
    transitions,
    true_counts,
)
from ltlshield.envs.gridmap import load_map
from ltlshield.mdp.counts import counts_to_dict, load_counts

SPECS = Path(__file__).resolve().parents[1] / "specs"


@pytest.fixture(scope="module")
def design_map():
    return load_map(SPECS / "gridworld.map")


@pytest.fixture(scope="module")
def fig2_map():
    return load_map(SPECS / "gridworld-fig2.map")


def test_states_and_labels(design_map):
    names = state_names(design_map)
    assert len(names) == 82 and names[0] == "0,0" and names[1] == "1,0" and names[-1] == OUTSIDE
    lab = labels(design_map)
    assert lab["4,2"] == ["bomb"] and lab["2,1"] == ["wall"] and lab[OUTSIDE] == [OUTSIDE]
    assert lab["8,0"] == ["pink"] and "0,0" not in lab
    assert "8,0" not in labels(design_map, goal_labels=False)


def test_abstraction_enters_walls_and_leaves_the_grid(design_map):
    mdp = map_mdp(design_map, "nominal")
    t = {(s, a): s2 for s, a, s2, _ in transitions(design_map, "nominal")}
    assert t[("1,0", "down")] == "1,1"
    assert t[("2,0", "down")] == "2,1"  # a wall cell
    assert t[("0,0", "up")] == OUTSIDE and t[("8,4", "right")] == OUTSIDE
    assert t[("2,1", "left")] == "2,1"  # wall cells are absorbing
    assert t[(OUTSIDE, "stay")] == OUTSIDE
    assert mdp.n_states == 82 and mdp.n_actions == 5 and mdp.known.all()
    assert mdp.states[mdp.initial] == "0,0"


def test_true_model_moves_fail_with_the_region_probability(fig2_map):
    rows: dict[tuple[str, str], dict[str, float]] = {}
    for s, a, s2, p in transitions(fig2_map, "true"):
        rows.setdefault((s, a), {})[s2] = p
    assert rows[("1,4", "down")] == {"1,5": 0.6, "1,4": 0.4}
    assert rows[("6,4", "up")] == {"6,3": 0.8, "6,4": 0.2}
    assert rows[("1,4", "stay")] == {"1,4": 1.0}
    assert rows[("4,2", "right")] == {"5,2": 1.0}
    for dist in rows.values():
        assert abs(sum(dist.values()) - 1.0) < 1e-12
    counts = true_counts(fig2_map, scale=10)
    mdp = map_mdp(fig2_map, "true")
    assert counts.n_states == mdp.n_states


def test_committed_counts_file_is_the_generated_one(design_map):
    committed = load_counts(SPECS / "gridworld.counts.json")
    fresh = nominal_counts(design_map)
    assert counts_to_dict(committed) == counts_to_dict(fresh)
    assert set(committed.count.tolist()) == {1}


def test_export_mdp_cli(tmp_path, capsys):
    out = tmp_path / "c.json"
    assert main(["gridworld", "export-mdp", "--map", str(SPECS / "gridworld-fig2.map"),
                 "-o", str(out), "--model", "true"]) == 0  # fmt: skip
    doc = json.loads(out.read_text())
    assert doc["format"] == "ltlshield.counts/1" and doc["actions"] == list(ACTIONS)
    assert doc["counts"]["1,4"]["down"] == {"1,4": 40, "1,5": 60}
    c = load_counts(out)
    assert np.all(c.count > 0)


def test_export_mdp_bad_map_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.map"
    bad.write_text("grid:\n S ? P\n")
    assert main(["gridworld", "export-mdp", "--map", str(bad), "-o", str(tmp_path / "o.json")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:2:4: unknown cell '?'" in err and "Traceback" not in err
    assert not (tmp_path / "o.json").exists()


def test_export_mdp_needs_an_explicit_output(capsys):
    """No default output: running it from anywhere never overwrites the repository's file."""
    assert main(["gridworld", "export-mdp"]) == 2
    assert "Missing option '-o'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("option", "value"),
    [("--initial-q", "nan"), ("--initial-q", "inf"), ("--max-risk", "nan"),
     ("--prior-weight", "nan"), ("--gamma", "nan")],
)  # fmt: skip
def test_run_refuses_non_finite_numbers(tmp_path, capsys, option, value):
    args = ["gridworld", "run", "--steps", "10", "--seeds", "1", "--shield", "none",
            "--out", str(tmp_path), option, value]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"Invalid value for '{option}'" in err and "finite" in err and "Traceback" not in err
