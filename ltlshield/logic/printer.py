"""Print formulas in Spot's syntax with minimal parentheses, so that ``parse(to_spot(f)) is f``.

Iterative (an explicit stack, no Python recursion): formulas may be nested 10^5 deep.
Style: ``!a``, ``X a``, ``G(a -> X[2] b)``, ``a U (b U c)``; constants print as true/false.
The printer reads only the ``ops.Node`` shape, so ``ast`` can use it for ``str(f)`` without a
cycle.
"""

from __future__ import annotations

import re

from ltlshield.logic import ops
from ltlshield.logic.ops import Node

# Binding strength, lowest first; the parser uses the same table (see grammars/ltl.lark).
PREC_IMPLIES = 1  # -> <-> (right associative)
PREC_OR = 2
PREC_XOR = 3  # left associative
PREC_AND = 4
PREC_UNTIL = 5  # U R W M (right associative)
PREC_UNARY = 6
PREC_ATOM = 7

_PLAIN_AP = re.compile(r"[a-zA-EH-WYZ_.][a-zA-Z0-9_.]*|[FGX][0-9][a-zA-Z0-9_.]*")
# Plain-looking names that Spot's lexer reads as something else.
_KEYWORDS = frozenset({"U", "R", "V", "W", "M", "xor"})

_BINARY_TEXT = {
    ops.IMPLIES: " -> ",
    ops.EQUIV: " <-> ",
    ops.XOR: " xor ",
    ops.U: " U ",
    ops.R: " R ",
    ops.W: " W ",
    ops.M: " M ",
}
_PREC = {
    ops.IMPLIES: PREC_IMPLIES,
    ops.EQUIV: PREC_IMPLIES,
    ops.OR: PREC_OR,
    ops.XOR: PREC_XOR,
    ops.AND: PREC_AND,
    ops.U: PREC_UNTIL,
    ops.R: PREC_UNTIL,
    ops.W: PREC_UNTIL,
    ops.M: PREC_UNTIL,
}


def quote_ap(name: str) -> str:
    """The proposition as Spot must read it: bare if Spot's lexer takes it whole, else quoted.

    Examples
    --------
    >>> [quote_ap(n) for n in ("bomb", "x1", "a b", "U", "true")]
    ['bomb', 'x1', '"a b"', '"U"', '"true"']
    """
    if (
        _PLAIN_AP.fullmatch(name)
        and name not in _KEYWORDS
        and name.lower() not in ("true", "false")
    ):
        return name
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def precedence(f: Node) -> int:
    """How tightly the printed form of ``f`` binds (atoms highest)."""
    if f.op in (ops.TRUE, ops.FALSE, ops.AP):
        return PREC_ATOM
    return _PREC.get(f.op, PREC_UNARY)


def _prefix(f: Node) -> str:
    op = f.op
    if op == ops.NOT:
        return "!"
    if op == ops.XN:
        return f"X[{f.lo}]"
    if op == ops.FB:
        return f"F[{f.lo}..{'' if f.hi is None else f.hi}]"
    if op == ops.GB:
        return f"G[{f.lo}..{'' if f.hi is None else f.hi}]"
    return op  # X F G


def to_spot(f: Node) -> str:
    """The formula in Spot syntax with the fewest parentheses that keep its structure.

    ``parse_formula(to_spot(f)) is f`` for every formula; propositions that Spot would read as
    something else are double-quoted (``quote_ap``).

    Examples
    --------
    >>> from ltlshield.logic import ast
    >>> to_spot(ast.until(ast.ap("a b"), ast.and_(ast.ap("c"), ast.next_n(2, ast.ap("d")))))
    '"a b" U (c & X[2] d)'
    """
    out: list[str] = []
    # Work items: a Node to print (with "parenthesize?" flag) or a literal string.
    stack: list[tuple[Node, bool] | str] = [(f, False)]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            out.append(item)
            continue
        node, paren = item
        if paren:
            out.append("(")
            stack.append(")")
        op = node.op
        if op == ops.TRUE:
            out.append("true")
        elif op == ops.FALSE:
            out.append("false")
        elif op == ops.AP:
            assert node.name is not None
            out.append(quote_ap(node.name))
        elif op in ops.UNARY:
            child = node.children[0]
            wrap = precedence(child) < PREC_UNARY
            text = _prefix(node)
            if op != ops.NOT and not wrap:
                text += " "
            out.append(text)
            stack.append((child, wrap))
        elif op in (ops.AND, ops.OR):
            prec = _PREC[op]
            sep = " & " if op == ops.AND else " | "
            for i in range(len(node.children) - 1, -1, -1):
                child = node.children[i]
                stack.append((child, precedence(child) <= prec))
                if i:
                    stack.append(sep)
        else:
            prec = _PREC[op]
            left, right = node.children
            if op == ops.XOR:  # left associative
                wrap_left, wrap_right = precedence(left) < prec, precedence(right) <= prec
            else:  # right associative
                wrap_left, wrap_right = precedence(left) <= prec, precedence(right) < prec
            stack.append((right, wrap_right))
            stack.append(_BINARY_TEXT[op])
            stack.append((left, wrap_left))
    return "".join(out)
