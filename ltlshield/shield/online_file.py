"""Resuming an ``OnlineShield`` from the ``online.json`` that ``OnlineShield.save`` wrote.

``online.json`` (format ``ltlshield.online/1``) holds what the learner knows, with the prior's
pseudo-counts and the observations kept apart (the observations go back into the count store,
the prior into the prior, so a resumed shield estimates exactly what the saved one did), the
states in the order met and their labels, the episode starts, the rule and options, the step
and observation counters, the main cursor's counters and position, the value-check counters,
and the re-synthesis log. The table itself is read back from the ``shield.json`` beside it.
Every problem raises ``FormatError`` naming the file and the JSON path; nothing is executed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ltlshield.errors import FormatError, UserError
from ltlshield.shield.fileformat import _Checker, check_mode, read_shield_text
from ltlshield.shield.rule import Rule
from ltlshield.shield.runtime import ShieldTable

if TYPE_CHECKING:
    from ltlshield.shield.synthesis import SpecParts

__all__ = ["FORMAT", "SavedOnline", "read_online"]

FORMAT = "ltlshield.online/1"


def _read(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise FormatError(f"{path}: cannot read: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise FormatError(f"{path}: not a UTF-8 text file") from None
    return read_shield_text(text, str(path))


def _number_rows(c: _Checker, value: Any, path: str, integral: bool) -> dict[str, Any]:
    """``{s: {a: {s2: weight}}}`` with non-negative numbers (positive integers if integral)."""
    obj = c.obj(value, path)
    for s, by_action in obj.items():
        for a, row in c.obj(by_action, f"{path}[{s!r}]").items():
            for s2, w in c.obj(row, f"{path}[{s!r}][{a!r}]").items():
                where = f"{path}[{s!r}][{a!r}][{s2!r}]"
                if integral:
                    c.integer(w, where, 1)
                else:
                    c.number(w, where, 0.0, float("inf"))
    return obj


@dataclass(frozen=True)
class SavedOnline:
    """A validated online.json (and the table of the shield.json beside it)."""

    source: str
    parts: SpecParts
    rule: Rule
    actions: tuple[str, ...]
    states: tuple[str, ...]
    labels: dict[str, frozenset[str]]
    options: dict[str, Any]  # prior_weight, min_new_samples, value_check, unknown, initial
    prior: dict[str, dict[str, dict[str, float]]]
    store: dict[str, Any]
    starts: tuple[str, ...]
    initial_states: tuple[str, ...] | None
    t: int
    observations: int
    log: tuple[dict[str, Any], ...]
    table: ShieldTable
    at: tuple[str, int] | None
    counters: dict[str, int]
    base: dict[int, float]
    dirty: frozenset[int]
    new_states: bool


LOG_KEYS = ("step", "reason", "state", "q", "action", "seconds", "changed", "observations")


def read_online(directory: Path) -> SavedOnline:
    """Read and validate ``directory/online.json`` and ``directory/shield.json``."""
    path = directory / "online.json"
    doc = _read(path)
    c = _Checker(str(path))
    if c.get(doc, "format", "$") != FORMAT:
        raise c.fail("$.format", f"expected {FORMAT!r}, got {doc['format']!r}")
    parts = _parts(c, doc)
    rule = check_mode(c, c.get(doc, "rule", "$"))
    actions = c.names(c.get(doc, "actions", "$"), "$.actions", nonempty=True)
    states = c.names(c.get(doc, "states", "$"), "$.states")
    known = frozenset(states)
    labels = {
        s: frozenset(c.names(props, f"$.labels[{s!r}]"))
        for s, props in c.obj(doc.get("labels", {}), "$.labels").items()
    }
    _known(c, known, labels, "$.labels")
    options = _options(c, c.obj(c.get(doc, "options", "$"), "$.options"), known)
    prior = _number_rows(c, doc.get("prior", {}), "$.prior", False)
    for s, by_action in prior.items():
        for a, row in by_action.items():
            if s not in known or a not in actions or not known.issuperset(row):
                raise c.fail(f"$.prior[{s!r}][{a!r}]", "unknown state or action")
    store = c.obj(c.get(doc, "store", "$"), "$.store")
    if store.get("kind") == "cells":
        _number_rows(c, store.get("counts"), "$.store.counts", True)
    starts = c.names(doc.get("starts", []), "$.starts")
    _known(c, known, starts, "$.starts")
    init = doc.get("initial_states")
    n_rows = len(states) * len(actions)
    table = ShieldTable.load(directory / "shield.json")
    if table.actions != actions or table.automaton != parts.automaton:
        raise FormatError(f"{directory / 'shield.json'}: not the shield of {path}")
    return SavedOnline(
        source=str(path),
        parts=parts,
        rule=rule,
        actions=actions,
        states=states,
        labels=labels,
        options=options,
        prior=prior,
        store=store,
        starts=starts,
        initial_states=None if init is None else c.names(init, "$.initial_states"),
        t=c.integer(doc.get("t", 0), "$.t", 0),
        observations=c.integer(doc.get("observations", 0), "$.observations", 0),
        log=_log(c, doc.get("log", [])),
        table=table,
        at=_at(c, doc.get("at"), known, parts.automaton.n_states),
        counters={
            k: c.integer(n, f"$.counters.{k}", 0)
            for k, n in c.obj(doc.get("counters", {}), "$.counters").items()
            if k in COUNTERS
        },
        base=_base(c, doc.get("base", {}), n_rows),
        dirty=frozenset(_rows(c, doc.get("dirty", []), n_rows)),
        new_states=bool(doc.get("new_states", False)),
    )


COUNTERS = ("decisions", "interventions", "violations", "unknown_visits")


def _parts(c: _Checker, doc: dict[str, Any]) -> SpecParts:
    from ltlshield.automata.safety import automaton_from_json_obj
    from ltlshield.shield.synthesis import SpecParts

    try:
        automaton = automaton_from_json_obj(c.obj(c.get(doc, "automaton", "$"), "$.automaton"))
    except (UserError, ValueError, KeyError, TypeError) as err:
        raise c.fail("$.automaton", f"bad automaton: {err}") from None
    spec = c.get(doc, "spec", "$")
    if not isinstance(spec, str):
        raise c.fail("$.spec", "expected a string")
    return SpecParts(
        automaton,
        spec,
        c.names(doc.get("state_props", []), "$.state_props"),
        c.names(doc.get("action_props", []), "$.action_props"),
    )


def _known(c: _Checker, known: frozenset[str], names: Any, path: str) -> None:
    for name in names:
        if name not in known:
            raise c.fail(path, f"unknown state {name!r} (not in $.states)")


def _options(c: _Checker, obj: dict[str, Any], known: frozenset[str]) -> dict[str, Any]:
    unknown = obj.get("unknown", "stay")
    if unknown not in ("stay", "unsafe"):
        raise c.fail("$.options.unknown", f"expected 'stay' or 'unsafe', got {unknown!r}")
    initial = obj.get("initial")
    if initial is not None and initial not in known:
        raise c.fail("$.options.initial", f"unknown state {initial!r}")
    weight = c.number(c.get(obj, "prior_weight", "$.options"), "$.options.prior_weight", 0.0,
                      float("inf"))  # fmt: skip
    if weight <= 0:
        raise c.fail("$.options.prior_weight", "expected a positive number")
    value_check = obj.get("value_check", True)
    if not isinstance(value_check, bool):
        raise c.fail("$.options.value_check", "expected a boolean")
    skip = obj.get("skip_unchanged", True)
    if not isinstance(skip, bool):
        raise c.fail("$.options.skip_unchanged", "expected a boolean")
    return {
        "skip_unchanged": skip,
        "prior_weight": weight,
        "min_new_samples": c.integer(obj.get("min_new_samples", 5), "$.options.min_new_samples", 1),
        "value_check": value_check,
        "unknown": unknown,
        "initial": initial,
    }


def _log(c: _Checker, value: Any) -> tuple[dict[str, Any], ...]:
    if not isinstance(value, list):
        raise c.fail("$.log", "expected an array")
    out = []
    for k, entry in enumerate(value):
        obj = c.obj(entry, f"$.log[{k}]")
        missing = [key for key in LOG_KEYS if key not in obj]
        if missing:
            raise c.fail(f"$.log[{k}]", f"missing required key {missing[0]!r}")
        out.append(obj)
    return tuple(out)


def _at(c: _Checker, value: Any, known: frozenset[str], n_q: int) -> tuple[str, int] | None:
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == 2 and value[0] in known):
        raise c.fail("$.at", "expected [known state, automaton state]")
    return value[0], c.integer(value[1], "$.at[1]", 0, n_q - 1)


def _base(c: _Checker, value: Any, n_rows: int) -> dict[int, float]:
    out = {}
    for key, n in c.obj(value, "$.base").items():
        if not key.isdigit() or int(key) >= n_rows:
            raise c.fail(f"$.base[{key!r}]", f"expected a row index below {n_rows}")
        out[int(key)] = c.number(n, f"$.base[{key!r}]", 0.0, float("inf"))
    return out


def _rows(c: _Checker, value: Any, n_rows: int) -> list[int]:
    if not isinstance(value, list):
        raise c.fail("$.dirty", "expected an array")
    return [c.integer(r, f"$.dirty[{k}]", 0, max(n_rows - 1, 0)) for k, r in enumerate(value)]
