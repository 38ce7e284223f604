"""Guards: Boolean functions over propositions as DNF cubes, and a tiny reader for them.

A ``Guard`` is a disjunction of cubes, a cube a sorted conjunction of literals ``(ap index,
polarity)``; they label automaton edges (``safety.SafetyAutomaton``), evaluate on a letter
with ``guard_holds`` and print in Spot syntax with ``guard_to_text``. The reader turns text
(``a & !b | "c d"``) into a guard.

>>> g = parse_guard('a & !b | "c d"', ("a", "b", "c d"))
>>> g
(((0, True), (1, False)), ((2, True),))
>>> guard_holds(g, {"c d"}, ("a", "b", "c d")), guard_to_text(g, ("a", "b", "c d"))
(True, '(a & !b) | "c d"')

Stdlib only, because the deployed runtime loads shield.json with it. The reader is iterative
(shunting-yard), so nesting depth is limited only by memory, and every syntax error is a
one-line ``FormatError`` naming the position and what was expected. The same reader parses HOA
labels (``0 & !1``, ``t``, ``@alias``) when called with ``indices=True``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

from ltlshield.errors import FormatError
from ltlshield.logic.printer import quote_ap

Literal = tuple[int, bool]  # (index into ``ap``, polarity: True means the proposition holds)
Cube = tuple[Literal, ...]  # conjunction of literals, sorted by index; () is ``true``
Guard = tuple[Cube, ...]  # disjunction of cubes; () is ``false``, ((),) is ``true``


def cube_holds(cube: Cube, letter: frozenset[str] | set[str], ap: Sequence[str]) -> bool:
    """Whether the set of true propositions ``letter`` satisfies every literal of ``cube``."""
    return all((ap[i] in letter) == pol for i, pol in cube)


def guard_holds(guard: Guard, letter: frozenset[str] | set[str], ap: Sequence[str]) -> bool:
    """Whether ``letter`` satisfies some cube of ``guard`` (never for ``false``, ``()``)."""
    return any(cube_holds(c, letter, ap) for c in guard)


def guard_to_text(guard: Guard, ap: Sequence[str]) -> str:
    """Spot syntax for a guard: ``t`` style constants become ``true``/``false``."""
    if not guard:
        return "false"
    parts = []
    for cube in guard:
        if not cube:
            return "true"
        lits = [("" if pol else "!") + quote_ap(ap[i]) for i, pol in cube]
        parts.append(" & ".join(lits))
    if len(parts) == 1:
        return parts[0]
    return " | ".join(p if " & " not in p else f"({p})" for p in parts)


MAX_CUBES = 1 << 14  # a guard whose DNF grows beyond this is refused rather than exhausting memory

TRUE_GUARD: Guard = ((),)
FALSE_GUARD: Guard = ()

_OPS = {"!": 3, "&": 2, "|": 1}
_SPELLINGS = {"&&": "&", "/\\": "&", "||": "|", "\\/": "|", "~": "!", "&": "&", "|": "|", "!": "!"}
_DIGITS = set("0123456789")
_TOKEN_RE = re.compile(
    r"""(?P<space>\s+)|(?P<op>&&|\|\||/\\|\\/|[&|!~])|(?P<paren>[()])"""
    r"""|(?P<quoted>"(?:[^"\\]|\\.)*")|(?P<alias>@[A-Za-z0-9_.]*)"""
    r"""|(?P<word>[A-Za-z_.0-9][A-Za-z0-9_.]*)"""
)
_UNESCAPE = re.compile(r"\\(.)")


def _cube_and(a: Cube, b: Cube) -> Cube | None:
    """Conjunction of two cubes, or None when they contradict."""
    lits: dict[int, bool] = dict(a)
    for i, pol in b:
        if lits.get(i, pol) != pol:
            return None
        lits[i] = pol
    return tuple(sorted(lits.items()))


_SUBSUMPTION_LIMIT = 64  # above this many cubes, skip the quadratic subsumption pass


