"""LTL safety formula -> minimal deterministic safety automaton (formula progression on BDDs).

One BDD variable per atomic proposition (sorted by name, on the top levels) and one per
obligation (``obligations.closure``). A state is a BDD over obligation variables; its
successors come from substituting every obligation by its one-step unfolding and reading off
the distinct sub-BDDs below the proposition levels, the guard of each being the set of letters
that lead to it, so letters are never enumerated. States are keyed by a canonical form modulo
syntactic implications between obligations (``canonical.py``), then doomed states are merged
into the sink and Hopcroft refinement makes the result minimal. See docs/automata.md.
"""

from __future__ import annotations

from typing import Any

from ltlshield.automata.bdd import Function, Isop, cofactors, new_manager, quantify, support
from ltlshield.automata.canonical import Canonicalizer
from ltlshield.automata.limits import (
    DEFAULT_MAX_STATES,
    MAX_PROPOSITIONS,
    bdd_out_of_memory,
    too_many_propositions,
    too_many_states,
)
from ltlshield.automata.minimize import SymbolicAutomaton, minimize, prune_doomed
from ltlshield.automata.names import Folder, abbreviate
from ltlshield.automata.obligations import closure, step_nodes
from ltlshield.automata.safety import SINK, Edge, Guard, SafetyAutomaton
from ltlshield.logic import ast
from ltlshield.logic.ast import Formula
from ltlshield.logic.spec import Spec

_FEW_SUCCESSORS = 48  # below this many successors of a state, guards come from ∀o. (u ⇔ f)


def _balanced(parts: list[Function], conj: bool) -> Function:
    """The conjunction (or disjunction) of ``parts`` as a balanced tree of BDD operations.

    A left fold of 10^4 propositions costs O(n^2) (each step copies the growing BDD)."""
    while len(parts) > 1:
        pairs = [
            (a & b) if conj else (a | b) for a, b in zip(parts[::2], parts[1::2], strict=False)
        ]
        parts = pairs + ([parts[-1]] if len(parts) % 2 else [])
    return parts[0]


def _level(item: tuple[int, Function, Function, Function]) -> int:
    return item[0]


