"""Operator tags of LTL formulas, and the shape of a node that printers read.

The bottom of the logic layer: ``ast`` builds nodes tagged with these strings and ``printer``
prints anything shaped like ``Node``, so neither needs the other's module and ``str(f)`` does
not import the parser. Nullary: TRUE, FALSE, AP. Unary: NOT, X, F, G and the bounded XN, FB,
GB. Binary: IMPLIES, EQUIV, XOR, U, R, W, M. N-ary (>= 2 children): AND, OR.

>>> from ltlshield.logic.ops import UNARY, G
>>> G in UNARY
True
"""

from __future__ import annotations

from typing import Final, Protocol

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
    "G",
    "M",
    "Node",
    "R",
    "U",
    "W",
    "X",
]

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


class Node(Protocol):
    """What a printer or walker reads of a formula node (``ast.Formula`` is one)."""

    @property
    def op(self) -> str: ...

    @property
    def children(self) -> tuple[Node, ...]: ...

    @property
    def name(self) -> str | None: ...

    @property
    def lo(self) -> int | None: ...

    @property
    def hi(self) -> int | None: ...
