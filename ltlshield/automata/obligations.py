"""Obligations of a safety formula in NNF: what may still be pending after each step.

A formula built from literals, ``&``, ``|``, ``X``, ``G``, ``R``, ``W`` unfolds by one step into
a Boolean function of the current letter and of *obligations* ``ψ`` that must hold from the
next position on: the argument of each ``X`` and each ``G``/``R``/``W`` node itself
(``G a = a & X G a``, ``a R b = b & (a | X(a R b))``, ``a W b = b | (a & X(a W b))``).
This module finds that finite set (the closure) and a sound syntactic implication test between
obligations, used to canonicalize states (e.g. pending deadlines of ``F[1..k]``, see
``canonical.py``).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Container, Iterator

from ltlshield.errors import NotSafetyError
from ltlshield.logic import ast
from ltlshield.logic.ast import Formula

RECURSIVE = frozenset({ast.G, ast.R, ast.W})  # nodes that are their own next obligation
FRAGMENT = frozenset({ast.TRUE, ast.FALSE, ast.AP, ast.NOT, ast.AND, ast.OR, ast.X}) | RECURSIVE
_MAX_DEPTH = 25_000  # implication search deeper than this answers "unknown" (False): sound


def _check_node(node: Formula) -> None:
    if node.op == ast.NOT and node.children[0].op != ast.AP:
        raise NotSafetyError(f"internal: translation needs NNF, got negation of {node.children[0]}")
    if node.op not in FRAGMENT:
        raise NotSafetyError(
            f"operator {node.op} is outside the safety fragment the translation accepts "
            "(literals, &, |, X, G, R, W)"
        )


def step_nodes(root: Formula, done: Container[int] = ()) -> Iterator[Formula]:
    """The nodes of ``root`` that its one-step unfolding visits (children first, not under X).

    Nodes whose id is in ``done`` are skipped together with everything below them.
    """
    seen: set[int] = set()
    stack: list[tuple[Formula, bool]] = [(root, False)]
    while stack:
        node, expanded = stack.pop()
        if node.id in seen or node.id in done:
            continue
        if expanded or node.op in (ast.X, ast.TRUE, ast.FALSE, ast.AP, ast.NOT):
            seen.add(node.id)
            _check_node(node)
            yield node
            continue
        _check_node(node)
        stack.append((node, True))
        for child in reversed(node.children):
            if child.id not in seen:
                stack.append((child, False))


def closure(root: Formula) -> list[Formula]:
    """All obligations reachable from ``root`` (itself first), in discovery order."""
    order: list[Formula] = [root]
    known: set[int] = {root.id}
    i = 0
    while i < len(order):
        for node in step_nodes(order[i]):
            nxt = node.children[0] if node.op == ast.X else node if node.op in RECURSIVE else None
            if nxt is not None and nxt.id not in known:
                known.add(nxt.id)
                order.append(nxt)
        i += 1
    return order


Chain = tuple[str, frozenset[int], int]  # (AND or OR, ids of the body's parts, length)


class ChainIndex:
    """Recognizes the expansions of ``F[0..n] f`` and ``G[0..n] f`` (memoized, iterative).

    ``f | X(f | X(... f))`` is the OR-chain of body f and length n ("f within n steps"),
    ``f & X(f & X(... f))`` the AND-chain ("f for n more steps"). Between chains of one body,
    implication is a comparison of lengths, so checking pending deadlines costs O(1) instead
    of a walk down the chain.
    """

    def __init__(self) -> None:
        self.memo: dict[tuple[str, int], Chain | None] = {}

    @staticmethod
    def _parts(f: Formula, op: str) -> frozenset[int]:
        return frozenset(c.id for c in f.children) if f.op == op else frozenset((f.id,))

    @staticmethod
    def _link(f: Formula) -> tuple[Formula, frozenset[int]] | None:
        """(next chain node, ids of the other parts) if ``f`` is ``body op X next``."""
        xs = [c for c in f.children if c.op == ast.X]
        if len(xs) != 1:
            return None
        return xs[0].children[0], frozenset(c.id for c in f.children if c is not xs[0])

    def chain(self, f: Formula, op: str) -> Chain | None:
        """The chain ``f`` is with junction ``op`` (AND/OR), or None; bodies of length 0 too."""
        memo = self.memo
        path: list[tuple[Formula, frozenset[int]]] = []
        node = f
        while node.op == op and (op, node.id) not in memo:
            link = self._link(node)
            if link is None:
                break
            path.append((node, link[1]))
            node = link[0]
        below = memo.get((op, node.id))
        if (op, node.id) not in memo:
            below = (op, self._parts(node, op), 0)
            memo[(op, node.id)] = below
        for n, body in reversed(path):
            fits = below is not None and below[1] == body
            below = (op, body, below[2] + 1) if fits and below is not None else None
            memo[(op, n.id)] = below
        return memo[(op, f.id)]


class Implication:
    """Sound, incomplete syntactic test ``a ⊨ b`` for NNF safety formulas (memoized).

    Plain recursion over both formulas (no generators, so no C-stack frames); searches deeper
    than ``_MAX_DEPTH`` answer False ("not shown"), which is always sound.
    """

    def __init__(self, chains: ChainIndex | None = None) -> None:
        self.memo: dict[tuple[int, int], bool] = {}
        self.depth = 0
        self.chains = ChainIndex() if chains is None else chains

    def _chain_rule(self, a: Formula, b: Formula) -> bool | None:
        """Between chains of one body: True/False by their lengths; None when not chains."""
        if a.op != b.op or a.op not in (ast.AND, ast.OR):
            return None
        ca, cb = self.chains.chain(a, a.op), self.chains.chain(b, b.op)
        if ca is None or cb is None or ca[1] != cb[1] or (ca[2] == 0 and cb[2] == 0):
            return None
        # OR: within fewer steps implies within more; AND: for more steps implies fewer.
        return ca[2] <= cb[2] if a.op == ast.OR else ca[2] >= cb[2]

    def imp(self, a: Formula, b: Formula) -> bool:
        if a is b or b.op == ast.TRUE or a.op == ast.FALSE:
            return True
        if b.op == ast.FALSE or a.op == ast.TRUE:
            return False
        by_length = self._chain_rule(a, b)
        if by_length is not None:
            return by_length
        key = (a.id, b.id)
        hit = self.memo.get(key)
        if hit is not None:
            return hit
        if self.depth > _MAX_DEPTH:
            return False
        self.memo[key] = False  # cycles (through G/R/W) are not proofs
        self.depth += 1
        try:
            result = self._rules(a, b)
        finally:
            self.depth -= 1
        self.memo[key] = result
        return result

    def _all_b(self, a: Formula, bs: tuple[Formula, ...]) -> bool:
        for c in bs:  # noqa: SIM110 - a loop, not all(genexpr): no C frames in deep recursion
            if not self.imp(a, c):
                return False
        return True

    def _all_a(self, as_: tuple[Formula, ...], b: Formula) -> bool:
        for c in as_:  # noqa: SIM110 - as above
            if not self.imp(c, b):
                return False
        return True

    def _rules(self, a: Formula, b: Formula) -> bool:
        imp = self.imp
        # Exact decompositions first.
        if b.op == ast.AND:
            return self._all_b(a, b.children)
        if a.op == ast.OR:
            return self._all_a(a.children, b)
        # Sufficient conditions.
        if b.op == ast.OR:
            for c in b.children:
                if imp(a, c):
                    return True
        if a.op == ast.AND:
            for c in a.children:
                if imp(c, b):
                    return True
        if a.op == ast.X and b.op == ast.X:
            return imp(a.children[0], b.children[0])
        if a.op == ast.G:
            c = a.children[0]
            if imp(c, b):  # G c ⊨ c
                return True
            if b.op == ast.X and imp(a, b.children[0]):  # G c ⊨ X G c
                return True
            if b.op == ast.G and imp(c, b.children[0]):
                return True
            if b.op == ast.W and imp(c, b.children[0]):  # G c ⊨ G e ⊨ e W f
                return True
            if b.op == ast.R and imp(c, b.children[1]):  # G c ⊨ G f ⊨ e R f
                return True
        if (
            b.op in (ast.W, ast.R)
            and a.op == b.op
            and imp(a.children[0], b.children[0])
            and imp(a.children[1], b.children[1])
        ):
            return True
        if b.op == ast.W and imp(a, b.children[1]):  # f ⊨ e W f
            return True
        if b.op == ast.R and imp(a, b.children[0]) and imp(a, b.children[1]):  # e & f ⊨ e R f
            return True
        if a.op == ast.W and imp(a.children[0], b) and imp(a.children[1], b):  # c W d ⊨ c | d
            return True
        return a.op == ast.R and imp(a.children[1], b)  # c R d ⊨ d


INF = float("inf")
Window = tuple[float, float]  # (low, high) X-depths; see depth_windows


def depth_windows(roots: list[Formula]) -> list[Window]:
    """The depth window ``(low(f), high(f))`` of each root: a necessary condition for ``imp``.

    ``Implication.imp(a, b)`` can only answer True when ``low(a) <= low(b)`` and
    ``high(a) >= high(b)`` (a's window contains b's), so pairs failing this never need asking.
    Literals: (0, 0); ``true``: (inf, 0); ``false``: (0, inf); ``X c``: both + 1; ``&``: (min of
    lows, max of highs); ``|``: (max of lows, min of highs); ``G c``: (low c, inf);
    ``c W d``: (max of lows, min of highs) like ``c | d``; ``c R d``: the window of ``d``.

    Soundness, by induction on the order in which ``imp`` derives True answers (every rule is
    monotone: it answers True only from True sub-answers; memo hits replay earlier answers,
    and the depth limit only answers False):

    * ``a is b``: equal windows. ``b = true``: low inf, high 0. ``a = false``: low 0, high inf.
    * chains of one body B (``_chain_rule``): an AND-chain of length n has the window
      (min low(B), max high(B) + n), an OR-chain (max low(B) + n, min high(B)); the rule says
      True exactly for AND n_a >= n_b and OR n_a <= n_b, which is containment.
    * ``b = & bs``: a contains every child's window, hence (min, max) of them. ``a = | as``:
      every child contains b's window, hence so does (max, min) of them. ``b = | bs`` via one
      child c: b's window (max lows, min highs) lies inside c's. ``a = & as`` via one child c:
      a's window (min lows, max highs) contains c's.
    * ``X c ⊨ X d`` from ``c ⊨ d``: both shifted by one.
    * ``G c`` (high inf; low(G c) = low c): ``G c ⊨ b`` from ``c ⊨ b``; ``G c ⊨ X b'`` from
      ``G c ⊨ b'`` (low(b') < low(X b')); ``G c ⊨ G d`` from ``c ⊨ d``; ``G c ⊨ e W f`` from
      ``c ⊨ e`` (low(e W f) >= low e); ``G c ⊨ e R f`` from ``c ⊨ f`` (low(e R f) = low f).
    * W/W and R/R monotonicity: the windows are monotone in the compared children.
    * ``a ⊨ e W f`` from ``a ⊨ f``: (max lows, min highs) lies inside f's window.
    * ``a ⊨ e R f`` from ``a ⊨ e`` and ``a ⊨ f``: e R f has f's window.
    * ``c W d ⊨ b`` from ``c ⊨ b`` and ``d ⊨ b``: like ``c | d``. ``c R d ⊨ b`` from ``d ⊨ b``.

    Iterative and memoized over the shared DAG of all roots (linear in its size).
    """
    memo: dict[int, Window] = {}
    for node in ast.postorder(roots):
        op = node.op
        kids = [memo[c.id] for c in node.children]
        if op in (ast.AP, ast.NOT):
            w: Window = (0, 0)
        elif op == ast.TRUE:
            w = (INF, 0)
        elif op == ast.FALSE:
            w = (0, INF)
        elif op == ast.X:
            w = (kids[0][0] + 1, kids[0][1] + 1)
        elif op == ast.AND:
            w = (min(k[0] for k in kids), max(k[1] for k in kids))
        elif op in (ast.OR, ast.W):
            w = (max(k[0] for k in kids), min(k[1] for k in kids))
        elif op == ast.G:
            w = (kids[0][0], INF)
        elif op == ast.R:
            w = kids[1]
        else:  # outside the fragment (never an obligation): no rule looks into such a
            w = (0, INF)  # node, so the induction holds for any fixed window
        memo[node.id] = w
    return [memo[r.id] for r in roots]


def with_deep_recursion(imp: Callable[[Formula, Formula], bool], a: Formula, b: Formula) -> bool:
    """Run an implication test with the recursion limit raised for chains up to _MAX_DEPTH.

    Python 3.11 runs Python-to-Python calls without growing the C stack, and the rules call
    only Python functions, so the raised limit is safe.
    """
    old_limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old_limit, 8 * _MAX_DEPTH + 1000))
    try:
        return imp(a, b)
    finally:
        sys.setrecursionlimit(old_limit)


def implies(a: Formula, b: Formula) -> bool:
    """Whether ``a ⊨ b`` is shown by the syntactic rules (with a fresh memo)."""
    return with_deep_recursion(Implication().imp, a, b)