class _Progression:
    """The BDD manager, obligation variables and one-step unfoldings for one formula."""

    def __init__(self, root: Formula, ap: tuple[str, ...]) -> None:
        self.root = root
        self.ap = ap
        self.m = len(ap)
        self.obligations = closure(root)
        self.index = {o.id: j for j, o in enumerate(self.obligations)}
        self.ap_vars = [f"p{i}" for i in range(self.m)]
        self.ob_vars = [f"o{j}" for j in range(len(self.obligations))]
        self.bdd: Any = new_manager(self.ap_vars + self.ob_vars)
        self.n_vars = len(self.ap_vars) + len(self.ob_vars)
        self.ap_index = {p: i for i, p in enumerate(ap)}
        self.true, self.false = self.bdd.true, self.bdd.false
        self.ap_bdd = [self.bdd.var(v) for v in self.ap_vars]
        self.ob_set = set(self.ob_vars)
        self.unfold_memo: dict[int, Function] = {}
        self.unfolding = {self.ob_vars[j]: self._unfold(o) for j, o in enumerate(self.obligations)}
        self.folded_memo: dict[int, Formula] = {}
        self.folder = Folder()
        self.canon = Canonicalizer(self.bdd, self.obligations, self.m, self.ob_vars)

    def obligation_var(self, f: Formula) -> Function:
        return self.bdd.var(self.ob_vars[self.index[f.id]])

    def _unfold(self, root: Formula) -> Function:
        """BDD of ``root`` unfolded one step: propositions now, obligation variables next."""
        bdd, memo = self.bdd, self.unfold_memo
        for node in step_nodes(root, memo):
            op = node.op
            if op == ast.TRUE:
                u = bdd.true
            elif op == ast.FALSE:
                u = bdd.false
            elif op == ast.AP:
                assert node.name is not None
                u = bdd.var(self.ap_vars[self.ap_index[node.name]])
            elif op == ast.NOT:
                name = node.children[0].name
                assert name is not None
                u = ~bdd.var(self.ap_vars[self.ap_index[name]])
            elif op == ast.X:
                u = self.obligation_var(node.children[0])
            elif op in (ast.AND, ast.OR):
                u = _balanced([memo[c.id] for c in node.children], op == ast.AND)
            elif op == ast.G:
                u = memo[node.children[0].id] & self.obligation_var(node)
            elif op == ast.R:
                a, b = (memo[c.id] for c in node.children)
                u = b & (a | self.obligation_var(node))
            else:  # ast.W, checked by step_nodes
                a, b = (memo[c.id] for c in node.children)
                u = b | (a & self.obligation_var(node))
            memo[node.id] = u
        return memo[root.id]

    def key(self, state: Function) -> Function:
        return self.canon.key(state)

    def step(self, state: Function) -> list[tuple[Function, Function]]:
        """Successor obligation BDDs of ``state`` with their guards (BDDs over propositions)."""
        bdd = self.bdd
        sub = {v: self.unfolding[v] for v in support(bdd, state, self.n_vars)}
        after = bdd.let(sub, state) if sub else state
        return self._frontier(after)

    def _frontier(self, u: Function) -> list[tuple[Function, Function]]:
        """The sub-BDDs of ``u`` just below the proposition levels, with the letters to each.

        Few successors: the guard of f is ∀o. (u ⇔ f) over the obligation variables (one C
        operation each). Many successors: path masses pushed down the proposition levels
        (linear in the size of ``u``), which avoids |successors| x |u| work.
        """
        m, true, false = self.m, self.true, self.false
        if u == false:
            return []
        if u == true or u.level >= m:
            return [(u, true)]
        inner: list[tuple[int, Function, Function, Function]] = []  # (level, node, low, high)
        seen = {u}
        stack = [u]
        frontier: list[Function] = []
        while stack:
            v = stack.pop()
            level = v.level
            if level >= m or v in (true, false):
                if v != false:
                    frontier.append(v)
                continue
            lo, hi = cofactors(v)
            inner.append((level, v, lo, hi))
            for c in (hi, lo):
                if c not in seen:
                    seen.add(c)
                    stack.append(c)
        # Quantify over the obligations u depends on, not all of them: a cube of every
        # obligation variable costs O(#obligations) per call (quadratic for G[0..k] a).
        bdd, n_vars = self.bdd, self.n_vars
        obs = self.ob_set.intersection(support(bdd, u, n_vars))
        if len(frontier) == 1:
            return [(frontier[0], quantify(bdd, obs, u, n_vars, forall=False))]
        if len(frontier) <= _FEW_SUCCESSORS:
            return [(f, quantify(bdd, obs, u.equiv(f), n_vars, forall=True)) for f in frontier]
        inner.sort(key=_level)
        mass: dict[Function, Function] = {u: true}
        for level, v, lo, hi in inner:
            here = mass[v]
            var = self.ap_bdd[level]
            mass[lo] = mass[lo] | (here & ~var) if lo in mass else here & ~var
            mass[hi] = mass[hi] | (here & var) if hi in mass else here & var
        return [(f, mass[f]) for f in frontier]

    def explore(self, max_states: int = DEFAULT_MAX_STATES) -> SymbolicAutomaton:
        """Breadth-first exploration of the reachable states from the root obligation.

        Stops with a ``SpecError`` once more than ``max_states`` states are found, so a formula
        whose monitor is exponential (``G(p -> X[200] q)``) fails fast instead of eating memory.
        """
        start = self.obligation_var(self.root)
        ids: dict[Function, int] = {self.key(start): 0}
        reps: list[Function] = [start]
        edges: list[list[tuple[int, Function]]] = []
        q = 0
        while q < len(reps):
            out: dict[int, Function] = {}
            for succ, guard in self.step(reps[q]):
                key = self.key(succ)
                if key == self.false:
                    continue
                dst = ids.get(key)
                if dst is None:
                    if len(reps) >= max_states:
                        raise too_many_states(max_states)
                    dst = ids[key] = len(reps)
                    reps.append(key)
                out[dst] = out[dst] | guard if dst in out else guard
            edges.append(list(out.items()))
            q += 1
        return SymbolicAutomaton(0, edges, reps)

    def folded(self, j: int) -> Formula:
        """Obligation j with its bounded operators folded back (for names; cached)."""
        hit = self.folded_memo.get(j)
        if hit is None:
            hit = self.folded_memo[j] = self.folder.fold(self.obligations[j])
        return hit

    def name(self, isop: Isop, rep: Function) -> str:
        """The obligation a state stands for, in Spot syntax (common conjuncts factored out)."""
        bdd = self.bdd
        common: list[Formula] = []
        rest = rep
        rep_support = support(bdd, rep, self.n_vars)
        conj = bdd.true
        for v in rep_support:
            conj &= bdd.var(v)
        if rep_support and rep == conj:
            # A conjunction of obligations: the loop below would find every one of them common
            # and leave ``true``; the same result without its 2 |support| BDD operations.
            level_of = self.canon.level_of
            common = [self.folded(lv - self.m) for lv in sorted(level_of[v] for v in rep_support)]
            rest = bdd.true
        else:
            for v in sorted(rep_support, key=bdd.level_of_var):
                u = bdd.var(v)
                if rep & ~u == bdd.false:
                    common.append(self.folded(bdd.level_of_var(v) - self.m))
                    rest = bdd.let({v: bdd.true}, rest)  # one variable: dd's fast path
        terms = []
        if rest != bdd.true:
            for cube in isop.cubes(rest):
                lits = []
                for level, pol in cube:
                    ob = self.folded(level - self.m)
                    lits.append(ob if pol else ast.not_(ob))
                terms.append(ast.and_(*lits))
        whole = ast.and_(*common, ast.or_(*terms)) if terms else ast.and_(*common)
        return str(abbreviate(whole))


