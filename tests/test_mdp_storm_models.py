"""Known models (``synth --model``): PRISM, DRN and explicit files read through stormpy."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from ltlshield.cli import main
from ltlshield.errors import ModelError, UserError
from ltlshield.mdp.storm_models import load_model, model_kind, parse_constants
from ltlshield.shield.synthesis import solver_state, synthesize

ROOT = Path(__file__).resolve().parent.parent
GRID_PRISM = ROOT / "specs" / "slippery-grid.prism"
GRID_SPEC = ROOT / "specs" / "slippery-grid.ltl"

TINY = """mdp
const double p;
module m
  s : [0..2] init 0;
  [go]   s = 0 -> p : (s' = 1) + 1 - p : (s' = 2);
  [stay] s = 0 -> (s' = 0);
  [go]   s > 0 -> (s' = s);
endmodule
label "hole" = s = 1;
"""


def test_constants_and_suffixes_need_no_storm() -> None:
    assert parse_constants("N=5, p = 0.3") == {"N": "5", "p": "0.3"}
    assert parse_constants(None) == {}
    with pytest.raises(UserError, match="item 2 'x': expected NAME=VALUE"):
        parse_constants("N=5,x")
    with pytest.raises(UserError, match="given twice"):
        parse_constants("N=5,N=6")
    assert model_kind("a.prism") == "prism" and model_kind("a.nm") == "prism"
    assert model_kind("a.drn") == "drn" and model_kind("a.tra") == "explicit"
    with pytest.raises(UserError, match=r"unknown model format '\.json'"):
        model_kind("counts.json")


def test_without_stormpy_the_message_says_how_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "stormpy", None)  # import stormpy -> ImportError
    path = tmp_path / "m.prism"
    path.write_text(TINY)
    with pytest.raises(ModelError, match=r"pip install 'ltlshield\[storm\]'"):
        load_model(path)
    out = tmp_path / "s.json"
    assert main(["synth", "G !hole", "--model", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "ltlshield[storm]" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_cli_refuses_mixed_or_missing_model_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    counts = str(ROOT / "specs" / "gridworld.counts.json")
    assert main(["synth", "G !wall"]) == 2
    assert "exactly one of --mdp" in capsys.readouterr().err
    assert main(["synth", "G !wall", "--mdp", counts, "--const", "N=3"]) == 2
    assert "--const applies to a --model" in capsys.readouterr().err
    assert main(["synth", "G !wall", "--model", "m.prism", "--confidence", "0.9"]) == 2
    assert "a known model (--model) is used as it is" in capsys.readouterr().err


stormpy = pytest.importorskip("stormpy")


@pytest.mark.storm
def test_prism_model_becomes_the_mdp(tmp_path: Path) -> None:
    path = tmp_path / "tiny.prism"
    path.write_text(TINY)
    mdp = load_model(path, constants={"p": 0.25})
    assert mdp.states == ("s=0", "s=1", "s=2") and mdp.actions == ("go", "stay")
    assert mdp.states[mdp.initial] == "s=0"
    assert mdp.label(1) == frozenset({"hole"}) and mdp.label(0) == frozenset()
    r = mdp.row(0, 0)
    succ = mdp.succ[mdp.row_ptr[r] : mdp.row_ptr[r + 1]].tolist()
    prob = mdp.prob[mdp.row_ptr[r] : mdp.row_ptr[r + 1]].tolist()
    assert dict(zip(succ, prob, strict=True)) == {1: 0.25, 2: 0.75}
    # "stay" exists in s=0 only: the other rows are unavailable (the shield never allows them)
    assert mdp.known.tolist() == [True, True, True, False, True, False]
    # the spec's declared action order wins over the order of first appearance
    assert load_model(path, constants="p=0.5", actions=["stay", "go"]).actions == ("stay", "go")


@pytest.mark.storm
@pytest.mark.parametrize(
    ("text", "consts", "message"),
    [
        (TINY, None, r"undefined constant\(s\) p; give --const p=\.\.\."),
        (TINY, "p=0.5,q=1", r"the model has no constant 'q' \(undefined constants: p\)"),
        (TINY.replace("const double p;", "const double p = 0.5;"), "p=0.2", "already defined"),
        (TINY.replace("(s' = 0);", "(s' = 0)"), "p=0.5", r"m\.prism:7:\d+: syntax error"),
        (TINY.replace("[stay]", "[]"), "p=0.5", "has a choice without an action label"),
        (TINY.replace("mdp", "ctmc"), "p=0.5", "CTMC"),
        ("pomdp\n" + TINY[4:], "p=0.5", "POMDP model; ltlshield reads MDPs"),
    ],
)
def test_bad_models_are_one_line_errors(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    text: str,
    consts: str | None,
    message: str,
) -> None:
    path = tmp_path / "m.prism"
    path.write_text(text)
    out = tmp_path / "s.json"
    argv = ["synth", "G !hole", "--model", str(path), "-o", str(out)]
    assert main([*argv, *(["--const", consts] if consts else [])]) == 2
    captured = capsys.readouterr()
    assert len(captured.err.strip().splitlines()) == 1, captured.err
    assert captured.out == ""  # Storm's own log lines are captured, not printed
    assert re.search(message, captured.err), captured.err
    assert not out.exists()


@pytest.mark.storm
def test_dtmc_is_an_mdp_with_one_action_and_index_names(tmp_path: Path) -> None:
    path = tmp_path / "d.pm"
    path.write_text(TINY.replace("mdp", "dtmc").replace("[stay] s = 0 -> (s' = 0);\n", ""))
    mdp = load_model(path, constants="p=0.5")
    assert mdp.actions == ("step",) and mdp.known.all()
    unlabelled = tmp_path / "u.nm"
    unlabelled.write_text(TINY.replace("[go]", "[]").replace("[stay]", "[]"))
    indexed = load_model(unlabelled, constants="p=0.5", choice_names="index")
    assert indexed.actions == ("c0", "c1")


@pytest.mark.storm
def test_explicit_tra_lab_and_choice_labels(tmp_path: Path) -> None:
    (tmp_path / "m.tra").write_text("mdp\n0 0 1 0.5\n0 0 2 0.5\n0 1 0 1\n1 0 1 1\n2 0 2 1\n")
    (tmp_path / "m.lab").write_text("#DECLARATION\ninit hole\n#END\n0 init\n1 hole\n")
    (tmp_path / "m.choicelab").write_text(
        "#DECLARATION\ngo stay\n#END\n0 0 go\n0 1 stay\n1 0 go\n2 0 go\n"
    )
    mdp = load_model(tmp_path / "m.tra")
    assert mdp.states == ("0", "1", "2") and mdp.actions == ("go", "stay")
    assert mdp.label(1) == frozenset({"hole"})
    doc = json.loads(synthesize("G !hole", mdp, mode="max-risk", delta=0.1, horizon=3).to_json())
    assert doc["table"]["0"]["0"]["allowed"] == ["stay"]
    assert doc["table"]["0"]["0"]["values"]["go"] == 0.5
    (tmp_path / "m.choicelab").unlink()
    with pytest.raises(ModelError, match="choice without an action label"):
        load_model(tmp_path / "m.tra")


def _shield_doc(path: Path) -> dict[str, object]:
    doc = json.loads(path.read_text())
    doc.pop("stats")  # timings differ
    return doc


@pytest.mark.storm
@pytest.mark.parametrize("mode", [[], ["--max-risk", "0.1"], ["--threshold", "0.9"]])
def test_export_prism_round_trips_to_the_same_shield(tmp_path: Path, mode: list[str]) -> None:
    counts = {
        "format": "ltlshield.counts/1",
        "actions": ["go", "stay"],
        "states": ["start", "on-bomb", "after", "lost"],
        "initial": "start",
        "labels": {"on-bomb": ["on-bomb"]},
        "counts": {
            "start": {"go": {"on-bomb": 7, "after": 3}, "stay": {"start": 3}},
            "on-bomb": {"go": {"after": 6, "on-bomb": 4}, "stay": {"on-bomb": 2}},
            "after": {"go": {"after": 1}, "stay": {"after": 1, "start": 2}},
        },
    }
    src = tmp_path / "c.json"
    src.write_text(json.dumps(counts))
    assert main(["export-prism", str(src), "-o", str(tmp_path / "m.drn")]) == 0
    spec = 'G !("on-bomb" & X "on-bomb")'
    common = ["--horizon", "4", "-q", *mode]
    assert main(["synth", spec, "--mdp", str(src), "-o", str(tmp_path / "a.json"), *common]) == 0
    drn = str(tmp_path / "m.drn")
    assert main(["synth", spec, "--model", drn, "-o", str(tmp_path / "b.json"), *common]) == 0
    assert _shield_doc(tmp_path / "a.json") == _shield_doc(tmp_path / "b.json")


@pytest.mark.storm
def test_prism_and_storms_drn_export_give_the_same_shield(tmp_path: Path) -> None:
    mdp = load_model(GRID_PRISM, constants="W=6,H=6")
    program, _ = stormpy.instantiate_constants(
        stormpy.parse_prism_program(str(GRID_PRISM)), "W=6,H=6"
    )
    model = stormpy.build_model(program, options=stormpy.BuilderOptions(build_full=True))
    stormpy.io.export_to_drn(model, str(tmp_path / "g.drn"))
    again = load_model(tmp_path / "g.drn")
    assert again.states == mdp.states and again.actions == mdp.actions
    np.testing.assert_array_equal(again.succ, mdp.succ)
    np.testing.assert_allclose(again.prob, mdp.prob, rtol=0, atol=1e-15)
    args = ["--max-risk", "0.05", "--horizon", "6", "-q"]
    for name, path, extra in (
        ("a", GRID_PRISM, ["--const", "W=6,H=6"]),
        ("b", tmp_path / "g.drn", []),
    ):
        out = str(tmp_path / f"{name}.json")
        assert main(["synth", str(GRID_SPEC), "--model", str(path), "-o", out, *args, *extra]) == 0
    assert _shield_doc(tmp_path / "a.json") == _shield_doc(tmp_path / "b.json")


def _storm_value(model_path: str, constants: str | None, pctl: str) -> float:
    program = stormpy.parse_prism_program(model_path)
    if constants:
        program, _ = stormpy.instantiate_constants(program, constants)
    model = stormpy.build_model(program)
    result = stormpy.model_checking(model, stormpy.parse_properties(pctl)[0])
    return float(result.get_value_vector()[int(model.initial_states[0])])


@pytest.mark.storm
@pytest.mark.parametrize(
    ("name", "constants", "spec", "horizon", "pctl", "expected"),
    [
        ("two_dice.nm", None, "G !seven", 10, '1 - Pmin=? [F<=10 "seven"]', 0.841796875),
        ("coin2-2.nm", None, "F[0..40] finished", 40, 'Pmax=? [F<=40 "finished"]', 0.533203125),
        (None, "W=8,H=8", "G !hole & F[0..20] goal", 20, 'Pmax=? [!"hole" U<=20 "goal"]', None),
    ],
)
def test_shield_values_equal_storms_on_peer_models(
    name: str | None,
    constants: str | None,
    spec: str,
    horizon: int,
    pctl: str,
    expected: float | None,
) -> None:
    """The shield's value at the initial state is what Storm computes on the model it built
    itself (benchmarks/bench_models.py runs the whole table); and every product state agrees
    with Storm on our product."""
    import stormpy.examples.files as files

    from ltlshield.solve.storm import storm_environment, storm_values, to_storm

    path = str(Path(files.testfile_dir) / "mdp" / name) if name else str(GRID_PRISM)
    mdp = load_model(path, constants=constants, choice_names="index" if name else "labels")
    shield = synthesize(spec, mdp, mode="max-risk", delta=0.05, horizon=horizon)
    state = solver_state(shield)
    product, ours = state.product, state.V
    complement = pctl.startswith("1 - ")
    theirs = _storm_value(path, constants, pctl.removeprefix("1 - "))
    value = 1.0 - theirs if complement else theirs
    assert 0.0 < value < 1.0  # a model where the shield has something to decide
    assert ours[int(product.initial)] == pytest.approx(value, abs=1e-9)
    if expected is not None:
        assert value == pytest.approx(expected, abs=1e-9)
    storm = storm_values(to_storm(product), horizon, storm_environment(1e-12))
    np.testing.assert_allclose(ours, storm, atol=1e-9, rtol=0)


@pytest.mark.storm
def test_matrix_read_from_umb_equals_the_row_iterator() -> None:
    from ltlshield.mdp.storm_models import _coo_loop, _coo_umb

    program, _ = stormpy.instantiate_constants(
        stormpy.parse_prism_program(str(GRID_PRISM)), "W=7,H=5"
    )
    model = stormpy.build_model(program)
    for fast, slow in zip(_coo_umb(model), _coo_loop(model), strict=True):
        np.testing.assert_array_equal(fast, slow)


@pytest.mark.storm
def test_spec_propositions_no_model_state_carries(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A misspelled PRISM label: a warning, and with --strict a one-line error (exit 2)."""
    path = tmp_path / "tiny.prism"
    path.write_text(TINY)
    out = tmp_path / "s.json"
    argv = ["synth", "G !hloe", "--model", str(path), "--const", "p=0.5", "-o", str(out)]
    assert main(argv) == 0
    assert "hloe appear in no MDP label" in capsys.readouterr().err
    assert main([*argv, "--strict"]) == 2
    err = capsys.readouterr().err
    assert "hloe appear in no MDP label" in err and len(err.strip().splitlines()) == 1


@pytest.mark.storm
def test_synthesize_reads_a_model_path_by_its_suffix(tmp_path: Path) -> None:
    path = tmp_path / "tiny.prism"
    path.write_text(TINY.replace("const double p;", "const double p = 0.25;"))
    shield = synthesize("G !hole", str(path), mode="max-risk", delta=0.5, horizon=2)
    assert shield.allowed() == ["stay", "go"] and shield.value("go") == 0.75
