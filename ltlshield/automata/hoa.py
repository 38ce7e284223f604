"""HOA v1 (Hanoi Omega-Automata) for safety monitors: writer and reader.

The writer prints what Spot's ``ltl2tgba -D -M`` prints: ``acc-name: all``,
``Acceptance: 0 t``, explicit transition labels over proposition numbers, the rejecting sink
left out. The reader accepts such monitors from Spot and from us (headers in any order,
``tool:``/``name:``/unknown headers, comments, aliases ``@a``, implicit labels, state names)
and refuses with a one-line reason anything that is not a deterministic safety monitor.
Stdlib only.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from ltlshield.automata.guards import guard_union, merge_cubes, parse_guard
from ltlshield.automata.limits import unbacked_states
from ltlshield.automata.safety import SINK, Cube, Edge, Guard, SafetyAutomaton
from ltlshield.errors import FormatError

PROPERTIES = "trans-labels explicit-labels state-acc deterministic"


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def hoa_label(guard: Guard) -> str:
    """A guard in HOA label syntax over proposition numbers: ``0&!1 | 2``, ``t``, ``f``.

    Examples
    --------
    >>> hoa_label((((0, True), (1, False)), ((2, True),))), hoa_label(((),)), hoa_label(())
    ('0&!1 | 2', 't', 'f')
    """
    if not guard:
        return "f"
    if () in guard:
        return "t"
    return " | ".join("&".join(("" if pol else "!") + str(i) for i, pol in cube) for cube in guard)


def write_hoa(aut: SafetyAutomaton, *, name: str | None = None, state_names: bool = False) -> str:
    """The automaton as a HOA v1 monitor, as Spot writes them (``acc-name: all``,
    ``Acceptance: 0 t``, the rejecting sink left out; an empty language is one state without
    edges).

    Examples
    --------
    >>> from ltlshield.automata.translate import translate
    >>> print(write_hoa(translate("G !wall")))
    HOA: v1
    name: "G !wall"
    States: 1
    Start: 0
    AP: 1 "wall"
    acc-name: all
    Acceptance: 0 t
    properties: trans-labels explicit-labels state-acc deterministic
    --BODY--
    State: 0
    [!0] 0
    --END--
    <BLANKLINE>
    """
    title = aut.formula if name is None else name
    n = max(aut.n_states, 1)
    lines = ["HOA: v1"]
    if title:
        lines.append(f"name: {_quote(title)}")
    lines += [
        f"States: {n}",
        "Start: 0" if aut.initial == SINK else f"Start: {aut.initial}",
        " ".join([f"AP: {len(aut.ap)}", *(_quote(p) for p in aut.ap)]),
        "acc-name: all",
        "Acceptance: 0 t",
        f"properties: {PROPERTIES}",
        "--BODY--",
    ]
    for q in range(n):
        head = f"State: {q}"
        if state_names and q < len(aut.names):
            head += " " + _quote(aut.names[q])
        lines.append(head)
        for e in aut.out_edges(q) if q < aut.n_states else ():
            lines.append(f"[{hoa_label(e.guard)}] {e.dst}")
    lines.append("--END--")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------- reader

_TOKEN = re.compile(
    r"""\s+|/\*.*?\*/|(?P<header>[A-Za-z_][A-Za-z0-9_-]*:)|(?P<string>"(?:[^"\\]|\\.)*")"""
    r"""|(?P<body>--BODY--|--END--|--ABORT--)|(?P<int>[0-9]+)|(?P<ident>[A-Za-z_][A-Za-z0-9_-]*)"""
    r"""|(?P<alias>@[A-Za-z0-9_-]+)|(?P<label>\[(?:[^\]"]|"(?:[^"\\]|\\.)*")*\])"""
    r"""|(?P<punct>[{}&|!()])""",
    re.DOTALL,
)


