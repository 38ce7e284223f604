"""``ltlshield show shield.json``: sizes, mode, unsafe and fallback states, timings."""

from __future__ import annotations

from typing import Any

import click

from ltlshield.errors import FormatError


def describe(shield: Any, path: str) -> str:
    """The summary as text (computed from the table; synthesis stats added when present)."""
    st = shield.stats
    nodes = shield.product_states()
    n_a = len(shield.actions)
    allowed = [len(shield.allowed_in(s, q)) for s, q in nodes]
    unsafe = [(s, q) for s, q in nodes if max(shield.values_in(s, q).values()) < 1.0]
    fallback = [(s, q) for s, q in nodes if shield.fallback_in(s, q)]
    init = (shield.data.initial_state, shield.data.initial_q)
    lines = [
        f"{path}: {shield.data.mode.describe()}",
        f"  spec: {shield.spec}",
        f"  actions: {', '.join(shield.actions)}",
        f"  sizes: {len(shield.states)} MDP states, {shield.automaton.n_states} automaton "
        f"states, {len(nodes)} product states",
        f"  allowed per state: {sum(allowed) / max(len(allowed), 1):.2f} of {n_a} on average; "
        f"{sum(n_a - k for k in allowed)} (state, action) pairs blocked",
        f"  initial: ({init[0]}, q{init[1]}), value {max(shield.values_in(*init).values()):.6g}",
        f"  value < 1 (unsafe within the horizon): {len(unsafe)} states{_examples(unsafe)}",
        f"  fallback (no action meets the rule): {len(fallback)} states{_examples(fallback)}",
    ]
    from ltlshield.mdp.confidence import guarantee_text

    mode = shield.data.mode
    lines += [
        "  " + x for x in guarantee_text(mode.confidence, mode.support, mode.horizon, mode.delta)
    ]
    lines += _levels(shield, nodes, init)
    from ltlshield.shield.advice import vacuity

    for message in vacuity(
        mode,
        initial_fallback=shield.fallback_in(*init),
        fallback=len(fallback),
        states=len(nodes),
    ):
        lines.append(f"  warning: {message}")
    if "shielded_reachable_states" in st:
        lines.append(
            f"  reachable under the shield: {st['shielded_reachable_states']} states, of which "
            f"{st['shielded_unsafe_states']} outside the almost-sure region and "
            f"{st['shielded_fallback_states']} fallback"
        )
    timings = st.get("timings")
    if isinstance(timings, dict) and timings:
        for k, v in timings.items():  # informational, but junk is a format error, not a crash
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise FormatError(f"{path}: $.stats.timings.{k}: expected a number of seconds")
        parts = ", ".join(f"{k} {float(v):.3f}" for k, v in timings.items() if k != "total")
        lines.append(f"  synthesis time: {float(timings.get('total', 0.0)):.3f} s ({parts})")
    return "\n".join(lines)


def _levels(shield: Any, nodes: list[tuple[str, int]], init: tuple[str, int]) -> list[str]:
    """For a prioritized shield: per level its formula, initial value and value < 1 count."""
    levels = getattr(shield.data, "levels", ())
    get = getattr(shield.data, "level_values", None)
    if not levels or get is None:
        return []
    lines = ["  levels (lexicographic: level 1 first, lower levels among what it keeps):"]
    rows = {node: get(node[1], node[0]) for node in nodes}
    for i, level in enumerate(levels):
        best = {node: max(r[i] for r in row) for node, row in rows.items()}
        below = sum(1 for v in best.values() if v < 1.0)
        lines.append(
            f"    [{level.priority}] {level.name}: {level.formula}; initial value "
            f"{best.get(init, 0.0):.6g}; value < 1 in {below} states"
        )
    return lines


def _examples(nodes: list[tuple[str, int]], limit: int = 6) -> str:
    if not nodes:
        return ""
    shown = ", ".join(f"({s}, q{q})" for s, q in nodes[:limit])
    more = f", ... {len(nodes) - limit} more" if len(nodes) > limit else ""
    return f": {shown}{more}"


@click.command(name="show")
@click.argument("shield_path", metavar="SHIELD", type=click.Path(dir_okay=False))
def command(shield_path: str) -> None:
    """Summarize a shield.json file."""
    from ltlshield.shield.runtime import Shield

    click.echo(describe(Shield.load(shield_path), shield_path))
