"""The shield.json document of a synthesized table: as Python objects, or as JSON bytes
written straight from the arrays.

``document_dict`` is the document as dicts and lists (``Shield.to_dict``; what ``json.dumps``
writes). ``document_json`` writes the same document as compact JSON without building it: the
small keys go through orjson, and the two big ones -- ``table`` (one entry per product state)
and ``support`` (the MDP successors) -- are assembled from the table's arrays as fixed-width
records of byte cells (state names, allowed lists and numbers formatted once each, by
orjson), gathered with numpy (see "the fixed-width writer" below). No Python statement runs
per product state or transition, and the output is byte for byte what
``orjson.dumps(document_dict(...))`` writes (tests compare them), floats included: numbers
are formatted by orjson's shortest round-trip writer.

Why: on a product of 10^7 transitions, building the document as Python objects took 37 s and
most of the 3.7 GB peak memory of ``ltlshield synth`` (docs/shield.md, Performance).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from itertools import islice
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.shield.fileformat import Support
from ltlshield.shield.table import Table, table_doc

if TYPE_CHECKING:
    from ltlshield.mdp.model import MDP

__all__ = ["DocumentParts", "document_dict", "document_json", "document_pieces", "support_of"]

NOT_FINITE = "Out of range float values are not JSON compliant"  # json.dumps's words
# The name cell of a record holds this many bytes of a state name's JSON text, or more when
# more than 1 name in TAIL_SHARE is longer (it is then as wide as the longest but that share);
# the rest of a longer name is inserted after the NUL padding is dropped, so a few long names
# do not widen every record. (A tail byte costs ~TAIL_SHARE times a padding byte.)
NAME_CELL = 64
TAIL_SHARE = 16
CHUNK_BYTES = 1 << 20  # fixed-width records are assembled this many bytes at a time (cache-sized)
NUMBERS_PER_SLICE = 1 << 16  # numbers formatted and cut out per orjson dump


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
    doc["states"] = list(doc["states"])  # (synthesis hands the MDP's tuple: listed here)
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
    pieces = document_pieces(parts, stats, support)
    return None if pieces is None else b"".join(pieces)


def document_pieces(
    parts: DocumentParts, stats: Mapping[str, Any] | None, support: bool = True
) -> Iterator[bytes] | None:
    """``document_json``'s bytes as consecutive pieces, made as they are consumed (a file is
    written from them chunk by chunk: the document is never held whole). None (decided
    before any piece) when orjson is missing or declines a small part.

    Raises
    ------
    ValueError
        From the iterator, before its first record: a value of the table is NaN or infinite
        (as ``json.dumps(allow_nan=False)``).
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
        names = orjson.dumps(parts.mdp.states)  # (all of them: checks they serialize)
        actions = [orjson.dumps(a) for a in parts.table.actions]
        patterns = [orjson.dumps(p) for p in parts.table.patterns]
    except (TypeError, orjson.JSONEncodeError):
        return None
    return _pieces(parts, support, head, tail, names, actions, patterns)


def _name_texts(names: tuple[str, ...], dumps: Callable[..., bytes]) -> list[bytes]:
    """Each name's JSON text, as ``dumps(name)`` writes it: one dump of all of them cut at
    its separators when it holds no escape (then no name holds a quote, so ``","`` only
    separates names), else one dump per name. (One dump: ~30 ms less per 10^5 names.)"""
    whole = dumps(names)
    if not names or b"\\" in whole:
        return list(map(dumps, names))
    return [b'"' + text + b'"' for text in whole[2:-2].split(b'","')]


def _pieces(
    parts: DocumentParts,
    support: bool,
    head: bytes,
    tail: bytes,
    whole: bytes,
    actions: list[bytes],
    patterns: list[bytes],
) -> Iterator[bytes]:
    import orjson

    from ltlshield.jsonio import compiled

    native = compiled()
    yield head[:-1]
    yield b',"table":'
    if native is not None and parts.level_values is None:
        name_vocab = _names_vocab(parts.mdp.states, whole)
        yield from _table_gathered(native, parts, name_vocab, actions, patterns)
        if support:
            yield b',"support":'
            yield from _support_gathered(
                native, parts.mdp, parts.support_states, name_vocab, actions
            )
    else:
        name_cell = _NameCell.of(_name_texts(parts.mdp.states, orjson.dumps))
        yield from _table_records(parts, name_cell, actions, patterns, orjson.dumps)
        if support:
            yield b',"support":'
            yield from _support_records(parts.mdp, parts.support_states, name_cell, actions)
    yield b"," + tail[1:] if len(tail) > 2 else b"}"