class _Tokens:
    """Tokens of a HOA text with their line numbers; ``kind`` is the regex group name."""

    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self.items: list[tuple[str, str, int]] = []
        pos, line = 0, 1
        while pos < len(text):
            m = _TOKEN.match(text, pos)
            if m is None:
                raise FormatError(f"{source}:{line}: unexpected character {text[pos]!r}")
            kind = m.lastgroup
            if kind is not None:
                self.items.append((kind, m.group(), line))
            line += m.group().count("\n")
            pos = m.end()
        self.i = 0

    def peek(self) -> tuple[str, str, int]:
        return self.items[self.i] if self.i < len(self.items) else ("eof", "", self.last_line())

    def last_line(self) -> int:
        return self.items[-1][2] if self.items else 1

    def next(self) -> tuple[str, str, int]:
        tok = self.peek()
        self.i += 1
        return tok

    def fail(self, what: str, line: int | None = None) -> FormatError:
        where = self.peek()[2] if line is None else line
        return FormatError(f"{self.source}:{where}: {what}")

    def expect(self, kind: str, what: str) -> tuple[str, str, int]:
        tok = self.peek()
        if tok[0] != kind:
            raise self.fail(f"expected {what}, found {tok[1] or 'end of file'!r}")
        return self.next()

    def integer(self, what: str) -> int:
        return int(self.expect("int", what)[1])


def _unquote(text: str) -> str:
    return re.sub(r"\\(.)", r"\1", text[1:-1])


Tok = tuple[str, str, int]  # (kind, text, line)


def _header(toks: _Tokens) -> dict[str, list[list[Tok]]]:
    """Header items: name -> the token lists of its occurrences (up to the next item)."""
    kind, text, line = toks.expect("header", "'HOA: v1'")
    if text != "HOA:":
        raise toks.fail("expected 'HOA: v1' at the start", line)
    version = toks.expect("ident", "the format version")[1]
    if version != "v1":
        raise toks.fail(f"unsupported HOA version {version!r} (expected v1)", line)
    items: dict[str, list[list[Tok]]] = {}
    while True:
        kind, text, line = toks.peek()
        if kind == "body" and text == "--BODY--":
            toks.next()
            return items
        if kind != "header":
            raise toks.fail(f"expected a header item or --BODY--, found {text or 'end of file'!r}")
        toks.next()
        values: list[Tok] = []
        while toks.peek()[0] not in ("header", "body", "eof"):
            values.append(toks.next())
        key = text[:-1]
        if key in items and key in ("States", "AP", "Acceptance", "acc-name", "name"):
            raise toks.fail(f"header item {key}: given twice", line)
        items.setdefault(key, []).append(values)


def _label(text: str, ap: Sequence[str], aliases: dict[str, Guard], where: str) -> Guard:
    return parse_guard(text[1:-1], ap, indices=True, aliases=aliases, source=where)


