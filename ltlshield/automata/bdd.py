"""BDD helpers for the translation: a manager with a fixed variable order, cofactors, and ISOP.

Uses ``dd.cudd`` (fast, C) and falls back to the pure-Python ``dd.autoref``. Reordering is
off: the translation relies on the propositions sitting on the top levels. ``isop`` is the
Minato–Morreale irredundant sum of products, which turns a guard BDD into short cubes.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

# dd imports networkx eagerly (~0.08 s of every CLI start) but needs it only for its graph
# export, which ltlshield never uses; dd runs without it. Hide networkx during this one
# import and lift the block right after, so a later ``import networkx`` works as usual.
_HIDE_NETWORKX = "dd" not in sys.modules and "networkx" not in sys.modules
if _HIDE_NETWORKX:
    sys.modules["networkx"] = None  # type: ignore[assignment]  # import networkx -> ImportError
try:
    try:  # pragma: no cover - depends on how dd was built
        import dd.cudd as _backend

        BACKEND = "cudd"
    except ImportError:  # pragma: no cover
        import dd.autoref as _backend

        BACKEND = "autoref"
finally:
    if _HIDE_NETWORKX:
        del sys.modules["networkx"]

Function = Any  # dd.cudd.Function or dd.autoref.Function (no shared static type)
LevelCube = tuple[tuple[int, bool], ...]  # literals (variable level, polarity), sorted by level


def new_manager(variables: Sequence[str]) -> Any:
    """A BDD manager with ``variables`` declared in this order (level i = variables[i])."""
    from ltlshield.automata.limits import MAX_BDD_BYTES

    bdd = _backend.BDD(memory_estimate=1 << 27) if BACKEND == "cudd" else _backend.BDD()
    bdd.configure(reordering=False)
    if BACKEND == "cudd":  # past this an operation fails (ValueError) instead of swapping
        bdd.configure(max_memory=MAX_BDD_BYTES)
    if variables:
        bdd.declare(*variables)
    return bdd


def support(bdd: Any, u: Function, n_vars: int) -> set[str]:
    """The variables ``u`` depends on.

    ``dd.cudd``'s ``support`` (like its ``cube``, ``exist`` and multi-variable ``let``) costs
    O(number of declared variables) per call, which makes a formula with k obligations
    quadratic in k (``G[0..4000] a``); a walk over u's nodes is used when u is small.
    """
    if u.dag_size * 16 > n_vars:
        return set(bdd.support(u))
    names: set[str] = set()
    seen = {u}
    stack = [u]
    true, false = bdd.true, bdd.false
    while stack:
        v = stack.pop()
        if v in (true, false):
            continue
        names.add(v.var)
        for c in (v.low, v.high):
            if c not in seen:
                seen.add(c)
                stack.append(c)
    return names


def quantify(bdd: Any, names: set[str], u: Function, n_vars: int, *, forall: bool) -> Function:
    """∃names. u (or ∀), one single-variable substitution per name when that is cheaper than
    dd's call, whose cost grows with the number of declared variables (see ``support``)."""
    if not names:
        return u
    if len(names) * 256 > n_vars:
        return bdd.forall(names, u) if forall else bdd.exist(names, u)
    true, false = bdd.true, bdd.false
    for v in names:
        lo, hi = bdd.let({v: false}, u), bdd.let({v: true}, u)
        u = (lo & hi) if forall else (lo | hi)
    return u


def cofactors(u: Function) -> tuple[Function, Function]:
    """(low, high) cofactors of ``u`` by its top variable (complement edges handled)."""
    lo, hi = u.low, u.high
    if u.negated:
        return ~lo, ~hi
    return lo, hi


class Isop:
    """Irredundant sums of products, memoized across calls on one manager."""

    def __init__(self, bdd: Any) -> None:
        self.bdd = bdd
        self.true, self.false = bdd.true, bdd.false
        self.memo: dict[tuple[Function, Function], tuple[Function, list[LevelCube]]] = {}

    def _cof(self, u: Function, level: int) -> tuple[Function, Function]:
        if u == self.true or u == self.false or u.level != level:
            return u, u
        return cofactors(u)

    def _known(self, lower: Function, upper: Function) -> tuple[Function, list[LevelCube]] | None:
        """The cover when it needs no recursion (a constant, or memoized), else None."""
        if lower == self.false:
            return self.false, []
        if upper == self.true:
            return self.true, [()]
        return self.memo.get((lower, upper))

    def cover(self, lower: Function, upper: Function) -> tuple[Function, list[LevelCube]]:
        """A cover f with lower <= f <= upper, as its BDD and its irredundant cube list.

        Minato-Morreale's recursion, run on an explicit stack: its depth is the number of BDD
        levels (propositions), which may be far beyond Python's recursion limit.
        """
        known = self._known(lower, upper)
        if known is not None:
            return known
        bdd = self.bdd
        results: list[tuple[Function, list[LevelCube]]] = []
        frames: list[list[Any]] = [[lower, upper, 0]]  # [lower, upper, stage, locals...]
        while frames:
            fr = frames[-1]
            stage = fr[2]
            if stage == 0:
                lo_f, up_f = fr[0], fr[1]
                level = min(lo_f.level, up_f.level)
                l0, l1 = self._cof(lo_f, level)
                u0, u1 = self._cof(up_f, level)
                fr[2:] = [1, level, l0, l1, u0, u1]
                child = (l0 & ~u1, u0)
            elif stage == 1:
                _, _, _, level, l0, l1, u0, u1 = fr
                fr.append(results.pop())  # (c0, cubes0)
                fr[2] = 2
                child = (l1 & ~u0, u1)
            elif stage == 2:
                _, _, _, level, l0, l1, u0, u1, r0 = fr
                fr.append(results.pop())  # (c1, cubes1)
                fr[2] = 3
                child = ((l0 & ~r0[0]) | (l1 & ~fr[-1][0]), u0 & u1)
            else:
                _, _, _, level, l0, l1, u0, u1, (c0, cubes0), (c1, cubes1) = fr
                cd, cubes_d = results.pop()
                var = bdd.var(bdd.var_at_level(level))
                cover = (~var & c0) | (var & c1) | cd
                cubes = [((level, True), *c) for c in cubes1]
                cubes += [((level, False), *c) for c in cubes0]
                cubes += cubes_d
                self.memo[(fr[0], fr[1])] = result = (cover, cubes)
                frames.pop()
                results.append(result)
                continue
            known = self._known(*child)
            if known is not None:
                results.append(known)
            else:
                frames.append([child[0], child[1], 0])
        return results.pop()

    def cube(self, u: Function) -> LevelCube | None:
        """The literals of ``u`` if it is a single cube (one path to ``true``), else None."""
        true, false = self.true, self.false
        lits: list[tuple[int, bool]] = []
        while u != true:
            if u == false:
                return None
            lo, hi = u.low, u.high
            if u.negated:
                lo, hi = ~lo, ~hi
            if lo == false:
                lits.append((u.level, True))
                u = hi
            elif hi == false:
                lits.append((u.level, False))
                u = lo
            else:
                return None
        return tuple(lits)

    def cubes(self, u: Function) -> list[LevelCube]:
        """The ISOP of a completely specified function ``u`` (a cube is returned as is)."""
        single = self.cube(u)
        if single is not None:
            return [single]
        return self.cover(u, u)[1]
