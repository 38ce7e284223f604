"""From solver arrays to the shield table: the rule mask, fallbacks, ranking, the JSON entries.

All per-product-state work is vectorized over ``Q`` (n_product x n_actions); only the final
loop that builds the ``table[q][s]`` dictionaries runs in Python, and it shares the ranked
allowed lists between states with the same pattern.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlshield.shield.rule import TIE, Rule

__all__ = [
    "TIE",
    "Decision",
    "Table",
    "decide",
    "make_table",
    "patterns_of_keys",
    "ranked_keys",
    "ranked_patterns",
    "table_doc",
]


@dataclass(frozen=True)
class Decision:
    """Per product state and action: allowed or not; per product state: fallback or not."""

    allowed: np.ndarray  # bool[n_product, n_actions], never an all-False row
    fallback: np.ndarray  # bool[n_product]: no action met the rule, the safest ones are allowed


def rule_mask(mode: Rule, q_values: np.ndarray, almost_sure: np.ndarray | None) -> np.ndarray:
    """Which actions meet the rule (may leave a row empty; see ``decide``): ``Rule.mask``."""
    return mode.mask(q_values, almost_sure)


def bool_array(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=bool)


def decide(mode: Rule, q_values: np.ndarray, almost_sure: np.ndarray | None = None) -> Decision:
    """The rule mask, with empty rows replaced by the safest actions (max Q, ties within the
    rule's tolerance ``mode.tie``)."""
    mask = mode.mask(q_values, almost_sure)
    fallback: np.ndarray = np.logical_not(_any_per_row(mask))
    if fallback.any():
        sub = q_values[fallback]
        mask[fallback] = sub >= sub.max(axis=1, keepdims=True) - mode.tie
    return Decision(mask, fallback)


def _any_per_row(mask: np.ndarray) -> np.ndarray:
    """``mask.any(axis=1)`` by one OR per column (numpy's reduction over a short last axis
    costs several times more per row)."""
    if mask.ndim != 2 or mask.shape[1] == 0:
        return np.asarray(mask.any(axis=1), dtype=bool)
    out = mask[:, 0].copy()
    for a in range(1, mask.shape[1]):
        out |= mask[:, a]
    return out


RANK_BY_COMPARISONS = 8  # up to this many actions, ranks by column comparisons (no sort)


def descending_order(q_values: np.ndarray) -> np.ndarray:
    """Per row the action indices by value, highest first, ties in action order: exactly
    ``np.argsort(-q_values, axis=1, kind="stable")``. For few actions by column comparisons
    (rank of a = how many actions come before it; n_actions^2 whole-column operations instead
    of a per-row sort, which numpy runs row by row)."""
    n, n_a = q_values.shape
    if n_a > RANK_BY_COMPARISONS or n == 0:
        return np.argsort(-q_values, axis=1, kind="stable")
    cols = [np.ascontiguousarray(q_values[:, a]) for a in range(n_a)]
    order = np.empty((n, n_a), dtype=np.int64)
    rows = np.arange(n)
    for a in range(n_a):
        rank = np.zeros(n, dtype=np.int64)
        for b in range(n_a):
            if b < a:
                rank += cols[b] >= cols[a]  # b before a when not lower (ties: lower index)
            elif b > a:
                rank += cols[b] > cols[a]
        order[rows, rank] = a
    return order


def ranked_patterns(
    q_values: np.ndarray, allowed: np.ndarray, actions: Sequence[str]
) -> tuple[list[list[str]], np.ndarray]:
    """Distinct ranked allowed lists and, per product state, the index of its list.

    Ranking is by value, highest first; ties keep the file's action order (stable sort).
    Lists are numbered in the order of their keys (``ranked_keys``).
    """
    n, n_a = q_values.shape
    if n == 0:
        return [], np.zeros(0, dtype=np.int64)
    if n_a > RANK_BY_COMPARISONS:
        return _ranked_by_sort(q_values, allowed, actions)
    return patterns_of_keys(ranked_keys(q_values, allowed), n_a, actions)


def patterns_of_keys(
    keys: np.ndarray, n_a: int, actions: Sequence[str]
) -> tuple[list[list[str]], np.ndarray]:
    """``ranked_patterns`` from the rows' ``ranked_keys`` (int64, at least one): the
    distinct lists in key order and each row's index among them."""
    n, base = keys.shape[0], n_a + 1
    if base**n_a <= 4 * n + (1 << 16):  # small key space: a presence table, no sort
        present = np.zeros(base**n_a, dtype=bool)
        present[keys] = True
        distinct = present.nonzero()[0]
        number = np.zeros(present.size, dtype=np.int64)
        number[distinct] = np.arange(distinct.size)
        inverse = number[keys]
    else:
        distinct, inverse = np.unique(keys, return_inverse=True)
    patterns = [pattern_of_key(key, base, actions) for key in distinct.tolist()]  # (few)
    return patterns, inverse.reshape(-1).astype(np.int64, copy=False)


def pattern_of_key(key: int, base: int, actions: Sequence[str]) -> list[str]:
    """The ranked allowed list of a ``ranked_keys`` key (``base``: n_actions + 1)."""
    ranked = []
    while key:
        key, digit = divmod(key, base)
        ranked.append(actions[digit - 1])
    return ranked


def ranked_keys(q_values: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """int64[n]: per row its ranked allowed list as one integer, digit r (base n_actions + 1)
    = 1 + the action of rank r among the allowed ones (0 past the list's end).

    The rank of an allowed action a is how many allowed actions come before it (a higher
    value, or the same value and a lower index): n_actions^2 whole-column comparisons, no
    per-row sort and no n x n_actions index array (few actions: ``RANK_BY_COMPARISONS``).
    With the compiled kernels: the same keys in one pass over the rows
    (``_kernels.ranked_keys``)."""
    n, n_a = q_values.shape
    compiled = _ranked_keys_compiled(q_values, allowed)
    if compiled is not None:
        return compiled
    cols = [np.ascontiguousarray(q_values[:, a]) for a in range(n_a)]
    ok = [np.ascontiguousarray(allowed[:, a], dtype=bool) for a in range(n_a)]
    digit_weight = (n_a + 1) ** np.arange(n_a, dtype=np.int64)
    small = np.int32 if (n_a + 1) ** n_a < 2**31 else np.int64  # less memory traffic
    keys: np.ndarray = np.zeros(n, dtype=small)
    before = np.empty(n, dtype=bool)
    for a in range(n_a):
        rank = np.zeros(n, dtype=np.int8)
        for b in range(n_a):
            if b == a:
                continue
            np.greater_equal(cols[b], cols[a], out=before) if b < a else np.greater(
                cols[b], cols[a], out=before
            )
            before &= ok[b]
            rank += before
        digit: np.ndarray = ((a + 1) * digit_weight).astype(small)[rank]  # a's digit at its rank
        digit *= ok[a]
        keys += digit
    return keys.astype(np.int64, copy=False)


def _ranked_keys_compiled(q_values: np.ndarray, allowed: np.ndarray) -> np.ndarray | None:
    """``ranked_keys`` by the compiled kernel, or None (not built, or a layout it does not
    take). Imported here: the runtime imports this module without the solvers."""
    from ltlshield.solve import native

    kernel = native.kernels()
    n, n_a = q_values.shape
    if kernel is None or q_values.dtype != np.float64 or not 1 <= n_a <= RANK_BY_COMPARISONS:
        return None
    keys = np.empty(n, dtype=np.int64)
    q = np.ascontiguousarray(q_values).reshape(-1)
    ok = np.ascontiguousarray(allowed, dtype=bool).reshape(-1)
    kernel.ranked_keys(q, ok, n_a, keys)
    return keys


def _ranked_by_sort(
    q_values: np.ndarray, allowed: np.ndarray, actions: Sequence[str]
) -> tuple[list[list[str]], np.ndarray]:
    """``ranked_patterns`` for many actions: a per-row sort, the allowed ones kept in order."""
    order = descending_order(q_values)
    sorted_mask = np.take_along_axis(allowed, order, axis=1)
    code = np.where(sorted_mask, order, -1).astype(np.int64)
    # the allowed ones first, in rank order (the same list gives the same row)
    first = np.argsort(~sorted_mask, axis=1, kind="stable")
    code = np.take_along_axis(code, first, axis=1)
    unique, inverse = np.unique(code, axis=0, return_inverse=True)
    patterns = [[actions[i] for i in row if i >= 0] for row in unique.tolist()]
    return patterns, inverse.reshape(-1)


DECIMALS = 12  # values are stored rounded: shorter files, ranking unchanged (rounding is monotone)


@dataclass(frozen=True)
class Table:
    """The shield table as arrays: what both the runtime entries and the JSON are built from."""

    actions: tuple[str, ...]
    state_names: tuple[str, ...]
    s_of: np.ndarray  # int32[n_product]
    q_of: np.ndarray  # int32[n_product]
    values: np.ndarray  # float64[n_product, n_actions], clipped to [0, 1] and rounded
    patterns: list[list[str]]  # distinct ranked allowed lists
    pattern_of: np.ndarray  # int64[n_product]: index into patterns
    fallback: np.ndarray  # bool[n_product]
    # the MDP's label code per state and the code's label set (the runtime compiles the label
    # classes from them in bulk; None: from the document's ``labels``)
    label_of: np.ndarray | None = None
    label_sets: tuple[frozenset[str], ...] | None = None


def make_table(
    *,
    actions: Sequence[str],
    state_names: Sequence[str],
    s_of: np.ndarray,
    q_of: np.ndarray,
    q_values: np.ndarray,
    decision: Decision,
    label_of: np.ndarray | None = None,
    label_sets: Sequence[frozenset[str]] | None = None,
) -> Table:
    values = np.clip(q_values, 0.0, 1.0)
    np.round(values, DECIMALS, out=values)  # in place: one array of n x n_actions, not two
    patterns, inverse = ranked_patterns(values, decision.allowed, actions)
    return Table(
        tuple(actions), tuple(state_names), s_of, q_of, values, patterns, inverse,
        decision.fallback, label_of, None if label_sets is None else tuple(label_sets),
    )  # fmt: skip


def table_doc(table: Table) -> dict[str, dict[str, dict[str, Any]]]:
    """``table[q][s] = {"allowed": [...], "values": {...}}`` for shield.json.

    Identical value rows share one dict (json writes each occurrence; nothing is mutated).
    """
    actions, names, patterns = table.actions, table.state_names, table.patterns
    doc: dict[str, dict[str, dict[str, Any]]] = {}
    shared: dict[tuple[float, ...], dict[str, float]] = {}
    columns = (table.s_of.tolist(), table.q_of.tolist(), table.pattern_of.tolist())
    fallback = table.fallback.tolist()
    for s, q, k, fb, vals in zip(
        *columns, fallback, map(tuple, table.values.tolist()), strict=True
    ):
        vdict = shared.get(vals)
        if vdict is None:
            vdict = shared[vals] = dict(zip(actions, vals, strict=True))
        entry: dict[str, Any] = {"allowed": patterns[k], "values": vdict}
        if fb:
            entry["fallback"] = True
        key = str(q)
        row = doc.get(key)
        if row is None:
            row = doc[key] = {}
        row[names[s]] = entry
    return doc
