"""counts.json (format ``ltlshield.counts/1``): validation with JSON paths, and the writer.

Every problem is reported as ``FILE: $.path: what was expected``, naming the first bad value,
so a user can fix the file without reading code. Duplicate object keys and NaN/Infinity
literals (which Python's json module would silently accept) are refused too.

Reading has three paths giving the same ``Counts``, tried in turn. For a large file the
*scan* (``scanned_counts``) reads the big ``counts`` table's bytes in one compiled pass
(``ltlshield._jsonio.scan_counts``, when built: ``CompiledTable``) or with numpy
(``counts_scan``), no Python object per entry, and parses only the rest with orjson. The
*fast* one (``fast_counts``) parses with orjson when installed (else ``json.loads`` without
hooks), flattens the nested tables with one Python step per (state, action) and validates
names and numbers with numpy. Both prove "no duplicate key" in the parsed part by counting
object members against the ``:`` characters of the text (a colon inside a name makes the
counts differ, and then the next path runs). Anything they do not accept -- any problem at
all -- sends the file to the *exact* path, the per-value walk below, which finds and
reports the first problem.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from itertools import chain
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.errors import FormatError
from ltlshield.jsoncheck import SURROGATE_MESSAGE, describe_value_error, lone_surrogate
from ltlshield.jsonio import compiled
from ltlshield.mdp.counts_value import FORMAT, MAX_COUNT, Counts, number_problem
from ltlshield.mdp.csr import canonical_coo
from ltlshield.mdp.space import index_transitions

SCAN_MIN_BYTES = 1 << 20  # smaller files: orjson alone is as fast (and the scan's set-up)
if TYPE_CHECKING:
    from ltlshield.mdp.counts_scan import Table

TOP_KEYS = ("format", "actions", "states", "initial", "labels", "counts", "prior")
FREE_KEYS = ("meta", "comment")  # ignored, for the user's notes


def _path(base: str, key: str) -> str:
    return f'{base}["{key}"]' if not key.isidentifier() else f"{base}.{key}"


class _DuplicateKey(Exception):
    def __init__(self, key: str) -> None:
        self.key = key


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not valid JSON (expected a finite number)")


def parse_json_text(text: str, source: str) -> Any:
    """``json.loads`` refusing duplicate keys and NaN/Infinity, errors as ``FormatError``."""
    try:
        doc = json.loads(text, object_pairs_hook=_no_duplicates, parse_constant=_no_constant)
    except _DuplicateKey as dup:
        raise FormatError(f"{source}: duplicate key {dup.key!r} in an object") from None
    except json.JSONDecodeError as err:
        raise FormatError(f"{source}:{err.lineno}:{err.colno}: invalid JSON: {err.msg}") from None
    except ValueError as err:
        raise FormatError(f"{source}: {describe_value_error(err)}") from None
    except RecursionError:  # json's C scanner recurses once per nesting level
        raise FormatError(f"{source}: invalid JSON: nested too deeply") from None
    bad = lone_surrogate(text, doc)
    if bad is not None:
        raise FormatError(f"{source}: {bad}: {SURROGATE_MESSAGE}")
    return doc


def _loads_fast(data: str | bytes) -> tuple[Any, bool]:
    """(the parsed document or None if the fast parser refused it, whether it was orjson).

    orjson refuses lone surrogates, NaN/Infinity and invalid UTF-8 itself; json's result is
    checked for surrogates by the caller. Bytes go to json only as strict UTF-8 text."""
    try:
        import orjson  # optional: ~2-4x json.loads on large files

        return orjson.loads(data), True
    except ImportError:
        pass
    except Exception:  # orjson.JSONDecodeError and anything else: let the exact path explain
        return None, True
    try:
        text = data.decode("utf-8") if isinstance(data, bytes) else data
        return json.loads(text, parse_constant=_no_constant), False
    except (ValueError, RecursionError):  # UnicodeDecodeError is a ValueError
        return None, False


def _names_fast(value: Any) -> dict[str, int] | None:
    """{name: index} for a non-empty list of distinct non-empty strings, else None."""
    if type(value) is not list or not value or set(map(type, value)) != {str} or "" in value:
        return None
    index = dict(zip(value, range(len(value)), strict=False))
    return index if len(index) == len(value) else None


def _indices(names: list[Any], index: dict[str, int]) -> np.ndarray | None:
    """index[name] per name in one C-level pass; None if a name is unknown (or unhashable)."""
    try:
        return np.fromiter(map(index.__getitem__, names), dtype=np.int64, count=len(names))
    except (KeyError, TypeError):
        return None


def _table_fast(
    table: Any, s_index: dict[str, int], a_index: dict[str, int], integral: bool
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], int] | None:
    """The nested table as canonical COO arrays and its number of object members, or None.

    Every level is flattened by C-level iteration (``map``, ``chain``): no Python statement
    runs per state, action or entry."""
    if type(table) is not dict:
        return None
    per_state = list(table.values())
    if per_state and set(map(type, per_state)) != {dict}:
        return None
    per_action = list(chain.from_iterable(map(dict.values, per_state)))
    if per_action and set(map(type, per_action)) != {dict}:
        return None
    state = _indices(list(table), s_index)
    action = _indices(list(chain.from_iterable(per_state)), a_index)
    names = list(chain.from_iterable(per_action))
    vals = list(chain.from_iterable(map(dict.values, per_action)))
    succ = _indices(names, s_index)
    if state is None or action is None or succ is None:
        return None
    if not set(map(type, vals)) <= ({int} if integral else {int, float}):
        return None  # bools, strings, floats among counts, ...: the exact path explains
    try:
        arr = np.array(vals, dtype=np.int64 if integral else np.float64)
    except OverflowError:
        return None
    if not (arr >= 0).all() or (arr > MAX_COUNT).any():
        return None  # (NaN fails ``arr >= 0``)
    n_a = len(a_index)
    per_state_len = np.fromiter(map(len, per_state), dtype=np.int64, count=len(per_state))
    rows = np.repeat(state * n_a, per_state_len) + action
    lengths = np.fromiter(map(len, per_action), dtype=np.int64, count=len(per_action))
    members = len(per_state) + len(per_action) + len(names)
    dtype = np.int64 if integral else np.float64
    return canonical_coo(np.repeat(rows, lengths), succ, arr, len(s_index), dtype), members


def fast_counts(data: str | bytes) -> Counts | None:
    """counts.json (text, or its UTF-8 bytes: parsed without decoding them when orjson is
    installed) as ``Counts`` when it is valid and a fast path can prove it; None sends the
    caller to ``counts_from_dict(parse_json_text(...))``, which explains any problem.
    Large files (bytes, at least ``SCAN_MIN_BYTES``) try the vectorized table reader first
    (``counts_scan``), then orjson. The caller may pause the garbage collector around it
    (``jsoncheck.gc_paused``).
    """
    if isinstance(data, bytes) and data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]  # a leading BOM is ignored, as RFC 8259 allows (and the exact path)
    if isinstance(data, bytes) and len(data) >= SCAN_MIN_BYTES:
        scanned = scanned_counts(data)
        if scanned is not None:
            return scanned
    obj, by_orjson = _loads_fast(data)
    if not by_orjson and type(obj) is dict:
        text = data.decode("utf-8") if isinstance(data, bytes) else data
        if "\\u" in text and lone_surrogate(text, obj) is not None:
            return None
    return _assemble(obj, data, None)


def scanned_counts(data: bytes) -> Counts | None:
    """counts.json's bytes read with the big ``counts`` table scanned (compiled when
    ``ltlshield._jsonio`` is built, else by numpy: ``counts_scan``) and only the rest -- the
    skeleton, the table replaced by ``{}`` -- parsed by orjson; None when either part
    declines (then ``fast_counts``'s orjson path or the exact path reads the file: same
    result, or the exact message)."""
    if b"\\" in data:
        return None  # an escape: quotes no longer delimit every string
    from ltlshield.mdp.counts_scan import find_table  # (large files only)

    start = find_table(data)
    table = None if start is None else _located(data, start)
    if start is None or table is None or data.find(b'"counts"', table.end) >= 0:
        return None  # (a second '"counts"' after the table: which is the top-level key?)
    skeleton = data[:start] + b"{}" + data[table.end :]
    if isinstance(table, CompiledTable) and table.head is not None and _closes(data, table.end):
        obj = table.head  # the skeleton is the head closed by "}": parsed once, with the names
    else:
        try:
            import orjson

            obj = orjson.loads(skeleton)
        except Exception:  # ImportError, orjson.JSONDecodeError: the general paths decide
            return None
    if type(obj) is not dict or obj.get("counts") != {}:
        return None  # (the one '"counts"' of the file is not the top-level key)
    return _assemble(obj, skeleton, table)


Coo = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True, eq=False)
class CompiledTable:
    """counts.json's table at data[start:end], read by the compiled scanner
    (``ltlshield._jsonio.scan_counts``: the contract of ``counts_scan``, in one pass).
    ``names`` and ``coo``: the (states, actions) it was read with and its entries, when it
    was read before the skeleton was parsed (see ``_located``); else read on demand.
    ``head``: that part's parse (the document itself when only ``}`` follows the table).
    ``found``: the lookup keys of ``_scanned_index`` (from ``head``) and their indices among
    the states, found by the scan from the states' hash table it built (not built again)."""

    data: bytes
    start: int
    end: int
    names: tuple[tuple[str, ...], tuple[str, ...]] | None = None
    coo: tuple[Coo, bool] | None = None
    head: dict[str, Any] | None = None  # the parsed part before the table, closed by "{}}"
    found: tuple[list[Any], list[int]] | None = None

    def read(self, states: tuple[str, ...], actions: tuple[str, ...]) -> tuple[Coo, bool] | None:
        """((row, successor, count) in file order, whether canonical_coo would keep them as
        they are), or None (the general reader decides)."""
        if self.names is not None:
            return self.coo if self.names == (states, actions) else None
        got = _scan(self.data, self.start, states, actions)
        return None if got is None or got[1] != self.end else got[0]


