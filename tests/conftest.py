"""Fixtures shared by the case-study tests: the grid-world spec and the Fig. 2 map."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltlshield.envs.gridmap import GridMap, load_map
from ltlshield.logic.parser import load_spec_or_formula
from ltlshield.logic.spec import Spec

SPECS = Path(__file__).resolve().parents[1] / "specs"


@pytest.fixture(scope="session")
def spec() -> Spec:
    return load_spec_or_formula(str(SPECS / "gridworld.ltl"))


@pytest.fixture(scope="session")
def fig2() -> GridMap:
    return load_map(SPECS / "gridworld-fig2.map")


@pytest.fixture(scope="session")
def free_cells(fig2: GridMap) -> list[str]:
    """The Fig. 2 map's non-wall cells: every state the online shield may be reset to."""
    return [f"{x},{y}" for y in range(9) for x in range(9) if (x, y) not in fig2.walls]
