"""The inline Lark transformer that builds Formula nodes and spec statements during the parse.

Callbacks run as the LALR parser reduces, so no parse tree is built and nothing recurses.
Pending n-ary ``&``/``|`` are kept as ``_Junction`` trees and flattened once, so deeply
right-nested conjunctions stay linear.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from lark import Token, Transformer

from ltlshield.errors import SpecError, SpecSyntaxError, UserError
from ltlshield.logic import ast
from ltlshield.logic.ast import Formula
from ltlshield.logic.bounded import MAX_BOUND, check_bound
from ltlshield.logic.diagnostics import located
from ltlshield.logic.spec import SPEC_KEYWORDS, Name, Statement

OPERATOR_WORDS = frozenset({"U", "R", "V", "W", "M", "xor"})
"""Plain words that are operators in Spot's syntax, never propositions (quote them)."""
RESERVED_NAMES = OPERATOR_WORDS | SPEC_KEYWORDS
"""Words refused as declared names, macro names or unquoted propositions in spec files."""


class _Junction:
    """A pending n-ary & or | built during the parse: kept as a tree of parts and flattened
    once when something consumes it, so ``a & (b & (c & ...))`` 10^5 deep stays linear."""

    __slots__ = ("op", "parts")

    def __init__(self, op: str, parts: list[Node]) -> None:
        self.op, self.parts = op, parts

    @staticmethod
    def of(op: str, children: list[Node]) -> _Junction:
        # Children of the other junction kind are finished now (each is finished once).
        parts: list[Node] = [
            c if isinstance(c, Formula) or c.op == op else c.finish() for c in children
        ]
        return _Junction(op, parts)

    def finish(self) -> Formula:
        """The flattened Formula (iterative; order of operands kept)."""
        flat: list[Formula] = []
        stack: list[Node] = [self]
        while stack:
            node = stack.pop()
            if isinstance(node, Formula):
                flat.append(node)
            else:
                stack.extend(reversed(node.parts))
        return ast.and_(*flat) if self.op == ast.AND else ast.or_(*flat)


Node = Formula | _Junction


def _f(node: object) -> Formula:
    """The Formula of a parse value (finishing a pending junction)."""
    if isinstance(node, _Junction):
        return node.finish()
    assert isinstance(node, Formula)
    return node


