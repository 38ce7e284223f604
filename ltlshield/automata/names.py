"""Readable state names: bounded operators folded back, then cut to a node budget.

The translation works on expanded formulas (``F[1..3] b`` is ``X(b | X(b | X b))``); names fold
such chains back (``X X X a`` -> ``X[3] a``, ``b | X(b | X b)`` -> ``F[0..2] b``, ``X F[0..2] b``
-> ``F[1..3] b``, likewise for ``G``). A name that is still longer than ``NAME_BUDGET`` nodes is
cut breadth-first with ``...`` for the rest, so names stay linear in the automaton's size.
"""

from __future__ import annotations

from collections import deque

from ltlshield.logic import ast
from ltlshield.logic.ast import Formula

NAME_BUDGET = 80  # formula nodes shown in a state name
ELLIPSIS = "..."  # printed bare by Spot's lexical rules; stands for the cut subformulas


def abbreviate(f: Formula, budget: int = NAME_BUDGET) -> Formula:
    """``f`` itself if it has at most ``budget`` nodes, else its first ``budget`` nodes
    (breadth-first) with every cut subformula replaced by the proposition ``...``."""
    if f.size <= budget:
        return f
    kept: set[int] = set()
    queue = deque([f])
    while queue and len(kept) < budget:
        node = queue.popleft()
        if node.id not in kept:
            kept.add(node.id)
            queue.extend(node.children)
    cut = ast.ap(ELLIPSIS)
    done: dict[int, Formula] = {}
    stack: list[tuple[Formula, bool]] = [(f, False)]
    while stack:
        node, expanded = stack.pop()
        if node.id in done:
            continue
        if node.id not in kept:
            done[node.id] = cut
        elif expanded or not node.children:
            done[node.id] = ast.rebuild(node, tuple(done[c.id] for c in node.children))
        else:
            stack.append((node, True))
            for c in node.children:  # cut children at once: a wide node costs no stack work
                if c.id in kept:
                    stack.append((c, False))
                else:
                    done[c.id] = cut
    return done[f.id]


def _shift(node: Formula) -> Formula | None:
    """``X`` applied to a bounded node, folded: F[a..b] -> F[a+1..b+1], X[n] -> X[n+1]."""
    if node.op == ast.XN and node.lo is not None:
        return ast.next_n(node.lo + 1, node.children[0])
    if node.op in (ast.FB, ast.GB) and node.lo is not None and node.hi is not None:
        make = ast.eventually_bounded if node.op == ast.FB else ast.always_bounded
        return make(node.lo + 1, node.hi + 1, node.children[0])
    return None


def _fold(node: Formula, kids: tuple[Formula, ...]) -> Formula:
    if node.op == ast.X:
        (child,) = kids
        shifted = _shift(child)
        if shifted is not None:
            return shifted
        if child.op == ast.X and child.children[0].op == ast.X:
            return ast.next_n(3, child.children[0].children[0])
        return ast.next_(child)
    if node.op in (ast.OR, ast.AND) and len(kids) >= 2:
        bounded, make = (ast.FB, ast.eventually_bounded)
        if node.op == ast.AND:
            bounded, make = (ast.GB, ast.always_bounded)
        for k, kid in enumerate(kids):
            is_bounded = kid.op == bounded and kid.lo == 1 and kid.hi is not None
            if not (is_bounded or kid.op == ast.X):
                continue  # only X body / F[1..h] body can fold with the rest: O(n), not O(n^2)
            if len(kids) > 2 and kid.children[0].op != node.op:
                continue
            rest = kids[:k] + kids[k + 1 :]
            body = ast.or_(*rest) if node.op == ast.OR else ast.and_(*rest)
            if kid.op == bounded and kid.lo == 1 and kid.hi is not None and kid.children[0] is body:
                return make(0, kid.hi, body)
            if kid.op == ast.X and kid.children[0] is body:
                return make(0, 1, body)
    return ast.rebuild(node, kids)


class Folder:
    """``fold(f)``: f with expanded bounded operators folded back (same meaning, shorter).

    One memo across calls, so folding all obligations of a chain costs its size once.
    """

    def __init__(self) -> None:
        self.done: dict[int, Formula] = {}

    def fold(self, f: Formula) -> Formula:
        done = self.done
        stack: list[tuple[Formula, bool]] = [(f, False)]
        while stack:
            node, expanded = stack.pop()
            if node.id in done:
                continue
            if expanded or not node.children:
                done[node.id] = _fold(node, tuple(done[c.id] for c in node.children))
            else:
                stack.append((node, True))
                stack.extend((c, False) for c in node.children if c.id not in done)
        return done[f.id]
