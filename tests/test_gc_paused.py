"""``jsoncheck.gc_paused``: the package's one way to hold the cyclic collector off (the JSON
readers, ``Shield.load`` and the formula rewrites use it; logic/ast.py re-exports it)."""

from __future__ import annotations

import gc

import pytest

from ltlshield import jsoncheck
from ltlshield.logic import ast, nnf, parser


def test_one_definition():
    assert ast.gc_paused is jsoncheck.gc_paused
    assert parser.gc_paused is jsoncheck.gc_paused
    assert nnf.ast.gc_paused is jsoncheck.gc_paused


def test_restores_the_state_it_found_also_on_errors():
    assert gc.isenabled()
    with pytest.raises(KeyError), jsoncheck.gc_paused():
        assert not gc.isenabled()
        with jsoncheck.gc_paused():  # nested
            assert not gc.isenabled()
        assert not gc.isenabled()
        raise KeyError("x")
    assert gc.isenabled()
    gc.disable()
    try:
        with jsoncheck.gc_paused():
            pass
        assert not gc.isenabled()  # it does not switch on a collector the caller switched off
    finally:
        gc.enable()