class Builder(Transformer[Token, object]):
    """Inline transformer: builds Formula nodes (and spec statements) as rules are reduced."""

    def __init__(self) -> None:
        super().__init__()
        self.source = "<formula>"
        self.text = ""
        self.occurrences: list[Name] = []  # propositions seen since the last statement

    def reset(self, source: str, text: str) -> None:
        self.source, self.text, self.occurrences = source, text, []

    def _error(self, tok: Token, message: str, cls: type[UserError] = SpecSyntaxError) -> UserError:
        line, col = tok.line or 1, tok.column or 1
        return cls(located(self.source, self.text, line, col, message))

    def check_word(self, tok: Token) -> Token:
        """Lexer callback on plain names: an operator word where a formula is expected
        (the contextual lexer read it as a name) is an error, reported at once."""
        name = str(tok)
        if name in OPERATOR_WORDS:
            raise self._error(
                tok,
                f"{name!r} is an operator, not a proposition or name "
                f'(quote it, "{name}", to use it as one)',
            )
        return tok

    # ------------------------------------------------------------------ atoms
    def ap(self, children: list[Token]) -> Formula:
        (tok,) = children
        name = str(tok)
        low = name.lower()
        if low == "true":
            return ast.true()
        if low == "false":
            return ast.false()
        self.occurrences.append(Name(name, tok.line or 1, tok.column or 1, False))
        return ast.ap(name)

    def qap(self, children: list[Token]) -> Formula:
        (tok,) = children
        name = re.sub(r"\\(.)", r"\1", str(tok)[1:-1], flags=re.DOTALL)
        if not name:
            raise self._error(tok, 'empty proposition name ""', SpecError)
        self.occurrences.append(Name(name, tok.line or 1, tok.column or 1, True))
        return ast.ap(name)

    def true(self, children: list[object]) -> Formula:
        return ast.true()

    def false(self, children: list[object]) -> Formula:
        return ast.false()

    # ------------------------------------------------------------------ operators
    def not_(self, c: list[Node]) -> Formula:
        return ast.not_(_f(c[0]))

    def next_(self, c: list[Node]) -> Formula:
        return ast.next_(_f(c[0]))

    def eventually(self, c: list[Node]) -> Formula:
        return ast.eventually(_f(c[0]))

    def always(self, c: list[Node]) -> Formula:
        return ast.always(_f(c[0]))

    def and_(self, c: list[Node]) -> Node:
        return c[0] if len(c) == 1 else _Junction.of(ast.AND, c)

    def or_(self, c: list[Node]) -> Node:
        return c[0] if len(c) == 1 else _Junction.of(ast.OR, c)

    def xor(self, c: list[Node]) -> Formula:
        return ast.xor(_f(c[0]), _f(c[1]))

    def implies(self, c: list[Node]) -> Formula:
        return ast.implies(_f(c[0]), _f(c[1]))

    def equiv(self, c: list[Node]) -> Formula:
        return ast.equiv(_f(c[0]), _f(c[1]))

    def until(self, c: list[Node]) -> Formula:
        return ast.until(_f(c[0]), _f(c[1]))

    def release(self, c: list[Node]) -> Formula:
        return ast.release(_f(c[0]), _f(c[1]))

    def weak_until(self, c: list[Node]) -> Formula:
        return ast.weak_until(_f(c[0]), _f(c[1]))

    def strong_release(self, c: list[Node]) -> Formula:
        return ast.strong_release(_f(c[0]), _f(c[1]))

    # ------------------------------------------------------------------ bounded operators
    def _bound(
        self, opener: Token, kind: str, lo_tok: Token, hi_tok: Token | None
    ) -> tuple[int, int | None]:
        def number(tok: Token) -> int:
            digits = str(tok).lstrip("0") or "0"
            if len(digits) > 18:  # no int() of huge digit strings (Python refuses > 4300)
                shown = digits if len(digits) <= 30 else f"{digits[:12]}...({len(digits)} digits)"
                raise self._error(
                    opener, f"{kind}[...]: bound {shown} is above the limit {MAX_BOUND}", SpecError
                )
            return int(digits)

        lo = number(lo_tok)
        hi = None if hi_tok is None else number(hi_tok)
        problem = check_bound(kind, lo, hi)
        if problem is not None:
            raise self._error(opener, problem, SpecError)
        return lo, hi

    def next_n(self, c: list[object]) -> Formula:
        opener, num, f = c
        assert isinstance(opener, Token) and isinstance(num, Token)
        lo, _ = self._bound(opener, "X", num, None)
        return ast.next_n(lo, _f(f))

    def _ranged(self, c: list[object], kind: str, bounded: bool) -> tuple[int, int | None, Formula]:
        opener, lo_tok = c[0], c[1]
        hi_tok = c[2] if bounded else None
        assert isinstance(opener, Token) and isinstance(lo_tok, Token)
        assert hi_tok is None or isinstance(hi_tok, Token)
        lo, hi = self._bound(opener, kind, lo_tok, hi_tok)
        return lo, hi, _f(c[-1])

    def f_bounded(self, c: list[object]) -> Formula:
        return ast.eventually_bounded(*self._ranged(c, "F", True))

    def f_from(self, c: list[object]) -> Formula:
        return ast.eventually_bounded(*self._ranged(c, "F", False))

    def g_bounded(self, c: list[object]) -> Formula:
        return ast.always_bounded(*self._ranged(c, "G", True))

    def g_from(self, c: list[object]) -> Formula:
        return ast.always_bounded(*self._ranged(c, "G", False))

    def start(self, c: list[Node]) -> Formula:
        return _f(c[0])

    # ------------------------------------------------------------------ spec files
    def name(self, children: list[Token]) -> Name:
        (tok,) = children
        text = str(tok)
        quoted = tok.type == "QAP"
        if quoted:
            text = re.sub(r"\\(.)", r"\1", text[1:-1], flags=re.DOTALL)
        if not quoted and (text in RESERVED_NAMES or text.lower() in ("true", "false")):
            raise self._error(
                tok, f"{text!r} is a reserved word and cannot be used as a name", SpecError
            )
        if not text:
            raise self._error(tok, 'empty name ""', SpecError)
        return Name(text, tok.line or 1, tok.column or 1, quoted)

    def _statement(
        self,
        kind: str,
        keyword: Token,
        names: Iterable[Name],
        formula: Formula | None,
        priority: int | None = None,
    ) -> Statement:
        occurrences = tuple(self.occurrences)
        self.occurrences = []
        line, column = keyword.line or 1, keyword.column or 1
        return Statement(kind, line, column, tuple(names), formula, occurrences, priority)

    def _priority(self, keyword: Token) -> int:
        """The N of ``safety[N]``: a priority >= 1 (1 is the most important)."""
        number = int(str(keyword).split("[", 1)[1].rstrip("] \t"))
        if number < 1:
            message = f"priorities start at 1 (the most important), got {number}"
            raise self._error(keyword, message, SpecError)
        return number

    def state_decl(self, c: list[object]) -> Statement:
        return self._statement("state", c[0], c[1:], None)  # type: ignore[arg-type]

    def action_decl(self, c: list[object]) -> Statement:
        return self._statement("action", c[0], c[1:], None)  # type: ignore[arg-type]

    def define(self, c: list[object]) -> Statement:
        return self._statement("define", c[0], [c[1]], _f(c[2]))  # type: ignore[arg-type, list-item]

    def safety_named(self, c: list[object]) -> Statement:
        return self._statement("safety", c[0], [c[1]], _f(c[2]))  # type: ignore[arg-type, list-item]

    def safety(self, c: list[object]) -> Statement:
        return self._statement("safety", c[0], [], _f(c[1]))  # type: ignore[arg-type]

    def safety_ranked_named(self, c: list[object]) -> Statement:
        rank = self._priority(c[0])  # type: ignore[arg-type]
        return self._statement("safety", c[0], [c[1]], _f(c[2]), rank)  # type: ignore[arg-type, list-item]

    def safety_ranked(self, c: list[object]) -> Statement:
        rank = self._priority(c[0])  # type: ignore[arg-type]
        return self._statement("safety", c[0], [], _f(c[1]), rank)  # type: ignore[arg-type]

    def spec(self, c: list[Statement]) -> tuple[Statement, ...]:
        return tuple(c)
