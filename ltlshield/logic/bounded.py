"""Expansion of the bounded operators X[n], F[a..b], G[a..b], F[n..], G[n..] into X chains.

Bounds above ``MAX_BOUND`` are refused (the parser refuses them too): an expansion is
linear in the bound, and a larger bound is almost always a typo or a liveness intent.
"""

from __future__ import annotations

from ltlshield.errors import SpecError
from ltlshield.logic import ast
from ltlshield.logic.ast import Formula

MAX_BOUND = 10_000
"""Largest bound accepted in X[n], F[a..b], G[a..b] (documented in docs/spec-language.md)."""


def check_bound(kind: str, lo: int, hi: int | None) -> str | None:
    """Why the bounds of ``kind`` ("X", "F" or "G") are refused, or None when they are fine."""
    text = f"{kind}[{lo}]" if kind == "X" else f"{kind}[{lo}..{'' if hi is None else hi}]"
    if hi is not None and hi < lo:
        return f"{text}: the lower bound {lo} is above the upper bound {hi}"
    worst = max(lo, hi or 0)
    if worst > MAX_BOUND:
        return f"{text}: bound {worst} is above the limit {MAX_BOUND}"
    return None


def _x_chain(n: int, f: Formula) -> Formula:
    for _ in range(n):
        f = ast.next_(f)
    return f


def _expand_node(node: Formula, children: tuple[Formula, ...]) -> Formula:
    op = node.op
    if op not in (ast.XN, ast.FB, ast.GB):
        return ast.rebuild(node, children)
    assert node.lo is not None
    kind = {ast.XN: "X", ast.FB: "F", ast.GB: "G"}[op]
    problem = check_bound(kind, node.lo, node.hi)
    if problem is not None:
        raise SpecError(problem)
    (f,) = children
    lo, hi = node.lo, node.hi
    if op == ast.XN:
        return _x_chain(lo, f)
    if hi is None:  # F[n..] f = X[n] F f, G[n..] f = X[n] G f
        return _x_chain(lo, ast.eventually(f) if op == ast.FB else ast.always(f))
    # F[lo..hi] f = X[lo] (f | X(f | ... X f)), with hi - lo nested X; G likewise with &.
    join = ast.or_ if op == ast.FB else ast.and_
    body = f
    for _ in range(hi - lo):
        body = join(f, ast.next_(body))
    return _x_chain(lo, body)


def expand_bounded(f: Formula) -> Formula:
    """``f`` without bounded operators (raises SpecError for a bound above MAX_BOUND)."""
    if not any(n.op in (ast.XN, ast.FB, ast.GB) for n in f.subformulas()):
        return f
    return ast.map_bottom_up(f, _expand_node)