def _scan(
    data: bytes,
    start: int,
    states: tuple[str, ...],
    actions: tuple[str, ...],
    keys: list[Any] | None = None,
) -> tuple[tuple[Coo, bool], int, list[int] | None] | None:
    """The compiled scan of the table at ``start``: ((coo, ordered), end, the indices of
    ``keys`` among ``states`` when given) or None."""
    native = compiled()
    if native is None:
        return None
    cap = (len(data) - start) // 6 + 1  # an entry takes 6 bytes at least ("a":0,)
    row = np.empty(cap, dtype=np.int64)
    succ = np.empty(cap, dtype=np.int32)
    count = np.empty(cap, dtype=np.int64)
    if keys is None:
        got = native.scan_counts(data, start, states, actions, MAX_COUNT, row, succ, count)
    else:
        got = native.scan_counts(data, start, states, actions, MAX_COUNT, row, succ, count, keys)
    if got is None:
        return None
    n, end, ordered = got[:3]
    return (
        ((row[:n], succ[:n], count[:n]), bool(ordered)),
        int(end),
        got[3] if keys is not None else None,
    )


def _head(
    data: bytes, start: int
) -> tuple[dict[str, Any], tuple[str, ...], tuple[str, ...]] | None:
    """(the parsed head, states, actions) when the file before the table holds both (as
    save_counts writes them: the part up to the table, closed by ``{}}``, parses), else None."""
    try:
        import orjson

        head = orjson.loads(data[:start] + b"{}}")
    except Exception:  # ImportError, orjson.JSONDecodeError: not this way
        return None
    if type(head) is not dict:
        return None
    states, actions = head.get("states"), head.get("actions")
    if type(states) is not list or type(actions) is not list:
        return None
    return head, tuple(states), tuple(actions)


