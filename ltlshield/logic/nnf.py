"""Negation normal form: negations only on propositions; xor, ->, <-> eliminated.

Negation is pushed through every operator with its dual: !X a = X !a, !F a = G !a,
!(a U b) = !a R !b, !(a W b) = !a M !b, !(a M b) = !a W !b, !F[i..j] a = G[i..j] !a,
!X[n] a = X[n] !a. Computed bottom-up over the DAG (iterative), keeping for every node
both its NNF and the NNF of its negation.
"""

from __future__ import annotations

from ltlshield.logic import ast
from ltlshield.logic.ast import Formula


def _pair(node: Formula, kids: list[tuple[Formula, Formula]]) -> tuple[Formula, Formula]:
    """(NNF of node, NNF of !node) from the same pairs of the children."""
    op = node.op
    if op == ast.TRUE:
        return ast.true(), ast.false()
    if op == ast.FALSE:
        return ast.false(), ast.true()
    if op == ast.AP:
        return node, ast.not_(node)
    if op == ast.NOT:
        pos, neg = kids[0]
        return neg, pos
    if op == ast.AND:
        return ast.and_(*(p for p, _ in kids)), ast.or_(*(n for _, n in kids))
    if op == ast.OR:
        return ast.or_(*(p for p, _ in kids)), ast.and_(*(n for _, n in kids))
    if op == ast.X:
        return ast.next_(kids[0][0]), ast.next_(kids[0][1])
    if op == ast.XN:
        assert node.lo is not None
        return ast.next_n(node.lo, kids[0][0]), ast.next_n(node.lo, kids[0][1])
    if op == ast.F:
        return ast.eventually(kids[0][0]), ast.always(kids[0][1])
    if op == ast.G:
        return ast.always(kids[0][0]), ast.eventually(kids[0][1])
    if op in (ast.FB, ast.GB):
        assert node.lo is not None
        lo, hi = node.lo, node.hi
        pos, neg = kids[0]
        f_pos = ast.eventually_bounded(lo, hi, pos)
        g_pos = ast.always_bounded(lo, hi, pos)
        f_neg = ast.eventually_bounded(lo, hi, neg)
        g_neg = ast.always_bounded(lo, hi, neg)
        return (f_pos, g_neg) if op == ast.FB else (g_pos, f_neg)
    (ap_, an), (bp, bn) = kids
    if op == ast.IMPLIES:
        return ast.or_(an, bp), ast.and_(ap_, bn)
    if op == ast.EQUIV:
        return ast.or_(ast.and_(ap_, bp), ast.and_(an, bn)), ast.or_(
            ast.and_(ap_, bn), ast.and_(an, bp)
        )
    if op == ast.XOR:
        return ast.or_(ast.and_(ap_, bn), ast.and_(an, bp)), ast.or_(
            ast.and_(ap_, bp), ast.and_(an, bn)
        )
    if op == ast.U:
        return ast.until(ap_, bp), ast.release(an, bn)
    if op == ast.R:
        return ast.release(ap_, bp), ast.until(an, bn)
    if op == ast.W:
        return ast.weak_until(ap_, bp), ast.strong_release(an, bn)
    if op == ast.M:
        return ast.strong_release(ap_, bp), ast.weak_until(an, bn)
    raise ValueError(f"unknown operator {op!r}")


def nnf(f: Formula) -> Formula:
    """Negation normal form: negations pushed down to the propositions (iterative, memoized).

    Examples
    --------
    >>> from ltlshield.logic.parser import parse_formula
    >>> str(nnf(parse_formula("!(a U b)"))), str(nnf(parse_formula("!G(a -> X b)")))
    ('!a R !b', 'F(a & X !b)')
    """
    done: dict[int, tuple[Formula, Formula]] = {}
    with ast.gc_paused():
        for node in f.subformulas():
            done[node.id] = _pair(node, [done[c.id] for c in node.children])
    return done[f.id][0]


def is_nnf(f: Formula) -> bool:
    """Whether negations apply only to propositions and no xor/->/<-> occurs.

    Examples
    --------
    >>> from ltlshield.logic.parser import parse_formula
    >>> is_nnf(parse_formula("!a U b")), is_nnf(parse_formula("!(a U b)"))
    (True, False)
    """
    for node in f.subformulas():
        if node.op in (ast.XOR, ast.IMPLIES, ast.EQUIV):
            return False
        if node.op == ast.NOT and node.children[0].op != ast.AP:
            return False
    return True
