"""DOT output (renders with Graphviz) and the ``ltlshield translate`` command."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_automata_support import same_language

from ltlshield.automata.dot import write_dot
from ltlshield.automata.hoa import read_hoa
from ltlshield.automata.safety import automaton_from_json_obj
from ltlshield.automata.translate import translate
from ltlshield.cli import main

GRID = "G !wall & G !outside & G !(bomb & X bomb & X X bomb)"


def test_dot_has_states_initial_arrow_and_guards() -> None:
    aut = translate(GRID)
    text = write_dot(aut)
    assert text.startswith("digraph automaton {") and text.rstrip().endswith("}")
    assert "init -> 0;" in text
    for q in range(aut.n_states):
        assert f"  {q} [" in text
    assert 'label="!bomb & !outside & !wall"' in text
    assert "sink" not in text
    assert "sink" in write_dot(aut, show_sink=True)


needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz dot not installed")


@needs_dot
@pytest.mark.parametrize("show_sink", [False, True])
def test_dot_renders_to_png(tmp_path: Path, show_sink: bool) -> None:
    src = tmp_path / "a.dot"
    src.write_text(write_dot(translate(GRID), show_sink=show_sink))
    png = tmp_path / "a.png"
    subprocess.run(["dot", "-Tpng", str(src), "-o", str(png)], check=True, timeout=60)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_dot_escapes_quotes() -> None:
    text = write_dot(translate('G !"say \\"hi\\""'))
    assert "say" in text
    for line in text.splitlines():  # every quote inside a label is escaped: quotes balance
        assert re.sub(r"\\.", "", line).count('"') % 2 == 0, line


@needs_dot
def test_dot_with_quotes_renders() -> None:
    text = write_dot(translate('G !"say \\"hi\\""'))
    subprocess.run(
        ["dot", "-Tsvg"], input=text.encode(), check=True, capture_output=True, timeout=60
    )


def test_cli_prints_the_bomb_monitor(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["translate", "G !(bomb & X bomb & X X bomb)", "--hoa"]) == 0
    out = capsys.readouterr().out
    assert "States: 3" in out and "Acceptance: 0 t" in out
    assert same_language(read_hoa(out), translate("G !(bomb & X bomb & X X bomb)"))


def test_cli_default_is_hoa_and_output_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["translate", "G(a -> X !a)"]) == 0
    assert capsys.readouterr().out.startswith("HOA: v1\n")
    target = tmp_path / "m.json"
    assert main(["translate", "G(a -> X !a)", "--json", "-o", str(target)]) == 0
    obj = json.loads(target.read_text())
    assert same_language(automaton_from_json_obj(obj), translate("G(a -> X !a)"))
    dot = tmp_path / "m.dot"
    assert main(["translate", "G(a -> X !a)", "--dot", "-o", str(dot)]) == 0
    assert dot.read_text().startswith("digraph")


def test_cli_spec_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "grid.ltl"
    spec.write_text(
        "state bomb, wall, outside\n"
        "define on_bomb3 = bomb & X bomb & X X bomb\n"
        "safety walls: G !wall & G !outside\n"
        "safety bombs: G !on_bomb3\n"
    )
    assert main(["translate", str(spec), "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["states"] == 3 and obj["ap"] == ["bomb", "outside", "wall"]


def test_cli_refuses_non_safety_with_exit_2() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "ltlshield.cli", "translate", "G(a -> F b)"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "liveness" in lines[0] and "Traceback" not in proc.stderr


def test_cli_unwritable_output_is_a_user_error(tmp_path: Path) -> None:
    assert main(["translate", "G a", "-o", str(tmp_path / "missing" / "a.hoa")]) == 2


def test_exponential_monitor_hits_the_state_limit_with_one_line(capsys) -> None:
    """G(p -> X[n] q) needs 2^n states: refused at the limit instead of exhausting memory."""
    from ltlshield.errors import SpecError

    with pytest.raises(SpecError, match="more than 500 states"):
        translate("G(p -> X[12] q)", max_states=500)
    assert translate("G(p -> X[3] q)", max_states=500).n_states == 8  # 2^3, under the limit
    assert main(["translate", "G(p -> X[12] q)", "--max-states", "500"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--max-states" in err and "Traceback" not in err


def test_output_format_flags_exclude_each_other(capsys) -> None:
    assert main(["translate", "G a", "--hoa", "--dot"]) == 2
    assert "exclude each other" in capsys.readouterr().err
    assert main(["translate", "G a", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["states"] == 1
