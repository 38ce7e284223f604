"""The shield at run time: an immutable table, light cursors over it, and ``Shield``.

- ``ShieldTable`` is what shield.json holds: per product state (q, s) the ranked allowed
  tuple, its frozenset and bool mask, the values, the fallback flag and the automaton successor
  per action. The decisions stay the arrays synthesis or the file gave; a product state's entry
  is compiled on its first lookup and kept (shield/entries.py), so building a table from a
  solve costs vectorized numpy, not a Python object per state. Its content never changes after
  construction, so any number of cursors (one per vectorized sub-environment, say) share it.
- ``ShieldCursor`` is the Mealy machine's memory over a table: the current (s, q), the counters
  (decisions, interventions, violations, unknown visits) and the ``on_unknown`` policy. Choosing
  and stepping cost a few dictionary lookups.
- ``Shield`` is a cursor that owns its table (``Shield.load``, ``Shield.from_dict``,
  ``synthesize``): every method it had before the split, so existing code keeps working.
  ``shield.cursor()`` gives further independent cursors over the same table.

Imports only the standard library, numpy and the stdlib-only parts of ltlshield (automata.safety,
errors, shield.fileformat, shield.rule), so a deployed agent does not pull in the synthesis stack.

>>> import ltlshield.shield.runtime as rt
>>> sorted(n for n in ("ShieldTable", "ShieldCursor", "Shield") if hasattr(rt, n))
['Shield', 'ShieldCursor', 'ShieldTable']
"""

from __future__ import annotations

import itertools
import json
import os
import warnings
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from ltlshield.automata.letters import letter_table
from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.errors import FormatError, RuntimeShieldError
from ltlshield.jsoncheck import gc_paused
from ltlshield.shield.entries import EntryRow, LazyEntries, label_classes_from_codes
from ltlshield.shield.fileformat import (
    ShieldData,
    Support,
    check_shield_doc,
    read_shield_text,
)
from ltlshield.shield.rule import Rule
from ltlshield.shield.table_scan import scanned_shield

__all__ = [
    "MONITOR_CACHE_MAX",
    "ON_UNKNOWN",
    "Shield",
    "ShieldCursor",
    "ShieldTable",
    "ShieldWarning",
    "monitor_entry",
    "state_name",
]

# Compiled entry: (allowed ranked, allowed set, values in action order, successor q per action,
# fallback, allowed mask in action order, doomed: every action violates at once). Entries with
# the same allowed list share the tuple, the frozenset and the (read-only) mask.
_Compiled = tuple[
    tuple[str, ...], frozenset[str], Sequence[float], dict[str, int], bool, np.ndarray, bool
]
MonitorFn = Callable[[int, str], _Compiled]
# (stats, support) -> the compact JSON as consecutive byte pieces, or None
TextBuilder = Callable[[Mapping[str, Any], bool], Iterable[bytes] | None]
_NO_ENTRY: _Compiled = ((), frozenset(), (), {}, False, np.zeros(0, dtype=bool), False)

ON_UNKNOWN = ("raise", "monitor")
WARN_MIN_DECISIONS = 1000  # decisions before the "overrides most proposals" warning may fire


class ShieldWarning(UserWarning):
    """A shield that is legal but probably not what its user wants (vacuous, overriding)."""


MONITOR_CACHE_MAX = 1 << 16  # monitor-mode entries kept per table (issue 12: bounded memory)


def state_name(state: Hashable) -> str:
    """The one rule for MDP state names: strings as they are, other hashables by ``str()``.

    Used at build, save, load and run time alike, so ``0`` and ``"0"`` name the same state.
    ``None`` and unhashable values are refused (``RuntimeShieldError``, also a ``ValueError``
    once errors.py makes it one).

    >>> state_name(3), state_name("3"), state_name((1, 2))
    ('3', '3', '(1, 2)')
    """
    if type(state) is str:
        return state
    if state is None:
        raise RuntimeShieldError("a state name cannot be None")
    try:
        hash(state)
    except TypeError:
        raise RuntimeShieldError(
            f"a state must be hashable (a name), got {type(state).__name__} {state!r}"
        ) from None
    return str(state)


# Read-only masks by (allowed actions, action index) content: the tables of an online
# shield's re-syntheses share most of their ranked lists (hundreds at 10^5 product states).
_MASKS: dict[tuple[tuple[str, ...], tuple[tuple[str, int], ...], int], np.ndarray] = {}


def _frozen_mask(allowed: Sequence[str], index: Mapping[str, int], n: int) -> np.ndarray:
    """The read-only bool mask of ``allowed`` over ``n`` actions numbered by ``index``
    (shared between tables: masks are never written)."""
    key = (tuple(allowed), tuple(index.items()), n)
    mask = _MASKS.get(key)
    if mask is None:
        mask = np.zeros(n, dtype=bool)
        mask[[index[a] for a in allowed]] = True
        mask.setflags(write=False)
        if len(_MASKS) >= 4096:
            _MASKS.clear()
        _MASKS[key] = mask
    return mask


