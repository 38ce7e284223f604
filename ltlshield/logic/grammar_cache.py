"""A cache of the LALR tables of the LTL grammar that never unpickles anything.

Building the tables costs ~0.1 s at every CLI start; loading them costs a few ms. Lark's own
cache is a pickle, and unpickling a file someone else could write runs their code. Here the
tables are stored as JSON (``Lark.memo_serialize``, with tuples and non-string keys tagged)
and handed back to Lark as plain data, so a planted file can at worst fail to load. A cache
file is used only when ``logic/user_cache`` accepts it (owned by the current user, in a safe
folder, its SHA-256 line matching); anything else is ignored and the tables are rebuilt (and
rewritten when the folder is safe). The file name carries the grammar digest and the Lark and
Python versions.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
from collections.abc import Callable
from typing import Any

from lark import Lark
from lark import __version__ as lark_version
from lark.grammar import Rule
from lark.lexer import TerminalDef

from ltlshield.logic.user_cache import cache_folder, read_checked, write_checked

_RUNTIME_OPTIONS = ("transformer", "lexer_callbacks", "postlex", "tree_class", "_plugins")


def _encode(value: Any) -> Any:
    """JSON-ready form: tuples as {"t": [...]}, dicts as {"d": [[key, value], ...]}."""
    if isinstance(value, tuple):
        return {"t": [_encode(v) for v in value]}
    if isinstance(value, list):
        return [_encode(v) for v in value]
    if isinstance(value, dict):
        return {"d": [[_encode(k), _encode(v)] for k, v in value.items()]}
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(f"cannot cache a {type(value).__name__}")


def _decode(obj: dict[str, Any]) -> Any:
    """``json.loads`` object hook undoing ``_encode`` (bottom-up, so no second walk)."""
    if "t" in obj:
        return tuple(obj["t"])
    return {key: value for key, value in obj["d"]}


def _path(folder: str, grammar: str, start: str) -> str:
    digest = hashlib.sha256(grammar.encode("utf-8")).hexdigest()[:16]
    py = "".join(map(str, sys.version_info[:2]))
    return os.path.join(folder, f"ltl-{start}-{digest}-lark{lark_version}-py{py}.json")


def _read(path: str) -> Any | None:
    """The decoded tables, or None (missing, not ours, writable by others, corrupt)."""
    body = read_checked(path)
    if body is None:
        return None
    try:
        return json.loads(body, object_hook=_decode)
    except (ValueError, KeyError, TypeError):
        return None


def _write(path: str, lark: Lark) -> None:
    """Store the tables atomically (0600 temp file, then rename); failures are ignored."""
    data, memo = lark.memo_serialize([TerminalDef, Rule])
    data["options"] = {k: v for k, v in data["options"].items() if k not in _RUNTIME_OPTIONS}
    try:
        body = json.dumps(_encode({"data": data, "memo": memo}), separators=(",", ":"))
    except TypeError:
        return
    write_checked(path, body.encode("utf-8"))


def cached_lark(
    grammar: str, start: str, runtime: dict[str, Any], build: Callable[[], Lark]
) -> Lark:
    """A Lark parser for ``start``: loaded from a safe cache file, else ``build()`` (and saved).

    ``runtime`` holds the options that are not data (transformer, lexer callbacks); they are
    passed to Lark when loading.
    """
    folder = cache_folder()
    path = _path(folder, grammar, start) if folder is not None else None
    if path is not None:
        tables = _read(path)
        if tables is not None:
            with contextlib.suppress(Exception):  # a stale or odd file: rebuild instead
                inst = Lark.__new__(Lark)
                return inst._load(tables, **runtime)
    lark = build()
    if path is not None:
        _write(path, lark)
    return lark
