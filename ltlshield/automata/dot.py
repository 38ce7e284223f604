"""Graphviz DOT of a safety automaton: numbered states with their obligation, guards on edges.

Meant to be read by people: left-to-right layout, an initial arrow, long obligations wrapped,
edge labels in Spot syntax. The rejecting sink is drawn (dashed) only on request.
Stdlib only.
"""

from __future__ import annotations

import re
import textwrap

from ltlshield.automata.safety import SINK, SafetyAutomaton, guard_to_text


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', '\\"')


_UNARY_SPACE = re.compile(r"(?<![\w\"])([XFG]|X\[\d+\]|[FG]\[[\d.]*\]) ")


def _wrap(text: str, width: int, max_lines: int = 6) -> str:
    """Wrapped at spaces, never between a temporal operator and its operand (``X !bomb``)."""
    glued = _UNARY_SPACE.sub(lambda m: m.group(1) + "\xa0", text)
    lines = textwrap.wrap(glued, width=width, break_on_hyphens=False) or [""]
    lines = [line.replace("\xa0", " ") for line in lines]
    if len(lines) > max_lines:
        lines = [*lines[: max_lines - 1], lines[max_lines - 1] + " …"]
    return "\\n".join(_escape(line) for line in lines)


def write_dot(
    aut: SafetyAutomaton,
    *,
    title: str | None = None,
    show_names: bool = True,
    show_sink: bool = False,
    width: int = 40,
) -> str:
    """The automaton as a DOT digraph (``dot -Tpng`` renders it); states show the obligation they
    stand for when ``show_names``.

    Examples
    --------
    >>> from ltlshield.automata.translate import translate
    >>> text = write_dot(translate("G !wall"))
    >>> text.splitlines()[0], "->" in text
    ('digraph automaton {', True)
    """
    label = aut.formula if title is None else title
    out = [
        "digraph automaton {",
        "  rankdir=LR;",
        '  node [shape=circle, fontname="Helvetica", fontsize=11];',
        '  edge [fontname="Helvetica", fontsize=10];',
    ]
    if label:
        out.append(f'  label="{_wrap(label, 80)}"; labelloc=t; fontname="Helvetica";')
    out.append('  init [shape=point, width=0.08, label=""];')
    for q in range(aut.n_states):
        name = aut.names[q] if show_names and q < len(aut.names) else ""
        text = f"{q}\\n{_wrap(name, width)}" if name else str(q)
        shape = "box, style=rounded" if name else "circle"
        out.append(f'  {q} [shape={shape}, label="{text}"];')
    need_sink = show_sink or aut.initial == SINK
    if need_sink:
        out.append('  sink [shape=box, style=dashed, label="sink\\n(violation)"];')
    out.append(f"  init -> {'sink' if aut.initial == SINK else aut.initial};")
    for e in aut.edges:
        out.append(
            f'  {e.src} -> {e.dst} [label="{_wrap(guard_to_text(e.guard, aut.ap), width)}"];'
        )
    if show_sink:
        for q in range(aut.n_states):
            rest = _complement_text(aut, q)
            if rest is not None:
                out.append(f'  {q} -> sink [style=dashed, label="{_wrap(rest, width)}"];')
    out.append("}")
    return "\n".join(out) + "\n"


def _complement_text(aut: SafetyAutomaton, q: int) -> str | None:
    """The letters leading from ``q`` to the sink, or None when there are none."""
    from ltlshield.automata.guards import FALSE_GUARD, guard_not, guard_or
    from ltlshield.errors import FormatError

    union = FALSE_GUARD
    for e in aut.out_edges(q):
        union = guard_or(union, e.guard)
    try:
        rest = guard_not(union)
    except FormatError:  # complement too large to print: say what it means instead
        return "otherwise"
    return None if not rest else guard_to_text(rest, aut.ap)
