"""Spec files: declarations, macros, named safety lines, and their errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltlshield.errors import SpecError, SpecSyntaxError, UserError
from ltlshield.logic.parser import load_spec, load_spec_or_formula, parse_formula, parse_spec

ROOT = Path(__file__).resolve().parent.parent
GRID = ROOT / "specs" / "gridworld.ltl"

DESIGN_EXAMPLE = """\
# Grid world, stochastic variant
state bomb, wall, outside          # propositions read off MDP state labels
action right, down, left, up, stay # propositions true when that action is taken
define on_bomb3 = bomb & X bomb & X X bomb
safety walls:  G !wall & G !outside
safety bombs:  G !on_bomb3
"""


def test_gridworld_spec_file_is_the_design_example() -> None:
    assert GRID.read_text() == DESIGN_EXAMPLE


def test_gridworld_spec() -> None:
    spec = load_spec(GRID)
    assert spec.source == str(GRID)
    assert spec.state_props == ("bomb", "wall", "outside")
    assert spec.action_props == ("right", "down", "left", "up", "stay")
    assert spec.defines == (("on_bomb3", parse_formula("bomb & X bomb & X X bomb")),)
    assert spec.safety == (
        ("walls", parse_formula("G !wall & G !outside")),
        ("bombs", parse_formula("G !(bomb & X bomb & X X bomb)")),
    )
    assert spec.formula is parse_formula("G !wall & G !outside & G !(bomb & X bomb & X X bomb)")


def test_macros_use_earlier_macros_and_lines_span_newlines() -> None:
    spec = parse_spec(
        "define p2 = p & X p\ndefine p3 = p2 & X X p\nsafety G !p3 &\n   G !q\nsafety r"
    )
    assert spec.safety[0] == ("", parse_formula("G !(p & X p & X X p) & G !q"))
    assert spec.formula is parse_formula("G !(p & X p & X X p) & G !q & r")


def test_without_declarations_any_proposition_is_accepted() -> None:
    spec = parse_spec("safety G(anything -> X other)")
    assert spec.state_props == () and spec.action_props == ()


def test_quoted_declarations() -> None:
    spec = parse_spec('state "Fire", "x y"\nsafety G !"Fire" & G !"x y"')
    assert spec.state_props == ("Fire", "x y")


def test_load_spec_or_formula(tmp_path: Path) -> None:
    path = tmp_path / "s.ltl"
    path.write_text("safety G a\n")
    assert load_spec_or_formula(str(path)).formula is parse_formula("G a")
    spec = load_spec_or_formula("G(a -> X[2] b)")
    assert spec.source == "<formula>" and spec.safety == (("", parse_formula("G(a -> X[2] b)")),)
    with pytest.raises(SpecError, match="no such spec file"):
        load_spec_or_formula(str(tmp_path / "missing.ltl"))


@pytest.mark.parametrize(
    ("text", "cls", "message", "where"),
    [
        (
            "state bomb, wall\nsafety G !bom",
            SpecError,
            "undeclared proposition 'bom' (did you mean 'bomb'?)",
            "2:11",
        ),
        (
            "state a\naction go\nsafety G(a -> X og)",
            SpecError,
            "undeclared proposition 'og' (did you mean 'go'?)",
            "3:17",
        ),
        ("state a\nsafety G zzz", SpecError, "undeclared proposition 'zzz' (declared: a)", "2:10"),
        ("state state", SpecError, "'state' is a reserved word", "1:7"),
        ("action U", SpecSyntaxError, "'U' is an operator", "1:8"),
        ("define true = a\nsafety a", SpecError, "'true' is a reserved word", "1:8"),
        ("safety G !define", SpecError, "'define' is a reserved word", "1:11"),
        ("define a = a & b\nsafety G a", SpecError, "macro 'a' refers to itself", "1:12"),
        (
            "define p = q\ndefine q = p\nsafety G p",
            SpecError,
            "macro cycle: 'p' uses 'q', which uses 'p'",
            "1:12",
        ),
        ("define p = q\ndefine q = r & p\nsafety G p", SpecError, "macro cycle", "1:12"),
        (
            "safety G p\ndefine p = q",
            SpecError,
            "macro 'p' is used before its definition (line 2)",
            "1:10",
        ),
        (
            "define p = a\ndefine p = b\nsafety p",
            SpecError,
            "macro 'p' is defined twice (first at line 1)",
            "2:8",
        ),
        ("state a\nstate a\nsafety a", SpecError, "'a' is already declared (line 1)", "2:7"),
        (
            "state a\ndefine a = b\nsafety a",
            SpecError,
            "declared and also defined as a macro",
            "1:7",
        ),
        ("safety x: G a\nsafety x: G b", SpecError, "two safety lines are named 'x'", "2:8"),
        ("state Fire\nsafety G !Fire", SpecSyntaxError, 'quote it: "Fire"', "1:7"),
        ("safety G (a", SpecSyntaxError, "unexpected end of input; expected ')'", "1:12"),
        ("stat a\nsafety a", SpecSyntaxError, "expected a statement", "1:1"),
        ("state a b\nsafety a", SpecSyntaxError, "unexpected proposition 'b'", "1:9"),
        (
            "safety G[5..2] a",
            SpecError,
            "F[5..2]".replace("F", "G") + ": the lower bound 5 is above",
            "1:8",
        ),
        ("", SpecError, "empty spec", "1:1"),
        ("# nothing\n\n", SpecError, "empty spec", "1:1"),
    ],
)
def test_spec_errors(text: str, cls: type[UserError], message: str, where: str) -> None:
    with pytest.raises(cls) as info:
        parse_spec(text, source="g.ltl")
    first = str(info.value).splitlines()[0]
    assert first.startswith(f"g.ltl:{where}: "), first
    assert message in first
    lines = str(info.value).splitlines()
    assert len(lines) == 3 and lines[2].strip() == "^"  # the offending line and a caret
    col = int(where.split(":")[1])
    assert lines[2].index("^") == col + 1  # two spaces of indentation


def test_spec_without_safety_line() -> None:
    with pytest.raises(SpecError, match="no 'safety' line"):
        parse_spec("state a\ndefine b = a")


def test_non_utf8_spec_file(tmp_path: Path) -> None:
    path = tmp_path / "latin1.ltl"
    path.write_bytes("state caf\xe9\nsafety G !caf\xe9\n".encode("latin-1"))
    with pytest.raises(SpecError, match=r"latin1.ltl:1:10: not UTF-8 text \(byte 0xe9"):
        load_spec(path)


def test_unreadable_spec_file(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match="cannot read the spec file"):
        load_spec(tmp_path)


def test_utf8_bom_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "bom.ltl"
    path.write_bytes(b"\xef\xbb\xbfsafety G a\n")
    assert load_spec(path).formula is parse_formula("G a")


def test_a_directory_argument_is_not_read_as_a_proposition(tmp_path: Path, monkeypatch) -> None:
    """QA regression: `ltlshield synth specs --mdp ...` enforced the proposition 'specs'."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "specs").mkdir()
    with pytest.raises(SpecError, match=r"specs: is a directory, not a spec file.*'\"specs\"'"):
        load_spec_or_formula("specs")
    assert load_spec_or_formula('"specs"').formula is parse_formula('"specs"')
