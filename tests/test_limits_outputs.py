"""Outputs (issue 12, classes 3, 5, 6, 12, 14): commands never destroy an input, check output
names before working, clean up temp files on SIGTERM/SIGHUP, and write only where told."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from ltlshield.atomic import path_component
from ltlshield.cli import main
from ltlshield.errors import UserError

ROOT = Path(__file__).resolve().parent.parent
SPECS = ROOT / "specs"


@pytest.fixture()
def work(tmp_path: Path) -> Path:
    for name in ("gridworld.ltl", "gridworld.counts.json", "gridworld-fig2.map"):
        shutil.copy(SPECS / name, tmp_path / name)
    assert main(["synth", str(tmp_path / "gridworld.ltl"), "--mdp",
                 str(tmp_path / "gridworld.counts.json"), "-o", str(tmp_path / "s.json"),
                 "-q"]) == 0  # fmt: skip
    return tmp_path


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


SAME_FILE_CASES = [
    (["synth", "{d}/gridworld.ltl", "--mdp", "{d}/gridworld.counts.json", "-o",
      "{d}/gridworld.counts.json"], "-o"),
    (["synth", "{d}/gridworld.ltl", "--mdp", "{d}/gridworld.counts.json", "-o", "{d}/x.json",
      "--dot", "{d}/gridworld.counts.json"], "--dot"),
    (["synth", "{d}/gridworld.ltl", "--mdp", "{d}/gridworld.counts.json", "-o",
      "{d}/gridworld.ltl"], "-o"),
    (["synth", "{d}/gridworld.ltl", "--mdp", "{d}/gridworld.counts.json", "-o", "{d}/x.json",
      "--product-dot", "{d}/link.json"], "--product-dot"),
    (["dot", "{d}/s.json", "-o", "{d}/s.json"], "-o"),
    (["translate", "{d}/gridworld.ltl", "-o", "{d}/gridworld.ltl"], "-o"),
    (["export-prism", "{d}/gridworld.counts.json", "-o", "{d}/gridworld.counts.json"], "-o"),
    (["export-prism", "{d}/gridworld.counts.json", "--spec", "{d}/gridworld.ltl", "-o",
      "{d}/hard.ltl"], "-o"),
    (["gridworld", "export-mdp", "--map", "{d}/gridworld-fig2.map", "-o",
      "{d}/gridworld-fig2.map"], "-o"),
    (["gridworld", "draw", "--map", "{d}/gridworld-fig2.map", "-o", "{d}/gridworld-fig2.map"],
     "-o"),
]  # fmt: skip


@pytest.mark.parametrize(("argv", "option"), SAME_FILE_CASES)
def test_an_output_equal_to_an_input_is_refused_before_any_work(work, capsys, argv, option):
    """``synth ... -o c.json`` used to replace the counts with the shield (exit 0)."""
    os.symlink(work / "gridworld.counts.json", work / "link.json")  # same file by another name
    os.link(work / "gridworld.ltl", work / "hard.ltl")  # a hard link: same inode
    before = _snapshot(work)
    code = main([a.format(d=work) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith(f"ltlshield: error: {option} ") and "is an input" in err
    assert err.count("\n") == 1
    assert _snapshot(work) == before


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("", "empty file name"),
        ("x" * 300 + ".json", "file name longer than 255 bytes"),
        ("y" * 300 + "/s.json", "cannot write"),
        ("é" * 130 + ".json", "file name longer than 255 bytes"),  # 260 bytes in UTF-8
    ],
)
def test_bad_output_names_fail_before_the_work(work, capsys, name, message):
    """``-o ""`` and a 300-byte name failed only after the synthesis (or as internal errors)."""
    argv = ["synth", str(work / "gridworld.ltl"), "--mdp", str(work / "gridworld.counts.json")]
    before = _snapshot(work)
    code = main([*argv, "-o", str(work / name) if name else ""])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "internal error" not in err, err
    assert _snapshot(work) == before


def test_a_250_byte_output_name_is_written(work, capsys):
    """The temp name (name + 14 bytes) used to exceed 255 bytes after the whole synthesis."""
    out = work / ("z" * 245 + ".json")
    assert len(out.name.encode()) == 250
    argv = ["synth", str(work / "gridworld.ltl"), "--mdp", str(work / "gridworld.counts.json")]
    assert main([*argv, "-o", str(out), "-q"]) == 0, capsys.readouterr().err
    assert out.read_text().startswith("{")
    assert not [p for p in work.iterdir() if p.name.endswith(".tmp")]


# The child starts with the tested signal at the disposition a terminal's shell hands over
# (SIG_DFL; Python then installs its KeyboardInterrupt handler for SIGINT), whatever this
# process inherited: a shell's background job (``cmd &`` without job control) ignores SIGINT
# and ``nohup`` ignores SIGHUP, and an ignored signal rightly does nothing -- the test failed
# "once under load" that way (exit status 0, the file written). Ignored: the second test.
_CHILD = (
    "import os, signal, sys\n"
    "SIG = {sig}\n"
    "signal.signal(SIG, {disposition})\n"
    "def fsync(fd):\n"
    "    signal.raise_signal(SIG)  # to this thread: handled before the next bytecode\n"
    "os.fsync = fsync\n"
    "from ltlshield.cli import main\n"
    "sys.exit(main(['translate', 'G a', '-o', sys.argv[1]]))\n"
)


def _translate_killed_at_fsync(tmp_path, sig: int, disposition: str):
    script = _CHILD.format(sig=int(sig), disposition=disposition)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-c", script, str(tmp_path / "out.hoa")],
        env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_temp_files_are_removed_on_termination_signals(tmp_path, sig):
    """SIGTERM or SIGHUP during a write left ``.out.hoa.*.tmp`` behind (SIGINT cleaned up)."""
    default = "signal.default_int_handler" if sig == signal.SIGINT else "signal.SIG_DFL"
    proc = _translate_killed_at_fsync(tmp_path, sig, default)
    expected = {128 + sig} if sig != signal.SIGINT else {1, 130}  # click: "aborted", status 1
    assert proc.returncode in expected, proc.stderr
    assert list(tmp_path.iterdir()) == [], "a temp file was left behind"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_an_ignored_signal_lets_the_write_finish(tmp_path, sig):
    """A signal the caller ignores (``nohup``, a background job) is left ignored: the
    output is written whole and no temp file stays."""
    proc = _translate_killed_at_fsync(tmp_path, sig, "signal.SIG_IGN")
    assert proc.returncode == 0, proc.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["out.hoa"]
    assert (tmp_path / "out.hoa").read_text().startswith("HOA: v1")


def test_stdout_on_a_full_disk_is_one_line(tmp_path):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full on this system")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [sys.executable, "-m", "ltlshield.cli", "translate", "G a"],
            env=env, stdout=full, stderr=subprocess.PIPE, text=True, timeout=60,
        )  # fmt: skip
    assert proc.returncode == 1
    assert proc.stderr == "ltlshield: error: cannot write the output: No space left on device\n"


@pytest.mark.parametrize(
    "name", ["../../../x", "/tmp/abs", "a/b", "..", ".hidden", "-rf", "", "x" * 101, "a b"]
)
def test_names_used_in_paths_are_checked(name):
    with pytest.raises(UserError, match="cannot be used in a file name"):
        path_component(name, "name")


def test_map_name_escaping_the_output_folder_is_refused(tmp_path, capsys):
    """``name: ../../../x`` made ``gridworld compare`` write outside ``--out``."""
    text = (SPECS / "gridworld-fig2.map").read_text()
    evil = tmp_path / "evil.map"
    evil.write_text(text.replace("name: gridworld-fig2", "name: ../../../x"))
    out = tmp_path / "a" / "b" / "c"
    code = main(["gridworld", "compare", "--map", str(evil), "--steps", "10", "--seeds", "1",
                 "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "evil.map:" in err and "cannot be used in a file name" in err
    assert list(tmp_path.rglob("metrics.json")) == []
    # a map without name: key is named after its file; a bad file name is caught at use
    odd = tmp_path / ".odd.map"
    odd.write_text(text.replace("name: gridworld-fig2\n", ""))
    code = main(["gridworld", "compare", "--map", str(odd), "--steps", "10", "--seeds", "1",
                 "--out", str(out)])  # fmt: skip
    assert code == 2 and "the map's name: '.odd' cannot be used" in capsys.readouterr().err


def test_compare_writes_only_under_out(tmp_path, monkeypatch, capsys):
    """``gridworld compare --out DIR`` rewrote the tracked docs/results.md of the cwd."""
    (tmp_path / "docs").mkdir()
    page = tmp_path / "docs" / "results.md"
    page.write_text("the project's page\n")
    monkeypatch.chdir(tmp_path)
    fig2 = str(SPECS / "gridworld-fig2.map")
    code = main(["gridworld", "compare", "--map", fig2, "--steps", "300", "--seeds", "1",
                 "--jobs", "1", "--out", "o", "--spec", str(SPECS / "gridworld.ltl")])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert page.read_text() == "the project's page\n"
    assert "## Map `gridworld-fig2`" in (tmp_path / "o" / "results.md").read_text()
    assert (tmp_path / "o" / "img" / "results-gridworld-fig2-curves.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["docs", "o"]
    code = main(["gridworld", "compare", "--map", fig2, "--update-docs", "--results", "r.md"])
    assert code == 2 and "exclude each other" in capsys.readouterr().err


def test_drn_comments_cannot_be_broken_by_names(tmp_path, capsys):
    """A state name with a newline broke out of a ``//`` comment in the product's DRN."""
    import json

    doc = {
        "format": "ltlshield.counts/1", "actions": ["go"],
        "states": ["a\nstate 99 init", "b\u2028x"], "initial": "a\nstate 99 init",
        "labels": {"b\u2028x": ["bomb"]}, "counts": {"a\nstate 99 init": {"go": {"b\u2028x": 1}}},
    }  # fmt: skip
    counts = tmp_path / "c.json"
    counts.write_text(json.dumps(doc))
    for extra in ([], ["--spec", "G !bomb"]):
        assert main(["export-prism", str(counts), *extra]) == 0
        out = capsys.readouterr().out
        lines = out.splitlines()
        assert not any(ln.startswith("state 99") for ln in lines), out
        inits = [ln for ln in lines if ln.startswith("state ") and "init" in ln.split()]
        assert len(inits) == 1, out
        assert "\u2028" not in out


def test_many_unused_propositions_give_a_short_warning(tmp_path, capsys):
    """10^5 declared but unused propositions printed one 789 KB warning line."""
    names = [f"p{i}" for i in range(100_000)]
    spec = tmp_path / "s.ltl"
    spec.write_text("state " + ", ".join(names) + "\nsafety s: G !(p0 | p1 | p99999)\n")
    argv = ["synth", str(spec), "--mdp", str(SPECS / "gridworld.counts.json"), "-q",
            "-o", str(tmp_path / "s.json")]  # fmt: skip
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert len(err) < 1000 and "... and 99990 more" in err, err[:300]
