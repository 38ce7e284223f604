"""The grammar file: one source (grammars/ltl.lark), an identical packaged copy, in the wheel."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from ltlshield.logic.parser import grammar_text

ROOT = Path(__file__).resolve().parent.parent


def test_packaged_grammar_is_identical_to_the_source() -> None:
    source = (ROOT / "grammars" / "ltl.lark").read_text("utf-8")
    packaged = (ROOT / "ltlshield" / "grammars" / "ltl.lark").read_text("utf-8")
    assert packaged == source
    assert grammar_text() == source


def test_logic_imports_stay_light() -> None:
    code = "import sys, ltlshield.logic.ast, ltlshield.logic.printer; print('lark' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.slow
def test_wheel_contains_the_grammar(tmp_path: Path) -> None:
    # Build from a copy, so the checkout gets no build/ folder.
    src = tmp_path / "src"
    shutil.copytree(
        ROOT, src, ignore=shutil.ignore_patterns(".*", "build", "runs", "out", "*.egg-info")
    )
    dist = tmp_path / "wheel"
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
    subprocess.run([*cmd, str(src), "-w", str(dist)], check=True, capture_output=True, timeout=600)
    (wheel,) = dist.glob("ltlshield-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        data = zf.read("ltlshield/grammars/ltl.lark").decode("utf-8")
    assert data == (ROOT / "grammars" / "ltl.lark").read_text("utf-8")
    # The installed wheel (not the checkout) finds its grammar and parses.
    site = tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site)]
    subprocess.run([*pip, str(wheel)], check=True, capture_output=True, timeout=600)
    code = (
        "import ltlshield, sys; from ltlshield.logic.parser import parse_formula; "
        "print(ltlshield.__file__); print(parse_formula('GFa'))"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    where, printed = out.stdout.splitlines()
    assert where.startswith(str(site)) and printed == "G F a"
