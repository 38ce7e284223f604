"""Spot-syntax LTL parser (Lark LALR, grammar ``ltlshield/grammars/ltl.lark``) and spec files.

The AST is built during the parse by an inline transformer: no parse tree and no Python
recursion, so 10^5-deep nesting and multi-megabyte formulas work. Every failure is a
``SpecSyntaxError``/``SpecError`` whose message has ``source:line:col``, the line and a caret.
"""

from __future__ import annotations

import functools
import importlib.resources
import os
import threading
from pathlib import Path

from lark import Lark
from lark.exceptions import UnexpectedInput

from ltlshield.errors import SpecError, SpecSyntaxError
from ltlshield.logic.ast import Formula, gc_paused
from ltlshield.logic.builder import OPERATOR_WORDS, RESERVED_NAMES, Builder
from ltlshield.logic.spec import Spec, build_spec
from ltlshield.logic.syntax_errors import syntax_error

__all__ = [
    "OPERATOR_WORDS",
    "RESERVED_NAMES",
    "grammar_text",
    "load_spec",
    "load_spec_or_formula",
    "parse_formula",
    "parse_spec",
]


@functools.cache
def grammar_text() -> str:
    """The grammar shipped inside the package (identical to the top-level grammars/ltl.lark)."""
    return (importlib.resources.files("ltlshield") / "grammars" / "ltl.lark").read_text("utf-8")


_lock = threading.Lock()  # the builder holds per-parse state: one parse at a time


@functools.cache
def _parser(start: str) -> tuple[Lark, Builder]:
    """One LALR parser per start symbol (separate tables give exact 'expected' sets).

    The tables come from a per-user JSON cache when a safe one exists (``grammar_cache``:
    never a pickle), else they are built (~0.1 s) and cached.
    """
    from ltlshield.logic.grammar_cache import cached_lark

    builder = Builder()
    runtime = {"transformer": builder, "lexer_callbacks": {"AP": builder.check_word}}

    def build() -> Lark:
        return Lark(
            grammar_text(),
            parser="lalr",
            lexer="contextual",
            start=start,
            maybe_placeholders=False,
            cache=False,
            **runtime,
        )

    return cached_lark(grammar_text(), start, runtime, build), builder


def _run(text: str, source: str, start: str, what: str) -> object:
    lark, builder = _parser(start)
    with _lock, gc_paused():
        builder.reset(source, text)
        try:
            return lark.parse(text)
        except UnexpectedInput as err:
            raise syntax_error(err, source, text, what) from None
        except RecursionError:  # pragma: no cover - the parse is iterative; belt and braces
            raise SpecSyntaxError(f"{source}: formula nested too deeply") from None
        finally:
            builder.reset("", "")


def parse_formula(text: str, source: str = "<formula>") -> Formula:
    """Parse one formula in Spot's syntax (docs/spec-language.md).

    Parameters
    ----------
    text : str
        The formula: Spot's operators (``!``, ``&``, ``->``, ``X``, ``F``, ``G``, ``U``, ``W``,
        ``R``, ``M``, ``[]``, ``<>``, ...) and the bounded ``X[n]``, ``F[a..b]``, ``G[a..b]``.
    source : str
        The name used in error messages (a file name, or ``<formula>``).

    Returns
    -------
    Formula
        The hash-consed formula: equal formulas are the same object.

    Raises
    ------
    SpecSyntaxError
        (a ``ValueError``) with ``source:line:col``, the text with a caret and what was expected.

    Examples
    --------
    >>> f = parse_formula("[](bomb -> X !bomb)")
    >>> str(f)
    'G(bomb -> X !bomb)'
    >>> f is parse_formula("G (bomb -> X(!bomb))")
    True
    >>> parse_formula("G (a &")
    Traceback (most recent call last):
    ...
    ltlshield.errors.SpecSyntaxError: <formula>:1:7: unexpected end of input; expected a formula
    ...
    """
    result = _run(text, source, "start", "formula")
    assert isinstance(result, Formula)
    return result


def parse_spec(text: str, source: str = "<spec>") -> Spec:
    """Parse a spec file's text: declarations, macros and ``safety`` lines (docs/spec-language.md).

    Returns
    -------
    Spec
        The declared propositions, the macros, the named safety lines and their conjunction.

    Raises
    ------
    SpecSyntaxError
        When the text does not parse (``source:line:col`` and a caret).
    SpecError
        For a spec that parses but is refused (undeclared names, macro cycles, bad bounds).

    Examples
    --------
    >>> spec = parse_spec("state bomb\\naction stay\\nsafety s: G(bomb -> !stay)\\n")
    >>> spec.state_props, spec.action_props, str(spec.formula)
    (('bomb',), ('stay',), 'G(bomb -> !stay)')
    """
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
    """Read and parse a spec file (decoded as UTF-8; anything else is refused).

    Raises
    ------
    SpecError
        When the file cannot be read or is not UTF-8 (also ``SpecSyntaxError`` as ``parse_spec``).

    Examples
    --------
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = os.path.join(d, "walls.ltl")
    ...     _ = open(path, "w").write("state wall\\nsafety walls: G !wall\\n")
    ...     print(load_spec(path).formula)
    G !wall
    """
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
        if os.path.isdir(arg):  # a mistyped path, not a one-proposition formula
            raise SpecError(
                f"{arg}: is a directory, not a spec file (for a proposition of that name, "
                f"quote it: '\"{arg}\"')"
            )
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
