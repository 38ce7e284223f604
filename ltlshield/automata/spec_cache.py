"""Translated spec files, cached per user: a repeated ``ltlshield synth`` skips Lark and dd.

Parsing and translating a spec costs ~0.1 s of a fresh command (importing Lark and dd, Lark's
lexer set-up, the BDD translation) although the monitor of a given file never changes. Here a
spec file's bytes map to what synthesis takes from them -- the monitor (``to_json_obj`` plus
its formula), the formula's Spot text and the declared propositions -- in a small JSON file
of the user cache (``logic/user_cache``: owned by the user, a SHA-256 line, never a pickle)
named by the SHA-256 of the spec file's bytes and of the *stamp*: name, size and modification
time of every file of ``ltlshield/logic``, ``ltlshield/automata``, ``ltlshield/shield`` (which
composes the parts), the grammar and the installed Lark and dd, so editing or upgrading any
of them misses the cache. Only a
translation that succeeded is stored, and only when its monitor reads back equal (so every
error and its message still come from the parser); at most ``MAX_ENTRIES`` files are kept,
the oldest dropped first. (A hit reads only its own file: one file of all entries grew to
4.5 MB under the test suite, 0.25 s to read.)
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import json
import os
import sys
from typing import Any

from ltlshield.automata.safety import SafetyAutomaton, automaton_from_json_obj
from ltlshield.logic.user_cache import cache_folder, read_checked, sha256, write_checked

MAX_ENTRIES = 64
Entry = tuple[SafetyAutomaton, str, tuple[str, ...], tuple[str, ...]]  # SpecParts' fields
_PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _folders() -> list[str]:
    """The folders whose files decide a translation (ours first, then Lark's and dd's)."""
    ours = [os.path.join(_PACKAGE, name) for name in ("logic", "automata", "shield", "grammars")]
    for name in ("lark", "dd"):
        found = importlib.util.find_spec(name)  # (a top-level name: nothing is imported)
        ours += list(found.submodule_search_locations or []) if found is not None else [name]
    return ours


@functools.cache
def stamp() -> bytes:
    """Digest of name, size and mtime of every file in ``_folders()`` (and the Python)."""
    h = sha256(sys.version.encode())
    for folder in _folders():
        h.update(b"\0" + os.fsencode(folder))
        try:
            entries = sorted(os.scandir(folder), key=lambda e: e.name)
        except OSError:
            continue
        for e in entries:
            if e.is_file():
                st = e.stat()
                h.update(b"%s %d %d\n" % (os.fsencode(e.name), st.st_size, st.st_mtime_ns))
    return h.digest()


def _path(folder: str, data: bytes) -> str:
    """The entry's file: named by the SHA-256 of the stamp and the spec file's bytes."""
    major, minor = sys.version_info[:2]
    key = sha256(stamp() + data).hexdigest()
    return os.path.join(folder, f"spec-py{major}{minor}-{key}.json")


def _decoded(obj: Any) -> Entry:
    aut = automaton_from_json_obj(obj["automaton"])
    aut = SafetyAutomaton(aut.ap, aut.n_states, aut.initial, aut.edges, aut.names, obj["formula"])
    state, action = (tuple(obj[k]) for k in ("state_props", "action_props"))
    if type(obj["text"]) is not str or not all(type(p) is str for p in state + action):
        raise TypeError("not a cached spec")
    return aut, obj["text"], state, action


def lookup(data: bytes) -> Entry | None:
    """The cached parts of the spec file with these bytes, or None."""
    folder = cache_folder()
    body = None if folder is None else read_checked(_path(folder, data))
    try:
        return None if body is None else _decoded(json.loads(body))
    except Exception:  # a stale or odd entry: translate again
        return None


def store(data: bytes, entry: Entry) -> None:
    """Keep ``entry`` for these bytes when it reads back equal (then drop the oldest entries
    beyond ``MAX_ENTRIES``); failures are ignored."""
    aut, text, state, action = entry
    obj = {
        "automaton": aut.to_json_obj(), "formula": aut.formula, "text": text,
        "state_props": list(state), "action_props": list(action),
    }  # fmt: skip
    folder = cache_folder()
    try:
        if folder is None or _decoded(json.loads(json.dumps(obj))) != entry:
            return
    except Exception:  # (a guard the runtime's reader would not give back the same)
        return
    write_checked(_path(folder, data), json.dumps(obj, separators=(",", ":")).encode("utf-8"))
    with contextlib.suppress(OSError):
        found = [e for e in os.scandir(folder) if e.name.startswith("spec-py") and e.is_file()]
        found.sort(key=lambda e: e.stat().st_mtime_ns)
        for old in found[: max(0, len(found) - MAX_ENTRIES)]:
            os.unlink(old.path)
