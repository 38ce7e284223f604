"""shield.json reading and validation (standard library and numpy, never executes file content).

``read_shield_text`` parses JSON strictly (NaN/Infinity refused); ``check_shield_doc`` walks the
document once and returns ``ShieldData``: the parts the runtime compiles into lookup tables,
the table as arrays (``shield.table.Table``, as synthesis hands it over). Each ``table[q]`` is
checked in bulk first (C-level iteration and numpy, no Python statement per entry); when that
declines, the entry-by-entry walk runs and names the first problem. Every problem raises
``FormatError`` naming the source and the JSON path of the first problem.

Declared sizes are never trusted: the automaton's ``states`` must be backed by the edges or
names the file holds, and the tables the runtime compiles are bounded (``MAX_*`` below,
docs/limits.md) before anything is allocated. Every value used as a name is checked to be a
string before it is hashed, so junk types are format errors, not crashes.
"""

from __future__ import annotations

import itertools
import json
import math
import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ltlshield.automata.limits import unbacked_states
from ltlshield.errors import FormatError, UserError
from ltlshield.jsoncheck import SURROGATE_MESSAGE, describe_value_error, lone_surrogate
from ltlshield.shield.rule import KINDS, SUPPORTS, Mode, Rule

FORMAT = "ltlshield.shield/1"
FORMAT_LEVELS = "ltlshield.shield/2"  # /1 plus prioritized levels (shield/levels_format.py)
MODES = KINDS
SUPPORT_KINDS = SUPPORTS  # Rule.support (mdp/confidence.py)
VALUE_TOLERANCE = 1e-9  # values may exceed [0, 1] by rounding noise of the solver

# Limits (docs/limits.md); the automaton's declared ``states`` is checked by
# ``automata.limits.unbacked_states`` (a limit, and backed by the file's edges/names).
# The runtime precomputes the automaton successor for every (q, label set, action): this many
# cells at most, checked before compiling (2*10^6 cells took 0.3 GB and 0.8 s to load with the
# dict-based runtime of December 2026: 10^7 took 1.3 GB and 7 s).
MAX_TRANSITION_CELLS = 2_000_000
# Guard cubes leaving one automaton state (their pairwise disjointness is checked).
MAX_CUBES_PER_STATE = 1 << 14

# One table entry as the runtime needs it: allowed (ranked), values in action order, fallback.
Entry = tuple[tuple[str, ...], Sequence[float], bool]
Support = dict[str, dict[str, Sequence[str]]]  # successor MDP states per (state, action)


@dataclass(frozen=True)
class ShieldData:
    """A validated shield.json, in the shapes the runtime compiles (see runtime.Shield)."""

    spec: str
    mode: Rule
    actions: tuple[str, ...]
    states: tuple[str, ...]
    labels: dict[str, frozenset[str]]
    automaton: Any  # SafetyAutomaton (typed loosely to keep this module import-light)
    action_props: dict[str, frozenset[str]]
    initial_state: str
    initial_q: int
    # The optional ``support`` key, parsed and validated on first use (only DOT needs it).
    support: Callable[[], Support]
    # The table as arrays (shield.table.Table), from synthesis or from the file's ``table``.
    arrays: Any
    # Prioritized shields (format /2, shield/levels_format.py): the levels, and per product
    # state (q, s) every action's value for every level (in action order); () / None otherwise.
    levels: tuple[Any, ...] = ()
    level_values: Callable[[int, str], Any] | None = None


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a valid JSON number")


def read_shield_text(text: str, source: str) -> dict[str, Any]:
    """Parse strict JSON (no NaN/Infinity); the top level must be an object."""
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as err:
        raise FormatError(f"{source}:{err.lineno}:{err.colno}: not valid JSON: {err.msg}") from None
    except ValueError as err:
        raise FormatError(f"{source}: not valid JSON: {describe_value_error(err)}") from None
    except RecursionError:
        raise FormatError(f"{source}: not valid JSON: nested too deeply") from None
    if not isinstance(doc, dict):
        raise FormatError(f"{source}: $: expected a JSON object, got {_kind(doc)}")
    bad = lone_surrogate(text, doc)
    if bad is not None:
        raise FormatError(f"{source}: {bad}: {SURROGATE_MESSAGE}")
    return doc


