"""The ``>>>`` examples of the adapter, pooled-count and wrapper modules run (STYLE.md)."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "ltlshield.envs.adapter",
    "ltlshield.envs.frozenlake",
    "ltlshield.envs.grid_adapter",
    "ltlshield.envs.minigrid",
    "ltlshield.gym",
    "ltlshield.mdp.tied",
]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    if name.endswith("minigrid"):
        pytest.importorskip("minigrid")
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
