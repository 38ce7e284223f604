"""Checks on parsed JSON that Python's ``json`` module does not make (standard library only).

``json.loads`` accepts ``"\\ud800"``: a lone UTF-16 surrogate, which is not a Unicode
character, so the string cannot be printed or written as UTF-8 later (a crash far from the
file that caused it). ``lone_surrogate`` finds the first such string with its JSON path; it
walks the document only when the text contains a surrogate escape, so valid files pay one
regular-expression search. ``describe_value_error`` turns the ``ValueError`` messages of
``json.loads`` that are not syntax errors (integers with too many digits) into plain words.
``gc_paused`` holds the cyclic garbage collector off while a large document is parsed and
flattened, or while many formula nodes are built (logic/ast.py re-exports it): the package's
one definition, here because this is the lowest layer every user of it may import.
"""

from __future__ import annotations

import gc
import re
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


@contextmanager
def gc_paused() -> Iterator[None]:
    """No cyclic garbage collection inside the block (restored after, also on errors).

    Parsing a large JSON document creates millions of containers that cannot form cycles;
    every 700 of them trigger a collection, and the full ones walk everything parsed so far.
    On a 44 MB counts.json that was 40 % of the reading time, on a 42 MB shield.json two
    thirds of ``Shield.load`` (docs/shield.md, Performance). Formulas are an acyclic DAG
    (reference counting frees them) and bulk rewrites of them are several times faster
    paused (logic/ast.py). Objects still alive when the block ends are walked by the next
    collection: free what is not kept inside the block (``ShieldTable.load`` does). Nested
    use is fine; the previous state is restored."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


# A high surrogate escape not followed by a low one, or a low one not preceded by a high one.
_LONE = re.compile(
    r"\\u[dD][89abAB][0-9a-fA-F]{2}(?!\\u[dD][c-fC-F][0-9a-fA-F]{2})"
    r"|(?<!\\u[dD][89abAB][0-9a-fA-F]{2})\\u[dD][c-fC-F][0-9a-fA-F]{2}"
)


def _bad(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return True
    return False


def _key_path(base: str, key: str) -> str:
    return f"{base}.{key}" if key.isidentifier() else f"{base}[{key!r}]"


def lone_surrogate(text: str, doc: Any) -> str | None:
    """The JSON path of the first string (key or value) holding a lone surrogate, or None."""
    if "\\u" not in text or _LONE.search(text) is None:
        return None
    stack: list[tuple[str, Any]] = [("$", doc)]
    while stack:  # iterative: the document may be nested deeply
        path, value = stack.pop()
        if isinstance(value, str):
            if _bad(value):
                return path
        elif isinstance(value, dict):
            items = list(value.items())
            for key, item in reversed(items):
                if _bad(key):
                    return f"{path} (an object key)"
                stack.append((_key_path(path, key), item))
        elif isinstance(value, list):
            stack.extend((f"{path}[{i}]", item) for i, item in reversed(list(enumerate(value))))
    return None


SURROGATE_MESSAGE = "invalid string: a lone UTF-16 surrogate escape (\\ud800-\\udfff) is not text"


def describe_value_error(err: ValueError) -> str:
    """A plain message for a ``ValueError`` raised by ``json.loads``."""
    text = str(err)
    if "integer string conversion" in text:
        return "a number with more than 4300 digits (too large for any count or value)"
    return text
