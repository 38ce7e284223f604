"""Spec files: declared propositions, macros (``define``) and the ``safety`` lines.

Lines of one priority are conjoined; ``safety[N]`` lines give priority N (1 first, plain
``safety`` lines are priority 1), which ``Spec.levels`` groups for lexicographic shields.

``build_spec`` turns the parsed statements into a ``Spec``: it expands macros (defined before
use, no self-reference or cycles), and, when the file declares propositions, refuses any
undeclared one with the closest declared name as a suggestion.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

from ltlshield.errors import SpecError
from ltlshield.logic import ast
from ltlshield.logic.ast import Formula
from ltlshield.logic.diagnostics import located

SPEC_KEYWORDS = frozenset({"state", "action", "define", "safety"})


@dataclass(frozen=True, slots=True)
class Spec:
    """A parsed specification; ``formula`` is the conjunction of the safety lines, macros expanded.

    ``state_props``/``action_props`` are empty when the file declares none (then any
    proposition is accepted). Unnamed safety lines have the name ``""``. Build it with
    ``parser.parse_spec`` or ``parser.load_spec``.

    Examples
    --------
    >>> from ltlshield.logic.parser import parse_spec
    >>> spec = parse_spec("state bomb\\naction stay, go\\ndefine twice = bomb & X bomb\\n"
    ...                   "safety b: G !twice\\nsafety G(bomb -> !stay)\\n")
    >>> [(name, str(f)) for name, f in spec.safety]
    [('b', 'G !(bomb & X bomb)'), ('', 'G(bomb -> !stay)')]
    >>> str(spec.formula)
    'G !(bomb & X bomb) & G(bomb -> !stay)'
    """

    source: str
    state_props: tuple[str, ...]
    action_props: tuple[str, ...]
    defines: tuple[tuple[str, Formula], ...]
    safety: tuple[tuple[str, Formula], ...]
    formula: Formula
    priorities: tuple[int, ...] = ()  # per safety line (``safety[N]``); () or all 1: one level

    @property
    def declared(self) -> frozenset[str]:
        """All declared propositions (state and action)."""
        return frozenset(self.state_props) | frozenset(self.action_props)

    @property
    def levels(self) -> tuple[Level, ...]:
        """The priority levels, most important first: the lines of one priority conjoined. A
        plain ``safety`` line has priority 1, so a spec without ``safety[N]`` lines (or with
        priority 1 only) has one level whose formula is ``formula``."""
        ranks = self.priorities or (1,) * len(self.safety)
        out = []
        for rank in sorted(set(ranks)):
            lines = [line for line, r in zip(self.safety, ranks, strict=True) if r == rank]
            out.append(Level(rank, tuple(n for n, _ in lines), ast.and_(*(f for _, f in lines))))
        return tuple(out)


@dataclass(frozen=True, slots=True)
class Level:
    """One priority level of a spec: its number, the names of its lines, their conjunction."""

    priority: int
    names: tuple[str, ...]
    formula: Formula

    @property
    def label(self) -> str:
        """``holes`` or ``holes+walls``; ``[2]`` for unnamed lines of priority 2."""
        named = "+".join(n for n in self.names if n)
        return named or f"[{self.priority}]"


@dataclass(frozen=True, slots=True)
class Name:
    """A name as written in a declaration or as a proposition, with its position."""

    text: str
    line: int
    column: int
    quoted: bool


@dataclass(frozen=True, slots=True)
class Statement:
    """One parsed spec statement: ``kind`` is state, action, define or safety."""

    kind: str
    line: int
    column: int
    names: tuple[Name, ...]
    formula: Formula | None
    occurrences: tuple[Name, ...]  # propositions used in ``formula``, in order
    priority: int | None = None  # ``safety[N]``: N; None for a plain ``safety`` line (= 1)


class _Checker:
    def __init__(self, source: str, text: str) -> None:
        self.source, self.text = source, text

    def error(self, where: Name | Statement, message: str) -> SpecError:
        return SpecError(located(self.source, self.text, where.line, where.column, message))


def _suggest(name: str, candidates: list[str]) -> str:
    close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.5)
    if close:
        return f" (did you mean {close[0]!r}?)"
    if len(candidates) <= 12:
        return f" (declared: {', '.join(candidates)})"
    return ""


def _substitute(f: Formula, macros: dict[str, Formula]) -> Formula:
    if not macros or not any(n.op == ast.AP and n.name in macros for n in f.subformulas()):
        return f

    def rewrite(node: Formula, children: tuple[Formula, ...]) -> Formula:
        if node.op == ast.AP and node.name in macros:
            return macros[node.name]
        return ast.rebuild(node, children)

    return ast.map_bottom_up(f, rewrite)


def build_spec(source: str, text: str, statements: tuple[Statement, ...]) -> Spec:
    """Check and resolve the statements of one spec file (raises SpecError with file:line:col)."""
    check = _Checker(source, text)
    state_props: list[str] = []
    action_props: list[str] = []
    declared_at: dict[str, Name] = {}
    define_names: dict[str, Statement] = {}  # first definition of each macro
    for st in statements:
        if st.kind == "define":
            define_names.setdefault(st.names[0].text, st)
    for st in statements:
        if st.kind not in ("state", "action"):
            continue
        for name in st.names:
            if name.text in declared_at:
                first = declared_at[name.text]
                raise check.error(name, f"{name.text!r} is already declared (line {first.line})")
            if name.text in define_names:
                raise check.error(name, f"{name.text!r} is declared and also defined as a macro")
            declared_at[name.text] = name
            (state_props if st.kind == "state" else action_props).append(name.text)
    known = list(declared_at) + list(define_names)

    macros: dict[str, Formula] = {}
    defines: list[tuple[str, Formula]] = []
    safety: list[tuple[str, Formula]] = []
    priorities: list[int] = []
    for st in statements:
        if st.kind in ("state", "action"):
            continue
        assert st.formula is not None
        own = st.names[0].text if st.kind == "define" else None
        for occ in st.occurrences:
            _check_occurrence(check, occ, own, macros, define_names, declared_at, known)
        formula = _substitute(st.formula, macros)
        if st.kind == "define":
            name = st.names[0]
            if name.text in macros:
                raise check.error(
                    name,
                    f"macro {name.text!r} is defined twice "
                    f"(first at line {define_names[name.text].line})",
                )
            macros[name.text] = formula
            defines.append((name.text, formula))
        else:
            label = st.names[0].text if st.names else ""
            if label and any(label == other for other, _ in safety):
                raise check.error(st.names[0], f"two safety lines are named {label!r}")
            safety.append((label, formula))
            priorities.append(1 if st.priority is None else st.priority)
    if not statements:
        raise SpecError(
            located(
                source,
                text,
                1,
                1,
                "empty spec: expected a statement (state, action, define, safety)",
            )
        )
    if not safety:
        raise SpecError(f"{source}: no 'safety' line: the spec has nothing to enforce")
    return Spec(
        source=source,
        state_props=tuple(state_props),
        action_props=tuple(action_props),
        defines=tuple(defines),
        safety=tuple(safety),
        formula=ast.and_(*(f for _, f in safety)),
        priorities=tuple(priorities),
    )


def _check_occurrence(
    check: _Checker,
    occ: Name,
    own: str | None,
    macros: dict[str, Formula],
    define_names: dict[str, Statement],
    declared_at: dict[str, Name],
    known: list[str],
) -> None:
    name = occ.text
    if not occ.quoted and name in SPEC_KEYWORDS:
        raise check.error(occ, f"{name!r} is a reserved word and cannot be used as a proposition")
    if name == own:
        raise check.error(occ, f"macro {name!r} refers to itself")
    if name in macros:
        return
    if name in define_names:
        later = define_names[name]
        if own is not None and _reaches(define_names, name, own):
            raise check.error(occ, f"macro cycle: {own!r} uses {name!r}, which uses {own!r}")
        raise check.error(occ, f"macro {name!r} is used before its definition (line {later.line})")
    if declared_at and name not in declared_at:
        raise check.error(occ, f"undeclared proposition {name!r}{_suggest(name, known)}")


def _reaches(define_names: dict[str, Statement], start: str, target: str) -> bool:
    """Whether macro ``start`` uses ``target``, directly or through other macros."""
    seen: set[str] = set()
    todo = [start]
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        seen.add(current)
        for occ in define_names[current].occurrences:
            if occ.text == target:
                return True
            if occ.text in define_names:
                todo.append(occ.text)
    return False
