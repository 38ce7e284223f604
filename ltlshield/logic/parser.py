"""Spot-syntax LTL parser (Lark LALR, grammar ``ltlshield/grammars/ltl.lark``) and spec files.

The AST is built during the parse by an inline transformer: no parse tree and no Python
recursion, so 10^5-deep nesting and multi-megabyte formulas work. Every failure is a
``SpecSyntaxError``/``SpecError`` whose message has ``source:line:col``, the line and a caret.
"""

from __future__ import annotations

import functools
import importlib.resources
import os
import re
import threading
from collections.abc import Iterable
from pathlib import Path

from lark import Lark, Token, Transformer
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from ltlshield.errors import SpecError, SpecSyntaxError, UserError
from ltlshield.logic import ast
from ltlshield.logic.ast import Formula
from ltlshield.logic.bounded import check_bound
from ltlshield.logic.diagnostics import located
from ltlshield.logic.spec import SPEC_KEYWORDS, Name, Spec, Statement, build_spec

OPERATOR_WORDS = frozenset({"U", "R", "V", "W", "M", "xor"})
"""Plain words that are operators in Spot's syntax, never propositions (quote them)."""
RESERVED_NAMES = OPERATOR_WORDS | SPEC_KEYWORDS
"""Words refused as declared names, macro names or unquoted propositions in spec files."""

_WORD_HINTS = {
    "and": "&",
    "or": "|",
    "not": "!",
    "implies": "->",
    "iff": "<->",
    "until": "U",
    "release": "R",
    "next": "X",
    "always": "G",
    "globally": "G",
    "eventually": "F",
    "finally": "F",
}
_OPERAND = "a formula"
_BINARY = "a binary operator"
_EXPECTED_TEXT = {
    "AP": _OPERAND,
    "QAP": _OPERAND,
    "_TRUE": _OPERAND,
    "_FALSE": _OPERAND,
    "_NOT": _OPERAND,
    "_X": _OPERAND,
    "_F": _OPERAND,
    "_G": _OPERAND,
    "XOPEN": _OPERAND,
    "FOPEN": _OPERAND,
    "GOPEN": _OPERAND,
    "_LPAR": _OPERAND,
    "_AND": _BINARY,
    "_OR": _BINARY,
    "_XOR": _BINARY,
    "_IMPLIES": _BINARY,
    "_EQUIV": _BINARY,
    "_U": _BINARY,
    "_R": _BINARY,
    "_W": _BINARY,
    "_M": _BINARY,
    "_RPAR": "')'",
    "_RSQB": "']'",
    "NUMBER": "a number",
    "_SEP": "'..'",
    "_INF": "'..'",
    "COLON": "':'",
    "EQUAL": "'='",
    "COMMA": "','",
    "STATE": "a statement (state, action, define, safety)",
    "ACTION": "a statement (state, action, define, safety)",
    "DEFINE": "a statement (state, action, define, safety)",
    "SAFETY": "a statement (state, action, define, safety)",
    "$END": "end of input",
}


@functools.cache
def grammar_text() -> str:
    """The grammar shipped inside the package (identical to the top-level grammars/ltl.lark)."""
    return (importlib.resources.files("ltlshield") / "grammars" / "ltl.lark").read_text("utf-8")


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


class _Builder(Transformer[Token, object]):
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
            # Guard int() against huge digit strings (Python refuses > 4300 digits).
            return int(digits) if len(digits) <= 18 else 10**18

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
        self, kind: str, keyword: Token, names: Iterable[Name], formula: Formula | None
    ) -> Statement:
        occurrences = tuple(self.occurrences)
        self.occurrences = []
        return Statement(
            kind, keyword.line or 1, keyword.column or 1, tuple(names), formula, occurrences
        )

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

    def spec(self, c: list[Statement]) -> tuple[Statement, ...]:
        return tuple(c)


_lock = threading.Lock()


@functools.cache
def _parser(start: str) -> tuple[Lark, _Builder]:
    """One LALR parser per start symbol (separate tables give exact 'expected' sets)."""
    builder = _Builder()
    lark = Lark(
        grammar_text(),
        parser="lalr",
        lexer="contextual",
        start=start,
        transformer=builder,
        lexer_callbacks={"AP": builder.check_word},
        maybe_placeholders=False,
    )
    return lark, builder


def _describe_expected(expected: Iterable[str]) -> str:
    texts: list[str] = []
    for name in sorted(expected):
        text = _EXPECTED_TEXT.get(name, name.lower())
        if text not in texts:
            texts.append(text)
    order = [_OPERAND, _BINARY]
    texts.sort(key=lambda t: (order.index(t) if t in order else 2, t == "end of input"))
    if not texts:
        return "nothing"
    return texts[0] if len(texts) == 1 else ", ".join(texts[:-1]) + " or " + texts[-1]


def _describe_token(tok: Token) -> str:
    if tok.type == "$END":
        return "end of input"
    value = str(tok)
    if len(value) > 30:
        value = value[:30] + "..."
    if tok.type == "AP":
        return f"proposition {value!r}"
    return repr(value)


