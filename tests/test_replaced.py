"""shield/replaced.py: ``replaced`` equals ``dataclasses.replace`` (fields, values, type),
for plain frozen dataclasses by a copy of the instance's fields, for the others through
``dataclasses.replace`` itself (a ``__post_init__`` runs, ``__slots__`` classes work)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ltlshield.shield.replaced import replaced


@dataclasses.dataclass(frozen=True)
class Plain:
    a: int
    b: np.ndarray
    c: str = "x"


@dataclasses.dataclass(frozen=True)
class Checked:
    a: int

    def __post_init__(self) -> None:
        if self.a < 0:
            raise ValueError("a must be >= 0")


@dataclasses.dataclass(frozen=True, slots=True)
class Slotted:
    a: int
    b: int = 2


def test_replaced_equals_dataclasses_replace() -> None:
    v = Plain(1, np.arange(3))
    for changes in ({}, {"a": 5}, {"b": np.zeros(2), "c": "y"}):
        got, want = replaced(v, **changes), dataclasses.replace(v, **changes)
        assert type(got) is Plain and got is not v
        assert vars(got).keys() == vars(want).keys()
        assert all(getattr(got, k) is getattr(want, k) for k in vars(want))
    with pytest.raises(dataclasses.FrozenInstanceError):
        replaced(v, a=2).a = 3  # type: ignore[misc]
    assert v.a == 1  # (the original untouched)


def test_replaced_falls_back_for_other_classes() -> None:
    with pytest.raises(ValueError, match="a must be"):
        replaced(Checked(1), a=-1)  # (__post_init__ ran)
    assert replaced(Slotted(1), b=7) == Slotted(1, 7)
    with pytest.raises(TypeError):
        replaced(Plain(1, np.arange(2)), d=1)  # (an unknown field: dataclasses.replace's error)


def test_replaced_solver_state_like_replace() -> None:
    from ltlshield.shield.synthesis import SolverState

    fields = {f.name: None for f in dataclasses.fields(SolverState)}
    state = SolverState(**fields)  # type: ignore[arg-type]
    got = replaced(state, V=np.ones(2))
    assert got == dataclasses.replace(state, V=got.V) and got.V is not None