# ---------------------------------------------------------------- the compiled writer
#
# The same records as below, each row's texts concatenated by ``ltlshield._jsonio.gather``
# (one call per chunk of rows): a column picks, per row, a text of a vocabulary (a blob and
# each text's span), so there is no fixed-width cell, no NUL padding and no long-name tail.

Vocab = tuple[bytes, np.ndarray, np.ndarray]  # (blob, begin, end): text k = blob[begin[k]:end[k]]
Column = tuple[int, np.ndarray | None, int, int]  # (vocab, codes, mult, add): codes[i] * mult + add


def _names_vocab(names: tuple[str, ...], whole: bytes) -> Vocab:
    """Each name's JSON text as ``_name_texts`` gives it, as spans of ``whole`` (orjson's
    dump of all of them) when it holds no escape: then its quotes are the names' own."""
    if not names or b"\\" in whole:
        return _vocab(_name_texts(names, _dumps()))
    quotes = np.flatnonzero(np.frombuffer(whole, dtype=np.uint8) == 34)
    return whole, quotes[0::2].astype(np.int64), quotes[1::2].astype(np.int64) + 1


def _vocab(items: list[bytes]) -> Vocab:
    """The texts as one blob and their spans."""
    end = np.cumsum(np.fromiter(map(len, items), dtype=np.int64, count=len(items)))
    return b"".join(items), end - np.fromiter(map(len, items), np.int64, len(items)), end


def _numbers_vocab(values: np.ndarray) -> Vocab | None:
    """orjson's text of every number of ``values`` (flattened, C order), cut out of one dump
    at its commas; None if the dump does not hold exactly one text per number."""
    import orjson

    flat = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    raw = orjson.dumps(flat, option=orjson.OPT_SERIALIZE_NUMPY)
    commas = np.flatnonzero(np.frombuffer(raw, dtype=np.uint8) == 44)
    if len(commas) + 1 != len(flat) or raw[:1] != b"[" or raw[-1:] != b"]":
        return None
    begin = np.empty(len(flat), dtype=np.int64)
    begin[0] = 1
    begin[1:] = commas + 1
    end = np.empty(len(flat), dtype=np.int64)
    end[:-1] = commas
    end[-1] = len(raw) - 1
    return raw, begin, end