def _label_classes(
    states: Sequence[str], labels: Mapping[str, frozenset[str]]
) -> tuple[dict[str, int], list[frozenset[str]]]:
    """Per state its label class (0 = no label, then by first appearance) and the classes'
    label sets (``entries.label_index_from_codes`` does the same from label codes in bulk)."""
    of_state, label_sets = _label_class_array(states, labels)
    return dict(zip(states, of_state.tolist(), strict=True)), label_sets


def _label_class_array(
    states: Sequence[str], labels: Mapping[str, frozenset[str]]
) -> tuple[np.ndarray, list[frozenset[str]]]:
    """``_label_classes`` with the classes as an int64 array in state order. C-level: each
    state's set gets the position of its first appearance (``setdefault`` with a counter),
    numbered in that order."""
    empty: frozenset[str] = frozenset()
    labs = list(map(labels.get, states, itertools.repeat(empty)))
    first: dict[frozenset[str], int] = {empty: -1}
    ids = np.fromiter(map(first.setdefault, labs, itertools.count()), np.int64, len(labs))
    distinct, label_of = np.unique(np.concatenate(([-1], ids)), return_inverse=True)
    label_sets = [empty] + [labs[i] for i in distinct[1:].tolist()]
    return label_of[1:].astype(np.int64, copy=False), label_sets


def monitor_entry(
    actions: tuple[str, ...],
    nexts: dict[str, int],
    doomed: bool,
    lost: Callable[[str, int], bool],
) -> _Compiled:
    """A fail-safe entry: block actions that violate at once or that ``lost(action, q')`` says
    may reach a doomed state; if nothing is left, every action not violating at once (all if
    none). Values 0.0, marked fallback."""
    live = tuple(a for a in actions if nexts[a] != SINK)
    ok = tuple(a for a in live if not lost(a, nexts[a])) or live or actions
    index = {a: i for i, a in enumerate(actions)}
    mask = _frozen_mask(ok, index, len(actions))
    return (ok, frozenset(ok), [0.0] * len(actions), nexts, True, mask, doomed)


def _orjson_dumps(doc: dict[str, Any]) -> str | None:
    """Compact JSON by orjson (several times faster than json.dumps on large shields), or
    None when orjson is missing or declines the document (then json.dumps writes it). Only
    used when saving: loading and stepping import nothing but the standard library and numpy.
    NaN/Infinity are refused as json.dumps(allow_nan=False) refuses them (orjson would write
    null)."""
    try:
        import orjson
    except ImportError:
        return None
    try:
        text: str = orjson.dumps(doc).decode("utf-8")
    except (TypeError, orjson.JSONEncodeError):
        return None
    # orjson writes NaN/Infinity as null: a null the small parts do not explain sends the
    # whole document through the exact check (the table and support hold no None values)
    small = {k: v for k, v in doc.items() if k not in ("table", "support")}
    if text.count("null") > orjson.dumps(small).count(b"null") and _has_nonfinite(doc):
        raise ValueError("Out of range float values are not JSON compliant")
    return text