def _normalize(cubes: list[Cube]) -> Guard:
    """Drop duplicate cubes (keeping first-seen order), and subsumed ones in small guards.

    ``true`` absorbs everything. Subsumption is only tidying (the function is unchanged), so
    it is skipped for large guards, keeping the reader linear in the size of the text.
    """
    unique: list[Cube] = []
    seen: set[Cube] = set()
    for c in cubes:
        if c == ():
            return TRUE_GUARD
        if c not in seen:
            seen.add(c)
            unique.append(c)
    if len(unique) > _SUBSUMPTION_LIMIT:
        return tuple(unique)
    sets = [frozenset(c) for c in unique]
    kept = [
        c
        for k, c in enumerate(unique)
        if not any(j != k and sets[j] < sets[k] for j in range(len(unique)))
    ]
    return tuple(kept)


def guard_and(a: Guard, b: Guard) -> Guard:
    """The conjunction of two guards, as a DNF (contradictory cubes dropped, cubes merged).

    Examples
    --------
    >>> guard_and((((0, True),),), (((1, False),),))
    (((0, True), (1, False)),)
    >>> guard_and((((0, True),),), (((0, False),),))
    ()
    """
    out: list[Cube] = []
    for ca in a:
        for cb in b:
            c = _cube_and(ca, cb)
            if c is not None:
                out.append(c)
                if len(out) > MAX_CUBES:
                    raise FormatError(f"guard too complex (more than {MAX_CUBES} cubes)")
    return _normalize(out)


def guard_or(a: Guard, b: Guard) -> Guard:
    """The disjunction of two guards, as a DNF (subsumed cubes dropped: ``a & b | a`` is ``a``).

    Examples
    --------
    >>> guard_or((((0, True), (1, True)),), (((0, True),),))
    (((0, True),),)
    """
    return _normalize(list(a) + list(b))


def guard_union(guards: list[Guard]) -> Guard:
    """The disjunction of many guards, normalized once (linear, unlike repeated guard_or)."""
    return _normalize([c for g in guards for c in g])


def guard_not(a: Guard) -> Guard:
    """The complement of a guard, as a DNF (cubes merged).

    Examples
    --------
    >>> guard_not((((0, True), (1, True)),))
    (((0, False),), ((1, False),))
    """
    result: Guard = TRUE_GUARD
    for cube in a:
        negated: Guard = tuple(((i, not pol),) for i, pol in cube)
        result = guard_and(result, negated)
        if not result:
            break
    return result


def merge_cubes(guard: Guard) -> Guard:
    """The guard with cubes that differ in one literal's polarity merged (``a & b | a & !b`` is
    ``a``), repeated until nothing merges; the function is unchanged.

    Used to tidy guards read from files with implicit or verbose labels.
    Partners are found by hashing (the cube with one literal flipped), so the cost is
    O(cubes x literals^2) rather than quadratic in the cubes (4096 minterms of 12 propositions
    took 26 s).

    Examples
    --------
    >>> merge_cubes((((0, True), (1, True)), ((0, True), (1, False))))
    (((0, True),),)
    """
    cubes: dict[Cube, None] = dict.fromkeys(_normalize(list(guard)))
    if () in cubes:
        return TRUE_GUARD
    work = list(cubes)
    while work:
        c = work.pop()
        if c not in cubes:
            continue
        for k, (i, pol) in enumerate(c):
            partner = (*c[:k], (i, not pol), *c[k + 1 :])
            if partner in cubes:
                del cubes[c], cubes[partner]
                merged = c[:k] + c[k + 1 :]
                if not merged:
                    return TRUE_GUARD
                if merged not in cubes:
                    cubes[merged] = None
                    work.append(merged)
                break
    return _normalize(list(cubes))


def _literal(i: int, pol: bool = True) -> Guard:
    lit: Literal = (i, pol)
    return ((lit,),)