def read_hoa(text: str, source: str = "<hoa>") -> SafetyAutomaton:
    """Parse a deterministic safety monitor (``Acceptance: 0 t``) from HOA v1 text.

    Raises
    ------
    FormatError
        (a ``ValueError``) naming ``source``, the line and what was expected, for a header or
        body that is malformed, not deterministic, or not a safety monitor.

    Examples
    --------
    >>> from ltlshield.automata.translate import translate
    >>> aut = read_hoa(write_hoa(translate("G(a -> X !a)")))
    >>> aut.n_states, aut.ap
    (2, ('a',))
    """
    toks = _Tokens(text, source)
    items = _header(toks)

    def need(key: str) -> list[Tok]:
        if key not in items:
            raise FormatError(f"{source}: header item {key}: is missing")
        return items[key][0]

    acc = need("Acceptance")
    acc_text = " ".join(t for _, t, _ in acc)
    if acc_text not in ("0 t",):
        raise FormatError(
            f"{source}:{acc[0][2] if acc else 1}: acceptance {acc_text!r} is not a safety "
            "monitor's (expected 'Acceptance: 0 t', every infinite run accepting)"
        )
    ap_items = need("AP")
    if not ap_items or ap_items[0][0] != "int":
        raise FormatError(f"{source}: AP: expected a count followed by quoted names")
    ap = tuple(_unquote(t) for k, t, _ in ap_items[1:] if k == "string")
    if len(ap) != int(ap_items[0][1]) or len(ap_items) != len(ap) + 1:
        raise FormatError(f"{source}:{ap_items[0][2]}: AP: announces {ap_items[0][1]} names")
    if len(set(ap)) != len(ap):
        raise FormatError(f"{source}:{ap_items[0][2]}: AP: duplicate proposition names")
    starts = _starts(items.get("Start", []), source)
    aliases = _aliases(items.get("Alias", []), ap, source)
    states_decl = items.get("States", [[]])[0]
    n_declared = int(states_decl[0][1]) if states_decl and states_decl[0][0] == "int" else None
    name_items = items.get("name", [[]])[0]
    formula = _unquote(name_items[0][1]) if name_items and name_items[0][0] == "string" else ""
    out, names = _body(toks, ap, aliases, source)
    used = [*starts, *out, *(d for es in out.values() for d, _ in es)]
    if n_declared is not None:
        for q in used:
            if q >= n_declared:
                raise FormatError(
                    f"{source}: state {q} is used, but the header declares States: {n_declared}"
                )
    n = max([n_declared or 0, *(q + 1 for q in used[len(starts) :])])
    # Before allocating per state: the size must be backed by what the body mentions.
    n_edges = sum(len(es) for es in out.values())
    bad = unbacked_states(n, 2 * n_edges + len(out) + len(starts) + 1)
    if bad is not None:
        raise FormatError(f"{source}: States: {bad}")
    if len(starts) > 1:
        raise FormatError(f"{source}: {len(starts)} initial states: not deterministic")
    for q in starts:
        if q >= n:
            raise FormatError(f"{source}: Start: state {q} is not declared")
    edges = _deterministic_edges(out, ap, source)
    if not starts or n == 0:
        return SafetyAutomaton(ap, 0, SINK, (), (), formula)
    state_names = tuple(names.get(q, "") for q in range(n)) if names else ()
    return SafetyAutomaton(ap, n, starts[0], edges, state_names, formula)


def _starts(occurrences: list[list[Tok]], source: str) -> list[int]:
    starts: list[int] = []
    for values in occurrences:
        line = values[0][2] if values else 0
        if len(values) != 1 or values[0][0] != "int":
            what = "a conjunction of states (alternating)" if len(values) > 1 else "no state"
            raise FormatError(f"{source}:{line}: Start: expected one state number, found {what}")
        starts.append(int(values[0][1]))
    return starts


def _aliases(occurrences: list[list[Tok]], ap: Sequence[str], source: str) -> dict[str, Guard]:
    aliases: dict[str, Guard] = {}
    for values in occurrences:
        if not values or values[0][0] != "alias":
            line = values[0][2] if values else 0
            raise FormatError(f"{source}:{line}: Alias: expected @name and a label expression")
        expr = " ".join(t for _, t, _ in values[1:])
        where = f"{source}:{values[0][2]}"
        aliases[values[0][1][1:]] = parse_guard(
            expr, ap, indices=True, aliases=aliases, source=where
        )
    return aliases


def _body(
    toks: _Tokens, ap: Sequence[str], aliases: dict[str, Guard], source: str
) -> tuple[dict[int, list[tuple[int, Guard]]], dict[int, str]]:
    """State -> [(dst, guard)] and state names, from ``State:`` blocks up to ``--END--``."""
    out: dict[int, list[tuple[int, Guard]]] = {}
    names: dict[int, str] = {}
    n_letters = 1 << len(ap)
    while True:
        kind, text, line = toks.next()
        if kind == "body" and text == "--END--":
            return out, names
        if kind == "body" and text == "--ABORT--":
            raise FormatError(f"{source}:{line}: the automaton stream was aborted (--ABORT--)")
        if kind != "header" or text != "State:":
            raise toks.fail(f"expected 'State:' or --END--, found {text or 'end of file'!r}", line)
        if toks.peek()[0] == "label":
            raise toks.fail("state labels are not supported (use transition labels)", line)
        q = toks.integer("a state number")
        if q in out:
            raise toks.fail(f"state {q} is defined twice", line)
        out[q] = []
        if toks.peek()[0] == "string":
            names[q] = _unquote(toks.next()[1])
        _no_acceptance_sets(toks)
        implicit = 0
        while toks.peek()[0] in ("label", "int"):
            kind, text, eline = toks.next()
            where = f"{source}:{eline}"
            if kind == "label":
                guard = _label(text, ap, aliases, where)
                dst = toks.integer("a destination state")
            else:  # implicit label: the k-th edge reads the k-th letter (bit i = proposition i)
                if implicit >= n_letters:
                    raise FormatError(f"{where}: more implicit edges than the {n_letters} letters")
                guard = _letter(implicit, len(ap))
                implicit += 1
                dst = int(text)
            if toks.peek()[0] == "punct" and toks.peek()[1] == "&":
                raise FormatError(f"{where}: a conjunction of destinations (alternating)")
            _no_acceptance_sets(toks)
            out[q].append((dst, guard))
        if implicit and implicit != n_letters:
            raise toks.fail(f"state {q} has {implicit} implicit edges, expected {n_letters}", line)


