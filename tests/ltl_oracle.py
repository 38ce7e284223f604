"""An independent, deliberately naive LTL evaluator on lasso words u·v^ω (test oracle).

Every operator, bounded ones included, is evaluated straight from its textbook semantics by
walking positions of the word; nothing goes through NNF, simplification or expansion, so it
can judge those transformations. A lasso has len(u) + len(v) distinct positions; from any
position the walk is periodic after at most that many steps, so looking 2·n steps ahead (plus
the bound for F[a..b]/G[a..b]) decides every quantifier over future positions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from ltlshield.logic import ast
from ltlshield.logic.ast import Formula

Letter = frozenset[str]


def holds(f: Formula, prefix: Sequence[Letter], loop: Sequence[Letter]) -> bool:
    """Whether ``f`` holds at position 0 of the infinite word prefix·loop·loop·…"""
    return values(f, prefix, loop)[0]


def values(f: Formula, prefix: Sequence[Letter], loop: Sequence[Letter]) -> list[bool]:
    """Truth value of ``f`` at each of the len(prefix) + len(loop) positions of the lasso."""
    if not loop:
        raise ValueError("the loop of a lasso word must not be empty")
    word = list(prefix) + list(loop)
    n, start, period = len(word), len(prefix), len(loop)

    def pos(i: int, k: int) -> int:
        """The lasso position of the word position reached k steps after position i."""
        j = i + k
        return j if j < n else start + (j - start) % period

    horizon = 2 * n
    table: dict[int, list[bool]] = {}
    for node in f.subformulas():  # children first, iterative
        kids = [table[c.id] for c in node.children]
        table[node.id] = [_at(node, kids, i, pos, horizon, word) for i in range(n)]
    return table[f.id]


def _at(
    node: Formula,
    kids: list[list[bool]],
    i: int,
    pos: Callable[[int, int], int],
    horizon: int,
    word: list[Letter],
) -> bool:
    op = node.op
    if op == ast.TRUE:
        return True
    if op == ast.FALSE:
        return False
    if op == ast.AP:
        return node.name in word[i]
    if op == ast.NOT:
        return not kids[0][i]
    if op == ast.AND:
        return all(k[i] for k in kids)
    if op == ast.OR:
        return any(k[i] for k in kids)
    if op == ast.XOR:
        return kids[0][i] != kids[1][i]
    if op == ast.IMPLIES:
        return (not kids[0][i]) or kids[1][i]
    if op == ast.EQUIV:
        return kids[0][i] == kids[1][i]
    if op == ast.X:
        return kids[0][pos(i, 1)]
    if op == ast.XN:
        assert node.lo is not None
        return kids[0][pos(i, node.lo)]
    if op == ast.F:
        return any(kids[0][pos(i, k)] for k in range(horizon))
    if op == ast.G:
        return all(kids[0][pos(i, k)] for k in range(horizon))
    if op in (ast.FB, ast.GB):
        assert node.lo is not None
        lo = node.lo
        hi = node.hi if node.hi is not None else lo + horizon
        window = (kids[0][pos(i, k)] for k in range(lo, hi + 1))
        return any(window) if op == ast.FB else all(window)
    a, b = kids
    if op == ast.U:  # exists k: b at k and a before k
        return any(b[pos(i, k)] and all(a[pos(i, j)] for j in range(k)) for k in range(horizon))
    if op == ast.M:  # exists k: a and b at k, b before k
        return any(
            a[pos(i, k)] and b[pos(i, k)] and all(b[pos(i, j)] for j in range(k))
            for k in range(horizon)
        )
    if op == ast.R:  # for all k: b at k, or a somewhere before k
        return all(b[pos(i, k)] or any(a[pos(i, j)] for j in range(k)) for k in range(horizon))
    if op == ast.W:  # for all k: a at k, or b at or before k
        return all(a[pos(i, k)] or any(b[pos(i, j)] for j in range(k + 1)) for k in range(horizon))
    raise ValueError(f"unknown operator {op!r}")