class _Reader:
    def __init__(
        self,
        text: str,
        ap: Sequence[str],
        indices: bool,
        aliases: Mapping[str, Guard] | None,
        source: str,
    ) -> None:
        self.text = text
        self.ap = ap
        self.index = {p: i for i, p in enumerate(ap)}
        self.indices = indices
        self.aliases = aliases or {}
        self.source = source
        self.pos = 0

    def fail(self, expected: str, at: int | None = None) -> FormatError:
        where = self.pos if at is None else at
        found = self.text[where : where + 12] or "end of guard"
        prefix = f"{self.source}: " if self.source else ""
        return FormatError(
            f"{prefix}guard {self.text!r}, column {where + 1}: expected {expected}, found {found!r}"
        )

    def tokens(self) -> list[Token]:
        """('atom', guard) or (operator/paren, None) with the start column of each token."""
        out: list[Token] = []
        text, n = self.text, len(self.text)
        atoms: dict[str, Guard] = {}
        match = _TOKEN_RE.match
        pos = 0
        while pos < n:
            m = match(text, pos)
            if m is None:
                if text[pos] == '"':
                    raise self.fail("a closing '\"'", n)
                raise self.fail("a proposition, constant, '!', '&', '|' or parenthesis", pos)
            kind = m.lastgroup
            tok = m.group()
            if kind == "op":
                out.append((_SPELLINGS[tok], None, pos))
            elif kind == "paren":
                out.append((tok, None, pos))
            elif kind == "word":
                atom = atoms.get(tok)
                if atom is None:
                    atom = atoms[tok] = (
                        self.number_atom(tok, pos)
                        if tok[0] in _DIGITS
                        else self.word_atom(tok, pos)
                    )
                out.append(("atom", atom, pos))
            elif kind == "quoted":
                out.append(("atom", self.name(_UNESCAPE.sub(r"\1", tok[1:-1]), pos), pos))
            elif kind == "alias":
                if not self.indices:
                    raise self.fail("a proposition, constant, '!', '&', '|' or parenthesis", pos)
                if tok[1:] not in self.aliases:
                    raise self.fail("a defined alias", pos)
                out.append(("atom", self.aliases[tok[1:]], pos))
            pos = m.end()
        return out

    def name(self, name: str, at: int) -> Guard:
        i = self.index.get(name)
        if i is None:
            known = (
                f"one of the propositions {list(self.ap)}" if len(self.ap) <= 8 else "a proposition"
            )
            raise self.fail(known, at)
        return _literal(i)

    def number_atom(self, word: str, at: int) -> Guard:
        if not word.isdigit():
            return self.name(word, at)
        if self.indices:
            i = int(word)
            if i >= len(self.ap):
                raise self.fail(f"a proposition number below {len(self.ap)}", at)
            return _literal(i)
        if word == "1":
            return TRUE_GUARD
        if word == "0":
            return FALSE_GUARD
        return self.name(word, at)

    def word_atom(self, word: str, at: int) -> Guard:
        if self.indices:
            if word == "t":
                return TRUE_GUARD
            if word == "f":
                return FALSE_GUARD
            raise self.fail("a proposition number, 't', 'f' or an alias", at)
        if word == "true":
            return TRUE_GUARD
        if word == "false":
            return FALSE_GUARD
        if word in self.index:
            return _literal(self.index[word])
        if word == "t":
            return TRUE_GUARD
        if word == "f":
            return FALSE_GUARD
        return self.name(word, at)

    def parse(self) -> Guard:
        """Shunting-yard over the tokens; operands are DNF guards (DNF text: a linear pass)."""
        toks = self.tokens()
        fast = _flat_dnf(toks)
        if fast is not None:
            return fast
        values: list[Guard] = []
        ops: list[tuple[str, int]] = []
        expect_operand = True

        def apply(op: str, at: int) -> None:
            if op == "!":
                values.append(guard_not(values.pop()))
                return
            right, left = values.pop(), values.pop()
            if op == "&":
                values.append(guard_and(left, right))
            elif len(left) + len(right) > _SUBSUMPTION_LIMIT:
                values.append(left + right)  # long disjunctions: normalized once at the end
            else:
                values.append(guard_or(left, right))

        for kind, guard, at in toks:
            if expect_operand:
                if kind == "atom":
                    assert guard is not None
                    values.append(guard)
                    expect_operand = False
                elif kind in ("!", "("):
                    ops.append((kind, at))
                else:
                    raise self.fail("a proposition, constant, '!' or '('", at)
            elif kind in ("&", "|"):
                while ops and ops[-1][0] != "(" and _OPS[ops[-1][0]] >= _OPS[kind]:
                    apply(*ops.pop())
                ops.append((kind, at))
                expect_operand = True
            elif kind == ")":
                while ops and ops[-1][0] != "(":
                    apply(*ops.pop())
                if not ops:
                    raise self.fail("'&', '|' or end of guard (unbalanced ')')", at)
                ops.pop()
            else:
                raise self.fail("'&', '|' or ')'", at)
        if expect_operand:
            raise self.fail("a proposition, constant, '!' or '('", len(self.text))
        while ops:
            op, at = ops.pop()
            if op == "(":
                raise self.fail("a closing ')'", len(self.text))
            apply(op, at)
        assert len(values) == 1
        return _normalize(list(values[0]))