def _no_acceptance_sets(toks: _Tokens) -> None:
    """Allow an empty acceptance-set list ``{}``; ``Acceptance: 0 t`` has no sets to name."""
    kind, text, _ = toks.peek()
    if kind == "punct" and text == "{":
        toks.next()
        while not (toks.peek()[0] == "punct" and toks.peek()[1] == "}"):
            kind, text, line = toks.next()
            if kind != "int":
                raise toks.fail(f"expected an acceptance set number or '}}', found {text!r}", line)
            raise toks.fail(f"acceptance set {text} used, but the acceptance has no sets", line)
        toks.next()


def _letter(k: int, n_ap: int) -> Guard:
    cube: Cube = tuple((i, bool(k >> i & 1)) for i in range(n_ap))
    return (cube,)


def _masks(guard: Guard) -> list[tuple[int, int]]:
    """Each cube as (bits that must be 1, bits that must be 0)."""
    out = []
    for cube in guard:
        pos = neg = 0
        for i, pol in cube:
            if pol:
                pos |= 1 << i
            else:
                neg |= 1 << i
        out.append((pos, neg))
    return out


def _common(masks: list[tuple[int, int]]) -> tuple[int, int]:
    """The literals shared by all cubes, as (positive bits, negative bits)."""
    pos, neg = -1, -1
    for p, n in masks:
        pos &= p
        neg &= n
    return (pos, neg) if masks else (0, 0)


def _disjoint(a: list[tuple[int, int]], b: list[tuple[int, int]]) -> bool:
    """No letter satisfies both: every pair of cubes has a conflicting literal."""
    (ca, cna), (cb, cnb) = _common(a), _common(b)
    if ca & cnb or cna & cb:  # a literal common to all of a, its negation to all of b
        return True
    for pa, na in a:
        for pb, nb in b:
            if not (pa & nb or na & pb):
                return False
    return True


def _deterministic_edges(
    out: dict[int, list[tuple[int, Guard]]], ap: Sequence[str], source: str
) -> tuple[Edge, ...]:
    """Edges merged per destination; refuses overlapping guards to different states."""
    edges: list[Edge] = []
    for q in sorted(out):
        parts: dict[int, list[Guard]] = {}
        for dst, guard in out[q]:
            if guard:
                parts.setdefault(dst, []).append(guard)
        # destinations reached by several edges: one union (pairwise guard_or was quadratic)
        several = {d for d, gs in parts.items() if len(gs) > 1}
        merged: dict[int, Guard] = {
            d: gs[0] if len(gs) == 1 else guard_union(gs) for d, gs in parts.items()
        }
        dsts = list(merged)
        masks = {d: _masks(merged[d]) for d in dsts}
        for i, d1 in enumerate(dsts):
            for d2 in dsts[i + 1 :]:
                if not _disjoint(masks[d1], masks[d2]):
                    raise FormatError(
                        f"{source}: state {q} is not deterministic: a letter leads to both "
                        f"{d1} and {d2}"
                    )
        edges.extend(
            Edge(q, merge_cubes(merged[d]) if d in several else merged[d], d) for d in sorted(dsts)
        )
    return tuple(edges)
