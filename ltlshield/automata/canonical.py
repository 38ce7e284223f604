"""Canonical state keys: an obligation BDD reduced modulo syntactic implications.

States are monotone Boolean functions of obligations, so their irredundant sum of products is
their set of minimal obligation sets. Within a set, an obligation implied by another one is
dropped (``F[0..2] b & F[0..5] b`` is ``F[0..2] b``); a set implying another set is dropped too
(``X a | a & X a``). Pending deadlines of ``F[1..k]``/``G[0..k]`` then collapse to one state
each instead of 2^k. Implications are tested only between obligations that occur together in
a reached state, and the shared implication memo is bounded, so memory stays linear in the
automaton's size.
"""

from __future__ import annotations

from typing import Any

from ltlshield.automata.bdd import Function, Isop
from ltlshield.automata.obligations import Implication, with_deep_recursion
from ltlshield.logic.ast import Formula

_MEMO_LIMIT = 200_000  # implication memo entries kept between questions


class Canonicalizer:
    """Maps each state BDD to a semantically equal canonical one (memoized per BDD)."""

    def __init__(self, bdd: Any, obligations: list[Formula], m: int, ob_vars: list[str]) -> None:
        self.bdd = bdd
        self.obligations = obligations
        self.m = m  # number of proposition levels above the obligation levels
        self.ob_vars = ob_vars
        self.isop = Isop(bdd)
        ap_bit: dict[str, int] = {}
        self.masks = []
        for o in obligations:
            mask = 0
            for p in o.atomic_propositions():
                mask |= 1 << ap_bit.setdefault(p, len(ap_bit))
            self.masks.append(mask)
        self.level_of = {v: bdd.level_of_var(v) for v in ob_vars}
        self.pairs: dict[tuple[int, int], bool] = {}
        self.implication = Implication()
        self.keys: dict[Function, Function] = {}
        self.plain_supports: set[frozenset[str]] = set()

    def implies(self, i: int, j: int) -> bool:
        """Whether obligation i syntactically implies obligation j (cached per pair)."""
        if i == j:
            return True
        if self.masks[j] & ~self.masks[i]:
            return False  # b mentions a proposition a does not: never shown (sound to skip)
        hit = self.pairs.get((i, j))
        if hit is None:
            imp = self.implication
            if len(imp.memo) > _MEMO_LIMIT:  # bounded memory; answers stay sound
                imp.memo.clear()
            hit = with_deep_recursion(imp.imp, self.obligations[i], self.obligations[j])
            self.pairs[(i, j)] = hit
        return hit

    def _may_reduce(self, support: frozenset[str]) -> bool:
        idx = [self.level_of[v] - self.m for v in support]
        masks = self.masks
        return any(i != j and not masks[j] & ~masks[i] for i in idx for j in idx)

    def key(self, state: Function) -> Function:
        """The canonical form of ``state`` (``state`` itself when nothing can be reduced)."""
        hit = self.keys.get(state)
        if hit is not None:
            return hit
        support = frozenset(self.bdd.support(state))
        if len(support) < 2 or support in self.plain_supports:
            self.keys[state] = state
            return state
        if not self._may_reduce(support):
            self.plain_supports.add(support)
            self.keys[state] = state
            return state
        result = self._reduce(state)
        self.keys[state] = result
        return result

    def _set_implies(self, s: list[int], t: list[int]) -> bool:
        """Whether the conjunction of s implies that of t (each of t implied by one of s)."""
        return all(any(self.implies(i, j) for i in s) for j in t)

    def _reduce(self, state: Function) -> Function:
        m = self.m
        sets: list[list[int]] = []
        for cube in self.isop.cubes(state):
            kept: list[int] = []
            for i in sorted(level - m for level, pol in cube if pol):
                if any(self.implies(k, i) for k in kept):
                    continue
                kept = [k for k in kept if not self.implies(i, k)]
                kept.append(i)
            sets.append(sorted(kept))
        # A set that implies another set is absorbed by it (s | t = t when s ⊨ t). Greedy, so
        # every dropped set implies one that is kept: sound even if implication tests are
        # incomplete or not transitive.
        chosen: list[list[int]] = []
        for s in sorted(sets, key=lambda s: (len(s), s)):
            if any(self._set_implies(s, t) for t in chosen):
                continue
            chosen = [t for t in chosen if not self._set_implies(t, s)]
            chosen.append(s)
        bdd = self.bdd
        result = bdd.false
        for s in chosen:
            term = bdd.true
            for i in s:
                term &= bdd.var(self.ob_vars[i])
            result |= term
        return result