Token = tuple[str, Guard | None, int]


def _flat_dnf(toks: list[Token]) -> Guard | None:
    """The guard of a text already in DNF (``a & !b | (c & d)``), or None for anything else.

    What ``guard_to_text`` and HOA writers print; read in one pass, each cube built once.
    """
    cubes: list[Cube] = []
    i, n = 0, len(toks)
    while True:
        paren = i < n and toks[i][0] == "("
        i += paren
        lits: dict[int, bool] = {}
        satisfiable = True
        while True:
            negated = i < n and toks[i][0] == "!"
            i += negated
            if i >= n or toks[i][0] != "atom":
                return None
            guard = toks[i][1]
            i += 1
            if guard in (TRUE_GUARD, FALSE_GUARD):
                satisfiable &= (guard == TRUE_GUARD) != negated
            elif guard is not None and len(guard) == 1 and len(guard[0]) == 1:
                ((index, pol),) = guard[0]
                pol = pol != negated
                satisfiable &= lits.setdefault(index, pol) == pol
            else:
                return None
            if i < n and toks[i][0] == "&":
                i += 1
                continue
            break
        if paren:
            if i >= n or toks[i][0] != ")":
                return None
            i += 1
        if satisfiable:
            cubes.append(tuple(sorted(lits.items())))
        if i == n:
            return _normalize(cubes)
        if toks[i][0] != "|":
            return None
        i += 1


_CONSTANT_WORDS = frozenset({"true", "false", "1", "0", "t", "f"})


def _split_dnf(text: str, index: Mapping[str, int], indices: bool, n_ap: int) -> Guard | None:
    """Plain DNF text (``a & !b | (c & d)``, ``0&!1 | 2``) by string splitting, else None.

    What our writers print, read at C speed; anything unusual (quotes, aliases, constants,
    nesting, unknown names) returns None and goes through the full reader, which also
    produces the error messages.
    """
    if '"' in text or "@" in text:
        return None
    cubes: list[Cube] = []
    for part in text.split("|"):
        part = part.strip()
        if part[:1] == "(" and part[-1:] == ")":
            part = part[1:-1]
        lits: dict[int, bool] = {}
        satisfiable = True
        for lit in part.split("&"):
            lit = lit.strip()
            negated = lit[:1] == "!"
            name = lit[1:].lstrip() if negated else lit
            if indices:
                if not name.isdigit() or int(name) >= n_ap:
                    return None
                i = int(name)
            else:
                if name in _CONSTANT_WORDS:
                    return None
                j = index.get(name)
                if j is None:
                    return None
                i = j
            satisfiable &= lits.setdefault(i, not negated) == (not negated)
        if satisfiable:
            cubes.append(tuple(sorted(lits.items())))
    return _normalize(cubes)


def parse_guard(
    text: str,
    ap: Sequence[str],
    *,
    indices: bool = False,
    aliases: Mapping[str, Guard] | None = None,
    source: str = "",
) -> Guard:
    """Read a Boolean formula over ``ap`` into a DNF ``Guard`` (duplicate/subsumed cubes dropped).

    Names are propositions of ``ap`` (bare or double-quoted); ``true``/``false``/``1``/``0`` and
    ``t``/``f`` (unless they name a proposition) are constants. With ``indices=True`` the HOA
    label syntax applies instead: integers index ``ap``, ``t``/``f`` are constants and
    ``@name`` refers to ``aliases``. Raises ``FormatError`` (prefixed with ``source``) on junk.
    """
    if not isinstance(text, str):
        raise FormatError(f"{source + ': ' if source else ''}guard must be a string, got {text!r}")
    reader = _Reader(text, ap, indices, aliases, source)
    quick = _split_dnf(text, reader.index, indices, len(ap))
    return quick if quick is not None else reader.parse()