def _has_nonfinite(value: Any) -> bool:
    """Some float in the (nested) value is NaN or infinite."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, float):
            if v != v or v in (float("inf"), float("-inf")):
                return True
        elif isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list | tuple):
            stack.extend(v)
    return False


def _load_fast(
    source: str,
) -> tuple[ShieldData, Callable[[], dict[str, Any]], dict[str, Any]] | None:
    """(data, the document parsed again from the file's bytes, its stats) of a valid
    shield.json: its table and support scanned by the compiled kernels when they are built
    (shield/table_scan.py), else parsed by orjson; None when
    orjson is missing, or refuses the file, or the checks do (then the exact path reads it and
    explains). The parsed document is freed on return (see ``ShieldTable.load``)."""
    try:
        import orjson  # optional: not a runtime dependency
    except ImportError:
        return None
    try:
        with open(source, "rb") as handle:
            raw = handle.read()
    except OSError:
        return None

    def reread() -> dict[str, Any]:
        again: dict[str, Any] = orjson.loads(raw)
        return again

    scanned = scanned_shield(raw, source, check_shield_doc)  # table and support scanned
    if scanned is not None:
        return scanned[0], reread, scanned[1]
    try:
        doc = orjson.loads(raw)
    except (orjson.JSONDecodeError, ValueError, RecursionError):
        return None
    if type(doc) is not dict:
        return None

    try:
        return check_shield_doc(doc, source, reread=reread), reread, _stats_of(doc)
    except FormatError:
        return None


def _stats_of(doc: Mapping[str, Any]) -> dict[str, Any]:
    raw = doc.get("stats")
    return raw if isinstance(raw, dict) else {}


# The last answers of _successors_by_label by (automaton identity, letters): every table of
# an online shield's re-syntheses asks the same ones (~0.1 ms each at MiniGrid's sizes).
_SUCCESSORS: list[tuple[tuple[Any, ...], tuple[list[list[dict[str, int]]], list[list[bool]]]]] = []


def _successors_by_label(
    aut: SafetyAutomaton,
    label_sets: Sequence[frozenset[str]],
    actions: tuple[str, ...],
    action_props: Mapping[str, frozenset[str]] | None,
) -> tuple[list[list[dict[str, int]]], list[list[bool]]]:
    """Per automaton state and label class, ``{action: successor q}`` and whether every action
    violates (the letters defined once, in automata/letters.py). Shared, never mutated: the
    last two answers are kept by the automaton's identity and equal letters."""
    key = (tuple(label_sets), actions, None if action_props is None else dict(action_props))
    for (kept_aut, *kept_key), got in _SUCCESSORS:
        if kept_aut is aut and tuple(kept_key) == key:
            return got
    # (n_q, n_labels * n_actions)
    delta = letter_table(aut, label_sets, actions, action_props).tolist()
    n_a = len(actions)
    nexts = [
        [dict(zip(actions, row[li * n_a : (li + 1) * n_a], strict=True))
         for li in range(len(label_sets))]
        for row in delta
    ]  # fmt: skip
    doomed = [[all(q2 == SINK for q2 in row.values()) for row in by_label] for by_label in nexts]
    _SUCCESSORS.insert(0, ((aut, *key), (nexts, doomed)))
    del _SUCCESSORS[2:]
    return nexts, doomed


class ShieldTable:
    """The compiled, immutable shield table (what shield.json holds).

    Build one with ``ShieldTable.load(path)``, ``ShieldTable.from_dict(obj)`` or synthesis;
    step through it with ``table.cursor()``. Lookups by product state: ``allowed_in``,
    ``values_in``, ``fallback_in``, ``next_q``, ``product_states``.
    """

    __slots__ = (
        "__weakref__",
        "_doc",
        "_doc_builder",
        "_label_index",
        "_lazy",
        "_monitor_cache",
        "_state_class",
        "_support",
        "_text_builder",
        "action_index",
        "action_set",
        "actions",
        "data",
        "doomed_by_label",
        "entries",
        "next_by_label",
        "stats",
    )

    def __init__(
        self,
        data: ShieldData,
        doc: dict[str, Any] | None,
        *,
        doc_builder: Callable[[], dict[str, Any]] | None = None,
        text_builder: TextBuilder | None = None,
        stats: Mapping[str, Any] | None = None,
    ) -> None:
        """Compile ``data``; ``doc`` is its shield.json (or built on demand by ``doc_builder``).
        ``text_builder(stats, support)`` writes the compact JSON of that document without
        building it (synthesis: shield/document.py), or returns None to let json do it."""
        if doc is None and doc_builder is None:
            raise ValueError("a shield table needs its document or a function building it")
        self.data = data
        self._doc = doc
        self._doc_builder = doc_builder
        self._text_builder = text_builder
        self._support: Support | None = None
        self.actions: tuple[str, ...] = data.actions
        self.action_set = frozenset(data.actions)
        self.action_index = {a: i for i, a in enumerate(data.actions)}
        if stats is None:
            raw = (doc or {}).get("stats")
            stats = raw if isinstance(raw, dict) else {}
        self.stats: dict[str, Any] = dict(stats)
        self._monitor_cache: dict[tuple[int, str], _Compiled] = {}
        self._compile()

    # ------------------------------------------------------------------ construction

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> ShieldTable:
        """Read and validate a shield.json file (json only, nothing is executed).

        Parsed by orjson when it is installed (optional; several times faster than json on
        large files), else by json. Whatever orjson or the checks refuse is read again by
        the exact path (json, strict), so every error message is the one json gives."""
        source = os.fspath(path)
        # The parsed document (about 7 containers per product state) is freed before the
        # collector is back on: kept, the collector's first pass after ``gc_paused`` walked
        # all of it (0.3-0.45 s of ~1 s at 10^5 product states). The table keeps the file's
        # text instead and parses it again if ``to_dict`` or ``support`` asks for it.
        with gc_paused():
            fast = _load_fast(source)
            if fast is not None:
                return cls(fast[0], None, doc_builder=fast[1], stats=fast[2])
            try:
                with open(source, encoding="utf-8") as handle:
                    text = handle.read()
            except OSError as err:
                raise FormatError(f"{source}: cannot read: {err.strerror or err}") from None
            except UnicodeDecodeError:
                raise FormatError(f"{source}: not a UTF-8 text file") from None
            doc = read_shield_text(text, source)
            data = check_shield_doc(doc, source, reread=lambda: read_shield_text(text, source))
            stats = _stats_of(doc)
            del doc
            return cls(data, None, doc_builder=lambda: read_shield_text(text, source), stats=stats)

    @classmethod
    def from_dict(cls, obj: Mapping[str, Any], *, source: str = "<shield>") -> ShieldTable:
        """Validate a shield.json document already parsed into Python objects."""
        if not isinstance(obj, Mapping):
            raise FormatError(f"{source}: $: expected a JSON object")
        doc = dict(obj)
        with gc_paused():
            return cls(check_shield_doc(doc, source), doc)

    def cursor(self, *, on_unknown: str = "raise") -> ShieldCursor:
        """A new cursor at the table's initial product state, counters at zero."""
        return ShieldCursor(self, on_unknown=on_unknown)

    def to_dict(self, *, support: bool = True) -> dict[str, Any]:
        """The shield.json document (top level copied; treat nested values as read-only).

        ``support=False`` leaves out the MDP successors (only the product DOT view uses them).
        """
        if self._doc is None:
            assert self._doc_builder is not None
            self._doc = self._doc_builder()
            self._doc_builder = None
        doc = dict(self._doc)
        if self.stats:
            doc["stats"] = self.stats
        if not support:
            doc.pop("support", None)
        return doc

    def to_json(self, *, indent: int | None = None, support: bool = True) -> str:
        """The shield.json text: compact by default, ``indent`` spaces per level if given."""
        if indent is None:
            raw = self._fast_json(support)
            if raw is not None:
                return b"".join(raw).decode("utf-8")
        doc = self.to_dict(support=support)
        if indent is None:
            fast = _orjson_dumps(doc)
            if fast is not None:
                return fast
        separators = (",", ":") if indent is None else None
        return json.dumps(
            doc, indent=indent, separators=separators, allow_nan=False, ensure_ascii=False
        )

    def to_json_bytes(self, *, support: bool = True) -> bytes:
        """The compact shield.json as UTF-8 bytes (what ``save`` writes, without the newline)."""
        return b"".join(self._json_pieces(support))

    def _json_pieces(self, support: bool) -> Iterable[bytes]:
        raw = self._fast_json(support)
        return raw if raw is not None else [self.to_json(support=support).encode("utf-8")]

    def _fast_json(self, support: bool) -> Iterable[bytes] | None:
        """The compact JSON written from the table's arrays (synthesized tables), or None."""
        if self._doc is not None or self._text_builder is None:
            return None
        return self._text_builder(self.stats, support)

    def save(self, path: str | os.PathLike[str], *, support: bool = True) -> None:
        """Write shield.json atomically (temp file + rename); see ``to_dict`` for ``support``."""
        from ltlshield.atomic import write_bytes_atomic

        # the pieces are made as the file is written (the document is never held whole)
        write_bytes_atomic(path, itertools.chain(self._json_pieces(support), (b"\n",)))

    def _compile(self) -> None:
        """The label classes and automaton successors; the entries stay the table's arrays
        (from synthesis or from the file), compiled per product state on first use
        (shield/entries.py: ``LazyEntries``)."""
        d = self.data
        aut: SafetyAutomaton = d.automaton
        t = d.arrays
        if getattr(t, "label_of", None) is not None:  # synthesis: from the MDP's label codes
            classes, label_sets = label_classes_from_codes(t.label_of, t.label_sets)
        else:
            classes, label_sets = _label_class_array(d.states, d.labels)
        self._state_class = classes
        self._label_index: dict[str, int] | None = None
        if not (t.state_names is d.states or tuple(t.state_names) == d.states):
            classes = np.fromiter(  # the table's own state order (not the case for our files)
                map(self.label_index.__getitem__, t.state_names), np.int64, len(t.state_names)
            )
        self.next_by_label, self.doomed_by_label = _successors_by_label(
            aut, label_sets, d.actions, d.action_props
        )
        n_a = len(d.actions)
        a_index = self.action_index
        self._lazy = LazyEntries(
            t, aut.n_states, classes, self.next_by_label, self.doomed_by_label,
            lambda p: _frozen_mask(p, a_index, n_a),
        )  # fmt: skip
        # per q the mapping {MDP state name: compiled entry}, compiled on first use
        self.entries: list[EntryRow] = self._lazy.rows

    @property
    def label_index(self) -> dict[str, int]:
        """``{MDP state name: label class}`` (the index into ``next_by_label[q]``), built on
        first use (stepping does not need it)."""
        if self._label_index is None:
            states = self.data.states
            self._label_index = dict(zip(states, self._state_class.tolist(), strict=True))
        return self._label_index

    def carry(self, q: int, state: str, old: ShieldTable) -> None:
        """Compile the entry of (state, q) from the product index ``old`` (an earlier table)
        has for it, when that is (state, q) here too (``LazyEntries.carried``): a cursor's
        rebind onto a re-synthesized table then scans no state names."""
        self._lazy.carried(q, state, old._lazy)

    def build_index(self) -> None:
        """Build every automaton state's index {MDP state name: product state} now, as a
        long-running cursor ends up doing (stepping builds them on demand: after a few
        lookups per automaton state). For a predictable first-visit latency, and what
        benchmarks/bench_synth_inprocess.py times as "index"."""
        for q in range(len(self.entries)):
            self._lazy.index(q)

    @property
    def caches(self) -> list[dict[str, _Compiled]]:
        """Per q the entries compiled so far (what a cursor's step looks up first)."""
        return self._lazy.caches

    # ------------------------------------------------------------------ lookups

    @property
    def rule(self) -> Rule:
        """The rule the table was built with."""
        return self.data.mode

    mode = rule

    @property
    def spec(self) -> str:
        return self.data.spec

    @property
    def states(self) -> tuple[str, ...]:
        return self.data.states

    @property
    def automaton(self) -> SafetyAutomaton:
        result: SafetyAutomaton = self.data.automaton
        return result

    @property
    def initial(self) -> tuple[str, int]:
        """The initial product state (MDP state, automaton state)."""
        return self.data.initial_state, self.data.initial_q

    @property
    def support(self) -> Support:
        """MDP successor states per (state, action) as synthesis saw them (may be empty)."""
        if self._support is None:
            self._support = self.data.support()
        return self._support

    @property
    def n_product_states(self) -> int:
        return sum(self._lazy.sizes)

    def covers(self, state: str, q: int) -> bool:
        """True when the table has an entry for product state (state, q)."""
        return 0 <= q < len(self.entries) and state in self.entries[q]

    def product_states(self) -> list[tuple[str, int]]:
        """Every (MDP state, automaton state) the table covers."""
        return [(s, q) for q, row in enumerate(self.entries) for s in row]

    def allowed_in(self, state: str, q: int) -> list[str]:
        """Allowed actions (safest first) in product state (state, q)."""
        return list(self.entry(q, state, "raise")[0])

    def values_in(self, state: str, q: int) -> dict[str, float]:
        return dict(zip(self.actions, self.entry(q, state, "raise")[2], strict=True))

    def fallback_in(self, state: str, q: int) -> bool:
        return self.entry(q, state, "raise")[4]

    @property
    def levels(self) -> tuple[str, ...]:
        """The names of a prioritized shield's levels (``safety[N]``), most important first;
        () for an ordinary shield."""
        return tuple(level.name for level in self.data.levels)

    def level_values_in(
        self, state: str, q: int, *, covered: bool = True
    ) -> dict[str, list[float]]:
        """{action: [value of level 1, level 2, ...]} in (state, q) of a prioritized shield.
        ``covered=False`` answers 0 for every level where the table has no entry."""
        get = self.data.level_values
        if get is None:
            raise RuntimeShieldError("level_values: this shield has no priority levels")
        try:
            rows = get(q, state)
        except KeyError:
            if covered:
                self.entry(q, state, "raise")  # names the uncovered product state
            rows = [[0.0] * len(self.data.levels)] * len(self.actions)
        return {a: list(row) for a, row in zip(self.actions, rows, strict=True)}

    def next_q(self, state: str, q: int, action: str) -> int:
        """Automaton state after ``action`` in (state, q); SINK (-1) if it violates at once."""
        self.check_q(q)
        li = self.label_index.get(state, 0)
        try:
            return self.next_by_label[q][li][action]
        except (KeyError, TypeError):
            raise RuntimeShieldError(f"unknown action {action!r}") from None

    def check_q(self, q: int) -> None:
        if isinstance(q, bool) or not isinstance(q, int) or not 0 <= q < len(self.entries):
            raise RuntimeShieldError(
                f"unknown automaton state {q!r} (expected 0..{len(self.entries) - 1})"
            )

    def entry(self, q: int, state: str, on_unknown: str) -> _Compiled:
        """The compiled entry of (state, q); outside the table per ``on_unknown``."""
        self.check_q(q)
        try:
            entry = self.entries[q].get(state)
        except TypeError:
            entry = None
            state = state_name(state)  # raises for unhashable states
        if entry is not None:
            return entry
        if on_unknown == "raise":
            what = "product state" if state in self.label_index else "MDP state"
            raise RuntimeShieldError(
                f"unknown {what} ({state!r}, q={q}): not covered by the shield "
                "(pass on_unknown='monitor' for a one-step fail-safe)"
            )
        return self.monitor_entry(q, state)

    def monitor_entry(self, q: int, state: str) -> _Compiled:
        """The fail-safe entry of an uncovered (state, q) (``on_unknown="monitor"``).

        Conservative with what the table knows: an action is blocked if it violates at once,
        or if a successor that synthesis saw for (state, action) (the ``support``) is doomed
        under the automaton state it leads to (every action there violates at once, e.g. a
        hole for ``G !hole``). If that blocks everything, the actions not violating at once are
        allowed (all of them if none). Values are 0.0 and the entry counts as a fallback.
        Cached per (q, state), at most ``MONITOR_CACHE_MAX`` entries.
        """
        key = (q, state)
        cached = self._monitor_cache.get(key)
        if cached is not None:
            return cached
        li = self.label_index.get(state, 0)
        succ = self.support.get(state, {}) if state in self.label_index else {}
        label_index, doomed = self.label_index, self.doomed_by_label

        def lost(a: str, q2: int) -> bool:
            return any(doomed[q2][label_index.get(s2, 0)] for s2 in succ.get(a, ()))

        entry = monitor_entry(
            self.actions, self.next_by_label[q][li], self.doomed_by_label[q][li], lost
        )
        if len(self._monitor_cache) >= MONITOR_CACHE_MAX:
            self._monitor_cache.clear()  # bounded: recomputing an entry is cheap
        self._monitor_cache[key] = entry
        return entry

    def __repr__(self) -> str:
        return (
            f"ShieldTable({self.data.mode.describe()}, {len(self.actions)} actions, "
            f"{self.n_product_states} product states)"
        )


class ShieldCursor:
    """Where one agent is in a shield table: (s, q), the counters, the ``on_unknown`` policy.

    ``on_unknown`` says what happens in a product state the table does not cover (an MDP state
    the model never saw, or one it deemed unreachable): ``"raise"`` (default) raises
    ``RuntimeShieldError``; ``"monitor"`` falls back to a one-step monitor that allows every
    action not violating the spec at once (value 0.0, ``known`` False) and counts the visit.
    Unknown *action* names always raise. A step with an action that violates the spec at once
    counts a violation and restarts the monitor from the automaton's initial state. A call
    that raises changes nothing.
    """

    __slots__ = (
        "_actions",
        "_entry",
        "_monitor",
        "_q",
        "_state",
        "_table",
        "_violations",
        "_warned",
        "decisions",
        "interventions",
        "on_unknown",
        "table",
        "unknown_visits",
    )

    def __init__(
        self, table: ShieldTable, *, on_unknown: str = "raise", monitor: MonitorFn | None = None
    ) -> None:
        if on_unknown not in ON_UNKNOWN:
            raise ValueError(f"on_unknown must be one of {ON_UNKNOWN}, got {on_unknown!r}")
        self.on_unknown = on_unknown
        # the fail-safe entry of uncovered states, if not the table's (online shields know
        # labels and successors the table does not)
        self._monitor = monitor
        self._warned = False
        self._bind(table)
        self.decisions = 0
        self.interventions = 0
        self._violations = 0
        self.unknown_visits = 0
        self._entry = _NO_ENTRY
        self.reset()

    def _bind(self, table: ShieldTable) -> None:
        self.table = table
        self._table = table.caches
        self._actions = table.action_set

    def rebind(self, table: ShieldTable, state: str | None = None, q: int | None = None) -> None:
        """Move to another table (a re-synthesized one), keeping the counters; continue in
        (state, q), default the current product state. Raises (changing nothing) if the new
        table cannot hold it."""
        state = self._state if state is None else state
        q = self._q if q is None else q
        old = self.table, self._table, self._actions
        if isinstance(state, str):
            table.carry(q, state, self.table)
        self._bind(table)
        try:
            self.reset(state, q)
        except BaseException:
            self.table, self._table, self._actions = old
            raise

    def cursor(self) -> ShieldCursor:
        """A new independent cursor over the same table (same ``on_unknown``)."""
        return ShieldCursor(self.table, on_unknown=self.on_unknown, monitor=self._monitor)

    # ------------------------------------------------------------------ stepping

    def reset(self, state: Hashable | None = None, q: int | None = None) -> None:
        """Start an episode in MDP state ``state`` (default: the table's initial state)."""
        data = self.table.data
        name = data.initial_state if state is None else state_name(state)
        q = data.initial_q if q is None else q
        entry = self._lookup(q, name)  # raises before anything changes
        # A doomed state left by reset keeps its (pending) violation; one entered by reset is
        # not a violation of this episode until a step makes it one (the step out of it).
        self._violations += self._entry[6] - entry[6]
        self._entry = entry
        self._state, self._q = name, q
        if not self._warned and self.decisions >= WARN_MIN_DECISIONS:
            self._check_interventions()

    def _check_interventions(self) -> None:
        """Warn once when the shield overrides most (over three quarters) of the agent's
        proposals."""
        if 4 * self.interventions > 3 * self.decisions:
            self._warned = True
            warnings.warn(
                f"the shield overrode {self.interventions} of {self.decisions} proposals: the "
                f"rule ({self.table.rule.describe()}) blocks most of what the agent tries; "
                "check the labels and the model, or allow more risk (--max-risk D, "
                "Rule.max_risk(delta))",
                ShieldWarning,
                stacklevel=3,
            )

    def allowed(self) -> list[str]:
        """Actions allowed now, safest first (never empty)."""
        return list(self._entry[0])

    def is_allowed(self, action: str) -> bool:
        try:
            return action in self._entry[1]
        except TypeError:
            return False

    def mask(self) -> np.ndarray:
        """bool[n_actions], in the table's action order: allowed now (read-only, shared)."""
        return self._entry[5]

    def choose(self, candidates: Sequence[str]) -> str:
        """The first allowed candidate in the agent's order, else the safest allowed action.

        Counts a decision, and an intervention when the result is not ``candidates[0]``
        (a call that raises counts nothing). A list or tuple of known action names is
        answered here; anything else (a string, an unknown action, something that is not a
        name, another iterable) goes through ``_choose_among``.
        """
        kind = type(candidates)
        if kind is list or kind is tuple:
            entry = self._entry
            allowed = entry[1]
            try:
                for c in candidates:
                    if c in allowed:
                        self.decisions += 1
                        if c is not candidates[0]:  # (equal to it: it was allowed first)
                            self.interventions += 1
                        return c
                    if c not in self._actions:
                        break  # unknown: _choose_among raises
                else:
                    self.decisions += 1
                    if candidates:
                        self.interventions += 1
                    return entry[0][0]
            except TypeError:  # not a name: _choose_among says so
                pass
        return self._choose_among(candidates)

    def _choose_among(self, candidates: Sequence[str]) -> str:
        """``choose`` for what is not a list or tuple of known names: any other iterable of
        names, or the error for a string, an unknown action or something that is not a name
        (raised before anything is counted)."""
        entry = self._entry
        allowed = entry[1]
        kind = type(candidates)
        if kind is not tuple and kind is not list and isinstance(candidates, str):
            raise RuntimeShieldError(  # a string is a sequence of letters, not of actions
                f"choose expects a list of action names, got the string {candidates!r} "
                f"(write choose([{candidates!r}]))"
            )
        try:
            for i, c in enumerate(candidates):
                if c in allowed:
                    self.decisions += 1
                    if i:
                        self.interventions += 1
                    return c
                if c not in self._actions:
                    raise RuntimeShieldError(
                        f"unknown action {c!r}; the shield knows {self._names()}"
                    )
        except TypeError:
            raise RuntimeShieldError(
                f"choose expects a list of action names, got {candidates!r}"
            ) from None
        self.decisions += 1
        if candidates:
            self.interventions += 1
        return entry[0][0]

    def step(self, action: str, next_state: Hashable) -> None:
        """Advance the memory: ``action`` was executed and the MDP reached ``next_state``.

        A violation is counted at the step that makes it: when the action violates the spec
        at once, or when the state reached is *doomed* (every action there violates at once,
        e.g. a hole for ``G !hole``: the violation is certain, and the episode may end there).
        The step out of a doomed state is that same violation, not counted again. After a
        violation at once the monitor restarts from the automaton's initial state.

        The common case (no violation at once, the entry reached compiled already) is two
        lookups and the three stores; ``_reach`` does the rest.
        """
        try:
            q2 = self._entry[3][action]
        except (KeyError, TypeError):
            raise RuntimeShieldError(
                f"unknown action {action!r}; the shield knows {self._names()}"
            ) from None
        if q2 != SINK:
            try:
                entry = self._table[q2][next_state]  # type: ignore[index]
            except (KeyError, TypeError):  # not compiled yet, uncovered, not a str or unhashable
                pass
            else:
                self._entry = entry
                self._q = q2
                self._state = next_state  # type: ignore[assignment]  # a key: a str
                return
        self._reach(q2, next_state)

    def _reach(self, q2: int, next_state: Hashable) -> None:
        """``step`` past its common case, from the automaton state ``q2`` the action leads to
        (SINK: a violation at once): the entry looked up by the naming rule, compiled or
        looked up per ``on_unknown`` (raising before anything changes)."""
        violated = q2 == SINK
        if violated:
            q2 = self.table.data.initial_q
        try:
            entry = self._table[q2].get(next_state)  # type: ignore[call-overload]
        except TypeError:  # unhashable: state_name says so
            entry = None
        name: str = next_state  # type: ignore[assignment]
        if entry is None:
            if type(next_state) is not str:  # the one naming rule: str() of any hashable
                name = state_name(next_state)
                entry = self._table[q2].get(name)
            if entry is None:  # uncovered: raises (on_unknown="raise") before anything changes
                entry = self._lookup(q2, name)
        if violated:  # out of a doomed state, this turns its pending violation into a counted one
            self._violations += 1
        self._entry = entry
        self._q = q2
        self._state = name

    @property
    def violations(self) -> int:
        """Violations so far, each counted at the step that makes it (see ``step``); a doomed
        state reached counts at once (it is the entry's pending violation)."""
        return self._violations + self._entry[6]

    @violations.setter
    def violations(self, value: int) -> None:
        self._violations = value - self._entry[6]

    def value(self, action: str) -> float:
        """Safety value of ``action`` now (probability of no violation within the horizon)."""
        try:
            return self._entry[2][self.table.action_index[action]]
        except (KeyError, TypeError):
            raise RuntimeShieldError(
                f"unknown action {action!r}; the shield knows {self._names()}"
            ) from None

    @property
    def levels(self) -> tuple[str, ...]:
        """The names of a prioritized shield's levels, most important first (else ())."""
        return self.table.levels

    def level_values(self) -> dict[str, list[float]]:
        """Every action's value for every level now (prioritized shields; level 1 first).
        ``value(a)`` is level 1's; in a product state the table does not cover
        (``on_unknown="monitor"``) every value is 0, as ``values()`` says."""
        return self.table.level_values_in(self._state, self._q, covered=False)

    def values(self) -> dict[str, float]:
        """Safety values of every action now."""
        return dict(zip(self.table.actions, self._entry[2], strict=True))

    def reset_counters(self) -> None:
        self.decisions = self.interventions = self.violations = self.unknown_visits = 0

    def counters(self) -> dict[str, int]:
        """decisions, interventions, violations and unknown_visits as a dict."""
        return {
            "decisions": self.decisions,
            "interventions": self.interventions,
            "violations": self.violations,
            "unknown_visits": self.unknown_visits,
        }

    # ------------------------------------------------------------------ inspection

    @property
    def state(self) -> str:
        """The current MDP state."""
        return self._state

    @property
    def q(self) -> int:
        """The current automaton state (the shield's memory)."""
        return self._q

    automaton_state = q

    @property
    def fallback(self) -> bool:
        """True when no action meets the rule here, so the safest ones are allowed."""
        return self._entry[4]

    @property
    def known(self) -> bool:
        """False while in a product state the table does not cover (``on_unknown="monitor"``)."""
        # the current entry, when covered, is compiled and kept: one lookup in the cache
        return self._state in self._table[self._q]

    @property
    def actions(self) -> tuple[str, ...]:
        return self.table.actions

    def _names(self) -> str:
        return ", ".join(self.table.actions)

    def _lookup(self, q: int, state: str) -> _Compiled:
        table = self.table
        table.check_q(q)
        entry = table.entries[q].get(state)
        if entry is not None:
            return entry
        monitor = self._monitor
        if monitor is not None and self.on_unknown == "monitor":
            entry = monitor(q, state)
        else:
            entry = table.entry(q, state, self.on_unknown)  # raises under "raise"
        self.unknown_visits += 1
        return entry

    def __repr__(self) -> str:
        rule = self.table.data.mode.describe()
        return f"{type(self).__name__}({rule}, at ({self._state!r}, {self._q}))"


class Shield(ShieldCursor):
    """A loaded shield: ``Shield.load(path)``, ``Shield.from_dict(obj)`` or ``synthesize(...)``.

    A cursor (see ``ShieldCursor``) that owns its ``ShieldTable``; the table's lookups and
    serialization are available here too. ``shield.cursor()`` gives another cursor over the
    same table (one per vectorized sub-environment).
    """

    __slots__ = ()

    def __init__(
        self,
        data: ShieldData | ShieldTable,
        doc: dict[str, Any] | None = None,
        *,
        on_unknown: str = "raise",
        doc_builder: Callable[[], dict[str, Any]] | None = None,
        monitor: MonitorFn | None = None,
    ) -> None:
        """Compile ``data`` (or wrap an existing table); ``doc`` is its shield.json."""
        if on_unknown not in ON_UNKNOWN:
            raise ValueError(f"on_unknown must be one of {ON_UNKNOWN}, got {on_unknown!r}")
        table = data if isinstance(data, ShieldTable) else ShieldTable(
            data, doc, doc_builder=doc_builder
        )  # fmt: skip
        super().__init__(table, on_unknown=on_unknown, monitor=monitor)

    # ------------------------------------------------------------------ construction

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, on_unknown: str = "raise") -> Shield:
        """Read and validate a shield.json file (json only, nothing is executed)."""
        return cls(ShieldTable.load(path), on_unknown=on_unknown)

    @classmethod
    def from_dict(
        cls, obj: Mapping[str, Any], *, on_unknown: str = "raise", source: str = "<shield>"
    ) -> Shield:
        """Validate a shield.json document already parsed into Python objects."""
        return cls(ShieldTable.from_dict(obj, source=source), on_unknown=on_unknown)

    def to_dict(self, *, support: bool = True) -> dict[str, Any]:
        """The shield.json document (see ``ShieldTable.to_dict``)."""
        return self.table.to_dict(support=support)

    def to_json(self, *, indent: int | None = None, support: bool = True) -> str:
        return self.table.to_json(indent=indent, support=support)

    def to_json_bytes(self, *, support: bool = True) -> bytes:
        """The compact shield.json as UTF-8 bytes (see ``ShieldTable.to_json_bytes``)."""
        return self.table.to_json_bytes(support=support)

    def save(self, path: str | os.PathLike[str], *, support: bool = True) -> None:
        """Write shield.json atomically (temp file + rename)."""
        self.table.save(path, support=support)

    # ------------------------------------------------------------------ the table's views

    @property
    def data(self) -> ShieldData:
        return self.table.data

    @property
    def stats(self) -> dict[str, Any]:
        """Sizes, timings, unsafe and fallback states of the synthesis (saved in the file)."""
        return self.table.stats

    @property
    def states(self) -> tuple[str, ...]:
        return self.table.states

    @property
    def mode(self) -> Rule:
        return self.table.rule

    @property
    def rule(self) -> Rule:
        return self.table.rule

    @property
    def spec(self) -> str:
        return self.table.spec

    @property
    def support(self) -> Support:
        """MDP successor states per (state, action) as synthesis saw them (may be empty)."""
        return self.table.support

    @property
    def automaton(self) -> SafetyAutomaton:
        return self.table.automaton

    @property
    def n_product_states(self) -> int:
        return self.table.n_product_states

    def allowed_in(self, state: str, q: int) -> list[str]:
        """Allowed actions (safest first) in product state (state, q), without moving."""
        return list(self._lookup(q, state_name(state))[0])

    def values_in(self, state: str, q: int) -> dict[str, float]:
        return dict(zip(self.table.actions, self._lookup(q, state_name(state))[2], strict=True))

    def fallback_in(self, state: str, q: int) -> bool:
        return self._lookup(q, state_name(state))[4]

    def next_q(self, state: str, q: int, action: str) -> int:
        """Automaton state after ``action`` in (state, q); SINK (-1) if it violates at once."""
        return self.table.next_q(state_name(state), q, action)

    def product_states(self) -> list[tuple[str, int]]:
        """Every (MDP state, automaton state) the table covers."""
        return self.table.product_states()

    def __repr__(self) -> str:
        return (
            f"Shield({self.table.data.mode.describe()}, {len(self.table.actions)} actions, "
            f"{self.n_product_states} product states, at ({self._state!r}, {self._q}))"
        )
