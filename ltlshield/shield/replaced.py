"""``replaced``: ``dataclasses.replace`` for the plain frozen dataclasses of the online path.

A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__``; for the
solver state (~20 fields) that is ~25 µs a call in the training run, and a re-tabled
re-synthesis made five of them (shield/absorb.py ``retable``, ``Synthesizer.retabled``).
``replaced`` copies the instance's ``__dict__`` instead (the fused skip, shield/skipfused.py,
makes three such copies per skip), when the class allows it: a plain dataclass
-- every field an ``__init__`` field, no ``__post_init__``, no ``__slots__`` -- whose
instance holds exactly its fields. Anything else goes through ``dataclasses.replace``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

__all__ = ["replaced"]

T = TypeVar("T")

_PLAIN: dict[type, frozenset[str] | None] = {}  # dataclass -> its fields, when plain


def replaced(value: T, **changes: Any) -> T:
    """``dataclasses.replace(value, **changes)`` (the same fields, the same values) without
    running ``__init__`` when ``value``'s class is a plain dataclass (module docstring)."""
    cls = type(value)
    if cls not in _PLAIN:
        fields = dataclasses.fields(value)  # type: ignore[arg-type]
        plain = not hasattr(cls, "__post_init__") and not hasattr(cls, "__slots__")
        every = plain and all(f.init for f in fields)
        _PLAIN[cls] = frozenset(f.name for f in fields) if every else None
    names = _PLAIN[cls]
    old = None if names is None else vars(value)
    if names is None or old is None or old.keys() != names or not changes.keys() <= names:
        return dataclasses.replace(value, **changes)  # type: ignore[type-var]
    out = object.__new__(cls)
    fresh = vars(out)
    fresh.update(old)
    fresh.update(changes)
    return out
