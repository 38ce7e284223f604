"""Graphviz views of a shield: the automaton (its memory, always small) and the product.

The product view draws product states (s, q) of the table, or a chosen region and its
neighbourhood: allowed actions as black edges, blocked ones as red dashed edges, and actions
into doomed states (or violating at once) as "✗ action" inside the node. Successor MDP states
come from the shield's ``support`` key (written by synthesis). Standard library only.
"""

from __future__ import annotations

import re
from collections import deque
from collections.abc import Iterable
from typing import TYPE_CHECKING

from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.errors import UserError

if TYPE_CHECKING:
    from ltlshield.shield.runtime import Shield

REGIONS = ("reachable", "unsafe", "fallback", "blocked")
MAX_NODES = 400  # larger product views are refused with a hint (unreadable when rendered)

Node = tuple[str, int]


def dot_quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def automaton_dot(aut: SafetyAutomaton, *, title: str = "", show_sink: bool = True) -> str:
    """The monitor (ltlshield.automata.dot): obligations in states, guards on edges."""
    from ltlshield.automata.dot import write_dot

    return write_dot(aut, title=title or None, show_sink=show_sink)


def _successors(shield: Shield, node: Node) -> dict[Node, list[str]]:
    """Product successors of ``node`` with the actions leading there (SINK as ('', -1))."""
    s, q = node
    support = shield.support
    out: dict[Node, list[str]] = {}
    for a in shield.actions:
        q2 = shield.next_q(s, q, a)
        targets = [("", SINK)] if q2 == SINK else [(s2, q2) for s2 in support.get(s, {}).get(a, ())]
        for t in targets:
            out.setdefault(t, []).append(a)
    return out


def select_region(shield: Shield, region: str, radius: int) -> list[Node]:
    """Product states to draw: the seeds of ``region`` and everything within ``radius`` steps."""
    nodes = shield.product_states()
    if region == "reachable":
        return nodes
    if region.startswith("state:"):
        name = region[len("state:") :]
        seeds = [n for n in nodes if n[0] == name]
    elif region == "unsafe":
        seeds = [n for n in nodes if max(shield.values_in(*n).values()) < 1.0]
    elif region == "fallback":
        seeds = [n for n in nodes if shield.fallback_in(*n)]
    elif region == "blocked":
        seeds = [n for n in nodes if len(shield.allowed_in(*n)) < len(shield.actions)]
    else:
        raise UserError(
            f"unknown region {region!r}: expected one of {', '.join(REGIONS)} or state:NAME"
        )
    if not seeds:
        raise UserError(f"the region {region!r} contains no product state of this shield")
    known = set(nodes)
    preds: dict[Node, set[Node]] = {}
    succs: dict[Node, list[Node]] = {}
    for n in nodes:
        succs[n] = [t for t in _successors(shield, n) if t in known]
        for t in succs[n]:
            preds.setdefault(t, set()).add(n)
    dist = {n: 0 for n in seeds}
    queue = deque(seeds)
    while queue:
        n = queue.popleft()
        if dist[n] >= radius:
            continue
        for m in (*succs.get(n, ()), *preds.get(n, ())):
            if m not in dist:
                dist[m] = dist[n] + 1
                queue.append(m)
    order = {n: i for i, n in enumerate(nodes)}
    return sorted(dist, key=order.__getitem__)


_GRID_NAME = re.compile(r"^(-?\d+),(-?\d+)$")
CELL = 1.9  # inches between grid cells in the grid layout
Q_OFFSET = 0.5  # inches between the product copies of one cell (one per automaton state)


def _doomed(shield: Shield, node: Node) -> bool:
    """Every action violates at once here (a wall, outside, the third bomb step)."""
    s, q = node
    return all(shield.next_q(s, q, a) == SINK for a in shield.actions)


def _grid_positions(nodes: list[Node]) -> dict[Node, str] | None:
    """``pos`` attributes when every state is named ``"x,y"`` (others are skipped): the grid
    world is then drawn at its coordinates, one small offset per automaton state."""
    pos: dict[Node, str] = {}
    for s, q in nodes:
        m = _GRID_NAME.match(s)
        if m is None:
            continue
        x, y = int(m.group(1)), int(m.group(2))
        pos[(s, q)] = f"{x * CELL + q * Q_OFFSET:.2f},{-y * CELL - q * Q_OFFSET:.2f}!"
    return pos if len(pos) * 2 >= len(nodes) else None


