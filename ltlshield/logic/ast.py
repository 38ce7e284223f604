"""LTL formula AST: immutable, hash-consed nodes (equal formulas are the same object).

Hash-consing gives structural sharing for free, makes equality an identity test and hashing
O(1), so formulas with 10^5 nodes (or 10^5 nesting levels) are cheap and never recurse.
Build nodes only through the constructor functions below; they flatten n-ary ``&``/``|``.
The table of nodes holds them weakly: a formula nobody references any more is freed (its
parents hold their children, so a live formula keeps its whole DAG). Formulas pickle as a flat
list of constructor calls, so unpickling needs neither the parser nor Lark.

>>> from ltlshield.logic import ast
>>> f = ast.always(ast.implies(ast.ap("a"), ast.next_(ast.ap("b"))))
>>> str(f)
'G(a -> X b)'
>>> f is ast.always(ast.implies(ast.ap("a"), ast.next_(ast.ap("b"))))
True
>>> import pickle
>>> pickle.loads(pickle.dumps(f)) is f
True
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable, Iterable, Iterator

# The operator tags live in ``ops`` (shared with the printer); they are part of this module's
# vocabulary too (``ast.AND``), so they are re-exported here.
from ltlshield.jsoncheck import gc_paused  # one definition for the package (re-exported)
from ltlshield.logic.ops import (
    AND,
    AP,
    BINARY,
    EQUIV,
    FALSE,
    FB,
    GB,
    IMPLIES,
    NARY,
    NOT,
    OR,
    TEMPORAL,
    TRUE,
    UNARY,
    XN,
    XOR,
    F,
    G,
    M,
    R,
    U,
    W,
    X,
)
from ltlshield.logic.printer import to_spot

__all__ = [
    "AND",
    "AP",
    "BINARY",
    "EQUIV",
    "FALSE",
    "FB",
    "GB",
    "IMPLIES",
    "NARY",
    "NOT",
    "OR",
    "TEMPORAL",
    "TRUE",
    "UNARY",
    "XN",
    "XOR",
    "F",
    "Formula",
    "G",
    "M",
    "R",
    "U",
    "W",
    "X",
    "always",
    "always_bounded",
    "and_",
    "ap",
    "const",
    "equiv",
    "eventually",
    "eventually_bounded",
    "false",
    "gc_paused",
    "implies",
    "live_nodes",
    "map_bottom_up",
    "next_",
    "next_n",
    "not_",
    "or_",
    "postorder",
    "rebuild",
    "release",
    "strong_release",
    "true",
    "until",
    "weak_until",
    "xor",
]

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
        text = to_spot(self)
        if len(text) > 200:
            text = text[:200] + "..."
        return f"Formula({text!r})"

    def __str__(self) -> str:
        return to_spot(self)

    def __reduce__(self) -> tuple[object, ...]:
        """Pickle as the DAG's nodes in post-order, rebuilt by ``_make`` (no parser needed).

        Flat, so a formula nested 10^5 deep pickles without recursion; hash-consing makes the
        unpickled formula the very same object when it is still alive.
        """
        nodes = list(self.subformulas())
        index = {n.id: i for i, n in enumerate(nodes)}
        rows = tuple(
            (n.op, tuple(index[c.id] for c in n.children), n.name, n.lo, n.hi) for n in nodes
        )
        return (_from_rows, (rows,))

    def __copy__(self) -> Formula:
        return self

    def __deepcopy__(self, memo: dict[int, object]) -> Formula:
        return self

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


def _from_rows(
    rows: tuple[tuple[str, tuple[int, ...], str | None, int | None, int | None], ...],
) -> Formula:
    """Inverse of ``Formula.__reduce__``: rows ``(op, child rows, name, lo, hi)`` in post-order."""
    built: list[Formula] = []
    for op, kids, name, lo, hi in rows:
        built.append(_make(op, tuple(built[k] for k in kids), name, lo, hi))
    return built[-1]


# The unique node per key, held by a plain weak reference (no callback: creating one is cheap
# and freeing a node runs no Python code). A dropped formula is freed at once by reference
# counting; the dead entries it leaves are swept whenever the table has doubled since the last
# sweep, so the table stays within a constant factor of the live nodes (amortized O(1) per
# node). Keys name children by id, and ids are never reused, so a key never matches a node
# built from different children.
_table: dict[_Key, weakref.ref[Formula]] = {}
_table_get = _table.get  # bound once: _make is the hottest function of the logic layer
_lock = threading.Lock()
_next_id = 0
_sweep_at = 1 << 12  # sweep dead entries when the table grows past this size
_SIZE_CAP = 1 << 62


def _sweep() -> None:
    """Drop the entries of freed nodes (call with ``_lock`` held)."""
    global _sweep_at
    dead = [key for key, ref in _table.items() if ref() is None]
    for key in dead:
        del _table[key]
    _sweep_at = max(1 << 12, 2 * len(_table))


def live_nodes() -> int:
    """How many distinct formula nodes are alive (in the hash-cons table) right now.

    >>> from ltlshield.logic import ast
    >>> before = live_nodes()
    >>> f = ast.and_(ast.ap("fresh_1"), ast.ap("fresh_2"))
    >>> live_nodes() - before
    3
    >>> del f
    >>> live_nodes() - before
    0
    """
    with _lock:
        _sweep()
        return len(_table)


def _make(
    op: str,
    children: tuple[Formula, ...] = (),
    name: str | None = None,
    lo: int | None = None,
    hi: int | None = None,
) -> Formula:
    """Return the unique node for this key, creating it on first use."""
    global _next_id
    key: _Key = (op, tuple([c.id for c in children]), name, lo, hi)
    ref = _table_get(key)
    if ref is not None:
        node = ref()
        if node is not None:
            return node
    with _lock:
        ref = _table.get(key)
        if ref is not None:
            node = ref()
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
        node.size = min(_SIZE_CAP, 1 + sum([c.size for c in children]))
        node._hash = hash(key)
        _table[key] = weakref.ref(node)
        if len(_table) > _sweep_at:
            _sweep()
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