def _closes(data: bytes, end: int) -> bool:
    """Only JSON whitespace and one ``}`` after ``end`` (then the skeleton parses as the
    head closed by ``{}}`` does)."""
    return data[end:].strip(b" \t\n\r") == b"}"


def _located(data: bytes, start: int) -> Table | CompiledTable | None:
    """Where the table starting at ``start`` ends: by the compiled scan when it is built
    (read at once with the names when they come before it, else its end found alone),
    else by numpy (``counts_scan.locate_table``)."""
    native = compiled()
    if native is None:
        from ltlshield.mdp.counts_scan import locate_table

        return locate_table(data, start)
    head = _head(data, start)
    if head is not None:
        obj, states, actions = head
        keys = _lookup_keys(obj)
        got = _scan(data, start, states, actions, keys)
        if got is None:
            return None
        found = None if keys is None or got[2] is None else (keys, got[2])
        return CompiledTable(data, start, got[1], (states, actions), got[0], obj, found)
    end = native.table_end(data, start)
    return None if end < 0 else CompiledTable(data, start, end)


def _lookup_keys(obj: dict[str, Any]) -> list[Any] | None:
    """The names ``_scanned_index`` looks up (``initial`` and the labels' keys), or None when
    ``labels`` is not an object (then it looks up nothing)."""
    labels = obj.get("labels", {})
    return [obj.get("initial"), *labels] if type(labels) is dict else None


