"""DRN export (``ltlshield export-prism``): Storm parses it and finds our values."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from test_product_build import action_monitor

from ltlshield.automata.translate import translate
from ltlshield.cli import main
from ltlshield.mdp.counts import counts_from_dict, save_counts
from ltlshield.mdp.drn import drn_label, label_names, mdp_to_drn
from ltlshield.mdp.estimate import estimate
from ltlshield.mdp.generate import random_mdp
from ltlshield.product import build_product
from ltlshield.solve import almost_sure_region, safety_values
from ltlshield.solve.storm import product_to_drn

COUNTS = {
    "format": "ltlshield.counts/1",
    "actions": ["go", "stay"],
    "states": ["start", "bomb", "after", "lost"],
    "initial": "start",
    "labels": {"bomb": ["bomb"]},
    "counts": {
        "start": {"go": {"bomb": 10}, "stay": {"start": 3}},
        "bomb": {"go": {"after": 6, "bomb": 4}, "stay": {"bomb": 2}},
        "after": {"go": {"after": 1}, "stay": {"after": 1}},
    },
}


def test_labels_are_sanitized() -> None:
    assert (
        drn_label("bomb") == "bomb" and drn_label("a-b c") == "a_b_c" and drn_label("3x") == "_3x"
    )


def test_drn_text_shape() -> None:
    mdp = estimate(counts_from_dict(COUNTS))
    text = mdp_to_drn(mdp)
    assert "@type: MDP" in text and "state 0 init" in text and "state 1 bomb" in text
    assert "state 3 unknown" in text  # no known action: a labelled self-loop
    prod = build_product(action_monitor(), random_mdp(5, 2, seed=1))
    ptext = product_to_drn(prod)
    assert f"state {prod.n_states} bad" in ptext
    assert ptext.count("\taction ") == prod.n_states * prod.n_actions + 1


def test_cli_writes_files_and_refuses_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "c.json"
    src.write_text(json.dumps(COUNTS))
    assert main(["export-prism", str(src), "-o", str(tmp_path / "m.drn")]) == 0
    assert (tmp_path / "m.drn").read_text().startswith("// Exported by ltlshield")
    assert main(["export-prism", str(src), "--spec", "G !(bomb & X bomb & X X bomb)"]) == 0
    assert "state 7 bad" in capsys.readouterr().out
    bad = dict(COUNTS, initial="nowhere")
    src.write_text(json.dumps(bad))
    assert main(["export-prism", str(src)]) == 2
    err = capsys.readouterr().err
    assert "$.initial" in err and "Traceback" not in err


@pytest.mark.storm
def test_storm_reads_our_drn(tmp_path: Path) -> None:
    stormpy = pytest.importorskip("stormpy")
    mdp = random_mdp(30, 3, seed=4, unknown=0.05, label_density=0.4)
    prod = build_product(action_monitor(), mdp)
    path = tmp_path / "p.drn"
    path.write_text(product_to_drn(prod))
    model = stormpy.build_model_from_drn(str(path))
    assert model.nr_states == prod.n_states + 1
    for horizon in (2, 7, None):
        bound = "" if horizon is None else f"<={horizon + 1}"
        prop = stormpy.parse_properties(f'Pmin=? [F{bound} "bad"]')[0]
        env = stormpy.environments.sound()
        env.solver().min_max().precision = stormpy.Rational(1e-12)
        res = stormpy.model_checking(model, prop, only_initial_states=False, environment=env)
        storm = 1.0 - np.asarray(res.get_value_vector())[:-1]
        np.testing.assert_allclose(safety_values(prod, horizon).V, storm, atol=1e-9)
    prop = stormpy.parse_properties('Pmin=? [F "bad"]')[0]
    prob0, _ = stormpy.analysis.compute_prob01_states(model, prop)
    region = np.array([prob0.get(i) for i in range(prod.n_states)])
    np.testing.assert_array_equal(region, almost_sure_region(prod))
    # the plain MDP parses too, with the same number of known choices
    mpath = tmp_path / "m.drn"
    counts = counts_from_dict(COUNTS)
    save_counts(counts, tmp_path / "c.npz")
    mpath.write_text(mdp_to_drn(estimate(counts)))
    m = stormpy.build_model_from_drn(str(mpath))
    assert m.nr_states == 4 and m.nr_choices == 7


def test_label_clashes_get_distinct_names() -> None:
    """QA regression: a proposition named 'bad' (or 'init') merged with the reserved labels,
    so Storm's Pmin=? [F "bad"] on the exported product counted the user's 'bad' states."""
    names = label_names(["bad", "init", "a b", "a_b", "bad_1", "x"], ("init", "bad"))
    assert names["x"] == "x" and names["a_b"] == "a_b" and names["bad_1"] == "bad_1"
    assert len(set(names.values())) == 6
    assert not {names["bad"], names["init"]} & {"bad", "init"}
    counts = copy.deepcopy(COUNTS)
    counts["labels"] = {s: ["bad"] for s in counts["labels"]}
    mdp = estimate(counts_from_dict(counts))
    text = product_to_drn(build_product(translate("G !(bad & X bad)"), mdp))
    n = text.count("\nstate ") - 1  # the absorbing state is the last one
    bad_states = [line for line in text.splitlines() if line.startswith("state ")]
    assert [line for line in bad_states if line.split()[2:] == ["bad"]] == [f"state {n} bad"]
    assert "label bad_1 is the proposition 'bad'" in text and "state 0 init" in text
    assert "init" not in mdp_to_drn(mdp).split("@model")[1].replace("state 0 init", "")