def translate_nnf(
    f: Formula, formula_text: str | None = None, *, max_states: int = DEFAULT_MAX_STATES
) -> SafetyAutomaton:
    """The minimal automaton of ``f``, which must already be a simplified safety NNF.

    ``f`` may use only literals, true/false, ``&``, ``|``, ``X``, ``G``, ``R`` and ``W``.
    ``max_states`` bounds the exploration before minimization (see ``automata/limits.py``).
    """
    ap = tuple(sorted(f.atomic_propositions()))
    if len(ap) > MAX_PROPOSITIONS:
        raise too_many_propositions(len(ap))
    try:
        return _translate(f, ap, str(f) if formula_text is None else formula_text, max_states)
    except ValueError as err:
        if "NULL" in str(err):  # CUDD refused to grow past MAX_BDD_BYTES (new_manager)
            raise bdd_out_of_memory() from None
        raise


def _translate(f: Formula, ap: tuple[str, ...], text: str, max_states: int) -> SafetyAutomaton:
    """Explore, prune, minimize and name (``translate_nnf`` without its limit checks)."""
    prog = _Progression(f, ap)
    aut = minimize(prune_doomed(prog.explore(max_states)))
    if aut.initial < 0:
        return SafetyAutomaton(ap, 0, SINK, (), (), text)
    isop = Isop(prog.bdd)
    edges: list[Edge] = []
    for q, out in enumerate(aut.edges):
        for dst, guard in sorted(out, key=lambda e: e[0]):
            g: Guard = tuple(isop.cubes(guard))
            edges.append(Edge(q, g, dst))
    names = tuple(prog.name(isop, rep) for rep in aut.reps)
    return SafetyAutomaton(ap, aut.n_states, aut.initial, tuple(edges), names, text)


def _prepare(f: Formula, source: str) -> Formula:
    """Safety check and normalization (bounded operators expanded, simplified NNF)."""
    from ltlshield.logic.classify import require_safety

    return require_safety(f, source=source)


def translate(
    f: Formula | Spec | str,
    *,
    source: str = "<formula>",
    max_states: int = DEFAULT_MAX_STATES,
) -> SafetyAutomaton:
    """The minimal deterministic safety automaton of a formula, spec or formula text.

    Parameters
    ----------
    f : Formula, Spec or str
        What to translate; a string is parsed with ``parse_formula`` (errors name ``source``).
    max_states : int
        Refuse (``SpecError``) monitors larger than this.

    Returns
    -------
    SafetyAutomaton
        Minimal, with an implicit rejecting sink (``SINK = -1``) and states whose language is
        empty merged into it.

    Raises
    ------
    NotSafetyError
        When the formula is not a safety property (a ``ValueError``).
    SpecError
        When the monitor would have more than ``max_states`` states, or the formula is too big.

    Examples
    --------
    >>> aut = translate("G(bomb -> X !bomb)")
    >>> aut.n_states, aut.ap
    (2, ('bomb',))
    >>> aut.step(aut.initial, {"bomb"}), aut.step(1, {"bomb"})
    (1, -1)
    """
    if isinstance(f, Spec):
        return translate_spec(f, max_states=max_states)
    if isinstance(f, str):
        from ltlshield.logic.parser import parse_formula

        f = parse_formula(f, source=source)
    return translate_nnf(_prepare(f, source), formula_text=str(f), max_states=max_states)


def translate_spec(spec: Spec, *, max_states: int = DEFAULT_MAX_STATES) -> SafetyAutomaton:
    """The automaton of the conjunction of a spec's ``safety`` lines."""
    return translate_nnf(
        _prepare(spec.formula, spec.source), formula_text=str(spec.formula), max_states=max_states
    )
