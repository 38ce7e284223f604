"""shield.json's big parts read from the file's bytes by the compiled scan
(``ltlshield._jsonio``), without a Python object per product state: accept-only.

``Shield.load`` of a large shield spends most of its time building and checking Python
objects: orjson's parse of ~7 containers per product state, the bulk checks over them, and
freeing them (docs/shield.md, "End to end, ninth session"). Here the ``table`` object is
read by ``scan_shield_table`` straight into the runtime's arrays (``shield.table.Table``),
the ``support`` object (read again only if asked for) is checked to be well-formed JSON by
``names_value_end``, and only the rest -- the *skeleton*, both replaced by ``{}`` -- is
parsed by orjson and checked by ``check_shield_doc`` as before.

It only accepts: a file with a backslash, a ``/2`` (prioritized) file, a table or support
the kernels decline (see their docstrings), a value out of range, an allowed list not ranked
safest first, ``"table"`` or ``"support"`` anywhere else in the skeleton -- anything gives
None, and the caller reads the file the general way (the same shield, or the exact message).
Standard library and numpy only (the runtime's rule); None when the extension or orjson is
missing.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np

from ltlshield.errors import FormatError
from ltlshield.jsonio import compiled
from ltlshield.shield.fileformat import FORMAT, VALUE_TOLERANCE, ShieldData, _ranked

__all__ = ["scanned_shield"]

_TABLE = re.compile(rb'"table"[ \t\n\r]*:[ \t\n\r]*\{')
_SUPPORT = re.compile(rb'[ \t\n\r]*,[ \t\n\r]*"support"[ \t\n\r]*:[ \t\n\r]*')


def scanned_shield(
    raw: bytes, source: str, check: Callable[..., ShieldData]
) -> tuple[ShieldData, dict[str, Any]] | None:
    """(the validated shield, its stats) of shield.json's bytes, read with the table and the
    support scanned (``check`` is ``fileformat.check_shield_doc``); None when the compiled
    scan or orjson is missing or anything declines (see the module docstring)."""
    native = compiled()
    if native is None or b"\\" in raw:
        return None
    try:
        import orjson
    except ImportError:
        return None
    m = _TABLE.search(raw)
    if m is None:
        return None
    start = m.end() - 1
    try:
        head = orjson.loads(raw[:start] + b"{}}")
    except orjson.JSONDecodeError:
        return None
    if type(head) is not dict or head.get("format") != FORMAT:
        return None  # (the prioritized /2 format: the general reader)
    states, actions = head.get("states"), head.get("actions")
    if type(states) is not list or type(actions) is not list or not states or not actions:
        return None
    got = _table(native, raw, start, tuple(states), tuple(actions))
    if got is None:
        return None
    table, end = got
    skeleton = _skeleton(native, raw, start, end)
    if skeleton is None:
        return None
    try:
        doc = orjson.loads(skeleton)
    except orjson.JSONDecodeError:
        return None
    if type(doc) is not dict or doc.get("table") != {} or doc.get("support", {}) != {}:
        return None
    if _top_level(skeleton, b'"table"') != 1 or _top_level(skeleton, b'"support"') > 1:
        return None  # (a second top-level "table": which one is the document's?)
    if doc.get("states") != states or doc.get("actions") != actions:
        return None

    def reread() -> dict[str, Any]:
        again: dict[str, Any] = orjson.loads(raw)
        return again

    def fitted(n_q: int) -> Any:
        if len(table.q_of) and int(table.q_of.max()) >= n_q:
            raise FormatError(f"{source}: $.table: an automaton state out of range")
        return table

    try:
        data = check(doc, source, reread=reread, table=fitted)
    except FormatError:
        return None
    stats = doc.get("stats")
    return data, stats if isinstance(stats, dict) else {}


def _table(
    native: Any, raw: bytes, start: int, states: tuple[str, ...], actions: tuple[str, ...]
) -> tuple[Any, int] | None:
    """The table at ``start`` as ``shield.table.Table`` and the offset after it, or None."""
    from ltlshield.shield.table import Table

    n_a = len(actions)
    cap = (len(raw) - start) // (17 + 6 * n_a) + 1  # an entry's bytes at least
    q_of = np.empty(cap, dtype=np.int32)
    s_of = np.empty(cap, dtype=np.int32)
    pattern_of = np.empty(cap, dtype=np.int64)
    values = np.empty(cap * n_a, dtype=np.float64)
    fallback = np.empty(cap, dtype=bool)
    items = np.empty(min(cap * n_a, 1 << 22), dtype=np.int32)
    starts = np.empty(min(cap, 1 << 20) + 1, dtype=np.int64)
    got = native.scan_shield_table(
        raw, start, states, actions, q_of, s_of, pattern_of, values, fallback, items, starts
    )
    if got is None or got[0] == 0:
        return None
    n, n_pat, end = got
    vals = values[: n * n_a].reshape(n, n_a)
    if vals.min() < -VALUE_TOLERANCE or vals.max() > 1.0 + VALUE_TOLERANCE:
        return None
    patterns = [
        [actions[a] for a in items[b:e].tolist()]
        for b, e in zip(starts[:n_pat].tolist(), starts[1 : n_pat + 1].tolist(), strict=True)
    ]
    pattern = pattern_of[:n]
    if not _ranked(vals, pattern, [tuple(p) for p in patterns], actions):
        return None
    table = Table(
        actions, states, s_of[:n], q_of[:n], vals, patterns, pattern, fallback[:n]
    )  # fmt: skip
    return table, int(end)


_STRING = re.compile(rb'"[^"]*"')


def _top_level(skeleton: bytes, key: bytes) -> int:
    """How many times ``key`` (a string token) is a key of the top-level object, in a
    backslash-free skeleton that parsed: there every occurrence is a string token, and it is
    top-level when the text after it closes exactly one more object or array than it opens
    (counted with the strings removed)."""
    n = 0
    for m in re.finditer(re.escape(key), skeleton):
        rest = _STRING.sub(b"", skeleton[m.end() :])
        n += rest.count(b"}") + rest.count(b"]") - rest.count(b"{") - rest.count(b"[") == 1
    return n


def _skeleton(native: Any, raw: bytes, start: int, end: int) -> bytes | None:
    """The file with the table (at start..end) and the support after it replaced by ``{}``;
    None when the support is not well-formed names-only JSON."""
    m = _SUPPORT.match(raw, end)
    if m is None:
        return raw[:start] + b"{}" + raw[end:]
    value_end = native.names_value_end(raw, m.end())
    if value_end < 0:
        return None
    return raw[:start] + b"{}" + raw[end : m.end()] + b"{}" + raw[value_end:]
