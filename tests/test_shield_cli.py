"""The synth / show / dot commands: files written, summaries, exit status 2 on bad usage."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_shield_gridworld import grid
from test_shield_support import random_mdp

from ltlshield.cli import main
from ltlshield.mdp.counts import counts_from_dict, save_counts
from ltlshield.shield.runtime import Shield

SPEC = """\
state bomb, wall, outside
action right, down, left, up, stay
define on_bomb3 = bomb & X bomb & X X bomb
safety walls: G !wall & G !outside
safety bombs: G !on_bomb3
"""


def counts_of(mdp) -> dict:
    """A counts.json document with 10 observations per unit of probability."""
    counts: dict = {}
    for s, name in enumerate(mdp.states):
        for a, act in enumerate(mdp.actions):
            r = s * mdp.n_actions + a
            lo, hi = int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])
            counts.setdefault(name, {})[act] = {
                mdp.states[int(t)]: round(float(p) * 10)
                for t, p in zip(mdp.succ[lo:hi], mdp.prob[lo:hi], strict=True)
            }
    return {
        "format": "ltlshield.counts/1", "actions": list(mdp.actions), "states": list(mdp.states),
        "initial": mdp.states[mdp.initial],
        "labels": {n: sorted(mdp.label(i)) for i, n in enumerate(mdp.states) if mdp.label(i)},
        "counts": counts,
    }  # fmt: skip


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("cli")
    (d / "grid.ltl").write_text(SPEC)
    save_counts(counts_from_dict(counts_of(grid()[0])), d / "grid.counts.json")
    return d


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_synth_writes_shield_and_dot(files, capsys):
    out = files / "shield.json"
    code, stdout, err = run(["synth", files / "grid.ltl", "--mdp", files / "grid.counts.json",
                             "-o", out, "--dot", files / "a.dot",
                             "--product-dot", files / "p.dot"], capsys)  # fmt: skip
    assert code == 0, err
    assert err == ""  # piped: no progress bar, no warning
    assert "wrote" in stdout and "product: 122 states" in stdout
    assert "0 reachable under the shield" in stdout
    sh = Shield.load(out)
    assert sh.mode.kind == "almost-sure" and sh.mode.horizon == 10
    assert sh.allowed_in("0,0", 0) == ["right", "down", "stay"]
    assert (files / "a.dot").read_text().startswith("digraph")
    assert "4,2 | q1" in (files / "p.dot").read_text()
    code, stdout, _ = run(["show", out], capsys)
    assert code == 0
    assert "122 product states" in stdout and "almost-sure" in stdout
    assert "fallback (no action meets the rule): 32 states" in stdout
    code, stdout, _ = run(["dot", out], capsys)
    assert code == 0 and stdout.startswith("digraph automaton")
    code, stdout, _ = run(["dot", out, "--product", "--region", "state:4,2"], capsys)
    assert code == 0 and stdout.startswith("digraph product") and "4,2 | q1" in stdout


def test_modes_and_horizon(files, capsys):
    base = ["synth", files / "grid.ltl", "--mdp", files / "grid.counts.json", "-q"]
    cases = [
        (["--max-risk", "0.1", "--horizon", "3"], "max-risk", 3),
        (["--threshold", "0.9", "--horizon", "inf"], "threshold", None),
        (["--mode", "max-risk", "--max-risk", "0"], "max-risk", 10),
    ]
    for extra, kind, h in cases:
        out = files / f"{kind}.json"
        code, stdout, err = run([*base, "-o", out, *extra], capsys)
        assert code == 0 and stdout == "", err
        doc = json.loads(out.read_text())
        assert doc["mode"]["kind"] == kind and doc["mode"]["horizon"] == h
        assert "support" in doc
    out = files / "slim.json"
    assert run([*base, "-o", out, "--no-support"], capsys)[0] == 0
    assert "support" not in json.loads(out.read_text())
    assert run(["dot", out], capsys)[0] == 0
    code, _, err = run(["dot", out, "--product"], capsys)
    assert code == 2 and "no 'support' key" in err


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--max-risk", "0.1", "--threshold", "0.5"], "exclude each other"),
     (["--max-risk", "1.5"], "not in the range"),
     (["--threshold", "-0.1"], "not in the range"),
     (["--horizon", "-2"], "integer >= 0"),
     (["--horizon", "ten"], "integer >= 0"),
     (["--mode", "almost-sure", "--max-risk", "0.1"], "contradicts --max-risk"),
     (["--mode", "threshold"], "needs --threshold"),
     (["--confidence", "1"], "not in the range")],
)  # fmt: skip
def test_usage_errors_exit_2(files, capsys, extra, message):
    code, _, err = run(["synth", files / "grid.ltl", "--mdp", files / "grid.counts.json",
                        "-o", files / "never.json", *extra], capsys)  # fmt: skip
    assert code == 2 and message in err and "Traceback" not in err
    assert not (files / "never.json").exists()


def test_model_errors_exit_2_in_one_line(files, tmp_path, capsys):
    mdp = random_mdp(np.random.default_rng(1), n_states=4, actions=("north", "south"))
    save_counts(counts_from_dict(counts_of(mdp)), tmp_path / "other.counts.json")
    code, _, err = run(["synth", files / "grid.ltl", "--mdp", tmp_path / "other.counts.json",
                        "-o", tmp_path / "x.json"], capsys)  # fmt: skip
    assert code == 2 and err.count("\n") == 1
    assert "actions do not match" in err and "not in the MDP: right" in err
    (tmp_path / "junk.json").write_text("{")
    code, _, err = run(["synth", files / "grid.ltl", "--mdp", tmp_path / "junk.json"], capsys)
    assert code == 2 and "junk.json" in err and err.count("\n") == 1


def test_missing_propositions_warn_on_stderr(tmp_path, capsys):
    mdp = random_mdp(np.random.default_rng(1), n_states=4, actions=("a", "b"))
    save_counts(counts_from_dict(counts_of(mdp)), tmp_path / "c.json")
    argv = ["synth", "G !(bomb & X lava)", "--mdp", tmp_path / "c.json", "-o", tmp_path / "s.json"]
    code, _, err = run(argv, capsys)
    assert code == 0 and "warning: state proposition(s) lava appear in no MDP label" in err
    code, _, err = run([*argv, "--strict"], capsys)
    assert code == 2 and "lava appear in no MDP label" in err


def test_console_script_end_to_end(files, tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "ltlshield.cli", "synth", str(files / "grid.ltl"), "--mdp",
         str(files / "grid.counts.json"), "-o", str(tmp_path / "s.json")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stderr == "" and "wrote" in out.stdout


def test_synth_path_stays_lean(files, tmp_path):
    code = (
        "import sys\n"
        "from ltlshield.cli import main\n"
        f"rc = main(['synth', {str(files / 'grid.ltl')!r}, '--mdp', "
        f"{str(files / 'grid.counts.json')!r}, '-o', {str(tmp_path / 's.json')!r}, "
        f"'--dot', {str(tmp_path / 's.dot')!r}, '-q'])\n"
        "heavy = ('networkx', 'matplotlib', 'gymnasium', 'rich', 'torch')\n"
        "print(rc, [m for m in heavy if m in sys.modules])\n"
        "import networkx\n"  # the temporary block on networkx was lifted
        "print(networkx.__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.splitlines() == ["0 []", "networkx"], out.stderr


# ---------------------------------------------------------------- QA regressions


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--max-risk", "nan"], "Invalid value for '--max-risk': 'nan' is not a finite number"),
     (["--threshold", "nan"], "Invalid value for '--threshold': 'nan' is not a finite number"),
     (["--confidence", "nan"], "Invalid value for '--confidence': 'nan' is not a finite number"),
     (["--max-risk", "1.5"], "(see 'ltlshield synth --help')"),
     (["--dot", "SAME"], "must name different files")],
)  # fmt: skip
def test_usage_errors_are_one_line(files, capsys, extra, message):
    """DESIGN.md: exit 2 with a one-line reason; click's Usage/Try block is folded into it."""
    never = files / "never.json"
    extra = [never if x == "SAME" else x for x in extra]
    code, _, err = run(["synth", files / "grid.ltl", "--mdp", files / "grid.counts.json",
                        "-o", never, *extra], capsys)  # fmt: skip
    assert code == 2 and message in err and err.count("\n") == 1, err
    assert err.startswith("ltlshield: error: ") and not never.exists()


