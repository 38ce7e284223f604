"""Lark's parse exceptions turned into SpecSyntaxError messages a user can act on:
``source:line:col``, what was found, what was expected (in words), the line and a caret.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from lark import Token
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from ltlshield.errors import SpecSyntaxError
from ltlshield.logic.diagnostics import located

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
    "RANKED": "a statement (state, action, define, safety)",
    "$END": "end of input",
}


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


def syntax_error(err: UnexpectedInput, source: str, text: str, what: str) -> SpecSyntaxError:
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