def _gathered(native: Any, vocabs: list[Vocab], columns: list[Column], n: int) -> Iterator[bytes]:
    """Rows 0..n-1 of the columns, ~``CHUNK_BYTES`` per piece."""
    width = sum(
        max(1, len(vocabs[v][0]) // max(1, len(vocabs[v][1]))) for v, *_ in columns
    )  # mean text widths: a row's expected length
    step = max(1, CHUNK_BYTES // width)
    tv, tc = tuple(vocabs), tuple(columns)
    for a in range(0, n, step):
        yield native.gather(tv, tc, a, min(n, a + step))


def _table_gathered(
    native: Any, parts: DocumentParts, names: Vocab, actions: list[bytes], patterns: list[bytes]
) -> Iterator[bytes]:
    """``_table_records``' bytes by ``gather`` (shields without level values)."""
    t = parts.table
    n, n_a = t.values.shape
    if n == 0:
        yield b"{}"
        return
    if not np.isfinite(t.values).all():
        raise ValueError(NOT_FINITE)
    numbers = _numbers_vocab(t.values)
    if numbers is None:
        yield from _table_records(parts, _NameCell.of(_texts(names)), actions, patterns, _dumps())
        return
    order, keys, starts = _grouped(t.q_of)
    sep = np.zeros(n, dtype=np.int64)
    sep[starts] = np.arange(1, len(starts) + 1)
    openers = [(b"}," if i else b"") + b'"%d":{' % k for i, k in enumerate(keys.tolist())]
    opening = [b':{"allowed":' + p + b',"values":{' + actions[0] + b":" for p in patterns]
    between = [b"," + a + b":" for a in actions[1:]]
    vocabs = [
        _vocab([b",", *openers]), names, _vocab(opening), numbers, _vocab(between or [b""]),
        _vocab([b"}}", b'},"fallback":true}']),
    ]  # fmt: skip
    columns: list[Column] = [
        (0, sep, 1, 0),
        (1, t.s_of[order].astype(np.int64), 1, 0),
        (2, t.pattern_of[order].astype(np.int64), 1, 0),
    ]
    for i in range(n_a):
        columns.append((3, order, n_a, i))
        if i + 1 < n_a:
            columns.append((4, None, 0, i))
    columns.append((5, t.fallback[order].astype(np.int64), 1, 0))
    yield b"{"
    yield from _gathered(native, vocabs, columns, n)
    yield b"}}"


def _support_gathered(
    native: Any, mdp: MDP, states: np.ndarray, names: Vocab, actions: list[bytes]
) -> Iterator[bytes]:
    """``_support_records``' bytes, a chunk of states per ``support_json`` call (from the
    MDP's CSR arrays: no array per successor)."""
    s_list = np.asarray(states, dtype=np.int64)
    if s_list.size == 0:
        yield b"{}"
        return
    acts = _vocab(actions)
    per_state = mdp.n_actions * 8 + (len(names[0]) // max(1, len(names[1])) + 1) * (
        1 + int(mdp.row_ptr[-1]) // max(1, mdp.n_states)
    )  # bytes: a state's expected share
    step = max(1, CHUNK_BYTES // per_state)
    yield b"{"
    for a in range(0, s_list.size, step):
        b = min(s_list.size, a + step)
        yield native.support_json(mdp.row_ptr, mdp.succ, s_list, mdp.n_actions, names, acts, a, b)
    yield b"}"


def _texts(v: Vocab) -> list[bytes]:
    blob, begin, end = v
    return [blob[b:e] for b, e in zip(begin.tolist(), end.tolist(), strict=True)]


def _dumps() -> Callable[..., bytes]:
    import orjson

    return orjson.dumps


def _nonempty_rows(mdp: MDP, s_list: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows of the states ``s_list`` that have successors: (row, its length, position of
    its state in ``s_list``), in state then action order (both support writers' layout)."""
    n_a = mdp.n_actions
    rows = (s_list[:, None] * n_a + np.arange(n_a)).ravel()
    length = np.diff(mdp.row_ptr)[rows]
    keep = length > 0
    return rows[keep], length[keep], np.repeat(np.arange(s_list.size), n_a)[keep]


# ---------------------------------------------------------------- the fixed-width writer
#
# Each row of the output (a table entry, or a support state or successor) is a record of
# fixed-width byte cells -- separators and keys from small vocabularies, the state name, the
# numbers -- gathered with numpy into one uint8 matrix; the NUL padding is then dropped in one
# pass (JSON written by orjson never holds a raw NUL: it escapes it as \u0000).

Cell = tuple[np.ndarray, np.ndarray | None]  # (S-dtype texts, row -> index) or (texts per row)


def _fixed(items: list[bytes]) -> np.ndarray:
    """The texts as one NUL-padded fixed-width array (numpy ``S`` dtype)."""
    return np.array(items, dtype=f"S{max(1, max(map(len, items), default=1))}")


@dataclass(frozen=True)
class _NameCell:
    """The state names' JSON texts as a record cell: at most ``NAME_CELL`` bytes each
    (``head``, NUL-padded), and the rest of the longer ones (``tail`` bytes; name i's rest
    is tail[tail_start[i] : tail_start[i] + tail_len[i]])."""

    head: np.ndarray
    tail: np.ndarray
    tail_start: np.ndarray
    tail_len: np.ndarray

    @staticmethod
    def of(texts: list[bytes]) -> _NameCell:
        length = np.sort(np.fromiter(map(len, texts), dtype=np.int64, count=len(texts)))
        longer = len(texts) // TAIL_SHARE  # names allowed to be longer than the cell
        width = NAME_CELL if longer >= len(texts) else max(NAME_CELL, int(length[-1 - longer]))
        rest = [t[width:] for t in texts]
        tail_len = np.fromiter(map(len, rest), dtype=np.int64, count=len(rest))
        tail = np.frombuffer(b"".join(rest), dtype=np.uint8)
        starts = np.cumsum(tail_len) - tail_len
        return _NameCell(_fixed([t[:width] for t in texts]), tail, starts, tail_len)


def _records(
    cells: list[Cell], n: int, names: tuple[int, _NameCell] | None = None
) -> Iterator[bytes]:
    """Row by row, every cell's text, concatenated. A cell is (texts, codes): row i holds
    texts[codes[i]]; codes None: texts has one text per row, or one for every row. ``names``:
    (which cell holds name heads, the names): the tails of long names are put back after
    their heads."""
    widths = [texts.dtype.itemsize for texts, _ in cells]
    total = sum(widths)
    step = max(1, CHUNK_BYTES // total)
    for a in range(0, n, step):
        b = min(n, a + step)
        rows = np.empty((b - a, total), dtype=np.uint8)
        at = 0
        for (texts, codes), w in zip(cells, widths, strict=True):
            if codes is not None:
                part = texts[codes[a:b]]
            else:
                part = texts if len(texts) == 1 else np.ascontiguousarray(texts[a:b])
            rows[:, at : at + w] = part.view(np.uint8).reshape(-1, w)
            at += w
        flat = rows.reshape(-1)
        text = flat[flat != 0]
        codes = None if names is None else cells[names[0]][1]
        if names is not None and codes is not None:
            end = sum(widths[: names[0] + 1])
            text = _with_tails(rows, text, names[1], codes[a:b], end)
        yield text.tobytes()


def _with_tails(
    rows: np.ndarray, text: np.ndarray, names: _NameCell, codes: np.ndarray, name_end: int
) -> np.ndarray:
    """``text`` (the rows without NULs) with each long name's tail inserted after its head
    (which ends at column ``name_end`` of its row, all of its bytes non-NUL)."""
    length = names.tail_len[codes]
    long = np.flatnonzero(length)
    if long.size == 0:
        return text
    kept = rows != 0
    per_row = kept.sum(axis=1)
    at = (np.cumsum(per_row) - per_row)[long] + kept[long, :name_end].sum(axis=1)
    length = length[long]
    offsets = np.cumsum(length) - length
    src = np.repeat(names.tail_start[codes[long]] - offsets, length) + np.arange(int(length.sum()))
    return np.insert(text, np.repeat(at, length), names.tail[src])


def _const(text: bytes) -> Cell:
    return _fixed([text]), None


def _number_cells(values: np.ndarray, dumps: Callable[..., bytes]) -> np.ndarray:
    """orjson's text of each number of ``values`` (float64[n, m]) as fixed-width S[n, m]; for
    float64[n, m, k] the texts ``v1,...,vk`` of the last axis. Cut out of orjson dumps of
    cache-sized slices (numbers hold no ``,``, ``[`` or ``]``)."""
    n, m = values.shape[:2]
    flat = np.ascontiguousarray(values.reshape(n * m, -1) if values.ndim == 3 else values.ravel())
    step = max(1, NUMBERS_PER_SLICE // (1 if values.ndim == 2 else flat.shape[1]))
    parts = [_texts_of(flat[a : a + step], dumps) for a in range(0, max(len(flat), 1), step)]
    width = max(p.dtype.itemsize for p in parts)
    out = np.zeros(len(flat), dtype=f"S{width}")
    at = 0
    for p in parts:
        out[at : at + len(p)] = p
        at += len(p)
    return out.reshape(n, m)


def _texts_of(flat: np.ndarray, dumps: Callable[..., bytes]) -> np.ndarray:
    """One slice of ``_number_cells``: S[len(flat)] texts of the numbers (1-D input) or of the
    rows (2-D input): the dump split at its separators, in C."""
    import orjson

    if len(flat) == 0:
        return np.zeros(0, dtype="S1")
    raw = dumps(flat, option=orjson.OPT_SERIALIZE_NUMPY)
    items = raw[2:-2].split(b"],[") if flat.ndim == 2 else raw[1:-1].split(b",")
    return np.array(items, dtype=f"S{max(map(len, items))}")


def _table_records(
    parts: DocumentParts,
    names: _NameCell,
    actions: list[bytes],
    patterns: list[bytes],
    dumps: Callable[..., bytes],
) -> Iterator[bytes]:
    """``{"q": {"state": {"allowed": [...], "values": {...}, "fallback": true}, ...}, ...}``
    (q in order of first appearance, states in product order, as ``table_doc``'s dicts), as
    fixed-width records (one per product state)."""
    t = parts.table
    n, n_a = t.values.shape
    if n == 0:
        yield b"{}"
        return
    order, keys, starts = _grouped(t.q_of)
    values = t.values[order]
    lv = None if parts.level_values is None else parts.level_values[order]
    if not np.isfinite(values).all() or (lv is not None and not np.isfinite(lv).all()):
        raise ValueError(NOT_FINITE)
    sep = np.zeros(n, dtype=np.int64)
    sep[starts] = np.arange(1, len(starts) + 1)
    openers = [(b"}," if i else b"") + b'"%d":{' % k for i, k in enumerate(keys.tolist())]
    opening = [b':{"allowed":' + p + b',"values":{' + actions[0] + b":" for p in patterns]
    cells: list[Cell] = [
        (_fixed([b",", *openers]), sep),
        (names.head, t.s_of[order]),
        (_fixed(opening), t.pattern_of[order]),
    ]
    numbers = _number_cells(values, dumps)
    for i in range(n_a):
        cells.append((numbers[:, i], None))
        if i + 1 < n_a:
            cells.append(_const(b"," + actions[i + 1] + b":"))
    fallback = t.fallback[order].astype(np.int64)
    if lv is None:
        cells.append((_fixed([b"}}", b'},"fallback":true}']), fallback))
    else:
        more = b',"level_values":{' + actions[0] + b":["
        cells.append((_fixed([b"}" + more, b'},"fallback":true' + more]), fallback))
        level = _number_cells(lv, dumps)
        for i in range(n_a):
            cells.append((level[:, i], None))
            cells.append(_const(b"]}}" if i + 1 == n_a else b"],%s:[" % actions[i + 1]))
    yield b"{"
    yield from _records(cells, n, (1, names))
    yield b"}}"


def _grouped(q_of: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Product states grouped by automaton state (groups in order of first appearance,
    product order inside), the group keys, and where each group starts."""
    q = q_of.astype(np.int64)
    distinct, first = np.unique(q, return_index=True)
    keys = distinct[np.argsort(first)]
    rank = np.zeros(int(distinct[-1]) + 1, dtype=np.int64)
    rank[keys] = np.arange(keys.size)
    order = np.argsort(rank[q], kind="stable")
    sorted_q = q[order]
    starts = np.flatnonzero(np.concatenate(([True], sorted_q[1:] != sorted_q[:-1])))
    return order, keys, starts


def _support_records(
    mdp: MDP, states: np.ndarray, names: _NameCell, actions: list[bytes]
) -> Iterator[bytes]:
    """``{"state": {"action": ["successor", ...], ...}, ...}`` as ``support_of`` builds it,
    as fixed-width records [lead, name, trail]: one opening each state (``},"s":{``) and one
    per successor (``,"a":["t"`` ... ``,"t"]``)."""
    s_list = np.asarray(states, dtype=np.int64)
    if s_list.size == 0:
        yield b"{}"
        return
    lead, name, trail = _support_codes(mdp, s_list)
    records = len(lead)
    leads = [b"", b"},", b","] + [b"," + a + b":[" for a in actions] + [a + b":[" for a in actions]
    cells: list[Cell] = [
        (_fixed(leads), lead),
        (names.head, name),
        (_fixed([b"", b":{", b"]"]), trail),
    ]
    yield b"{"
    yield from _records(cells, records, (1, names))
    yield b"}}"


def _support_codes(mdp: MDP, s_list: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The support's records [lead, name, trail] as codes (see ``_support_records``)."""
    n_a = mdp.n_actions
    kept, klen, state_of_row = _nonempty_rows(mdp, s_list)
    total = int(klen.sum())
    offsets = np.cumsum(klen) - klen
    succ = mdp.succ[np.repeat(mdp.row_ptr[kept] - offsets, klen) + np.arange(total)]
    n_s = s_list.size
    records = n_s + total
    per_state = np.bincount(state_of_row, weights=klen, minlength=n_s).astype(np.int64)
    state_at = np.arange(n_s) + np.cumsum(per_state) - per_state
    is_state = np.zeros(records, dtype=bool)
    is_state[state_at] = True
    elem_at = np.flatnonzero(~is_state)
    del is_state
    # lead: 0 "", 1 "},", 2 ",", 3 + a: ',"a":[', 3 + n_a + a: '"a":[' (a state's first row)
    lead = np.full(records, 2, dtype=np.int32)
    lead[state_at] = 1
    lead[state_at[0]] = 0
    first_row = np.concatenate(([True], state_of_row[1:] != state_of_row[:-1]))
    lead[elem_at[offsets]] = 3 + first_row * n_a + kept % n_a
    # trail: 0 "", 1 ":{", 2 "]"
    trail = np.zeros(records, dtype=np.int8)
    trail[state_at] = 1
    trail[elem_at[offsets + klen - 1]] = 2
    name = np.empty(records, dtype=np.int32)
    name[state_at] = s_list
    name[elem_at] = succ
    return lead, name, trail