def _scanned_index(
    obj: dict[str, Any], table: Table | CompiledTable | None
) -> dict[str, int] | None:
    """{name: index} of the states ``initial`` and ``labels`` name, when the compiled scan
    read the table with these very states (so they are distinct non-empty strings: its hash
    of them proved it) and no prior needs all of them; else None (the caller builds the
    whole index). Without the dict of 10^5 names (~15 ms)."""
    native = compiled()
    if native is None or not isinstance(table, CompiledTable) or table.names is None:
        return None
    states, keys = obj.get("states"), _lookup_keys(obj)
    if obj.get("prior", {}) != {} or type(states) is not list or keys is None:
        return None
    if len(states) != len(table.names[0]) or tuple(states) != table.names[0]:
        return None
    if table.found is not None and table.found[0] == keys:
        found: list[int] | None = table.found[1]  # (the scan's: its hash table of the states)
    else:
        found = native.name_indices(table.names[0], keys)
    if found is None:
        return None
    return {k: i for k, i in zip(keys, found, strict=True) if i >= 0 and type(k) is str}


def _assemble(obj: Any, data: str | bytes, table: Table | CompiledTable | None) -> Counts | None:
    """``Counts`` from a parsed document whose names, labels and tables the checks below
    accept (``table``: the scanned ``counts``, the document holding ``{}`` there)."""
    if type(obj) is not dict or obj.get("format") != FORMAT:
        return None
    if any(k not in TOP_KEYS and k not in FREE_KEYS for k in obj):
        return None
    a_index, s_index = _names_fast(obj.get("actions")), _scanned_index(obj, table)
    if s_index is None:
        s_index = _names_fast(obj.get("states"))
    initial, labels = obj.get("initial"), obj.get("labels", {})
    if a_index is None or s_index is None or type(initial) is not str or initial not in s_index:
        return None
    if type(labels) is not dict or any(type(v) is not list for v in labels.values()):
        return None
    members = len(obj) + len(labels)
    prior = _table_fast(obj.get("prior", {}), s_index, a_index, False)
    if table is None:
        counts = _table_fast(obj.get("counts", {}), s_index, a_index, True)
    else:
        from ltlshield.mdp.counts_scan import read_table

        states, actions = tuple(obj["states"]), tuple(obj["actions"])
        if isinstance(table, CompiledTable):
            read = table.read(states, actions)
            coo, ordered = (None, False) if read is None else read
        else:
            coo, ordered = read_table(table, states, actions), False
        if coo is not None and not ordered:
            coo = canonical_coo(*coo, len(obj["states"]), np.int64)
        counts = None if coo is None else (coo, 0)
    if counts is None or prior is None:
        return None
    colons = data.count(b":") if isinstance(data, bytes) else data.count(":")
    if members + counts[1] + prior[1] != colons:
        return None  # duplicate keys (or a colon inside a name, or objects under meta/comment)
    try:  # labels by the exact walk (names and initial are checked above)
        sets, label_of = _labels(obj, s_index, "counts.json", len(obj["states"]))
    except FormatError:
        return None
    (row, succ, count), (prow, psucc, pval) = counts[0], prior[0]
    return Counts(
        tuple(obj["states"]), tuple(obj["actions"]), s_index[initial], tuple(sets), label_of,
        row, succ, count, prow, psucc, pval,
    )  # fmt: skip


