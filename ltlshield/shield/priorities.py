"""Synthesis with prioritized safety lines (``safety[N]``): levels in, one lexicographic table out.

``spec_levels`` finds a spec's priority levels (two or more make the shield lexicographic);
``level_monitor_of`` translates each level and builds the tuple monitor
(``automata/priorities.py``); ``solve_levels`` runs the lexicographic solve
(``solve/lexicographic.py``) with the shield's rule at every level and returns what the table
needs: level 1's values (``values`` in shield.json and ``value(a)``, unchanged meaning), every
level's values (``level_values``), the final allowed actions, and a ranking key that orders
them by (level 1, level 2, ...) value. docs/spec-language.md ("Priorities") has the semantics.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlshield.automata.priorities import LevelMonitor, level_monitor
from ltlshield.product import ProductMDP
from ltlshield.shield.table import DECIMALS, Decision, decide
from ltlshield.solve.lexicographic import LevelSolution, lexicographic_solve


def spec_levels(spec: Any) -> tuple[Any, ...]:
    """The priority levels of a Spec (or spec file path); () when there is only one level."""
    if isinstance(spec, str | os.PathLike) and os.path.isfile(os.fspath(spec)):
        from ltlshield.logic.parser import load_spec

        spec = load_spec(os.fspath(spec))
    levels = tuple(getattr(spec, "levels", ()))
    return levels if len(levels) > 1 else ()


def level_monitor_of(levels: tuple[Any, ...], formula: str) -> LevelMonitor:
    """Each level translated to its minimal monitor, combined into the tuple monitor."""
    from ltlshield.automata.translate import translate

    automata = [translate(level.formula) for level in levels]
    return level_monitor(automata, [level.label for level in levels], formula)


@dataclass(frozen=True, eq=False)
class LevelResult:
    """What synthesis keeps of a lexicographic solve."""

    levels: list[LevelSolution]
    decision: Decision  # the actions kept after the last level; fallback = level 1 fell back
    level_values: np.ndarray  # float64[n, n_actions, n_levels]
    rank_key: np.ndarray  # float64[n, n_actions]: argsort(-key) is the lexicographic order

    @property
    def primary(self) -> LevelSolution:
        return self.levels[0]


def lexicographic_key(level_values: np.ndarray) -> np.ndarray:
    """A key whose descending order is (level 1, level 2, ...) descending, ties by action."""
    n, n_a, k = level_values.shape
    rounded = np.round(np.clip(level_values, 0.0, 1.0), DECIMALS)
    keys = [np.broadcast_to(np.arange(n_a), (n, n_a))]
    keys += [-rounded[:, :, i] for i in reversed(range(k))]
    order = np.lexsort(keys, axis=-1)
    rank = np.empty((n, n_a), dtype=np.float64)
    np.put_along_axis(rank, order, np.arange(n_a, dtype=np.float64)[None, :], axis=1)
    return -rank


def solve_levels(product: ProductMDP, monitor: LevelMonitor, rule: Any) -> LevelResult:
    """The lexicographic solve with ``rule`` (a Rule/Mode) and its fallback at every level."""

    def decide_level(
        level: int, q: np.ndarray, almost_sure: np.ndarray, kept: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        d = decide(rule, q, almost_sure if rule.kind == "almost-sure" else None)
        return d.allowed & kept, d.fallback

    levels = lexicographic_solve(
        product, monitor, rule.horizon, decide_level, robust=rule.confidence is not None
    )
    values = np.stack([lv.Q for lv in levels], axis=2)
    decision = Decision(levels[-1].allowed, levels[0].fallback)
    return LevelResult(levels, decision, values, lexicographic_key(values))


def prioritized_monitor(spec: Any, text: str) -> LevelMonitor | None:
    """The tuple monitor when ``spec`` has two or more priority levels, else None."""
    levels = spec_levels(spec)
    return level_monitor_of(levels, text) if levels else None


def rerank(table: Any, result: LevelResult) -> Any:
    """The table with its allowed lists ranked by (level 1, level 2, ...) value."""
    import dataclasses

    from ltlshield.shield.table import ranked_patterns

    patterns, inverse = ranked_patterns(result.rank_key, result.decision.allowed, table.actions)
    return dataclasses.replace(table, patterns=patterns, pattern_of=inverse)


def levels_doc(monitor: LevelMonitor, spec: Any) -> list[dict[str, Any]]:
    """shield.json's ``levels``: priority, name and formula (Spot syntax) of every level."""
    from ltlshield.logic.printer import to_spot

    levels = spec_levels(spec)
    return [
        {"priority": lv.priority, "name": lab, "formula": to_spot(lv.formula)}
        for lv, lab in zip(levels, monitor.labels, strict=True)
    ]


def add_level_values(doc_table: dict[str, dict[str, dict[str, Any]]], table: Any,
                     result: LevelResult) -> None:  # fmt: skip
    """Every entry of shield.json's table gets ``level_values``: {action: [v1, ..., vk]}."""
    values = np.round(np.clip(result.level_values, 0.0, 1.0), DECIMALS).tolist()
    names, actions = table.state_names, table.actions
    for s, q, row in zip(table.s_of.tolist(), table.q_of.tolist(), values, strict=True):
        entry = doc_table[str(q)][names[s]]
        entry["level_values"] = dict(zip(actions, row, strict=True))


def level_stats(result: LevelResult, monitor: LevelMonitor, initial: int) -> list[dict[str, Any]]:
    """Per level: its name, the initial value and how many product states fell back."""
    return [
        {
            "name": lab,
            "initial_value": float(lv.V[initial]),
            "fallback_states": int(lv.fallback.sum()),
            "unsafe_states": int((~lv.region).sum()),
        }
        for lab, lv in zip(monitor.labels, result.levels, strict=True)
    ]


def level_fields(
    result: LevelResult, docs: list[dict[str, Any]], product: ProductMDP, mdp: Any
) -> dict[str, Any]:
    """ShieldData's ``levels`` and ``level_values(q, s)`` for an in-memory shield."""
    from ltlshield.shield.levels_format import LevelInfo

    values = np.round(np.clip(result.level_values, 0.0, 1.0), DECIMALS)

    def level_values(q: int, state: str) -> tuple[tuple[float, ...], ...]:
        p = int(product.index_of(mdp.state_index(state), q))
        if p < 0:
            raise KeyError((state, q))
        return tuple(map(tuple, values[p].tolist()))

    infos = tuple(LevelInfo(d["priority"], d["name"], d["formula"]) for d in docs)
    return {"levels": infos, "level_values": level_values}