def test_unwritable_outputs_fail_in_one_line_before_writing_anything(files, tmp_path, capsys):
    base = ["synth", files / "grid.ltl", "--mdp", files / "grid.counts.json", "-q"]
    out = tmp_path / "s.json"
    code, _, err = run([*base, "-o", out, "--dot", tmp_path / "no" / "s.dot"], capsys)
    assert code == 2 and err.count("\n") == 1 and "s.dot: cannot write: no such folder" in err
    assert not out.exists()  # checked before synthesis: nothing written
    code, _, err = run([*base, "-o", tmp_path / "no" / "s.json"], capsys)
    assert code == 2 and "cannot write" in err and "internal error" not in err
    assert run([*base, "-o", out], capsys)[0] == 0
    code, _, err = run(["dot", out, "-o", tmp_path / "no" / "a.dot"], capsys)
    assert code == 2 and "a.dot: cannot write" in err and err.count("\n") == 1
    code, _, err = run(
        ["export-prism", files / "grid.counts.json", "-o", tmp_path / "no/x"], capsys
    )
    assert code == 2 and "cannot write" in err


def test_export_prism_checks_the_spec_against_the_mdp_like_synth(files, tmp_path, capsys):
    (tmp_path / "other.ltl").write_text(SPEC.replace("stay", "jump"))
    code, _, err = run(["export-prism", files / "grid.counts.json", "--spec",
                        tmp_path / "other.ltl"], capsys)  # fmt: skip
    assert code == 2 and "actions do not match" in err and "not in the MDP: jump" in err
    code, out, err = run(["export-prism", files / "grid.counts.json", "--spec", "G !lava"], capsys)
    assert code == 0 and "@type: MDP" in out
    assert "warning: state proposition(s) lava appear in no MDP label" in err