def _fail(source: str, path: str, msg: str) -> FormatError:
    return FormatError(f"{source}: {path}: {msg}")


def _names(obj: dict[str, Any], key: str, source: str) -> list[str]:
    path = f"$.{key}"
    if key not in obj:
        raise _fail(source, "$", f"missing key {key!r} (expected a list of {key} names)")
    value = obj[key]
    if not isinstance(value, list) or not value:
        raise _fail(source, path, f"expected a non-empty list of names, got {value!r:.60}")
    seen: set[str] = set()
    for i, name in enumerate(value):
        if not isinstance(name, str) or not name:
            raise _fail(source, f"{path}[{i}]", f"expected a non-empty string, got {name!r}")
        if name in seen:
            raise _fail(source, f"{path}[{i}]", f"duplicate name {name!r}")
        seen.add(name)
    return value


def _table(
    obj: dict[str, Any],
    key: str,
    s_index: dict[str, int],
    a_index: dict[str, int],
    integral: bool,
    source: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nested ``{s: {a: {s': n}}}`` object as COO arrays (row, succ, value).

    The walk checks the object's shape (and the names that key an object, so the path of an
    unknown state or action is that of its key); each leaf ``(s, a, s', n)`` then goes through
    the one validator of name-based transitions, ``space.index_transitions``.
    """
    table = obj.get(key, {})
    base = f"$.{key}"
    if not isinstance(table, dict):
        raise _fail(source, base, "expected an object {state: {action: {successor: count}}}")
    paths: list[str] = []

    def leaves() -> Iterator[tuple[str, str, str, Any]]:
        for s, per_action in table.items():
            ps = _path(base, s)
            if s not in s_index:
                raise _fail(source, ps, f"unknown state {s!r}")
            if not isinstance(per_action, dict):
                raise _fail(source, ps, "expected an object {action: {successor: count}}")
            for a, per_succ in per_action.items():
                pa = _path(ps, a)
                if a not in a_index:
                    raise _fail(source, pa, f"unknown action {a!r}")
                if not isinstance(per_succ, dict):
                    raise _fail(source, pa, "expected an object {successor: count}")
                for s2, n in per_succ.items():
                    paths.append(_path(pa, s2))
                    yield s, a, s2, n

    row, succ, vals = index_transitions(
        leaves(), s_index, a_index, where=lambda k, part: f"{source}: {paths[k]}",
        check=lambda n: number_problem(n, integral), successor="successor state",
        error=FormatError,
    )  # fmt: skip
    dtype = np.int64 if integral else np.float64
    return canonical_coo(row, succ, np.array(vals, dtype=dtype), len(s_index), dtype)


def _labels(
    obj: dict[str, Any], s_index: dict[str, int], source: str, n_states: int | None = None
) -> tuple[dict[frozenset[str], int], np.ndarray]:
    """The label sets (the empty one first) and each state's index into them (``s_index``
    may hold only the labelled states when ``n_states`` is given)."""
    labels = obj.get("labels", {})
    if not isinstance(labels, dict):
        raise _fail(source, "$.labels", "expected an object {state: [proposition, ...]}")
    sets: dict[frozenset[str], int] = {frozenset(): 0}
    label_of = np.zeros(len(s_index) if n_states is None else n_states, dtype=np.int32)
    for s, props in labels.items():
        ps = _path("$.labels", s)
        if s not in s_index:
            raise _fail(source, ps, f"unknown state {s!r}")
        if not isinstance(props, list):
            raise _fail(source, ps, f"expected a list of proposition names, got {props!r:.60}")
        for i, p in enumerate(props):
            if not isinstance(p, str) or not p:
                raise _fail(source, f"{ps}[{i}]", f"expected a proposition name, got {p!r}")
        fs = frozenset(props)
        label_of[s_index[s]] = sets.setdefault(fs, len(sets))
    return sets, label_of


def counts_from_dict(obj: Any, source: str = "counts.json") -> Counts:
    """Validate a parsed counts.json object; the first problem raises ``FormatError``.

    Raises
    ------
    FormatError
        (a ``ValueError``) ``source: $.json.path: what was expected``.

    Examples
    --------
    >>> doc = {"format": "ltlshield.counts/1", "actions": ["go"], "states": ["s", "t"],
    ...        "initial": "s", "counts": {"s": {"go": {"t": 3}}}}
    >>> c = counts_from_dict(doc)
    >>> c.count.tolist(), counts_to_dict(c)["counts"]
    ([3], {'s': {'go': {'t': 3}}})
    >>> counts_from_dict({**doc, "counts": {"s": {"go": {"u": 1}}}})
    Traceback (most recent call last):
    ...
    ltlshield.errors.FormatError: counts.json: $.counts.s.go.u: unknown successor state 'u'
    """
    if not isinstance(obj, dict):
        raise _fail(source, "$", "expected a JSON object with format, actions, states, ...")
    fmt = obj.get("format")
    if fmt != FORMAT:
        raise _fail(source, "$.format", f"expected {FORMAT!r}, got {fmt!r}")
    for key in obj:
        if key not in TOP_KEYS and key not in FREE_KEYS:
            raise _fail(source, _path("$", key), f"unknown key (expected one of {TOP_KEYS})")
    actions = _names(obj, "actions", source)
    states = _names(obj, "states", source)
    s_index = {n: i for i, n in enumerate(states)}
    a_index = {n: i for i, n in enumerate(actions)}
    if "initial" not in obj:
        raise _fail(source, "$", "missing key 'initial' (expected the initial state's name)")
    initial = obj["initial"]
    if not isinstance(initial, str) or initial not in s_index:
        raise _fail(source, "$.initial", f"expected the name of a state, got {initial!r}")

    sets, label_of = _labels(obj, s_index, source)
    row, succ, count = _table(obj, "counts", s_index, a_index, True, source)
    prow, psucc, pval = _table(obj, "prior", s_index, a_index, False, source)
    return Counts(
        tuple(states), tuple(actions), s_index[initial], tuple(sets), label_of,
        row, succ, count, prow, psucc, pval,
    )  # fmt: skip


def _nested(counts: Counts, row: np.ndarray, succ: np.ndarray, vals: list[Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    n_a = counts.n_actions
    for r, s2, v in zip(row.tolist(), succ.tolist(), vals, strict=True):
        s, a = divmod(r, n_a)
        per_a = out.setdefault(counts.states[s], {})
        per_a.setdefault(counts.actions[a], {})[counts.states[s2]] = v
    return out


def counts_to_dict(counts: Counts) -> dict[str, Any]:
    """The counts.json object for ``counts`` (labels only for states that have some)."""
    obj: dict[str, Any] = {
        "format": FORMAT,
        "actions": list(counts.actions),
        "states": list(counts.states),
        "initial": counts.states[counts.initial],
        "labels": counts.labels_dict(),
        "counts": _nested(counts, counts.row, counts.succ, counts.count.tolist()),
    }
    if counts.has_prior:
        pv = [int(v) if float(v).is_integer() else float(v) for v in counts.prior_value.tolist()]
        obj["prior"] = _nested(counts, counts.prior_row, counts.prior_succ, pv)
    return obj
