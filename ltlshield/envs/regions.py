"""Labels of abstract cells from geometry: regions given as boxes or (2-D) polygons.

A proposition (``bomb``, ``tilted``, ...) is true in an abstract cell according to a chosen
rule:

- ``"intersect"`` (default, *conservative* for avoidance specs): the cell is labelled when its
  interior overlaps the region's by a positive area (touching along an edge does not count).
  Every continuous point in the region then lies in a labelled cell, so a shield that keeps
  the agent out of labelled cells keeps it out of the region (as far as the abstract model
  is right), at the price of also blocking the free part of partly covered cells.
- ``"centre"``: the cell is labelled when its centre lies in the region (closed). Cheaper and
  less restrictive, but *optimistic*: a point of the region may sit in an unlabelled cell, so
  the shield may let the agent into the region.

For cells aligned with the regions (e.g. a 9x9 grid over a 9x9 map) both rules agree.

Examples
--------
>>> from ltlshield.envs.discretize import GridDiscretizer
>>> d = GridDiscretizer(low=(0.0, 0.0), high=(4.0, 4.0), cells=(4, 4))
>>> lab = RegionLabels(d, {"hot": [BoxRegion((0.5, 0.5), (1.2, 1.2))]})
>>> sorted(c for c in d.names() if "hot" in lab(c))
['0,0', '0,1', '1,0', '1,1']
>>> sorted(c for c in d.names() if "hot" in RegionLabels(d, lab.regions, rule="centre")(c))
['0,0']
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ltlshield.envs.discretize import OUTSIDE, GridDiscretizer

Rule = Literal["intersect", "centre"]
_EPS = 1e-12

__all__ = ["BoxRegion", "PolygonRegion", "RegionLabels", "combine_labels"]


@dataclass(frozen=True)
class BoxRegion:
    """An axis-aligned box ``low <= x <= high`` in the discretizer's chosen dimensions."""

    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        low = tuple(float(v) for v in self.low)
        high = tuple(float(v) for v in self.high)
        if len(low) != len(high) or not low or any(a > b for a, b in zip(low, high, strict=True)):
            raise ValueError(f"BoxRegion needs low <= high per dimension, got {low}, {high}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    def contains(self, point: np.ndarray) -> bool:
        p = np.asarray(point, dtype=np.float64)
        return bool(np.all(p >= self.low) and np.all(p <= self.high))

    def overlaps(self, lo: np.ndarray, hi: np.ndarray) -> bool:
        """True when the box and the cell ``[lo, hi]`` share a positive volume."""
        inter = np.minimum(hi, self.high) - np.maximum(lo, self.low)
        return bool(np.all(inter > _EPS))


@dataclass(frozen=True)
class PolygonRegion:
    """A simple polygon (convex or not) in the plane, vertices in order (either direction).
    Only for discretizers over exactly two dimensions."""

    vertices: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        verts = tuple((float(x), float(y)) for x, y in self.vertices)
        if len(verts) < 3:
            raise ValueError("PolygonRegion needs at least three vertices")
        if abs(_area(verts)) <= _EPS:
            raise ValueError("PolygonRegion has zero area")
        object.__setattr__(self, "vertices", verts)

    def contains(self, point: np.ndarray) -> bool:
        """Even-odd rule; points on the boundary count as inside."""
        x, y = float(point[0]), float(point[1])
        verts = self.vertices
        inside = False
        for (x1, y1), (x2, y2) in zip(verts, verts[1:] + verts[:1], strict=True):
            if _on_segment(x, y, x1, y1, x2, y2):
                return True
            if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
                inside = not inside
        return inside

    def overlaps(self, lo: np.ndarray, hi: np.ndarray) -> bool:
        """True when the polygon covers a positive area of the cell (Sutherland–Hodgman
        clipping by the cell; the clipped area is exact for non-convex polygons too)."""
        clipped = list(self.vertices)
        for axis, bound, keep_above in (
            (0, lo[0], True),
            (0, hi[0], False),
            (1, lo[1], True),
            (1, hi[1], False),
        ):
            clipped = _clip(clipped, axis, float(bound), keep_above)
            if not clipped:
                return False
        return abs(_area(clipped)) > _EPS * float(np.prod(hi - lo))


Region = BoxRegion | PolygonRegion


class RegionLabels:
    """A label function over a discretizer's cells: ``labels(cell_name) -> set of props``.

    ``regions`` maps each proposition to one region or a list of them (their union).
    Labels are computed once for every cell. ``outside`` (the discretizer's out-of-bounds
    state) gets ``outside_labels`` (default ``{"outside"}``).

    Raises
    ------
    ValueError
        A polygon on a discretizer that is not 2-D, a box of the wrong dimension, or an
        unknown rule.
    """

    def __init__(
        self,
        discretizer: GridDiscretizer,
        regions: Mapping[str, Region | Sequence[Region]],
        *,
        rule: Rule = "intersect",
        outside_labels: Iterable[str] = (OUTSIDE,),
    ) -> None:
        if rule not in ("intersect", "centre"):
            raise ValueError(f"RegionLabels: rule must be 'intersect' or 'centre', got {rule!r}")
        k = len(discretizer.cells)
        self.discretizer = discretizer
        self.rule: Rule = rule
        self.regions: dict[str, tuple[Region, ...]] = {}
        for prop, shapes in regions.items():
            group = (shapes,) if isinstance(shapes, BoxRegion | PolygonRegion) else tuple(shapes)
            for shape in group:
                if isinstance(shape, PolygonRegion) and k != 2:
                    raise ValueError(f"region {prop!r}: polygons need a 2-D discretizer, not {k}-D")
                if isinstance(shape, BoxRegion) and len(shape.low) != k:
                    raise ValueError(f"region {prop!r}: a {len(shape.low)}-D box on a {k}-D grid")
            self.regions[prop] = group
        self._labels: dict[str, frozenset[str]] = {}
        for idx in discretizer.cell_indices():
            lo, hi = discretizer.bounds(idx)
            mid = (lo + hi) / 2
            props = set()
            for prop, group in self.regions.items():
                hit = (
                    any(s.overlaps(lo, hi) for s in group)
                    if rule == "intersect"
                    else any(s.contains(mid) for s in group)
                )
                if hit:
                    props.add(prop)
            self._labels[",".join(map(str, idx))] = frozenset(props)
        self._labels[OUTSIDE] = frozenset(outside_labels)

    def __call__(self, cell: str) -> frozenset[str]:
        try:
            return self._labels[cell]
        except KeyError:
            raise ValueError(f"RegionLabels: no cell {cell!r}") from None

    def as_dict(self) -> dict[str, list[str]]:
        """``{state: sorted labels}`` for the labelled states of the discretizer (the
        ``labels`` of counts.json); ``outside`` only if its ``out_of_bounds`` is "outside"."""
        reach_outside = self.discretizer.out_of_bounds == "outside"
        return {
            c: sorted(p) for c, p in self._labels.items() if p and (c != OUTSIDE or reach_outside)
        }


def combine_labels(*fns: Callable[[str], Iterable[str]]) -> Callable[[str], frozenset[str]]:
    """The union of several label functions (e.g. geometry labels and a user function)."""

    def labels(state: str) -> frozenset[str]:
        out: set[str] = set()
        for fn in fns:
            out.update(fn(state))
        return frozenset(out)

    return labels


# -- polygon helpers --------------------------------------------------------------------------


def _area(verts: Sequence[tuple[float, float]]) -> float:
    """Signed area (shoelace)."""
    s = 0.0
    for (x1, y1), (x2, y2) in zip(verts, [*verts[1:], verts[0]], strict=True):
        s += x1 * y2 - x2 * y1
    return s / 2


def _on_segment(x: float, y: float, x1: float, y1: float, x2: float, y2: float) -> bool:
    cross = (x2 - x1) * (y - y1) - (y2 - y1) * (x - x1)
    if abs(cross) > 1e-9:
        return False
    return (
        min(x1, x2) - 1e-9 <= x <= max(x1, x2) + 1e-9
        and min(y1, y2) - 1e-9 <= y <= max(y1, y2) + 1e-9
    )


def _clip(
    verts: list[tuple[float, float]], axis: int, bound: float, keep_above: bool
) -> list[tuple[float, float]]:
    """One Sutherland–Hodgman step: keep the half-plane ``v[axis] >= bound`` (or ``<=``)."""

    def inside(p: tuple[float, float]) -> bool:
        return p[axis] >= bound if keep_above else p[axis] <= bound

    out: list[tuple[float, float]] = []
    for i, cur in enumerate(verts):
        prev = verts[i - 1]
        if inside(cur):
            if not inside(prev):
                out.append(_cross(prev, cur, axis, bound))
            out.append(cur)
        elif inside(prev):
            out.append(_cross(prev, cur, axis, bound))
    return out


def _cross(
    a: tuple[float, float], b: tuple[float, float], axis: int, bound: float
) -> tuple[float, float]:
    t = (bound - a[axis]) / (b[axis] - a[axis])
    return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
