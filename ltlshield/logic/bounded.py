"""Expansion of the bounded operators X[n], F[a..b], G[a..b], F[n..], G[n..] into X chains.

Bounds above ``MAX_BOUND`` are refused (the parser refuses them too): an expansion is
linear in the bound, and a larger bound is almost always a typo or a liveness intent.
Before expanding, ``check_size`` also bounds the whole formula (docs/limits.md): its X-depth
(how many steps it looks ahead, written ``X X X a`` or ``X[3] a``, nested bounds added) is at
most ``MAX_DEPTH``, and the product of the window widths of nested F[a..b]/G[a..b] (which the
monitor's state count grows with) at most ``MAX_WINDOW_PRODUCT``, so a formula within the
limits translates in seconds and any other is refused at once.
"""

from __future__ import annotations

from ltlshield.errors import SpecError
from ltlshield.logic import ast
from ltlshield.logic.ast import Formula

MAX_BOUND = 10_000
"""Largest bound accepted in X[n], F[a..b], G[a..b] (documented in docs/spec-language.md)."""
MAX_DEPTH = MAX_BOUND
"""Largest X-depth of a whole formula, bounded operators expanded (docs/limits.md)."""
MAX_WINDOW_PRODUCT = 20_000
"""Largest product of (b - a + 1) over nested F[a..b]/G[a..b] (docs/limits.md)."""


def check_size(f: Formula) -> None:
    """Refuse, before anything is expanded, a formula past ``MAX_DEPTH`` or
    ``MAX_WINDOW_PRODUCT`` (one pass over the DAG, iterative)."""
    depth: dict[int, int] = {}
    window: dict[int, int] = {}
    for node in ast.postorder((f,)):
        kids = node.children
        d = max((depth[c.id] for c in kids), default=0)
        w = max((window[c.id] for c in kids), default=1)
        op = node.op
        if op == ast.X:
            d += 1
        elif op in (ast.XN, ast.FB, ast.GB):
            assert node.lo is not None
            problem = check_bound({ast.XN: "X", ast.FB: "F", ast.GB: "G"}[op], node.lo, node.hi)
            if problem is not None:  # one bound alone is too large: say which
                raise SpecError(problem)
            d += node.lo if node.hi is None else node.hi
            if op != ast.XN and node.hi is not None:
                w *= node.hi - node.lo + 1
        depth[node.id], window[node.id] = d, w
        if d > MAX_DEPTH:
            raise SpecError(
                f"the formula looks {d} steps ahead (nested X, X[n], F[a..b] and G[a..b] "
                f"added up), more than the limit {MAX_DEPTH}; see docs/limits.md"
            )
        if w > MAX_WINDOW_PRODUCT:
            raise SpecError(
                f"nested bounded operators multiply to windows of {w} steps (the product of "
                f"b - a + 1 over nested F[a..b] and G[a..b]), more than the limit "
                f"{MAX_WINDOW_PRODUCT}: the monitor would be too large; see docs/limits.md"
            )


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
    """``f`` without bounded operators: ``X[n]``, ``F[a..b]``, ``G[a..b]`` unrolled into ``X``.

    Raises
    ------
    SpecError
        For a bound above ``MAX_BOUND`` or a formula past ``check_size``'s limits (refused
        before anything is expanded).

    Examples
    --------
    >>> from ltlshield.logic.parser import parse_formula
    >>> [str(expand_bounded(parse_formula(t))) for t in ("F[1..2] a", "X[2] b")]
    ['X(a | X a)', 'X X b']
    """
    check_size(f)
    if not any(n.op in (ast.XN, ast.FB, ast.GB) for n in f.subformulas()):
        return f
    return ast.map_bottom_up(f, _expand_node)
