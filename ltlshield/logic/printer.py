"""Print formulas in Spot's syntax with minimal parentheses, so that ``parse(to_spot(f)) is f``.

Iterative (an explicit stack, no Python recursion): formulas may be nested 10^5 deep.
Style: ``!a``, ``X a``, ``G(a -> X[2] b)``, ``a U (b U c)``; constants print as true/false.
"""

from __future__ import annotations

import re

from ltlshield.logic import ast
from ltlshield.logic.ast import Formula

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
    ast.IMPLIES: " -> ",
    ast.EQUIV: " <-> ",
    ast.XOR: " xor ",
    ast.U: " U ",
    ast.R: " R ",
    ast.W: " W ",
    ast.M: " M ",
}
_PREC = {
    ast.IMPLIES: PREC_IMPLIES,
    ast.EQUIV: PREC_IMPLIES,
    ast.OR: PREC_OR,
    ast.XOR: PREC_XOR,
    ast.AND: PREC_AND,
    ast.U: PREC_UNTIL,
    ast.R: PREC_UNTIL,
    ast.W: PREC_UNTIL,
    ast.M: PREC_UNTIL,
}


def quote_ap(name: str) -> str:
    """The proposition as Spot must read it: bare if Spot's lexer takes it whole, else quoted."""
    if (
        _PLAIN_AP.fullmatch(name)
        and name not in _KEYWORDS
        and name.lower() not in ("true", "false")
    ):
        return name
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def precedence(f: Formula) -> int:
    """How tightly the printed form of ``f`` binds (atoms highest)."""
    if f.op in (ast.TRUE, ast.FALSE, ast.AP):
        return PREC_ATOM
    return _PREC.get(f.op, PREC_UNARY)


def _prefix(f: Formula) -> str:
    op = f.op
    if op == ast.NOT:
        return "!"
    if op == ast.XN:
        return f"X[{f.lo}]"
    if op == ast.FB:
        return f"F[{f.lo}..{'' if f.hi is None else f.hi}]"
    if op == ast.GB:
        return f"G[{f.lo}..{'' if f.hi is None else f.hi}]"
    return op  # X F G


def to_spot(f: Formula) -> str:
    """The formula in Spot syntax with the fewest parentheses that keep its structure."""
    out: list[str] = []
    # Work items: a Formula to print (with "parenthesize?" flag) or a literal string.
    stack: list[tuple[Formula, bool] | str] = [(f, False)]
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
        if op == ast.TRUE:
            out.append("true")
        elif op == ast.FALSE:
            out.append("false")
        elif op == ast.AP:
            assert node.name is not None
            out.append(quote_ap(node.name))
        elif op in ast.UNARY:
            child = node.children[0]
            wrap = precedence(child) < PREC_UNARY
            text = _prefix(node)
            if op != ast.NOT and not wrap:
                text += " "
            out.append(text)
            stack.append((child, wrap))
        elif op in (ast.AND, ast.OR):
            prec = _PREC[op]
            sep = " & " if op == ast.AND else " | "
            for i in range(len(node.children) - 1, -1, -1):
                child = node.children[i]
                stack.append((child, precedence(child) <= prec))
                if i:
                    stack.append(sep)
        else:
            prec = _PREC[op]
            left, right = node.children
            if op == ast.XOR:  # left associative
                wrap_left, wrap_right = precedence(left) < prec, precedence(right) <= prec
            else:  # right associative
                wrap_left, wrap_right = precedence(left) <= prec, precedence(right) < prec
            stack.append((right, wrap_right))
            stack.append(_BINARY_TEXT[op])
            stack.append((left, wrap_left))
    return "".join(out)
