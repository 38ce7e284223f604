"""The docs/examples scripts run and keep their promise (no violation, no wall hit)."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "docs" / "examples"


@pytest.fixture
def gridworld_files():
    for name in ("gridworld.ltl", "gridworld.counts.json", "gridworld.map"):
        if not (ROOT / "specs" / name).exists():
            pytest.skip(f"specs/{name} not written yet")
    pytest.importorskip("ltlshield.envs.gridworld")


def test_custom_agent_example(gridworld_files, tmp_path, monkeypatch, capsys):
    from ltlshield.cli import main

    out = tmp_path / "shield.json"
    spec, counts = ROOT / "specs/gridworld.ltl", ROOT / "specs/gridworld.counts.json"
    assert main(["synth", str(spec), "--mdp", str(counts), "-o", str(out), "-q"]) == 0
    monkeypatch.setattr(sys, "argv", ["custom_agent.py", str(out)])
    runpy.run_path(str(EXAMPLES / "custom_agent.py"), run_name="__main__")
    assert "0 violations" in capsys.readouterr().out
    assert len((EXAMPLES / "custom_agent.py").read_text().splitlines()) <= 30


def test_train_wrapped_example(gridworld_files, capsys):
    module = runpy.run_path(str(EXAMPLES / "train_wrapped.py"), run_name="example")
    module["main"](20_000)
    out = capsys.readouterr().out
    assert "0 violations, 0 wall hits" in out


def test_custom_env_example(capsys):
    """docs/examples/custom_env.py: a custom env (no grid world) shielded in <= 25 lines; the
    learning shield falls off the cliff far less often than the same random agent alone."""
    path = EXAMPLES / "custom_env.py"
    text = path.read_text()
    assert len(text.splitlines()) <= 25 and "gridworld" not in text
    module = runpy.run_path(str(path), run_name="__main__")
    shielded = module["env"].shield.violations
    assert f"{shielded} falls in 300 episodes" in capsys.readouterr().out
    alone, env = 0, module["Ledge"]()
    for episode in range(300):
        obs, _ = env.reset(seed=episode)
        while obs not in (0, 7):
            obs, *_ = env.step(int(env.np_random.integers(2)))  # seeded by reset
        alone += obs == 0
    assert 0 < shielded < alone / 1.5
