"""Bad formulas get a clear error (source:line:col, the line, a caret, what was expected)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ltlshield.errors import SpecError, SpecSyntaxError, UserError
from ltlshield.logic.bounded import MAX_BOUND
from ltlshield.logic.parser import parse_formula


def error_of(text: str) -> UserError:
    with pytest.raises(UserError) as info:
        parse_formula(text, source="f.ltl")
    return info.value


@pytest.mark.parametrize(
    ("text", "cls", "where", "message"),
    [
        ("", SpecSyntaxError, "1:1", "empty formula: expected a formula"),
        ("   \n  ", SpecSyntaxError, "1:1", "empty formula"),
        ("a &", SpecSyntaxError, "1:4", "unexpected end of input; expected a formula"),
        ("a & & b", SpecSyntaxError, "1:5", "unexpected '&'; expected a formula"),
        ("(a | b", SpecSyntaxError, "1:7", "unexpected end of input; expected ')'"),
        ("((a) & b", SpecSyntaxError, "1:9", "expected ')'"),
        ("a | b)", SpecSyntaxError, "1:6", "unexpected ')'; expected end of input"),
        ("G (a))", SpecSyntaxError, "1:6", "unexpected ')'"),
        ("()", SpecSyntaxError, "1:2", "unexpected ')'; expected a formula"),
        ("a % b", SpecSyntaxError, "1:3", "unexpected character '%'"),
        ("a until b", SpecSyntaxError, "1:3", "(Spot writes 'until' as 'U')"),
        ("a and b", SpecSyntaxError, "1:3", "(Spot writes 'and' as '&')"),
        ("a ==> b", SpecSyntaxError, "1:3", "unexpected character '='"),
        ("a % b", SpecSyntaxError, "1:3", "expected a binary operator or end of input"),
        ("(a % b)", SpecSyntaxError, "1:4", "expected a binary operator or ')'"),
        ("a <- b", SpecSyntaxError, "1:3", "unexpected character '<'"),
        ("G U a", SpecSyntaxError, "1:3", "'U' is an operator, not a proposition or name"),
        ("xor", SpecSyntaxError, "1:1", "'xor' is an operator"),
        ("a U V", SpecSyntaxError, "1:5", "'V' is an operator"),
        ('"abc', SpecSyntaxError, "1:1", "unterminated quoted proposition"),
        ('""', SpecError, "1:1", "empty proposition name"),
        ("X[a] b", SpecSyntaxError, "1:3", "expected a number"),
        ("F[2] b", SpecSyntaxError, "1:4", "expected '..'"),
        ("F[5..2] a", SpecError, "1:1", "F[5..2]: the lower bound 5 is above the upper bound 2"),
        (
            "G[0..1000000000] a",
            SpecError,
            "1:1",
            f"bound 1000000000 is above the limit {MAX_BOUND}",
        ),
        ("G a & X[10001] b", SpecError, "1:7", "X[10001]: bound 10001 is above the limit"),
        ("F[1.." + "9" * 5000 + "] a", SpecError, "1:1", "is above the limit"),
        ("a\n&\n(b |\n  c d)", SpecSyntaxError, "4:5", "unexpected proposition 'd'"),
    ],
)
def test_formula_errors(text: str, cls: type[UserError], where: str, message: str) -> None:
    err = error_of(text)
    assert type(err) is cls
    lines = str(err).splitlines()
    assert lines[0].startswith(f"f.ltl:{where}: "), lines[0]
    assert message in lines[0]
    assert len(lines) == 3 and lines[2].strip() == "^"
    col = int(where.split(":")[1])
    assert lines[2].index("^") == col + 1


def test_caret_window_on_a_long_line() -> None:
    text = " & ".join(["a"] * 10_000) + " & & b"
    lines = str(error_of(text)).splitlines()
    assert lines[0].startswith(f"f.ltl:1:{len(text) - 2}: unexpected '&'")
    assert len(lines[1]) < 200 and lines[1].lstrip().startswith("...")
    assert lines[1][lines[2].index("^")] == "&"


def test_deep_nesting_error_is_clean() -> None:
    depth = 100_000
    err = error_of("(" * depth + "a" + ")" * (depth - 1))
    assert f"f.ltl:1:{2 * depth + 1}: unexpected end of input; expected ')'" in str(err)


def run_cli(*args: str, stdin: bytes | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ltlshield.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_cli_error_has_no_traceback() -> None:
    proc = run_cli("parse", "G (a &")
    assert proc.returncode == 2
    assert proc.stderr.startswith("ltlshield: error: <formula>:1:7: unexpected end of input")
    assert "Traceback" not in proc.stderr and proc.stdout == ""


@pytest.mark.slow
def test_ten_megabyte_formula(tmp_path: Path) -> None:
    """A 10 MB one-line spec parses (linear time, no recursion); takes about a minute."""
    clause = "(p{0} | X !q{0}) & "
    parts, size, i = [], 0, 0
    while size < 10 * 1024 * 1024:
        parts.append(clause.format(i % 1000))
        size, i = size + len(parts[-1]), i + 1
    path = tmp_path / "big.ltl"
    path.write_text("safety " + "".join(parts) + "true\n")
    assert path.stat().st_size >= 10 * 1024 * 1024
    proc = run_cli("parse", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    assert '"class": "safety"' in proc.stdout


@pytest.mark.slow
def test_ten_megabyte_formula_with_error_at_the_end(tmp_path: Path) -> None:
    path = tmp_path / "big.ltl"
    path.write_text("safety " + "a & " * (10 * 1024 * 1024 // 4) + ")\n")
    proc = run_cli("parse", str(path))
    assert proc.returncode == 2
    assert "unexpected ')'; expected a formula" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr) < 500


def test_huge_bounds_are_reported_as_written():
    """QA regression: a 23-digit bound was reported as 1000000000000000000."""
    with pytest.raises(SpecError, match=r"bound 99999999999999999999999 is above the limit"):
        parse_formula("G[0..99999999999999999999999] a")
    with pytest.raises(SpecError, match=r"bound 999999999999\.\.\.\(5000 digits\) is above"):
        parse_formula("X[" + "9" * 5000 + "] a")
    assert parse_formula("X[000000000000000000000003] a") == parse_formula("X[3] a")
