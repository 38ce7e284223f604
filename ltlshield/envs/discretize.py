"""Abstraction of continuous observations: a grid over chosen dimensions of a ``Box``.

A shield reasons about a finite MDP, so a continuous observation is mapped to an *abstract
state*: the cell of a regular grid over some of its dimensions. ``GridDiscretizer`` names cells
``"i,j,..."`` (one index per chosen dimension, ``0 .. cells - 1``); ``ProductAbstraction`` joins
discretized ``Box`` parts with discrete parts of a ``Dict``/``Tuple`` observation.

Values outside ``[low, high)`` are *clipped* to the border cells by default
(``out_of_bounds="clip"``: the border cells stand for everything beyond them), or mapped to
the single abstract state ``"outside"`` (``out_of_bounds="outside"``), which a spec can forbid
by labelling it. A value exactly at ``high`` belongs to the last cell.

What the shield then guarantees holds for the *abstract* MDP (cells, with transition
probabilities averaged over where in a cell the agent is); docs/continuous.md says when this
is optimistic or conservative for the continuous system.

Examples
--------
>>> d = GridDiscretizer(low=(0.0, 0.0), high=(9.0, 9.0), cells=(9, 9))
>>> d.name([2.5, 7.1])
'2,7'
>>> d.name([-3.0, 9.0])          # clipped to the border cells
'0,8'
>>> GridDiscretizer(low=(-2.4,), high=(2.4,), cells=(4,), dims=(0,), out_of_bounds="outside").name(
...     [3.0, 0.1, 0.0, 0.0])
'outside'
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

OUTSIDE = "outside"
OutOfBounds = Literal["clip", "outside"]

__all__ = ["OUTSIDE", "GridDiscretizer", "ProductAbstraction"]


@dataclass(frozen=True)
class GridDiscretizer:
    """A regular grid over dimensions ``dims`` of a flat ``Box`` observation.

    ``low``/``high`` bound each chosen dimension (finite, ``low < high``), ``cells`` is the
    number of cells along it; ``dims`` defaults to ``0 .. len(cells) - 1``.

    Raises
    ------
    ValueError
        Mismatched lengths, non-finite or empty bounds, fewer than one cell, a bad
        ``out_of_bounds``.
    """

    low: tuple[float, ...]
    high: tuple[float, ...]
    cells: tuple[int, ...]
    dims: tuple[int, ...] | None = None
    out_of_bounds: OutOfBounds = "clip"

    def __post_init__(self) -> None:
        low = tuple(float(v) for v in self.low)
        high = tuple(float(v) for v in self.high)
        cells = tuple(int(c) for c in self.cells)
        dims = tuple(range(len(cells))) if self.dims is None else tuple(int(d) for d in self.dims)
        if not (len(low) == len(high) == len(cells) == len(dims)) or not cells:
            raise ValueError(
                "GridDiscretizer: low, high, cells (and dims) need one entry per chosen "
                f"dimension, got {len(low)}, {len(high)}, {len(cells)}, {len(dims)}"
            )
        for k, (lo, hi, n) in enumerate(zip(low, high, cells, strict=True)):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"GridDiscretizer: dimension {k} needs finite low < high")
            if n < 1:
                raise ValueError(f"GridDiscretizer: dimension {k} needs at least one cell")
        if len(set(dims)) != len(dims) or min(dims) < 0:
            raise ValueError(f"GridDiscretizer: dims must be distinct indices, got {dims}")
        if self.out_of_bounds not in ("clip", "outside"):
            raise ValueError(
                f"GridDiscretizer: out_of_bounds must be 'clip' or 'outside', "
                f"got {self.out_of_bounds!r}"
            )
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        object.__setattr__(self, "cells", cells)
        object.__setattr__(self, "dims", dims)

    # -- geometry ---------------------------------------------------------------------------

    @property
    def n_cells(self) -> int:
        """Number of grid cells (``"outside"`` not included)."""
        return math.prod(self.cells)

    @property
    def width(self) -> np.ndarray:
        """Cell size along each chosen dimension."""
        return (np.asarray(self.high) - np.asarray(self.low)) / np.asarray(self.cells)

    def index(self, obs: Any) -> tuple[int, ...] | None:
        """The cell of an observation, or None when it is out of bounds and not clipped."""
        x = np.asarray(obs, dtype=np.float64).reshape(-1)
        dims = self.dims or ()
        if len(x) <= max(dims):
            raise ValueError(
                f"GridDiscretizer: observation has {len(x)} values, dimension {max(dims)} chosen"
            )
        v = x[list(dims)]
        if not np.all(np.isfinite(v)):
            raise ValueError(f"GridDiscretizer: non-finite observation {v.tolist()}")
        low, high = np.asarray(self.low), np.asarray(self.high)
        if self.out_of_bounds == "outside" and (np.any(v < low) or np.any(v > high)):
            return None
        idx = np.floor((v - low) / self.width).astype(np.int64)
        idx = np.clip(idx, 0, np.asarray(self.cells) - 1)
        return tuple(int(i) for i in idx)

    def name(self, obs: Any) -> str:
        """The abstract state name of an observation: ``"i,j,..."`` or ``"outside"``."""
        idx = self.index(obs)
        return OUTSIDE if idx is None else cell_key(idx)

    def __call__(self, obs: Any, info: Mapping[str, Any] | None = None) -> str:
        """A ``state_fn`` for ``ShieldWrapper``: the name of ``obs`` (``info`` is ignored)."""
        return self.name(obs)

    def cell_indices(self) -> Iterator[tuple[int, ...]]:
        """Every cell's index tuple, the first dimension varying fastest (x, then y)."""
        for rev in itertools.product(*(range(n) for n in reversed(self.cells))):
            yield tuple(reversed(rev))

    def names(self) -> tuple[str, ...]:
        """Every abstract state name: the cells, then ``"outside"`` if it can be reached."""
        cells = tuple(cell_key(i) for i in self.cell_indices())
        return (*cells, OUTSIDE) if self.out_of_bounds == "outside" else cells

    def bounds(self, cell: str | Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """The lower and upper corners of a cell (by name or index tuple)."""
        idx = parse_cell(cell) if isinstance(cell, str) else tuple(int(i) for i in cell)
        if len(idx) != len(self.cells) or any(
            not 0 <= i < n for i, n in zip(idx, self.cells, strict=True)
        ):
            raise ValueError(f"GridDiscretizer: no cell {cell!r}")
        lo = np.asarray(self.low) + np.asarray(idx) * self.width
        return lo, lo + self.width

    def centre(self, cell: str | Sequence[int]) -> np.ndarray:
        """The centre point of a cell."""
        lo, hi = self.bounds(cell)
        return (lo + hi) / 2


def cell_key(idx: Sequence[int]) -> str:
    """``(2, 7) -> "2,7"``: the name of a cell."""
    return ",".join(str(int(i)) for i in idx)


def parse_cell(name: str) -> tuple[int, ...]:
    """``"2,7" -> (2, 7)``; ValueError for anything else (e.g. ``"outside"``)."""
    try:
        return tuple(int(p) for p in name.split(","))
    except ValueError:
        raise ValueError(f"not a cell name: {name!r}") from None


@dataclass(frozen=True)
class ProductAbstraction:
    """Abstract states of a ``Dict`` or ``Tuple`` observation: discretized ``Box`` parts and
    discrete parts (``Discrete`` values, taken as they are), joined with ``"|"``.

    ``parts`` maps a key (a ``Dict`` key or a ``Tuple`` position) to a ``GridDiscretizer``,
    or to None for a discrete part. The name lists the parts in the given order.

    Examples
    --------
    >>> pos = GridDiscretizer(low=(0.0, 0.0), high=(9.0, 9.0), cells=(9, 9))
    >>> ab = ProductAbstraction((("position", pos), ("goal", None)))
    >>> ab.name({"position": [2.5, 7.1], "goal": 3})
    '2,7|3'
    >>> ab.split("2,7|3")
    ('2,7', '3')
    """

    parts: tuple[tuple[Any, GridDiscretizer | None], ...]

    def __post_init__(self) -> None:
        parts = tuple((k, d) for k, d in self.parts)
        if not parts:
            raise ValueError("ProductAbstraction needs at least one part")
        for key, d in parts:
            if d is not None and not isinstance(d, GridDiscretizer):
                raise TypeError(f"part {key!r}: expected a GridDiscretizer or None, got {d!r}")
        object.__setattr__(self, "parts", parts)

    def name(self, obs: Any) -> str:
        out = []
        for key, d in self.parts:
            value = obs[key]
            out.append(d.name(value) if d is not None else str(int(np.asarray(value).item())))
        return "|".join(out)

    def __call__(self, obs: Any, info: Mapping[str, Any] | None = None) -> str:
        return self.name(obs)

    def split(self, name: str) -> tuple[str, ...]:
        """The per-part names of an abstract state name."""
        pieces = tuple(name.split("|"))
        if len(pieces) != len(self.parts):
            raise ValueError(f"not a state of this abstraction: {name!r}")
        return pieces
