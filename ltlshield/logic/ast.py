"""LTL formula AST: immutable, hash-consed nodes (equal formulas are the same object).

Hash-consing gives structural sharing for free, makes equality an identity test and hashing
O(1), so formulas with 10^5 nodes (or 10^5 nesting levels) are cheap and never recurse.
Build nodes only through the constructor functions below; they flatten n-ary ``&``/``|``.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Final

# Operator tags. Nullary: TRUE, FALSE, AP. Unary: NOT, X, F, G and the bounded XN, FB, GB.
# Binary: IMPLIES, EQUIV, XOR, U, R, W, M. N-ary (>= 2 children): AND, OR.
TRUE: Final = "true"
FALSE: Final = "false"
AP: Final = "ap"
NOT: Final = "!"
AND: Final = "&"
OR: Final = "|"
XOR: Final = "xor"
IMPLIES: Final = "->"
EQUIV: Final = "<->"
X: Final = "X"
F: Final = "F"
G: Final = "G"
U: Final = "U"
R: Final = "R"
W: Final = "W"
M: Final = "M"
XN: Final = "X[n]"  # X[n] f, lo = n
FB: Final = "F[a..b]"  # F[lo..hi] f, hi None means unbounded (F[lo..])
GB: Final = "G[a..b]"  # G[lo..hi] f, hi None means unbounded (G[lo..])

UNARY: Final = frozenset({NOT, X, F, G, XN, FB, GB})
BINARY: Final = frozenset({IMPLIES, EQUIV, XOR, U, R, W, M})
NARY: Final = frozenset({AND, OR})
TEMPORAL: Final = frozenset({X, F, G, U, R, W, M, XN, FB, GB})

_Key = tuple[str, tuple[int, ...], str | None, int | None, int | None]


class Formula:
    """One LTL node. Never instantiate directly: use the constructors (``ap``, ``and_``, ...)."""

    __slots__ = ("__weakref__", "_hash", "children", "hi", "id", "lo", "name", "op", "size")

    op: str
    children: tuple[Formula, ...]
    name: str | None
    lo: int | None
    hi: int | None
    id: int
    _hash: int
    size: int  # number of distinct nodes in the DAG is expensive; this is the tree size, capped

    def __init__(self) -> None:  # pragma: no cover - guarded by _make
        raise TypeError("use the constructor functions of ltlshield.logic.ast")

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        return self is other

    def __ne__(self, other: object) -> bool:
        return self is not other

    def __lt__(self, other: Formula) -> bool:
        """A total order (creation order) so that formulas can be sorted canonically."""
        return self.id < other.id

    def __repr__(self) -> str:
        from ltlshield.logic.printer import to_spot

        text = to_spot(self)
        if len(text) > 200:
            text = text[:200] + "..."
        return f"Formula({text!r})"

    def __str__(self) -> str:
        from ltlshield.logic.printer import to_spot

        return to_spot(self)

    def __reduce__(self) -> tuple[object, ...]:
        """Pickle/copy by re-parsing the printed form keeps hash-consing intact."""
        from ltlshield.logic.printer import to_spot

        return (_from_spot, (to_spot(self),))

    @property
    def is_constant(self) -> bool:
        return self.op in (TRUE, FALSE)

    def subformulas(self) -> Iterator[Formula]:
        """Every distinct node of the DAG once, children before parents (iterative)."""
        return postorder((self,))

    def atomic_propositions(self) -> frozenset[str]:
        return frozenset(n.name for n in self.subformulas() if n.op == AP and n.name is not None)


def postorder(roots: Iterable[Formula]) -> Iterator[Formula]:
    """Every distinct node reachable from ``roots`` once, children before parents.

    Iterative (nesting may be 10^5 deep) and shared across the roots, so a fold over many
    formulas that share subformulas visits each node once.
    """
    seen: set[int] = set()
    for root in roots:
        stack: list[tuple[Formula, bool]] = [(root, False)]
        while stack:
            node, expanded = stack.pop()
            if node.id in seen:
                continue
            if expanded:
                seen.add(node.id)
                yield node
            else:
                stack.append((node, True))
                for child in reversed(node.children):
                    if child.id not in seen:
                        stack.append((child, False))


def _from_spot(text: str) -> Formula:
    from ltlshield.logic.parser import parse_formula

    return parse_formula(text)


_table: dict[_Key, Formula] = {}
_lock = threading.Lock()
_next_id = 0
_SIZE_CAP = 1 << 62


def _make(
    op: str,
    children: tuple[Formula, ...] = (),
    name: str | None = None,
    lo: int | None = None,
    hi: int | None = None,
) -> Formula:
    """Return the unique node for this key, creating it on first use."""
    global _next_id
    key: _Key = (op, tuple(c.id for c in children), name, lo, hi)
    node = _table.get(key)
    if node is not None:
        return node
    with _lock:
        node = _table.get(key)
        if node is not None:
            return node
        node = object.__new__(Formula)
        node.op = op
        node.children = children
        node.name = name
        node.lo = lo
        node.hi = hi
        node.id = _next_id
        _next_id += 1
        node.size = min(_SIZE_CAP, 1 + sum(c.size for c in children))
        node._hash = hash(key)
        _table[key] = node
        return node


# ---------------------------------------------------------------------------- constructors


def true() -> Formula:
    return _make(TRUE)


def false() -> Formula:
    return _make(FALSE)


def const(value: bool) -> Formula:
    return true() if value else false()


def ap(name: str) -> Formula:
    """An atomic proposition; any non-empty string (the printer quotes it when needed)."""
    if not isinstance(name, str) or not name:
        raise ValueError("an atomic proposition needs a non-empty name")
    return _make(AP, (), name)


def not_(f: Formula) -> Formula:
    return _make(NOT, (f,))


def _nary(op: str, fs: tuple[Formula, ...]) -> Formula:
    flat: list[Formula] = []
    for f in fs:
        if f.op == op:
            flat.extend(f.children)
        else:
            flat.append(f)
    if not flat:
        return true() if op == AND else false()
    if len(flat) == 1:
        return flat[0]
    return _make(op, tuple(flat))


def and_(*fs: Formula) -> Formula:
    """Conjunction, flattened (``a & (b & c)`` is the node ``&(a, b, c)``); order is kept."""
    return _nary(AND, fs)


def or_(*fs: Formula) -> Formula:
    """Disjunction, flattened; order is kept."""
    return _nary(OR, fs)


def xor(a: Formula, b: Formula) -> Formula:
    return _make(XOR, (a, b))


def implies(a: Formula, b: Formula) -> Formula:
    return _make(IMPLIES, (a, b))


def equiv(a: Formula, b: Formula) -> Formula:
    return _make(EQUIV, (a, b))


def next_(f: Formula) -> Formula:
    return _make(X, (f,))


def eventually(f: Formula) -> Formula:
    return _make(F, (f,))


def always(f: Formula) -> Formula:
    return _make(G, (f,))


def until(a: Formula, b: Formula) -> Formula:
    return _make(U, (a, b))


def release(a: Formula, b: Formula) -> Formula:
    return _make(R, (a, b))


def weak_until(a: Formula, b: Formula) -> Formula:
    return _make(W, (a, b))


def strong_release(a: Formula, b: Formula) -> Formula:
    return _make(M, (a, b))


def next_n(n: int, f: Formula) -> Formula:
    """``X[n] f`` (n >= 0)."""
    if n < 0:
        raise ValueError("X[n] needs n >= 0")
    return _make(XN, (f,), None, n)


def eventually_bounded(lo: int, hi: int | None, f: Formula) -> Formula:
    """``F[lo..hi] f``; ``hi=None`` is ``F[lo..]``."""
    if lo < 0 or (hi is not None and hi < lo):
        raise ValueError(f"bad bounds F[{lo}..{'' if hi is None else hi}]")
    return _make(FB, (f,), None, lo, hi)


def always_bounded(lo: int, hi: int | None, f: Formula) -> Formula:
    """``G[lo..hi] f``; ``hi=None`` is ``G[lo..]``."""
    if lo < 0 or (hi is not None and hi < lo):
        raise ValueError(f"bad bounds G[{lo}..{'' if hi is None else hi}]")
    return _make(GB, (f,), None, lo, hi)


_BINARY_CONSTRUCTORS = {
    IMPLIES: implies,
    EQUIV: equiv,
    XOR: xor,
    U: until,
    R: release,
    W: weak_until,
    M: strong_release,
}
_UNARY_CONSTRUCTORS = {NOT: not_, X: next_, F: eventually, G: always}


def rebuild(node: Formula, children: tuple[Formula, ...]) -> Formula:
    """The node of the same kind as ``node`` with new children (constructors re-flatten)."""
    op = node.op
    if op in (TRUE, FALSE, AP):
        return node
    if op == AND:
        return and_(*children)
    if op == OR:
        return or_(*children)
    if op in _UNARY_CONSTRUCTORS:
        return _UNARY_CONSTRUCTORS[op](children[0])
    if op in _BINARY_CONSTRUCTORS:
        return _BINARY_CONSTRUCTORS[op](children[0], children[1])
    if op == XN:
        assert node.lo is not None
        return next_n(node.lo, children[0])
    if op == FB:
        assert node.lo is not None
        return eventually_bounded(node.lo, node.hi, children[0])
    if op == GB:
        assert node.lo is not None
        return always_bounded(node.lo, node.hi, children[0])
    raise ValueError(f"unknown operator {op!r}")


@contextmanager
def gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector while building many nodes.

    Formulas are an acyclic DAG (reference counting frees them), but every full collection
    walks all live nodes; pausing it around bulk construction makes big rewrites several
    times faster. Nesting is fine; the previous state is restored.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def map_bottom_up(
    root: Formula, rewrite: Callable[[Formula, tuple[Formula, ...]], Formula]
) -> Formula:
    """Apply ``rewrite(node, new_children) -> Formula`` to every node, children first.

    Iterative (no recursion limit) and memoized over the DAG, so shared subformulas are
    rewritten once. ``rewrite`` receives the original node and its already-rewritten children.
    """
    done: dict[int, Formula] = {}
    with gc_paused():
        for node in root.subformulas():
            done[node.id] = rewrite(node, tuple(done[c.id] for c in node.children))
    return done[root.id]
