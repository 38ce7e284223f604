"""Pseudo-counts from a density model (Bellemare et al. 2016, "Unifying Count-Based Exploration
and Intrinsic Motivation").

A density model ρ_n over events x, trained on n observations, gives each event a probability
ρ_n(x) and a *recoding probability* ρ'_n(x): the probability it would give x after one more
observation of x. The pseudo-count is the count that explains both as empirical frequencies:

    N̂_n(x) = ρ_n(x) (1 − ρ'_n(x)) / (ρ'_n(x) − ρ_n(x))

For the empirical model (ρ_n(x) = N(x)/n) it is exactly the count N(x).

Here the events are transitions ``x = (s, a, e)``: the source abstract state ``s``, the action
``a`` and the *effect* ``e`` (the displacement from ``s`` to the next abstract state, so that
"moved one cell right" means the same thing in every cell). The model is a kernel mixture:
observation ``(s_i, a_i, e_i)`` puts mass ``k(s | s_i)`` on ``(s, a_i, e_i)`` for every ``s``
in a neighbourhood of ``s_i`` (``Σ_s k(s | s_i) = 1``), so

    ρ_n(x) = S(x) / n,   S(x) = Σ_i k(s | s_i) [a_i = a, e_i = e],
    ρ'_n(x) = (S(x) + k(s | s)) / (n + 1),
    N̂_n(x) = S(x) (n + 1 − S(x) − k₀) / (n k₀ − S(x)),   k₀ = k(s | s).

With no sharing (k₀ = 1) this is the plain count; for large n it tends to S(x)/k₀: an
observation in a neighbouring cell counts as ``k(s | s_i) / k(s | s)`` of one here.
Where the model is not learning-positive (n k₀ ≤ S(x): all the data sits in one
neighbourhood) the formula has no finite value and ``S(x)/k₀`` is used instead.

What the model assumes: the distribution of *effects* of an action is the same within a
kernel's neighbourhood (dynamics that vary slowly across cells, like the failure regions of
the grid world away from their borders). Near a border between regions, walls or the edge of
the grid, neighbours lend evidence that does not hold: docs/continuous.md discusses it.

This module is pure (stdlib + numpy-free arithmetic): it knows nothing of shields.

Examples
--------
>>> counts = KernelPseudoCounts(GridKernel((3, 3), decay=0.0))   # no sharing: plain counts
>>> for s2 in ["1,1", "2,1", "2,1"]:
...     counts.record("1,1", "right", s2)
>>> counts.row("1,1", "right")
{'1,1': 1.0, '2,1': 2.0}
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "GridKernel",
    "KernelPseudoCounts",
    "kernel_pseudo_count",
    "pseudo_count",
]

Effect = tuple[int, ...] | str  # a displacement in cells, or an absolute non-cell state name


def pseudo_count(rho: float, rho_recoded: float) -> float:
    """Bellemare et al.'s pseudo-count from a probability and its recoding probability.

    Raises
    ------
    ValueError
        ``rho_recoded <= rho`` (the model is not learning-positive at this event) or
        probabilities outside [0, 1].

    Examples
    --------
    >>> round(pseudo_count(2 / 10, 3 / 11), 9)   # an empirical model: 2 of 10 observations
    2.0
    """
    if not (0.0 <= rho <= 1.0 and 0.0 <= rho_recoded <= 1.0):
        raise ValueError(f"probabilities must be in [0, 1], got {rho}, {rho_recoded}")
    if rho_recoded <= rho:
        raise ValueError(f"no pseudo-count: recoding probability {rho_recoded} <= {rho}")
    return rho * (1.0 - rho_recoded) / (rho_recoded - rho)


def kernel_pseudo_count(mass: float, n: float, self_weight: float) -> float:
    """The closed form of the kernel mixture's pseudo-count (module docstring): ``mass`` =
    S(x), ``n`` observations, ``self_weight`` = k₀. 0 when nothing was seen near x."""
    if mass <= 0.0:
        return 0.0
    denom = n * self_weight - mass
    if denom <= 1e-12 * max(n, 1.0):  # not learning-positive: use the large-n limit
        return mass / self_weight
    return mass * (n + 1.0 - mass - self_weight) / denom


@dataclass(frozen=True)
class GridKernel:
    """A kernel over the cells ``"i,j,..."`` of a grid of shape ``cells``.

    Weight 1 on the cell itself and ``decay ** d`` on the cells at Chebyshev distance
    ``1 <= d <= radius``, normalized over the neighbours inside the grid and not in
    ``exclude`` (e.g. wall cells, where the agent never is). ``decay = 0`` is no sharing
    (plain counts). States that are not cells (e.g. ``"outside"``) are their own
    neighbourhood, and moves to them are absolute effects.
    """

    cells: tuple[int, ...]
    radius: int = 1
    decay: float = 0.25
    exclude: frozenset[str] = frozenset()
    _cache: dict[str, tuple[tuple[str, float], ...]] = field(
        default_factory=dict, repr=False, compare=False, hash=False
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "cells", tuple(int(c) for c in self.cells))
        object.__setattr__(self, "exclude", frozenset(self.exclude))
        if self.radius < 0 or not 0.0 <= self.decay <= 1.0:
            raise ValueError("GridKernel: radius >= 0 and 0 <= decay <= 1 expected")

    def parse(self, state: str) -> tuple[int, ...] | None:
        """The index tuple of a cell name, None for other states."""
        try:
            idx = tuple(int(p) for p in state.split(","))
        except ValueError:
            return None
        ok = len(idx) == len(self.cells) and all(
            0 <= i < n for i, n in zip(idx, self.cells, strict=True)
        )
        return idx if ok else None

    def neighbours(self, state: str) -> tuple[tuple[str, float], ...]:
        """``((s, k(s | state)), ...)``: the normalized kernel around ``state``."""
        hit = self._cache.get(state)
        if hit is not None:
            return hit
        idx = self.parse(state)
        if idx is None or self.radius == 0 or self.decay == 0.0:
            out: tuple[tuple[str, float], ...] = ((state, 1.0),)
        else:
            items = [(state, 1.0)]
            for off in _offsets(len(idx), self.radius):
                nb = tuple(i + o for i, o in zip(idx, off, strict=True))
                name = ",".join(map(str, nb))
                if self.parse(name) is not None and name not in self.exclude:
                    items.append((name, self.decay ** max(abs(o) for o in off)))
            total = sum(w for _, w in items)
            out = tuple((s, w / total) for s, w in items)
        self._cache[state] = out
        return out

    def effect(self, state: str, next_state: str) -> Effect:
        """The displacement from ``state`` to ``next_state`` (or the absolute name)."""
        a, b = self.parse(state), self.parse(next_state)
        if a is None or b is None:
            return next_state
        return tuple(j - i for i, j in zip(a, b, strict=True))

    def apply(self, state: str, effect: Effect, outside: str | None) -> str | None:
        """The state an effect leads to from ``state``; off the grid: ``outside`` (or None)."""
        if isinstance(effect, str):
            return effect
        idx = self.parse(state)
        if idx is None:
            return None
        name = ",".join(str(i + d) for i, d in zip(idx, effect, strict=True))
        return name if self.parse(name) is not None else outside


def _offsets(dim: int, radius: int) -> Iterator[tuple[int, ...]]:
    """Every non-zero offset with all coordinates in [-radius, radius]."""
    for off in itertools.product(range(-radius, radius + 1), repeat=dim):
        if any(off):
            yield off


class KernelPseudoCounts:
    """A count store fed by observed transitions, answering with pseudo-counts per row.

    ``record(s, a, s2)`` adds one observation; ``row(s, a)`` is ``{s2: N̂}`` over the effects
    seen in the neighbourhood. An observation lends nothing to a neighbour where its effect
    would lead into an excluded cell (a wall: the agent is never there, so nothing leads
    there) or off the grid when ``outside`` is None (the kernel's mass there is dropped).
    ``take_changed()`` returns (and forgets) the rows whose mass changed since the last call
    (one observation changes the rows of the whole neighbourhood). ``outside`` names the
    state a displacement off the grid leads to. Between two calls ``row`` values also drift
    slightly with ``n`` (the formula's n);
    only rows whose mass changed are reported.
    """

    def __init__(self, kernel: GridKernel, *, outside: str | None = "outside") -> None:
        self.kernel = kernel
        self.outside = outside
        self.n = 0
        self._mass: dict[tuple[str, str], dict[Effect, float]] = {}
        self._changed: set[tuple[str, str]] = set()

    def record(self, s: str, a: str, s2: str) -> None:
        e = self.kernel.effect(s, s2)
        for nb, w in self.kernel.neighbours(s):
            if nb != s and not self._possible(nb, e):
                continue  # no evidence for an impossible event: that mass is dropped
            row = self._mass.setdefault((nb, a), {})
            row[e] = row.get(e, 0.0) + w
            self._changed.add((nb, a))
        self.n += 1

    def _possible(self, s: str, e: Effect) -> bool:
        """False when effect ``e`` from ``s`` leads into an excluded cell or off the grid with
        no ``outside`` state: the agent is never there, so no transition can lead there."""
        s2 = self.kernel.apply(s, e, self.outside)
        return s2 is not None and s2 not in self.kernel.exclude

    def density(self, s: str, a: str, s2: str) -> tuple[float, float]:
        """(ρ_n(x), ρ'_n(x)) of the event x = (s, a, effect of s -> s2)."""
        e = self.kernel.effect(s, s2)
        mass = self._mass.get((s, a), {}).get(e, 0.0)
        k0 = dict(self.kernel.neighbours(s))[s]
        rho = mass / self.n if self.n else 0.0
        return rho, (mass + k0) / (self.n + 1)

    def row(self, s: str, a: str) -> dict[str, float]:
        """``{s2: pseudo-count}`` of the row (s, a); empty when nothing was seen near s."""
        masses = self._mass.get((s, a))
        if not masses:
            return {}
        k0 = dict(self.kernel.neighbours(s))[s]
        out: dict[str, float] = {}
        for e, m in masses.items():
            s2 = self.kernel.apply(s, e, self.outside)
            if s2 is None:
                continue
            out[s2] = out.get(s2, 0.0) + kernel_pseudo_count(m, self.n, k0)
        return out

    def samples(self, s: str, a: str) -> float:
        """The pseudo-samples behind the row (s, a): the sum of its pseudo-counts."""
        return sum(self.row(s, a).values())

    def rows(self) -> Iterator[tuple[str, str]]:
        """Every row with some mass."""
        yield from self._mass

    def take_changed(self) -> set[tuple[str, str]]:
        out, self._changed = self._changed, set()
        return out


def rows_as_weights(
    store: Any, keys: Callable[[], Iterator[tuple[str, str]]] | None = None
) -> Mapping[tuple[str, str], dict[str, float]]:
    """Every row of a store as ``{(s, a): {s2: weight}}`` (for estimation or comparison)."""
    it = store.rows() if keys is None else keys()
    return {(s, a): store.row(s, a) for s, a in it}


def total_variation(p: Mapping[str, float], q: Mapping[str, float]) -> float:
    """½ Σ |p − q| between two rows given as weights (each normalized first)."""
    tp, tq = sum(p.values()), sum(q.values())
    if tp <= 0 or tq <= 0:
        return 1.0
    keys = set(p) | set(q)
    return 0.5 * math.fsum(abs(p.get(k, 0.0) / tp - q.get(k, 0.0) / tq) for k in keys)
