"""The hash-cons table frees unused formulas, and formulas pickle without the parser (issue 10)."""

from __future__ import annotations

import gc
import pickle
import subprocess
import sys

from ltlshield.logic import ast
from ltlshield.logic.printer import to_spot


def _build(i: int) -> ast.Formula:
    return ast.always(ast.implies(ast.ap(f"p{i}"), ast.next_(ast.ap(f"q{i}"))))


def test_dropped_formulas_are_freed() -> None:
    gc.collect()
    before = ast.live_nodes()
    kept = [_build(i) for i in range(10_000)]
    assert ast.live_nodes() - before >= 50_000  # 5 distinct nodes each
    del kept
    gc.collect()
    assert ast.live_nodes() - before <= 10


def test_identity_survives_freeing_and_rebuilding() -> None:
    f = _build(1)
    g = _build(1)
    assert f is g and f == g and hash(f) == hash(g)
    fid = f.id
    del f, g
    gc.collect()
    h = _build(1)
    assert h is _build(1)
    assert h.id != fid  # a fresh node (ids are never reused)
    assert str(h) == "G(p1 -> X q1)"


def test_children_stay_alive_while_the_parent_lives() -> None:
    f = ast.and_(ast.ap("only_here_1"), ast.ap("only_here_2"))
    gc.collect()
    a = ast.ap("only_here_1")
    assert a is f.children[0]


def test_pickle_is_flat_and_deep_formulas_round_trip() -> None:
    f = ast.ap("a")
    for i in range(100_000):
        f = ast.next_(f) if i % 2 else ast.until(ast.ap("b"), f)
    data = pickle.dumps(f)
    assert pickle.loads(data) is f


def test_unpickling_needs_neither_the_parser_nor_lark() -> None:
    f = ast.and_(
        ast.always_bounded(1, 3, ast.ap("a b")),
        ast.weak_until(ast.ap("c"), ast.eventually_bounded(2, None, ast.not_(ast.ap("d")))),
        ast.next_n(4, ast.true()),
    )
    code = (
        "import pickle, sys\n"
        "f = pickle.loads(sys.stdin.buffer.read())\n"
        "print(str(f))\n"
        "print(sorted(m for m in ('lark', 'ltlshield.logic.parser') if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], input=pickle.dumps(f), capture_output=True, check=True
    )
    text, mods = out.stdout.decode().splitlines()
    assert text == to_spot(f)
    assert mods == "[]"