def _syntax_error(err: UnexpectedInput, source: str, text: str, what: str) -> SpecSyntaxError:
    if isinstance(err, UnexpectedToken):
        tok = err.token
        expected_names = _accepted(err) or set(err.expected)
        expected = _describe_expected(expected_names)
        if tok.type == "$END":
            if not text.strip() or all(
                line.lstrip().startswith("#") or not line.strip() for line in text.splitlines()
            ):
                message = f"empty {what}: expected {expected}"
                return SpecSyntaxError(located(source, text, 1, 1, message))
            message = f"unexpected end of input; expected {expected}"
        elif expected_names <= {"AP", "QAP"}:
            message = f"unexpected {_describe_token(tok)}; expected a name"
            word = re.match(r"[A-Za-z0-9_.]+", text[tok.start_pos or 0 :])
            if tok.type in ("_F", "_G", "_X") and word is not None:
                w = word.group()
                message += (
                    " (a plain name cannot start with F, G or X followed by a letter: Spot reads "
                    f'{w} as {w[0]} {w[1:]}; quote it: "{w}")'
                )
        else:
            message = f"unexpected {_describe_token(tok)}; expected {expected}"
            hint = _WORD_HINTS.get(str(tok).lower()) if tok.type == "AP" else None
            if hint is not None:
                message += f" (Spot writes {str(tok)!r} as {hint!r})"
        line, col = (tok.line or 1), (tok.column or 1)
        if tok.type == "$END":
            line, col = _end_position(text)
        return SpecSyntaxError(located(source, text, line, col, message))
    if isinstance(err, UnexpectedCharacters):
        at = err.pos_in_stream or 0
        char = text[at] if at < len(text) else ""
        message = f"unexpected character {char!r}"
        if char == '"':
            message = "unterminated quoted proposition (missing closing '\"')"
        else:
            allowed = _accepted(err)
            if allowed:
                message += f"; expected {_describe_expected(allowed)}"
        return SpecSyntaxError(located(source, text, err.line, err.column, message))
    if isinstance(err, UnexpectedEOF):
        line, col = _end_position(text)
        message = f"unexpected end of input; expected {_describe_expected(err.expected)}"
        return SpecSyntaxError(located(source, text, line, col, message))
    return SpecSyntaxError(f"{source}: {err}")  # pragma: no cover - lark has no other kinds


def _accepted(err: UnexpectedInput) -> set[str]:
    """The terminals the parser would accept where the lexer failed (exact, via lark's
    interactive parser; falls back to what the contextual lexer tried)."""
    interactive = getattr(err, "interactive_parser", None)
    if interactive is not None:
        try:
            return set(interactive.accepts())
        except Exception:  # pragma: no cover - defensive: keep the lexer's guess
            pass
    return set(getattr(err, "allowed", None) or ())


def _end_position(text: str) -> tuple[int, int]:
    stripped = text.rstrip()
    line = stripped.count("\n") + 1
    last = stripped.rfind("\n")
    return line, len(stripped) - last


def _run(text: str, source: str, start: str, what: str) -> object:
    lark, builder = _parser(start)
    with _lock:
        builder.reset(source, text)
        try:
            return lark.parse(text)
        except UnexpectedInput as err:
            raise _syntax_error(err, source, text, what) from None
        except RecursionError:  # pragma: no cover - the parse is iterative; belt and braces
            raise SpecSyntaxError(f"{source}: formula nested too deeply") from None
        finally:
            builder.reset("", "")


def parse_formula(text: str, source: str = "<formula>") -> Formula:
    """Parse one formula in Spot's syntax (see docs/spec-language.md)."""
    result = _run(text, source, "start", "formula")
    assert isinstance(result, Formula)
    return result


def parse_spec(text: str, source: str = "<spec>") -> Spec:
    """Parse a spec file's text: declarations, macros, safety lines (docs/spec-language.md)."""
    statements = _run(text, source, "spec", "spec")
    assert isinstance(statements, tuple)
    return build_spec(source, text, statements)


def decode_spec_bytes(data: bytes, source: str) -> str:
    """UTF-8 text of a spec file; a clear SpecError (with line:col) for bytes that are not UTF-8."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        before = data[: err.start]
        line = before.count(b"\n") + 1
        col = err.start - (before.rfind(b"\n") + 1) + 1
        raise SpecError(
            f"{source}:{line}:{col}: not UTF-8 text (byte 0x{data[err.start]:02x} at offset "
            f"{err.start}); save the spec file as UTF-8"
        ) from None


def load_spec(path: str | os.PathLike[str]) -> Spec:
    """Read and parse a spec file (bytes are decoded as UTF-8; anything else is refused)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as err:
        raise SpecError(f"{p}: cannot read the spec file: {err.strerror or err}") from None
    return parse_spec(decode_spec_bytes(data, str(p)), source=str(p))


def load_spec_or_formula(arg: str) -> Spec:
    """A path to an existing file is a spec file; otherwise ``arg`` is parsed as one formula."""
    if "\n" not in arg and len(arg) < 4096:
        if os.path.isfile(arg):
            return load_spec(arg)
        if arg.endswith(".ltl"):
            raise SpecError(f"{arg}: no such spec file")
    formula = parse_formula(arg, source="<formula>")
    return Spec(
        source="<formula>",
        state_props=(),
        action_props=(),
        defines=(),
        safety=(("", formula),),
        formula=formula,
    )
