"""Canonical state keys: an obligation BDD reduced modulo syntactic implications.

States are monotone Boolean functions of obligations, so their irredundant sum of products is
their set of minimal obligation sets. Within a set, an obligation implied by another one is
dropped (``F[0..2] b & F[0..5] b`` is ``F[0..2] b``); a set implying another set is dropped too
(``X a | a & X a``). Pending deadlines of ``F[1..k]``/``G[0..k]`` then collapse to one state
each instead of 2^k. Implications are tested only between obligations that occur together in
a reached state, and the shared implication memo is bounded, so memory stays linear in the
automaton's size.

**Candidate filter.** ``Implication.imp(a, b)`` can only be True when b's propositions are
among a's and a's depth window contains b's (``obligations.depth_windows``, proved there by
induction over the rules). Both conditions are precomputed per obligation as bitsets over
obligation indices (Python ints): ``_implied_by(i)`` holds every k that may imply i,
``_may_imply(i)`` every j that i may imply. A state's reduction then only asks ``implies`` about
pairs inside these bitsets, and a support with no candidate pair at all is irreducible and
kept as it is. The filter only skips questions whose answer is False, and the answers do not
depend on which other questions were asked (the rules recurse on strictly smaller pairs, so
the memo never answers a pending question; only searches beyond the depth limit, which answer
False, could depend on it), so the keys are exactly those of the unfiltered pairwise test:
``G X[n] a``, whose n pending ``X^k a`` have the disjoint windows [k, k], costs O(n) bitset
operations per state instead of O(n^2) implication look-ups. The bitsets take O(m^2) bits for
m obligations (prefix unions by window bound, plus the per-obligation ones on first use):
2.3 MB for the 3001 obligations of ``X[3000] a``.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Iterator
from typing import Any

from ltlshield.automata.bdd import Function, Isop
from ltlshield.automata.bdd import support as bdd_support
from ltlshield.automata.obligations import Implication, depth_windows, with_deep_recursion
from ltlshield.logic import ast
from ltlshield.logic.ast import Formula

_MEMO_LIMIT = 200_000  # implication memo entries kept between questions


def _bits(x: int) -> Iterator[int]:
    """The indices of the set bits of ``x``, ascending."""
    while x:
        low = x & -x
        yield low.bit_length() - 1
        x ^= low


def _proposition_masks(obligations: list[Formula]) -> list[int]:
    """Per obligation, the bitset of the propositions it mentions (one pass over the DAG)."""
    bit: dict[str, int] = {}
    memo: dict[int, int] = {}
    for node in ast.postorder(obligations):
        mask = 0
        if node.op == ast.AP and node.name is not None:
            mask = 1 << bit.setdefault(node.name, len(bit))
        for c in node.children:
            mask |= memo[c.id]
        memo[node.id] = mask
    return [memo[o.id] for o in obligations]


class _Thresholds:
    """Bitsets of the obligations whose value is <= v or >= v, for any v (prefix unions)."""

    def __init__(self, values: list[float]) -> None:
        order = sorted(range(len(values)), key=values.__getitem__)
        self.keys = [values[i] for i in order]
        self.all = (1 << len(values)) - 1
        self.prefix = [0]  # prefix[r]: the r obligations with the smallest values
        acc = 0
        for i in order:
            acc |= 1 << i
            self.prefix.append(acc)

    def at_most(self, v: float) -> int:
        return self.prefix[bisect_right(self.keys, v)]

    def at_least(self, v: float) -> int:
        return self.all & ~self.prefix[bisect_left(self.keys, v)]


class Canonicalizer:
    """Maps each state BDD to a semantically equal canonical one (memoized per BDD)."""

    def __init__(self, bdd: Any, obligations: list[Formula], m: int, ob_vars: list[str]) -> None:
        self.bdd = bdd
        self.obligations = obligations
        self.m = m  # number of proposition levels above the obligation levels
        self.ob_vars = ob_vars
        self.isop = Isop(bdd)
        self.masks = _proposition_masks(obligations)
        windows = depth_windows(obligations)
        self.lows = [w[0] for w in windows]
        self.highs = [w[1] for w in windows]
        self._low = _Thresholds(self.lows)
        self._high = _Thresholds(self.highs)
        n_props = max(self.masks, default=0).bit_length()  # bits 0 .. n_props - 1 in use
        self._props = (1 << n_props) - 1
        self._with_prop = [0] * n_props  # per proposition, the obligations mentioning it
        for i, mask in enumerate(self.masks):
            for p in _bits(mask):
                self._with_prop[p] |= 1 << i
        self._implied_by_memo: dict[int, int] = {}
        self._may_imply_memo: dict[int, int] = {}
        self.level_of = {v: bdd.level_of_var(v) for v in ob_vars}
        self.pairs: dict[tuple[int, int], bool] = {}
        self.implication = Implication()
        self.keys: dict[Function, Function] = {}
        self.plain_supports: set[frozenset[str]] = set()

    def _implied_by(self, i: int) -> int:
        """Bitset of the k != i that pass the filter for ``k ⊨ i`` (mask and window)."""
        hit = self._implied_by_memo.get(i)
        if hit is None:
            hit = self._low.at_most(self.lows[i]) & self._high.at_least(self.highs[i])
            for p in _bits(self.masks[i]):  # k must mention every proposition of i
                hit &= self._with_prop[p]
            hit &= ~(1 << i)
            self._implied_by_memo[i] = hit
        return hit

    def _may_imply(self, i: int) -> int:
        """Bitset of the j != i that pass the filter for ``i ⊨ j`` (mask and window)."""
        hit = self._may_imply_memo.get(i)
        if hit is None:
            hit = self._low.at_least(self.lows[i]) & self._high.at_most(self.highs[i])
            for p in _bits(self._props & ~self.masks[i]):
                hit &= ~self._with_prop[p]  # j must not mention a proposition i does not
            hit &= ~(1 << i)
            self._may_imply_memo[i] = hit
        return hit

    def _passes(self, i: int, j: int) -> bool:
        """The candidate filter for ``i ⊨ j`` (necessary, see the module docstring)."""
        return (
            not self.masks[j] & ~self.masks[i]
            and self.lows[i] <= self.lows[j]
            and self.highs[i] >= self.highs[j]
        )

    def implies(self, i: int, j: int) -> bool:
        """Whether obligation i syntactically implies obligation j (cached per pair)."""
        if i == j:
            return True
        if not self._passes(i, j):
            return False  # never shown by the rules (sound to skip)
        hit = self.pairs.get((i, j))
        if hit is None:
            imp = self.implication
            if len(imp.memo) > _MEMO_LIMIT:  # bounded memory; answers stay sound
                imp.memo.clear()
            hit = with_deep_recursion(imp.imp, self.obligations[i], self.obligations[j])
            self.pairs[(i, j)] = hit
        return hit

    def _may_reduce(self, support: frozenset[str]) -> bool:
        """Whether some pair of the support passes the candidate filter (else irreducible)."""
        level_of, m = self.level_of, self.m
        idx = [level_of[v] - m for v in support]
        bits = 0
        for i in idx:
            bits |= 1 << i
        memo = self._may_imply_memo
        for i in idx:
            cands = memo.get(i)
            if cands is None:
                cands = self._may_imply(i)
            if cands & bits:
                return True
        return False

    def key(self, state: Function) -> Function:
        """The canonical form of ``state`` (``state`` itself when nothing can be reduced)."""
        hit = self.keys.get(state)
        if hit is not None:
            return hit
        support = frozenset(bdd_support(self.bdd, state, self.m + len(self.ob_vars)))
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

    def _set_implies(self, s: int, t: list[int]) -> bool:
        """Whether the conjunction of s (a bitset) implies that of t (each of t implied by one
        of s)."""
        implies, implied_by = self.implies, self._implied_by
        for j in t:
            if s >> j & 1:
                continue
            if not any(implies(i, j) for i in _bits(s & implied_by(j))):
                return False
        return True

    def _reduce(self, state: Function) -> Function:
        m = self.m
        implies, implied_by, may_imply = self.implies, self._implied_by, self._may_imply
        sets: list[list[int]] = []
        for cube in self.isop.cubes(state):
            kept = 0  # bitset of the kept obligations
            for i in sorted(level - m for level, pol in cube if pol):
                if any(implies(k, i) for k in _bits(kept & implied_by(i))):
                    continue
                for k in _bits(kept & may_imply(i)):
                    if implies(i, k):
                        kept ^= 1 << k
                kept |= 1 << i
            sets.append(list(_bits(kept)))
        # A set that implies another set is absorbed by it (s | t = t when s ⊨ t). Greedy, so
        # every dropped set implies one that is kept: sound even if implication tests are
        # incomplete or not transitive.
        chosen: list[tuple[list[int], int]] = []
        for s in sorted(sets, key=lambda s: (len(s), s)):
            s_bits = sum(1 << i for i in s)
            if any(self._set_implies(s_bits, t) for t, _ in chosen):
                continue
            chosen = [(t, t_bits) for t, t_bits in chosen if not self._set_implies(t_bits, s)]
            chosen.append((s, s_bits))
        bdd = self.bdd
        result = bdd.false
        for s, _ in chosen:
            term = bdd.true
            for i in s:
                term &= bdd.var(self.ob_vars[i])
            result |= term
        return result
