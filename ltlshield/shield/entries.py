"""The runtime's compiled entries built straight from synthesis's table arrays, in bulk.

``ShieldTable`` keeps per automaton state q a dict ``{MDP state name: entry}`` (the cursor's
hot path is one dict lookup). Synthesis hands over its table as arrays (``shield.table.Table``);
this module turns them into those dicts with numpy gathers, ``tolist`` and C-level
``dict(zip(...))``: no Python statement per product state or per MDP state, so compiling a
10^6-state table costs a fraction of solving it. Entries with the same allowed list share one
tuple, frozenset and read-only mask, as the file path does. Imports only numpy (the runtime's
rule).
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["entries_from_arrays", "label_classes_from_codes", "label_index_from_codes"]


def _objects(items: Sequence[Any]) -> np.ndarray:
    """A 1-d object array holding ``items`` themselves (tuples and arrays are not unpacked)."""
    out = np.empty(len(items), dtype=object)
    for i, item in enumerate(items):  # one per distinct pattern or label: few
        out[i] = item
    return out


def label_index_from_codes(
    states: Sequence[str], label_of: np.ndarray, label_sets: Sequence[frozenset[str]]
) -> tuple[dict[str, int], list[frozenset[str]]]:
    """Per state its label class (0 = no label, then by first appearance in state order) and
    the classes' label sets: what the runtime derives from the ``labels`` mapping, from the
    MDP's label codes in bulk (codes naming equal sets share a class)."""
    index, sets, _ = label_classes_from_codes(states, label_of, label_sets)
    return index, sets


def label_classes_from_codes(
    states: Sequence[str], label_of: np.ndarray, label_sets: Sequence[frozenset[str]]
) -> tuple[dict[str, int], list[frozenset[str]], np.ndarray]:
    """``label_index_from_codes`` and the class of every state as an int64 array."""
    set_ids: dict[frozenset[str], int] = {frozenset(): 0}
    code_set = np.asarray(
        [set_ids.setdefault(frozenset(ls), len(set_ids)) for ls in label_sets], dtype=np.int64
    )
    per_state = code_set[np.asarray(label_of, dtype=np.int64)] if len(states) else code_set[:0]
    sets_by_id = list(set_ids)
    present, first = np.unique(per_state, return_index=True)
    order = present[np.argsort(first, kind="stable")]
    order = order[order != 0]
    cls = np.zeros(len(sets_by_id), dtype=np.int64)
    cls[order] = np.arange(1, order.size + 1)
    of_state = cls[per_state]
    index = dict(zip(states, of_state.tolist(), strict=True))
    return index, [frozenset(), *(sets_by_id[int(i)] for i in order)], of_state


def entries_from_arrays(
    table: Any,
    n_q: int,
    state_class: np.ndarray,
    nexts_of: list[list[dict[str, int]]],
    doomed_of: list[list[bool]],
    mask_of: Callable[[Sequence[str]], np.ndarray],
) -> list[dict[str, Any]]:
    """``entries[q][name] = (allowed, allowed set, values, nexts, fallback, mask, doomed)`` for
    every product state of ``table`` (a ``shield.table.Table``), in product order within q.

    ``state_class[s]``: MDP state s's label class (the index into ``nexts_of[q]``).
    """
    patterns = [tuple(p) for p in table.patterns]
    ranked = _objects(patterns)
    sets = _objects([frozenset(p) for p in patterns])
    masks = _objects([mask_of(p) for p in patterns])
    paused = gc.isenabled()
    gc.disable()  # millions of new tuples: the cyclic collector would rescan them over and over
    try:
        return _build(table, n_q, state_class, nexts_of, doomed_of, (ranked, sets, masks))
    finally:
        if paused:
            gc.enable()


def _build(
    table: Any,
    n_q: int,
    state_class: np.ndarray,
    nexts_of: list[list[dict[str, int]]],
    doomed_of: list[list[bool]],
    shared: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> list[dict[str, Any]]:
    ranked, sets, masks = shared
    names = np.empty(len(table.state_names), dtype=object)
    names[:] = list(table.state_names)  # strings: filled at C level
    q_of = np.asarray(table.q_of)
    order = np.argsort(q_of, kind="stable")  # product order within each q
    bounds = np.searchsorted(q_of[order], np.arange(n_q + 1)).tolist()
    out: list[dict[str, Any]] = []
    for q in range(n_q):  # one round of bulk operations per automaton state
        at = order[bounds[q] : bounds[q + 1]]
        s = np.asarray(table.s_of)[at]
        k = np.asarray(table.pattern_of)[at]
        cls = state_class[s]
        nexts = _objects(nexts_of[q])[cls].tolist()
        doomed = np.asarray(doomed_of[q], dtype=bool)[cls].tolist()
        columns = zip(
            ranked[k].tolist(),
            sets[k].tolist(),
            table.values[at].tolist(),
            nexts,
            np.asarray(table.fallback)[at].tolist(),
            masks[k].tolist(),
            doomed,
            strict=True,
        )
        out.append(dict(zip(names[s].tolist(), columns, strict=True)))
    return out


def state_classes(label_index: Mapping[str, int], states: Sequence[str]) -> np.ndarray:
    """int64[n_states]: the label class of every state, in state order (C-level gathers)."""
    return np.fromiter(map(label_index.__getitem__, states), dtype=np.int64, count=len(states))