def product_dot(
    shield: Shield,
    nodes: Iterable[Node] | None = None,
    *,
    max_nodes: int = MAX_NODES,
) -> str:
    """The product view over ``nodes`` (default: every product state of the table).

    Allowed actions are black edges, blocked ones red dashed edges; actions into a doomed
    state (every action violates there: walls, outside) or violating at once are listed as
    "✗ action" inside the node instead of drawn, which keeps the picture readable. Grid-world
    state names ``"x,y"`` are drawn at their coordinates (Graphviz ``layout=neato``).
    """
    chosen = list(shield.product_states() if nodes is None else nodes)
    if not chosen:
        raise UserError("no product state to draw")
    if not shield.support:
        raise UserError("this shield has no 'support' key (MDP successors): no product view")
    if len(chosen) > max_nodes:
        raise UserError(
            f"the product view would have {len(chosen)} states (limit {max_nodes}): "
            "choose a smaller --region or --radius"
        )
    doomed = {n for n in chosen if _doomed(shield, n)}
    pos = _grid_positions(chosen)
    # doomed states are drawn (grey, no edges) only where the grid layout gives them a cell
    drawn = [n for n in chosen if n not in doomed or (pos is not None and n in pos)]
    ids = {n: f"p{i}" for i, n in enumerate(drawn)}
    lines = ["digraph product {"]
    if pos is not None:
        lines.append("  layout=neato; splines=false; outputorder=edgesfirst;")
    else:
        lines.append("  rankdir=LR; nodesep=0.25; ranksep=0.6;")
    legend = (
        "(state | automaton state)   black: allowed   red dashed: blocked   "
        "✗: blocked into a doomed state or violating at once\n"
        "yellow: some action blocked   orange: fallback   pink: value < 1   "
        "grey: doomed (every action violates)"
    )
    legend_pos = ""
    if pos is not None:
        xy = [tuple(float(v) for v in pos[n].rstrip("!").split(",")) for n in drawn if n in pos]
        xs, ys = [x for x, _ in xy], [y for _, y in xy]
        legend_pos = f', pos="{(min(xs) + max(xs)) / 2:.2f},{max(ys) + 0.7:.2f}!"'

    lines += [
        '  node [shape=box, style="rounded,filled", fillcolor=white, fontname="Helvetica", '
        "fontsize=9, margin=0.03, width=0.3, height=0.2];",
        '  edge [fontname="Helvetica", fontsize=8, arrowsize=0.5];',
        '  legend [shape=plaintext, style="", fontsize=11, '
        f"label={dot_quote(legend)}{legend_pos}];",
    ]
    crosses: dict[Node, list[str]] = {}
    for n in drawn:
        if n not in doomed:
            lines += _edges(shield, n, ids, doomed, crosses, labels=pos is None)
    initial = (shield.data.initial_state, shield.data.initial_q)
    for n, ident in ids.items():
        attrs = [] if pos is None or n not in pos else [f"pos={dot_quote(pos[n])}"]
        lines.append(f"  {ident} [{', '.join(_node_attrs(shield, n, n in doomed, crosses) + attrs)}"
                     f"{', peripheries=2' if n == initial else ''}];")  # fmt: skip
    lines.append("}")
    return "\n".join(lines) + "\n"


def _edges(
    shield: Shield,
    n: Node,
    ids: dict[Node, str],
    doomed: set[Node],
    crosses: dict[Node, list[str]],
    *,
    labels: bool,
) -> list[str]:
    """DOT edges out of ``n``; actions into doomed states or the sink go to ``crosses[n]``."""
    out: list[str] = []
    allowed = set(shield.allowed_in(*n))
    for target, acts in _successors(shield, n).items():
        ok = [a for a in acts if a in allowed]
        bad = [a for a in acts if a not in allowed]
        if target == ("", SINK) or target in doomed:
            crosses.setdefault(n, []).extend(bad)
            bad = []
        if target not in ids:
            continue
        if ok and (labels or target != n):  # grid layout: allowed self-loops left implicit
            text = ",".join(ok) if labels else ""
            out.append(f"  {ids[n]} -> {ids[target]} [label={dot_quote(text)}];")
        if bad:
            out.append(
                f"  {ids[n]} -> {ids[target]} [label={dot_quote('✗ ' + ','.join(bad))}, "
                "color=red, fontcolor=red, style=dashed];"
            )
    return out


def _node_attrs(shield: Shield, n: Node, doomed: bool, crosses: dict[Node, list[str]]) -> list[str]:
    s, q = n
    if doomed:
        return [f"label={dot_quote(f'{s} q{q}')}", "fillcolor=gray70", "fontcolor=gray30"]
    best = max(shield.values_in(s, q).values())
    if shield.fallback_in(s, q):
        color = "orange"
    elif best < 1.0:
        color = "mistyrose"
    elif len(shield.allowed_in(s, q)) < len(shield.actions):
        color = "lightyellow"
    else:
        color = "white"
    label = f"{s} | q{q}"
    if best < 1.0:
        label += f"\nV={best:.3g}"
    cross = crosses.get(n)
    if cross:
        label += "\n✗ " + ",".join(sorted(set(cross), key=shield.actions.index))
    return [f"label={dot_quote(label)}", f"fillcolor={color}"]


def shield_dot(
    shield: Shield,
    *,
    product: bool = False,
    region: str = "reachable",
    radius: int = 1,
    max_nodes: int = MAX_NODES,
) -> str:
    """What ``ltlshield dot`` prints: the automaton view, or the product view of a region."""
    if not product:
        return automaton_dot(shield.automaton, title=shield.spec)
    return product_dot(shield, select_region(shield, region, radius), max_nodes=max_nodes)
