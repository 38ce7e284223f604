"""The shield.json document of a synthesized table: as Python objects, or as JSON bytes
written straight from the arrays.

``document_dict`` is the document as dicts and lists (``Shield.to_dict``; what ``json.dumps``
writes). ``document_json`` writes the same document as compact JSON without building it: the
small keys go through orjson, and the two big ones -- ``table`` (one entry per product state)
and ``support`` (the MDP successors) -- are assembled from the table's arrays as one array of
byte pieces (state names, allowed lists and numbers formatted once each, by orjson) and one
``bytes.join``. No Python statement runs per product state or transition, and the output is
byte for byte what ``orjson.dumps(document_dict(...))`` writes (tests compare them), floats
included: numbers are formatted by orjson's shortest round-trip writer.

Why: on a product of 10^7 transitions, building the document as Python objects took 37 s and
most of the 3.7 GB peak memory of ``ltlshield synth`` (docs/shield.md, Performance).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from itertools import islice
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.shield.fileformat import Support
from ltlshield.shield.table import Table, table_doc

if TYPE_CHECKING:
    from ltlshield.mdp.model import MDP

__all__ = ["DocumentParts", "document_dict", "document_json", "support_of"]

NOT_FINITE = "Out of range float values are not JSON compliant"  # json.dumps's words


@dataclass(frozen=True)
class DocumentParts:
    """What a synthesized shield.json is made of, in file order: the small keys before the
    table (``head``: format, spec, mode, actions, states, labels, automaton, initial), the
    table's arrays, the MDP states the support covers, and the keys after it (``tail``:
    action_props, levels). ``level_values``: a prioritized shield's values per product state,
    action and level (float64[n, n_actions, n_levels], rounded), else None."""

    head: dict[str, Any]
    table: Table
    mdp: MDP
    support_states: np.ndarray  # distinct MDP state indices of the product, ascending
    support: Callable[[], Support]  # the support as dicts (built once, cached by the caller)
    tail: dict[str, Any]
    level_values: np.ndarray | None = None


def support_of(mdp: MDP, states: np.ndarray) -> Support:
    """MDP successors of every known row of ``states`` (distinct, ascending; for DOT views).

    Built by C-level iteration (``map``/``islice`` over precomputed slices): one ``dict``
    call per MDP state, no Python statement per row or successor."""
    n_a = mdp.n_actions
    names = np.asarray(mdp.states, dtype=object)[mdp.succ].tolist()
    s_list = np.asarray(states, dtype=np.int64)
    rows = (s_list[:, None] * n_a + np.arange(n_a)).ravel()
    length = np.diff(mdp.row_ptr)[rows]
    kept = rows[length > 0]
    starts, ends = mdp.row_ptr[kept].tolist(), mdp.row_ptr[kept + 1].tolist()
    slices = map(names.__getitem__, map(slice, starts, ends))
    acts = np.asarray(mdp.actions, dtype=object)[kept % n_a].tolist()
    pairs = zip(acts, slices, strict=True)
    per_state = (length > 0).reshape(-1, n_a).sum(axis=1).tolist()
    all_states = mdp.states
    return {
        all_states[s]: dict(islice(pairs, k))
        for s, k in zip(s_list.tolist(), per_state, strict=True)
    }


def document_dict(parts: DocumentParts) -> dict[str, Any]:
    """The shield.json document as Python objects (identical value rows share one dict)."""
    doc: dict[str, Any] = dict(parts.head)
    doc["table"] = table_doc(parts.table)
    doc["support"] = parts.support()
    doc.update(parts.tail)
    if parts.level_values is not None:  # prioritized: every entry gets {action: [v1, ...]}
        t, rows = parts.table, parts.level_values.tolist()
        for s, q, row in zip(t.s_of.tolist(), t.q_of.tolist(), rows, strict=True):
            entry = doc["table"][str(q)][t.state_names[s]]
            entry["level_values"] = dict(zip(t.actions, row, strict=True))
    return doc


def document_json(
    parts: DocumentParts, stats: Mapping[str, Any] | None, support: bool = True
) -> bytes | None:
    """The compact JSON of ``document_dict(parts)`` plus ``stats`` (last, when non-empty),
    without building it; ``support=False`` leaves the support out. None when orjson is not
    installed or declines a small part (then the caller serializes the dicts).

    Raises
    ------
    ValueError
        A value of the table is NaN or infinite (as ``json.dumps(allow_nan=False)``).
    """
    try:
        import orjson
    except ImportError:
        return None
    rest = dict(parts.tail)
    if stats:
        rest["stats"] = stats
    try:
        head = orjson.dumps(parts.head)
        tail = orjson.dumps(rest)
        names = _objects(list(map(orjson.dumps, parts.mdp.states)))
        actions = [orjson.dumps(a) for a in parts.table.actions]
        patterns = [orjson.dumps(p) for p in parts.table.patterns]
    except (TypeError, orjson.JSONEncodeError):
        return None
    dumps = orjson.dumps
    pieces = [head[:-1], b',"table":', _table_json(parts, names, actions, patterns, dumps)]
    if support:
        pieces += [b',"support":', _support_json(parts.mdp, parts.support_states, names, actions)]
    if len(tail) > 2:
        pieces += [b",", tail[1:]]
    else:
        pieces.append(b"}")
    return b"".join(pieces)


def _objects(items: list[bytes]) -> np.ndarray:
    out = np.empty(len(items), dtype=object)
    out[:] = items
    return out


def _numbers(values: np.ndarray, dumps: Callable[..., bytes]) -> np.ndarray:
    """orjson's text of every number of ``values`` (float64[n, m] or [n, m, k]) as an object
    array: [n, m] numbers, or for 3-D input [n, m] texts ``"v1,...,vk"`` of the last axis."""
    import orjson

    raw = dumps(np.ascontiguousarray(values, dtype=np.float64), option=orjson.OPT_SERIALIZE_NUMPY)
    n, m = values.shape[:2]
    if values.ndim == 2:
        flat = raw[2:-2].replace(b"],[", b",").split(b",")
    else:
        flat = raw[3:-3].replace(b"]],[[", b"],[").split(b"],[")
    return _objects(flat).reshape(n, m)


def _table_json(
    parts: DocumentParts,
    names: np.ndarray,
    actions: list[bytes],
    patterns: list[bytes],
    dumps: Callable[..., bytes],
) -> bytes:
    """``{"q": {"state": {"allowed": [...], "values": {...}, "fallback": true}, ...}, ...}``:
    q in order of first appearance, states in product order (as ``table_doc``'s dicts)."""
    t = parts.table
    n, n_a = t.values.shape
    if n == 0:
        return b"{}"
    q = t.q_of.astype(np.int64)
    distinct, first = np.unique(q, return_index=True)
    keys = distinct[np.argsort(first)]  # automaton states in order of first appearance
    rank = np.zeros(int(distinct[-1]) + 1, dtype=np.int64)
    rank[keys] = np.arange(keys.size)
    order = np.argsort(rank[q], kind="stable")
    values = t.values[order]
    if not np.isfinite(values).all():
        raise ValueError(NOT_FINITE)
    lv = None if parts.level_values is None else parts.level_values[order]
    if lv is not None and not np.isfinite(lv).all():
        raise ValueError(NOT_FINITE)
    # separator, name, allowed list + first key, number and next key per action, the end
    width = 2 * n_a + 3 + (0 if lv is None else n_a)
    cells = np.empty((n, width), dtype=object)
    sep = np.full(n, b",", dtype=object)
    starts = np.flatnonzero(np.concatenate(([True], q[order][1:] != q[order][:-1])))
    sep[starts] = [(b"}," if i else b"") + b'"%d":{' % k for i, k in enumerate(keys.tolist())]
    cells[:, 0] = sep
    cells[:, 1] = names[t.s_of[order]]
    opening = _objects([b':{"allowed":' + p + b',"values":{' + actions[0] + b":" for p in patterns])
    cells[:, 2] = opening[t.pattern_of[order]]
    numbers = _numbers(values, dumps)
    for i in range(n_a):
        cells[:, 3 + 2 * i] = numbers[:, i]
        if i + 1 < n_a:
            cells[:, 4 + 2 * i] = b"," + actions[i + 1] + b":"
    fallback = t.fallback[order]
    if lv is None:
        cells[:, -1] = np.where(fallback, b'},"fallback":true}', b"}}").astype(object)
    else:
        more = b',"level_values":{' + actions[0] + b":["
        cells[:, 2 * n_a + 2] = np.where(fallback, b'},"fallback":true' + more, b"}" + more)
        level = _numbers(lv, dumps)
        for i in range(n_a):
            cells[:, 2 * n_a + 3 + i] = level[:, i]
        # the separators after each action's list ride on the next column's text
        for i in range(n_a):
            closing = b"]}}" if i + 1 == n_a else b"],%s:[" % actions[i + 1]
            cells[:, 2 * n_a + 3 + i] = np.add(cells[:, 2 * n_a + 3 + i], closing)
    return b"{" + b"".join(cells.ravel().tolist()) + b"}}"


def _support_json(mdp: MDP, states: np.ndarray, names: np.ndarray, actions: list[bytes]) -> bytes:
    """``{"state": {"action": ["successor", ...], ...}, ...}`` as ``support_of`` builds it.

    One piece per state opening, row opening, successor and state closing, placed by index
    arithmetic: before row r come the pieces of the earlier rows and two per earlier state."""
    n_a = mdp.n_actions
    s_list = np.asarray(states, dtype=np.int64)
    if s_list.size == 0:
        return b"{}"
    rows = (s_list[:, None] * n_a + np.arange(n_a)).ravel()
    length = np.diff(mdp.row_ptr)[rows]
    keep = length > 0
    kept, klen = rows[keep], length[keep]
    state_of_row = np.repeat(np.arange(s_list.size), n_a)[keep]
    row_pieces = 1 + klen
    before = np.cumsum(row_pieces) - row_pieces
    row_at = before + 2 * state_of_row + 1
    rows_of_state = np.bincount(state_of_row, weights=row_pieces, minlength=s_list.size)
    state_pieces = 2 + rows_of_state.astype(np.int64)
    state_at = np.cumsum(state_pieces) - state_pieces
    pieces = np.empty(int(state_pieces.sum()), dtype=object)
    opening = np.add(names[s_list], b":{")
    opening[1:] = np.add(b",", opening[1:])
    pieces[state_at] = opening
    pieces[state_at + state_pieces - 1] = b"}"
    first_row = np.concatenate(([True], state_of_row[1:] != state_of_row[:-1]))
    row_open = _objects([b"," + a + b":[" for a in actions] + [a + b":[" for a in actions])
    pieces[row_at] = row_open[first_row * n_a + kept % n_a]
    start = mdp.row_ptr[kept]
    total = int(klen.sum())
    offsets = np.cumsum(klen) - klen
    elem = np.arange(total, dtype=np.int64)
    succ = mdp.succ[np.repeat(start - offsets, klen) + elem]
    at = np.repeat(row_at + 1 - offsets, klen) + elem
    last = np.zeros(total, dtype=bool)
    last[offsets + klen - 1] = True
    with_comma, with_close = np.add(names, b","), np.add(names, b"]")
    pieces[at] = np.where(last, with_close[succ], with_comma[succ])
    return b"{" + b"".join(pieces.tolist()) + b"}"
