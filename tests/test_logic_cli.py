"""``ltlshield parse``: formulas and spec files, human and JSON output, exit statuses."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ltlshield.cli import main

ROOT = Path(__file__).resolve().parent.parent
GRID = str(ROOT / "specs" / "gridworld.ltl")


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_parse_formula(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "parse", "G(a -> X[2] b)")
    assert code == 0 and err == ""
    assert "spec: G(a -> X[2] b)" in out
    assert "normalized:   G(!a | X X b)" in out
    assert "class:        safety" in out
    assert "propositions: undeclared a, b" in out


def test_parse_gridworld(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "parse", GRID)
    assert code == 0 and err == ""
    assert "safety walls: G !wall & G !outside" in out
    assert "safety bombs: G !(bomb & X bomb & X X bomb)" in out
    assert "normalized:   G(!bomb | X !bomb | X X !bomb)" in out
    assert "propositions: state wall, outside" in out
    assert "spec: G !wall & G !outside & G !(bomb & X bomb & X X bomb)" in out


def test_parse_gridworld_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "parse", GRID, "--json")
    assert code == 0
    rep = json.loads(out)
    assert rep["state_props"] == ["bomb", "wall", "outside"]
    assert rep["action_props"] == ["right", "down", "left", "up", "stay"]
    assert rep["defines"] == {"on_bomb3": "bomb & X bomb & X X bomb"}
    assert [e["name"] for e in rep["safety"]] == ["walls", "bombs"]
    assert rep["safety"][1]["props"] == {"state": ["bomb"], "action": [], "undeclared": []}
    assert rep["spec"]["class"] == "safety" and rep["spec"]["safety"] is True


def test_parse_action_props(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "s.ltl"
    path.write_text("state wall\naction left, right\nsafety G(wall -> !X left)\n")
    code, out, _ = run(capsys, "parse", str(path), "--json")
    assert code == 0
    assert json.loads(out)["spec"]["props"] == {
        "state": ["wall"],
        "action": ["left"],
        "undeclared": [],
    }


def test_parse_refuses_liveness(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "live.ltl"
    path.write_text("safety ok: G !wall\nsafety reach: F goal\n")
    code, out, err = run(capsys, "parse", str(path))
    assert code == 2
    assert "class:        guarantee" in out
    assert err == (
        "ltlshield: error: safety line 'reach': F goal is a liveness objective (guarantee): "
        "put it in the reward, not the shield\n"
    )


def test_parse_refuses_liveness_formula_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "parse", "G(req -> F grant)", "--json")
    assert code == 2
    assert json.loads(out)["spec"]["class"] == "recurrence"
    assert "F grant is a liveness objective" in err


@pytest.mark.parametrize(
    ("arg", "needle"),
    [
        ("G (a &", "<formula>:1:7: unexpected end of input; expected a formula"),
        ("a & & b", "<formula>:1:5: unexpected '&'"),
        ("F[5..2] a", "F[5..2]: the lower bound 5 is above the upper bound 2"),
        ("missing.ltl", "missing.ltl: no such spec file"),
    ],
)
def test_parse_errors_exit_2(capsys: pytest.CaptureFixture[str], arg: str, needle: str) -> None:
    code, out, err = run(capsys, "parse", arg)
    assert code == 2 and out == ""
    assert err.startswith("ltlshield: error: ") and needle in err
    assert "Traceback" not in err


def test_parse_non_utf8_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "bad.ltl"
    path.write_bytes(b"safety G !\xff\n")
    code, _, err = run(capsys, "parse", str(path))
    assert code == 2 and "bad.ltl:1:11: not UTF-8 text (byte 0xff" in err


def test_parse_undeclared_with_suggestion(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "typo.ltl"
    path.write_text("state bomb\nsafety G !bmob\n")
    code, _, err = run(capsys, "parse", str(path))
    assert code == 2
    assert f"{path}:2:11: undeclared proposition 'bmob' (did you mean 'bomb'?)" in err
    assert err.rstrip().endswith("^")
