"""shield.json ``ltlshield.shield/2``: format 1 plus the levels of prioritized safety lines.

A /2 file has everything of /1 (whose ``values`` are level 1's values, and whose ``allowed``
lists are ranked by (level 1, level 2, ...) value, so a /1 reader would still step it right)
and two more things, checked here with JSON paths (standard library only: the runtime
imports it):

* ``levels``: ``[{"priority": 1, "name": "holes", "formula": "G !hole"}, ...]``, most
  important first, priorities strictly increasing;
* ``table[q][s].level_values``: ``{action: [v_1, ..., v_k]}`` for every entry and action,
  each in [0, 1], with ``v_1`` equal to ``values[action]``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

VALUE_TOLERANCE = 1e-9

Fail = Callable[[str, str], Exception]  # (JSON path, message) -> the error to raise


@dataclass(frozen=True)
class LevelInfo:
    """One level of a prioritized shield: its priority, name and formula (Spot syntax)."""

    priority: int
    name: str
    formula: str


def _kind(value: object) -> str:
    return {dict: "an object", list: "an array", str: "a string", bool: "a boolean"}.get(
        type(value), "null" if value is None else "a number"
    )


def check_levels(value: Any, fail: Fail) -> tuple[LevelInfo, ...]:
    """The ``levels`` array of a /2 file."""
    if not isinstance(value, list) or len(value) < 2:
        raise fail("$.levels", "expected an array of at least two levels")
    out: list[LevelInfo] = []
    for i, item in enumerate(value):
        path = f"$.levels[{i}]"
        if not isinstance(item, dict):
            raise fail(path, f"expected an object, got {_kind(item)}")
        priority, name, formula = item.get("priority"), item.get("name"), item.get("formula")
        if isinstance(priority, bool) or not isinstance(priority, int) or priority < 1:
            raise fail(f"{path}.priority", f"expected an integer >= 1, got {priority!r}")
        if out and priority <= out[-1].priority:
            raise fail(f"{path}.priority", "priorities must increase (most important first)")
        for key, x in (("name", name), ("formula", formula)):
            if not isinstance(x, str) or not x:
                raise fail(f"{path}.{key}", f"expected a non-empty string, got {_kind(x)}")
        out.append(LevelInfo(priority, name, formula))  # type: ignore[arg-type]
    return tuple(out)


def check_level_values(
    entry: Mapping[str, Any],
    values: Sequence[float],
    actions: Sequence[str],
    n_levels: int,
    path: str,
    fail: Fail,
) -> tuple[tuple[float, ...], ...]:
    """One entry's ``level_values`` as a tuple per action (in action order) of k values."""
    lv = entry.get("level_values")
    if not isinstance(lv, dict):
        if lv is None:
            raise fail(path, "missing required key 'level_values' (a prioritized shield)")
        raise fail(f"{path}.level_values", f"expected an object, got {_kind(lv)}")
    if len(lv) != len(actions) or not set(lv) <= set(actions):
        extra = sorted(set(lv) - set(actions))
        if extra:
            raise fail(f"{path}.level_values", f"unknown action {extra[0]!r} (not in $.actions)")
        missing = next(a for a in actions if a not in lv)
        raise fail(f"{path}.level_values", f"missing the values of action {missing!r}")
    out = []
    for a, v1 in zip(actions, values, strict=True):
        row = lv[a]
        where = f"{path}.level_values.{a}"
        if not isinstance(row, list) or len(row) != n_levels:
            raise fail(where, f"expected an array of {n_levels} values, one per level")
        for j, x in enumerate(row):
            ok = isinstance(x, int | float) and not isinstance(x, bool)
            if not ok or not -VALUE_TOLERANCE <= x <= 1 + VALUE_TOLERANCE:
                raise fail(f"{where}[{j}]", f"expected a probability in [0, 1], got {x!r}")
        if abs(row[0] - v1) > VALUE_TOLERANCE:
            raise fail(f"{where}[0]", f"level 1's value {row[0]!r} differs from values.{a}")
        out.append(tuple(float(x) for x in row))
    return tuple(out)
