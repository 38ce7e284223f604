"""Meaning-preserving rewrites: constants, idempotence, absorption, temporal identities.

Applied bottom-up (iterative over the DAG); each rule only looks at a node whose children are
already simplified, so one pass reaches a local fixpoint. Rules never introduce negations
above propositions, so NNF input stays in NNF. Examples: ``X true = true``, ``G G a = G a``,
``F F a = F a``, ``a W false = G a``, ``a U false = false``, ``a & (a | b) = a``,
``(a U b) | G a = a W b``.
"""

from __future__ import annotations

from ltlshield.logic import ast
from ltlshield.logic.ast import Formula
from ltlshield.logic.bounded import MAX_BOUND

_T = ast.true
_F = ast.false


def _neg(f: Formula) -> Formula:
    """The simplified negation of an already simplified formula (NNF-preserving on literals)."""
    if f.op == ast.TRUE:
        return _F()
    if f.op == ast.FALSE:
        return _T()
    if f.op == ast.NOT:
        return f.children[0]
    return ast.not_(f)


def _junction(op: str, kids: tuple[Formula, ...]) -> Formula:
    """Simplify an n-ary & (op AND) or | (op OR) over simplified children."""
    unit, zero = (ast.TRUE, ast.FALSE) if op == ast.AND else (ast.FALSE, ast.TRUE)
    dual = ast.OR if op == ast.AND else ast.AND
    flat: list[Formula] = []
    seen: set[Formula] = set()
    for k in kids:
        for c in k.children if k.op == op else (k,):
            if c.op == zero:
                return ast.const(zero == ast.TRUE)
            if c.op == unit or c in seen:
                continue
            seen.add(c)
            flat.append(c)
    # complementary literals: a & !a = false, a | !a = true
    for c in flat:
        if c.op == ast.NOT and c.children[0] in seen:
            return ast.const(zero == ast.TRUE)
    # absorption: a & (a | b) = a, a | (a & b) = a
    if any(c.op == dual for c in flat):
        flat = [c for c in flat if not (c.op == dual and any(d in seen for d in c.children))]
    if op == ast.OR:
        flat = _weaken(flat, seen)
    # G a & G b = G(a & b) and F a | F b = F(a | b) are not applied (they hide structure).
    builder = ast.and_ if op == ast.AND else ast.or_
    return builder(*flat)


def _weaken(flat: list[Formula], seen: set[Formula]) -> list[Formula]:
    """In a disjunction: (a U b) | G a = a W b and (a M b) | G b = a R b (both safety)."""
    out: list[Formula] = []
    dropped: set[Formula] = set()
    for c in flat:
        if c.op in (ast.U, ast.M):
            a, b = c.children
            g = ast.always(a if c.op == ast.U else b)
            if g in seen:
                dropped.add(g)
                c = ast.weak_until(a, b) if c.op == ast.U else ast.release(a, b)
        out.append(c)
    return [c for c in out if c not in dropped] if dropped else out


def _unary(node: Formula, c: Formula) -> Formula:
    op = node.op
    if op == ast.NOT:
        return _neg(c)
    if c.is_constant and op in (ast.X, ast.F, ast.G, ast.XN, ast.FB, ast.GB):
        return c  # X true = true, G false = false, F[1..3] true = true, ...
    if op == ast.X:
        return ast.next_(c)
    if op == ast.F:
        while c.op == ast.U:  # F(a U b) = F b (a loop: U chains may be long)
            c = c.children[1]
        if c.op == ast.F:  # F F a = F a
            return c
        if c.op == ast.G and c.children[0].op == ast.F:  # F G F a = G F a
            return c
        return ast.eventually(c)
    if op == ast.G:
        if c.op == ast.G:  # G G a = G a
            return c
        if c.op == ast.F and c.children[0].op == ast.G:  # G F G a = F G a
            return c
        return ast.always(c)
    assert node.lo is not None
    lo, hi = node.lo, node.hi
    if op == ast.XN:
        if lo == 0:
            return c
        if c.op == ast.XN and c.lo is not None and lo + c.lo <= MAX_BOUND:
            return ast.next_n(lo + c.lo, c.children[0])
        return ast.next_n(lo, c)
    if hi == lo:  # F[n..n] a = G[n..n] a = X[n] a
        return _unary(ast.next_n(lo, c), c)
    if lo == 0 and hi is None:  # F[0..] = F, G[0..] = G
        return _unary(ast.eventually(c) if op == ast.FB else ast.always(c), c)
    if op == ast.FB:
        return ast.eventually_bounded(lo, hi, c)
    return ast.always_bounded(lo, hi, c)


def _binary(op: str, a: Formula, b: Formula) -> Formula:
    t, f = ast.TRUE, ast.FALSE
    if op == ast.IMPLIES:
        if a.op == f or b.op == t or a is b:
            return _T()  # false -> b, a -> true, a -> a
        if a.op == t:
            return b
        if b.op == f:
            return _neg(a)
        return ast.implies(a, b)
    if op in (ast.EQUIV, ast.XOR):
        same = op == ast.EQUIV
        if a is b:
            return ast.const(same)
        for x, y in ((a, b), (b, a)):
            if x.is_constant:
                return y if (x.op == t) == same else _neg(y)
        return ast.equiv(a, b) if same else ast.xor(a, b)
    if a is b and op in (ast.U, ast.R, ast.W, ast.M):
        return a  # a U a = a R a = a W a = a M a = a
    if op == ast.U:
        if b.is_constant or a.op == f:
            return b  # a U true = true, a U false = false, false U b = b
        if a.op == t:
            return _unary(ast.eventually(b), b)  # true U b = F b
        return ast.until(a, b)
    if op == ast.R:
        if b.is_constant or a.op == t:
            return b  # a R true = true, a R false = false, true R b = b
        if a.op == f:
            return _unary(ast.always(b), b)  # false R b = G b
        return ast.release(a, b)
    if op == ast.W:
        if b.op == t or a.op == t:
            return _T()  # a W true = true W b = true
        if a.op == f:
            return b  # false W b = b
        if b.op == f:
            return _unary(ast.always(a), a)  # a W false = G a
        return ast.weak_until(a, b)
    if op == ast.M:
        if b.op == f or a.op == f:
            return _F()  # a M false = false M b = false
        if a.op == t:
            return b  # true M b = b
        if b.op == t:
            return _unary(ast.eventually(a), a)  # a M true = F a
        return ast.strong_release(a, b)
    raise ValueError(f"unknown operator {op!r}")


def _rewrite(node: Formula, kids: tuple[Formula, ...]) -> Formula:
    op = node.op
    if op in (ast.TRUE, ast.FALSE, ast.AP):
        return node
    if op in (ast.AND, ast.OR):
        return _junction(op, kids)
    if op in ast.UNARY:
        return _unary(node, kids[0])
    return _binary(op, kids[0], kids[1])


def simplify(f: Formula) -> Formula:
    """Language-preserving rewrites (constants, idempotence, absorption, temporal identities).

    Examples
    --------
    >>> from ltlshield.logic.parser import parse_formula
    >>> str(simplify(parse_formula("a & true & a"))), str(simplify(parse_formula("G G a")))
    ('a', 'G a')
    """
    return ast.map_bottom_up(f, _rewrite)
