"""The Examples sections of the continuous-state modules run (STYLE.md: docstrings that run)."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "ltlshield.envs.discretize",
    "ltlshield.envs.regions",
    "ltlshield.envs.continuous",
    "ltlshield.mdp.pseudocounts",
    "ltlshield.experiments.continuous_report",
    "ltlshield.agents.ppo",
]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0