def _kind(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


class _Checker:
    """Helpers that raise FormatError with ``source: path: message``."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, message: str) -> FormatError:
        return FormatError(f"{self.source}: {path}: {message}")

    def get(self, obj: Mapping[str, Any], key: str, path: str) -> Any:
        if key not in obj:
            raise self.fail(path, f"missing required key {key!r}")
        return obj[key]

    def obj(self, value: Any, path: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(path, f"expected an object, got {_kind(value)}")
        return value

    def names(self, value: Any, path: str, *, nonempty: bool = False) -> tuple[str, ...]:
        if not isinstance(value, list):
            raise self.fail(path, f"expected an array of strings, got {_kind(value)}")
        if (value or not nonempty) and _distinct_names(value):  # C-level; else find the problem
            return tuple(value)
        seen: set[str] = set()
        for i, item in enumerate(value):
            if not isinstance(item, str) or not item:
                raise self.fail(f"{path}[{i}]", f"expected a non-empty string, got {_kind(item)}")
            if item in seen:
                raise self.fail(f"{path}[{i}]", f"duplicate name {item!r}")
            seen.add(item)
        if nonempty and not value:
            raise self.fail(path, "expected at least one name")
        return tuple(value)

    def integer(self, value: Any, path: str, lo: int, hi: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f"expected an integer, got {_kind(value)}")
        if value < lo or (hi is not None and value > hi):
            bound = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
            raise self.fail(path, f"expected an integer {bound}, got {value}")
        return value

    def number(self, value: Any, path: str, lo: float, hi: float) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(path, f"expected a number, got {_kind(value)}")
        x = float(value)
        if not (math.isfinite(x) and lo <= x <= hi):
            raise self.fail(path, f"expected a number in [{lo:g}, {hi:g}], got {value!r}")
        return x

    def optional_number(self, obj: Mapping[str, Any], key: str, path: str) -> float | None:
        value = obj.get(key)
        return None if value is None else self.number(value, f"{path}.{key}", 0.0, 1.0)


def _distinct_names(value: list[Any]) -> bool:
    """All non-empty strings, no two equal (checked without a Python step per item)."""
    return {str}.issuperset(map(type, value)) and "" not in value and len(set(value)) == len(value)


def _labels_fast(value: Any, states: frozenset[str]) -> dict[str, frozenset[str]] | None:
    """``labels`` when every key is a state and every value a list of distinct non-empty
    strings (checked by C-level iteration), else None (the per-state walk names the problem)."""
    if not isinstance(value, dict) or not states.issuperset(value):
        return None
    props = list(value.values())
    if not {list}.issuperset(map(type, props)):
        return None
    flat = list(itertools.chain.from_iterable(props))
    if not {str}.issuperset(map(type, flat)) or "" in flat:
        return None
    sets = list(map(frozenset, props))
    if any(map(operator.ne, map(len, sets), map(len, props))):
        return None
    return dict(zip(value, sets, strict=True))


def check_mode(c: _Checker, value: Any) -> Mode:
    obj = c.obj(value, "$.mode")
    kind = c.get(obj, "kind", "$.mode")
    if kind not in MODES:
        raise c.fail("$.mode.kind", f"expected one of {', '.join(MODES)}, got {kind!r}")
    delta = c.optional_number(obj, "delta", "$.mode")
    lam = c.optional_number(obj, "lambda", "$.mode")
    horizon_obj = obj.get("horizon")
    horizon = None if horizon_obj is None else c.integer(horizon_obj, "$.mode.horizon", 0)
    confidence = obj.get("confidence")
    conf = None if confidence is None else c.number(confidence, "$.mode.confidence", 0.0, 1.0)
    if kind == "max-risk" and delta is None:
        raise c.fail("$.mode.delta", "max-risk mode needs a number delta in [0, 1]")
    if kind == "threshold" and lam is None:
        raise c.fail("$.mode.lambda", "threshold mode needs a number lambda in [0, 1]")
    support = obj.get("support")
    if support is not None and support not in SUPPORT_KINDS:
        raise c.fail(
            "$.mode.support", f"expected one of {', '.join(SUPPORT_KINDS)} or null, got {support!r}"
        )
    if support is not None and conf is None:
        raise c.fail("$.mode.support", "a support assumption needs a confidence")
    try:
        return Rule(kind, delta, lam, horizon, conf, support)
    except UserError as err:
        raise c.fail("$.mode", str(err)) from None


def _check_automaton(c: _Checker, value: Any) -> Any:
    from ltlshield.automata.safety import automaton_from_json_obj

    obj = c.obj(value, "$.automaton")
    c.names(c.get(obj, "ap", "$.automaton"), "$.automaton.ap")
    n = c.integer(c.get(obj, "states", "$.automaton"), "$.automaton.states", 1)
    edges = c.get(obj, "edges", "$.automaton")
    if not isinstance(edges, list):
        raise c.fail("$.automaton.edges", f"expected an array, got {_kind(edges)}")
    names = obj.get("names")
    if names is not None and not (
        isinstance(names, list) and len(names) == n and all(isinstance(x, str) for x in names)
    ):
        raise c.fail("$.automaton.names", f"expected an array of {n} strings")
    # Before allocating anything per state: every state is the initial one, or the source or
    # target of an edge, or has a name (a state nothing mentions is dead and unreachable).
    held = max(2 * len(edges) + 1, len(names) if names is not None else 0)
    bad = unbacked_states(n, held)
    if bad is not None:
        raise c.fail("$.automaton.states", bad)
    c.integer(c.get(obj, "initial", "$.automaton"), "$.automaton.initial", 0, n - 1)
    for i, edge in enumerate(edges):
        path = f"$.automaton.edges[{i}]"
        if not (isinstance(edge, list) and len(edge) == 3 and isinstance(edge[1], str)):
            raise c.fail(path, "expected [source state, guard string, target state]")
        c.integer(edge[0], f"{path}[0]", 0, n - 1)
        c.integer(edge[2], f"{path}[2]", 0, n - 1)
    try:
        automaton = automaton_from_json_obj(obj)
    except (UserError, ValueError, KeyError, TypeError) as err:
        raise c.fail("$.automaton.edges", f"bad guard or edge: {err}") from None
    _check_deterministic(c, automaton)
    return automaton


def _check_deterministic(c: _Checker, automaton: Any) -> None:
    """Refuse guards leaving one state that overlap and lead to different targets.

    The runtime takes one successor per letter; overlapping guards would make it depend on the
    order of the edges. Cubes are compared pairwise as bit masks with numpy (vectorized per
    block of rows), so the cost is bounded by ``MAX_CUBES_PER_STATE`` squared.
    """
    import numpy as np

    n_ap = len(automaton.ap)
    words = max(1, (n_ap + 63) // 64)
    by_src: dict[int, list[tuple[int, int, Any]]] = {}
    for k, e in enumerate(automaton.edges):
        for cube in e.guard:
            by_src.setdefault(e.src, []).append((k, e.dst, cube))
    for src, cubes in by_src.items():
        if len({dst for _, dst, _ in cubes}) < 2:
            continue
        if len(cubes) > MAX_CUBES_PER_STATE:
            raise c.fail(
                "$.automaton.edges",
                f"the guards leaving state {src} have {len(cubes)} cubes together, more than "
                f"the limit {MAX_CUBES_PER_STATE}",
            )
        pos = np.zeros((len(cubes), words), dtype=np.uint64)
        neg = np.zeros((len(cubes), words), dtype=np.uint64)
        for row, (_, _, cube) in enumerate(cubes):
            for i, pol in cube:
                (pos if pol else neg)[row, i // 64] |= np.uint64(1 << (i % 64))
        dst = np.array([d for _, d, _ in cubes])
        block = max(1, (1 << 22) // (len(cubes) * words))
        for i0 in range(0, len(cubes), block):
            p, q = pos[i0 : i0 + block, None, :], neg[i0 : i0 + block, None, :]
            conflict = ((p & neg[None]) | (q & pos[None])).any(axis=2)
            clash = ~conflict & (dst[i0 : i0 + block, None] != dst[None, :])
            hit = np.argwhere(clash)
            if len(hit):
                a, b = cubes[i0 + int(hit[0][0])][0], cubes[int(hit[0][1])][0]
                raise c.fail(
                    f"$.automaton.edges[{max(a, b)}]",
                    f"its guard overlaps the guard of edge {min(a, b)} from the same state "
                    "with a different target (the automaton must be deterministic)",
                )


_NUMBER_TYPES = frozenset({float, int})
_ALLOWED = operator.itemgetter("allowed")
_VALUES = operator.itemgetter("values")
_FALLBACK = operator.methodcaller("get", "fallback", False)

# One ``table[q]`` as arrays: pattern index, values (float64[n, n_actions]), fallback (bool[n]).
RowArrays = tuple[Any, Any, Any]


def _row_fast(
    entries: list[Any], actions: tuple[str, ...], action_set: frozenset[str],
    patterns: dict[tuple[str, ...], int],
) -> RowArrays | None:  # fmt: skip
    """The fast path: every entry of one ``table[q]`` checked by C-level iteration (``map``)
    and numpy, no Python statement per entry. Returns its arrays, or None if anything is off
    (``_check_entry`` then finds and names the first problem). ``patterns`` numbers the
    distinct allowed lists (each is checked once, when first seen)."""
    import numpy as np

    n, n_a = len(entries), len(actions)
    if not {dict}.issuperset(map(type, entries)):
        return None
    try:
        allowed = list(map(_ALLOWED, entries))
        values = list(map(_VALUES, entries))
    except KeyError:
        return None
    if not {list}.issuperset(map(type, allowed)) or not {dict}.issuperset(map(type, values)):
        return None
    if not {str}.issuperset(map(type, itertools.chain.from_iterable(allowed))):
        return None
    if not {n_a}.issuperset(map(len, values)):
        return None
    try:  # n_a keys each, all of them actions: the keys are exactly the actions
        rows = list(map(operator.itemgetter(*actions), values))
    except KeyError:
        return None
    flat = rows if n_a == 1 else list(itertools.chain.from_iterable(rows))
    if not _NUMBER_TYPES.issuperset(map(type, flat)):
        return None
    vals = np.array(flat, dtype=np.float64).reshape(n, n_a)
    if n and (vals.min() < -VALUE_TOLERANCE or vals.max() > 1.0 + VALUE_TOLERANCE):
        return None
    keys = list(map(tuple, allowed))
    for key in set(keys).difference(patterns):
        if not key or not action_set.issuperset(key) or len(set(key)) != len(key):
            return None
        patterns[key] = len(patterns)
    pattern = np.fromiter(map(patterns.__getitem__, keys), dtype=np.int64, count=n)
    if not _ranked(vals, pattern, list(patterns), actions):
        return None
    fallback = list(map(_FALLBACK, entries))
    if not {bool}.issuperset(map(type, fallback)):
        return None
    return pattern, vals, np.array(fallback, dtype=bool).reshape(n)


def _ranked(
    vals: Any, pattern: Any, patterns: list[tuple[str, ...]], actions: tuple[str, ...]
) -> bool:
    """Every allowed list is ranked safest first (as ``_check_entry`` checks it: no value
    above the previous one by more than 1e-12), for all entries at once."""
    import numpy as np

    if not len(vals) or len(actions) == 1:
        return True
    index = {a: i for i, a in enumerate(actions)}
    order = np.full((len(patterns), len(actions)), -1, dtype=np.int64)
    for k, key in enumerate(patterns):
        order[k, : len(key)] = [index[a] for a in key]
    at = order[pattern]
    used = at >= 0
    ranked = np.take_along_axis(vals, np.where(used, at, 0), axis=1)
    rises = used[:, 1:] & (ranked[:, 1:] > ranked[:, :-1] + 1e-12)
    return not bool(rises.any())


def _check_entry(
    c: _Checker, value: Any, path: str, actions: tuple[str, ...], action_set: frozenset[str]
) -> Entry:
    """The slow path: find the first problem of an entry and name it."""
    if not isinstance(value, dict):
        raise c.fail(path, f"expected an object, got {_kind(value)}")
    allowed = value.get("allowed")
    values = value.get("values")
    if not isinstance(allowed, list) or not allowed:
        if allowed is None:
            raise c.fail(path, "missing required key 'allowed'")
        raise c.fail(f"{path}.allowed", "expected a non-empty array of action names")
    if not isinstance(values, dict):
        if values is None:
            raise c.fail(path, "missing required key 'values'")
        raise c.fail(f"{path}.values", f"expected an object, got {_kind(values)}")
    for i, a in enumerate(allowed):
        if not isinstance(a, str):
            raise c.fail(f"{path}.allowed[{i}]", f"expected an action name, got {_kind(a)}")
        if a not in action_set:
            raise c.fail(f"{path}.allowed[{i}]", f"unknown action {a!r} (not in $.actions)")
    if len(set(allowed)) != len(allowed):
        raise c.fail(f"{path}.allowed", "duplicate action")
    if len(values) != len(actions) or not action_set.issuperset(values):
        extra = sorted(set(values) - action_set)
        if extra:
            raise c.fail(f"{path}.values", f"unknown action {extra[0]!r} (not in $.actions)")
        missing = [a for a in actions if a not in values]
        raise c.fail(f"{path}.values", f"missing the value of action {missing[0]!r}")
    lo, hi = -VALUE_TOLERANCE, 1.0 + VALUE_TOLERANCE
    for a, x in values.items():
        if isinstance(x, bool) or not isinstance(x, int | float) or not lo <= x <= hi:
            raise c.fail(f"{path}.values.{a}", f"expected a probability in [0, 1], got {x!r}")
    prev = math.inf
    for a in allowed:
        x = values[a]
        if x > prev + 1e-12:
            raise c.fail(f"{path}.allowed", "not ranked safest first (values increase)")
        prev = x
    fallback = value.get("fallback", False)
    if not isinstance(fallback, bool):
        raise c.fail(f"{path}.fallback", f"expected a boolean, got {_kind(fallback)}")
    return tuple(allowed), [float(values[a]) for a in actions], fallback


def check_shield_doc(
    doc: Mapping[str, Any],
    source: str,
    *,
    reread: Callable[[], Mapping[str, Any]] | None = None,
    table: Callable[[int], Any] | None = None,
) -> ShieldData:
    """Validate a parsed shield.json (DESIGN.md, Files) and return its parts.

    The result holds no container of ``doc`` except, for ``support()``, its ``support`` key;
    with ``reread`` (the same document parsed again, e.g. from the file's bytes) not even
    that, so the caller can free the parsed document (``ShieldTable.load`` does: see
    docs/shield.md, "Loading without a collector pass"). ``table``: the table read already
    (shield/table_scan.py), given the automaton's number of states; it raises FormatError
    when it does not fit (then ``doc["table"]`` is not read)."""
    c = _Checker(source)
    fmt = c.get(doc, "format", "$")
    if fmt not in (FORMAT, FORMAT_LEVELS):
        hint = " (a counts file? use --mdp)" if fmt == "ltlshield.counts/1" else ""
        raise c.fail("$.format", f"expected {FORMAT!r} or {FORMAT_LEVELS!r}, got {fmt!r}{hint}")
    for key in ("spec", "mode", "actions", "states", "labels", "automaton", "initial", "table"):
        c.get(doc, key, "$")
    spec = doc["spec"]
    if not isinstance(spec, str):
        raise c.fail("$.spec", f"expected a string, got {_kind(spec)}")
    mode = check_mode(c, doc["mode"])
    actions = c.names(doc["actions"], "$.actions", nonempty=True)
    action_set = frozenset(actions)
    states = c.names(doc["states"], "$.states", nonempty=True)
    state_set = frozenset(states)
    labels = _labels_fast(doc["labels"], state_set) or {}
    for s, props in () if labels else c.obj(doc["labels"], "$.labels").items():
        if s not in state_set:
            raise c.fail(f"$.labels[{s!r}]", f"unknown state {s!r} (not in $.states)")
        labels[s] = frozenset(c.names(props, f"$.labels[{s!r}]"))
    automaton = _check_automaton(c, doc["automaton"])
    n_q = int(automaton.n_states)
    n_letters = len(set(labels.values()) | {frozenset()}) * len(actions)
    cells = n_letters * (n_q + len(automaton.ap))
    if cells > MAX_TRANSITION_CELLS:
        raise c.fail(
            "$.automaton",
            f"{n_q} automaton states x {n_letters} (label set, action) letters need {cells} "
            f"transition cells, more than the limit {MAX_TRANSITION_CELLS}",
        )
    action_props: dict[str, frozenset[str]] = {a: frozenset((a,)) for a in actions}
    if "action_props" in doc:
        for a, props in c.obj(doc["action_props"], "$.action_props").items():
            if a not in action_set:
                raise c.fail(f"$.action_props[{a!r}]", f"unknown action {a!r}")
            action_props[a] = frozenset(c.names(props, f"$.action_props[{a!r}]"))
    init = c.obj(doc["initial"], "$.initial")
    init_state = c.get(init, "state", "$.initial")
    if not isinstance(init_state, str):
        raise c.fail("$.initial.state", f"expected a state name, got {_kind(init_state)}")
    if init_state not in state_set:
        raise c.fail("$.initial.state", f"unknown state {init_state!r} (not in $.states)")
    init_q = c.integer(c.get(init, "q", "$.initial"), "$.initial.q", 0, n_q - 1)
    if table is None:
        table_arrays = _check_table(c, doc["table"], actions, action_set, states, n_q)
    else:
        table_arrays = table(n_q)
    raw_support = doc.get("support", {}) if reread is None else None

    def support() -> Support:
        value = raw_support if reread is None else reread().get("support", {})
        return _check_support(c, value, state_set, action_set)

    if not _covers(table_arrays, states.index(init_state), init_q):
        raise c.fail(
            "$.table", f"no entry for the initial product state ({init_state!r}, {init_q})"
        )
    levels: tuple[Any, ...] = ()
    level_values = None
    if fmt == FORMAT_LEVELS:
        levels, level_values = _check_levels(c, doc, table_arrays, actions)
    return ShieldData(
        spec, mode, actions, states, labels, automaton, action_props, init_state, init_q,
        support, table_arrays, levels, level_values,
    )  # fmt: skip


def _covers(table: Any, s: int, q: int) -> bool:
    return bool(((table.s_of == s) & (table.q_of == q)).any())


def _check_table(
    c: _Checker, value: Any, actions: tuple[str, ...], action_set: frozenset[str],
    states: tuple[str, ...], n_q: int,
) -> Any:  # fmt: skip
    """``table`` as arrays (shield.table.Table: what synthesis hands the runtime), checked row
    by row: the fast path first, the entry-by-entry one when it declines (it names the first
    problem)."""
    import numpy as np

    from ltlshield.shield.table import Table

    state_set = frozenset(states)
    s_index = dict(zip(states, range(len(states)), strict=True))
    patterns: dict[tuple[str, ...], int] = {}
    parts: list[tuple[int, Any, Any, Any, Any]] = []
    for q_key, row in c.obj(value, "$.table").items():
        try:
            q = int(q_key)
        except ValueError:
            q = -1
        if not (0 <= q < n_q) or str(q) != q_key:
            raise c.fail(f"$.table[{q_key!r}]", f"expected an automaton state 0..{n_q - 1}")
        if not isinstance(row, dict):
            raise c.fail(f"$.table[{q_key!r}]", f"expected an object, got {_kind(row)}")
        if not state_set.issuperset(row):
            s = next(s for s in row if s not in state_set)
            raise c.fail(f"$.table[{q_key!r}][{s!r}]", f"unknown state {s!r} (not in $.states)")
        arrays = _row_fast(list(row.values()), actions, action_set, patterns)
        if arrays is None:
            arrays = _row_exact(c, q_key, row, actions, action_set, patterns)
        s_of = np.fromiter(map(s_index.__getitem__, row), dtype=np.int32, count=len(row))
        parts.append((q, s_of, *arrays))
    n_a = len(actions)

    def joined(i: int, dtype: Any, shape: tuple[int, ...] = ()) -> Any:
        got = [p[i] for p in parts]
        return np.concatenate(got) if got else np.zeros((0, *shape), dtype=dtype)

    sizes = np.array([len(p[1]) for p in parts], dtype=np.int64)
    q_of = np.repeat(np.array([p[0] for p in parts], dtype=np.int32), sizes)
    return Table(
        actions, states, joined(1, np.int32), q_of,
        joined(3, np.float64, (n_a,)), [list(k) for k in patterns], joined(2, np.int64),
        joined(4, bool),
    )  # fmt: skip


def _row_exact(
    c: _Checker, q_key: str, row: dict[str, Any], actions: tuple[str, ...],
    action_set: frozenset[str], patterns: dict[tuple[str, ...], int],
) -> RowArrays:  # fmt: skip
    """The slow path: every entry checked on its own, the first problem named by JSON path."""
    import numpy as np

    entries = [
        _check_entry(c, entry, f"$.table[{q_key!r}][{s!r}]", actions, action_set)
        for s, entry in row.items()
    ]
    pattern = [patterns.setdefault(allowed, len(patterns)) for allowed, _, _ in entries]
    vals = np.array([v for _, v, _ in entries], dtype=np.float64).reshape(-1, len(actions))
    return np.array(pattern, dtype=np.int64), vals, np.array([f for *_, f in entries], bool)


def _check_levels(
    c: _Checker, doc: Mapping[str, Any], table: Any, actions: Any
) -> tuple[tuple[Any, ...], Callable[[int, str], Any]]:
    """A /2 file's ``levels`` and every entry's ``level_values`` (shield/levels_format.py)."""
    from ltlshield.shield.levels_format import check_level_values, check_levels

    levels = check_levels(c.get(doc, "levels", "$"), c.fail)
    found: dict[int, dict[str, Any]] = {}
    names = table.state_names
    rows = zip(table.q_of.tolist(), table.s_of.tolist(), table.values.tolist(), strict=True)
    for q, si, values in rows:
        s = names[si]
        found.setdefault(q, {})[s] = check_level_values(
            doc["table"][str(q)][s], values, actions, len(levels), f"$.table[{str(q)!r}][{s!r}]",
            c.fail,
        )  # fmt: skip
    return levels, lambda q, s: found[q][s]


def _check_support(
    c: _Checker, value: Any, states: frozenset[str], actions: frozenset[str]
) -> Support:
    """The optional ``support`` key: successor MDP states per (state, action)."""
    out: Support = {}
    for s, row in c.obj(value, "$.support").items():
        if s not in states:
            raise c.fail(f"$.support[{s!r}]", f"unknown state {s!r} (not in $.states)")
        out[s] = {}
        for a, succ in c.obj(row, f"$.support[{s!r}]").items():
            path = f"$.support[{s!r}][{a!r}]"
            if a not in actions:
                raise c.fail(path, f"unknown action {a!r} (not in $.actions)")
            names = c.names(succ, path)
            for i, s2 in enumerate(names):
                if s2 not in states:
                    raise c.fail(f"{path}[{i}]", f"unknown state {s2!r} (not in $.states)")
            out[s][a] = names
    return out
