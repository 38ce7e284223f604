"""The robust-shield comparison (experiments/robust_compare.py): configurations and a tiny run."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltlshield.experiments.robust_compare import (
    CONFIGS,
    Row,
    grid_rows,
    grid_runs,
    lake_rows,
    lake_runs,
    ratio,
    rule_options,
    table_markdown,
)

SPECS = Path(__file__).resolve().parents[1] / "specs"


def test_rule_options_per_configuration() -> None:
    def possible(s: str, a: str) -> list[str]:
        return [s, "x"]

    assert rule_options("plain", 0.1, 5, 0.95, possible) == {
        "mode": "max-risk", "delta": 0.1, "horizon": 5}  # fmt: skip
    assert rule_options("robust-unknown", 0.1, 5, 0.9, possible)["support"] == "unknown"
    assert rule_options("robust-observed", 0.1, 5, 0.9, possible)["confidence"] == 0.9
    assert rule_options("robust-possible", 0.1, 5, 0.9, possible)["support"]("a", "go") == [
        "a",
        "x",
    ]
    with pytest.raises(ValueError, match="unknown configuration"):
        rule_options("robust", 0.1, 5, 0.9, possible)


def test_tiny_runs_and_tables() -> None:
    grid = grid_runs(SPECS / "gridworld-fig2.map", SPECS / "gridworld.ltl", CONFIGS, 1, 300, 0.95)
    rows = grid_rows(grid, "fig2")
    assert [r.config for r in rows] == list(CONFIGS)
    for kind, runs in grid.items():
        assert runs[0].shield == kind and runs[0].steps == 300
    lake = lake_rows(lake_runs(["plain", "robust-possible"], 1, 300, 0.95), "lake")
    text = table_markdown(lake)
    assert text.splitlines()[0].startswith("| configuration | violations (holes)")
    assert "| robust-possible |" in text
    assert (
        ratio([Row("e", "plain", {"v": (2.0, 4.0)}), Row("e", "x", {"v": (1.0, 2.0)})], "v", "x")
        == 0.5
    )
