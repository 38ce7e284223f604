"""The ``>>>`` examples of the shield layer's public modules run (STYLE.md: examples that run)."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "ltlshield.shield.rule",
    "ltlshield.shield.runtime",
    "ltlshield.shield.protocols",
    "ltlshield.shield.store",
    "ltlshield.shield.synthesis",
    "ltlshield.shield.inputs",
    "ltlshield.shield.online",
]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
    assert result.attempted > 0
