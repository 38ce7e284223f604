"""``synthesize(spec, model, rule=...) -> Shield`` and the ``Synthesizer`` that owns solver state.

Stages: load/translate the spec into a SafetyAutomaton, load/estimate the MDP, check that the
two fit (action and state propositions), build the reachable product, solve (almost-sure
region, horizon-H or unbounded safety values, robust with ``confidence``), apply the rule
(``Rule.mask``) with the never-empty fallback, and build the shield table (the shield.json
document only when asked for). The table carries ``stats`` (sizes, timings, unsafe and fallback
states), also saved in the file.

The solver state of a synthesis (product, V, Q, the almost-sure region, the reverse graph)
lives in the ``Synthesizer``, not in the runtime objects: ``Synthesizer.run(new_counts)`` turns
new counts into a new table, warm-started from the previous solve. ``synthesize(...,
warm_start=shield)`` still works: the synthesis module remembers (weakly, per table) the solver
state that built each table, see ``solver_state``.
"""

from __future__ import annotations

import dataclasses
import operator
import os
import time
import warnings
import weakref
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from types import EllipsisType
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.automata.safety import SafetyAutomaton
from ltlshield.errors import ModelError, UserError
from ltlshield.mdp.counts_value import Counts
from ltlshield.mdp.csr import entries_of_rows
from ltlshield.mdp.model import MDP
from ltlshield.mdp.space import states_extend
from ltlshield.shield.advice import vacuity
from ltlshield.shield.document import DocumentParts, document_dict, document_pieces, support_of
from ltlshield.shield.fileformat import FORMAT, FORMAT_LEVELS, ShieldData, Support
from ltlshield.shield.inputs import (
    ModelLike,
    PropositionWarning,
    SpecLike,
    SpecParts,
    _is_model_path,
    _support_of_model,
    check_fit,
    load_mdp,
    load_spec_parts,
    make_mode,
    make_rule,
    named_states,
)
from ltlshield.shield.priorities import (
    LevelResult,
    level_fields,
    level_stats,
    rerank,
    solve_levels,
)
from ltlshield.shield.reach import reachable_under
from ltlshield.shield.replaced import replaced
from ltlshield.shield.resynth import (
    Increment,
    ModelStep,
    graph_step,
    incremental_decision,
    model_step,
    product_step,
    reachable_update,
    small_same_graph,
    table_update,
)
from ltlshield.shield.rule import Rule
from ltlshield.shield.runtime import Shield, ShieldTable, ShieldWarning, state_name
from ltlshield.shield.stages import _Stages
from ltlshield.shield.table import DECIMALS, Decision, Table, decide, make_table

if TYPE_CHECKING:
    from ltlshield.product import ProductMDP
    from ltlshield.product_update import ProductUpdate

__all__ = [
    "ModelLike",
    "PropositionWarning",
    "SolverState",
    "SpecLike",
    "SpecParts",
    "Synthesizer",
    "check_fit",
    "load_mdp",
    "load_spec_parts",
    "make_mode",
    "make_rule",
    "named_states",
    "solver_state",
    "synthesize",
]


MAX_EXAMPLES = 20  # unsafe / fallback product states listed by name in stats


@dataclass(frozen=True)
class SolverState:
    """The solver's values of one synthesis, kept by the ``Synthesizer`` for warm starts."""

    states: tuple[str, ...]
    automaton: SafetyAutomaton
    s_of: np.ndarray
    q_of: np.ndarray
    V: np.ndarray
    Q: np.ndarray
    almost_sure: np.ndarray  # bool[n_product]: in the almost-sure-safe region W
    product: ProductMDP | None = None  # the product solved (finite-horizon warm starts diff it)
    horizon: int | None = None
    robust: bool = False
    reverse: Any = None  # the product's reverse graph if a warm solve built it (reused)
    # how the product was built (start states, action props) and, per product transition, its
    # MDP entry: a next model with the same graph reuses the product with new probabilities
    built: tuple[Any, ...] | None = None
    entries: np.ndarray | None = None
    # the decision's allowed actions and the product states reachable under them (stats): the
    # same graph and the same allowed actions give the same reachable set
    allowed: np.ndarray | None = None
    shielded: np.ndarray | None = None
    error: float = 0.0  # bound of |V - value| (the incremental unbounded update's constants)
    # what the incremental re-synthesis (shield/resynth.py) updates: the counts the MDP was
    # estimated from (Counts models only), the almost-sure actions, the fallback states and
    # the table's arrays
    counts: Any = None
    action_mask: np.ndarray | None = None
    fallback: np.ndarray | None = None
    table: Table | None = None
    positive: np.ndarray | None = None  # unbounded: the positive region (incremental updates)
    labels: Any = None  # the file's and the runtime's labels (``_labels_pair``), reused


# The solver state that built each table (weakly: it goes when the table goes).
_STATES: weakref.WeakKeyDictionary[ShieldTable, SolverState] = weakref.WeakKeyDictionary()


def solver_state(shield: Shield | ShieldTable | None) -> SolverState | None:
    """The solver state of the synthesis that built ``shield`` (None for a loaded file)."""
    if shield is None:
        return None
    table = shield.table if isinstance(shield, Shield) else shield
    return _STATES.get(table)


# ---------------------------------------------------------------------------- synthesis


def synthesize(
    spec: SpecLike,
    model: ModelLike | None = None,
    *,
    rule: Rule | None = None,
    mode: str | None = None,
    horizon: int | EllipsisType | None = ...,
    delta: float | None = None,
    lam: float | None = None,
    confidence: float | None = None,
    support: Any = None,
    initial_states: Sequence[Hashable] | None = None,
    action_props: dict[str, frozenset[str]] | None = None,
    warm_start: Shield | ShieldTable | None = None,
    changed_rows: Sequence[int] | np.ndarray | None = None,
    progress: bool = False,
    strict: bool = False,
    on_unknown: str = "raise",
    mdp: ModelLike | None = None,
) -> Shield:
    """Synthesize a shield (DESIGN.md, Semantics: shield modes).

    Parameters
    ----------
    spec
        Spec, Formula, formula or spec text, spec file path or SafetyAutomaton.
    model
        MDP, Counts or counts file path (``mdp=`` is the old keyword for it).
    rule
        A ``Rule`` (``Rule.max_risk(0.1, horizon=5)``); or the old keywords ``mode``
        (almost-sure, max-risk, threshold), ``delta``, ``lam``. ``horizon`` (default 10;
        None: unbounded) and ``confidence`` override the rule's own when given.
        ``confidence`` makes the values robust lower bounds; ``support`` says what they assume
        about unseen successors ("observed" by default, "unknown", or a function/mapping of
        possible successors: ``mdp/confidence.py``, docs/solver.md "What the robust bound
        guarantees").
    initial_states
        MDP state names the table must cover with the automaton's initial state.
    warm_start
        A previous shield of the same spec and MDP states: unbounded horizons start their
        iteration from its values; finite horizons (point estimates) recompute only the
        product states whose H-step forward cone meets an MDP row whose data changed (bitwise
        the same result as a full solve; docs/solver.md). ``changed_rows`` (MDP row indices
        s * n_actions + a) names rows known to have new counts; rows whose data differ are
        found by comparing the two MDPs anyway, so it can only widen what is recomputed.
        ``stats["warm_start"]`` says whether the warm path was used.
    strict
        Turns the unknown-proposition warning into a ModelError.

    Raises
    ------
    UserError
        Bad spec, model or rule (ModelError when they do not fit together).

    Examples
    --------
    >>> from ltlshield.mdp.counts import counts_from_transitions
    >>> counts = counts_from_transitions(["a", "b"], ["go"], "a", {"b": ["hot"]},
    ...                                  [("a", "go", "b", 1), ("b", "go", "a", 1)])
    >>> shield = synthesize("G !(hot & X hot)", counts, rule=Rule.max_risk(0.1, horizon=3))
    >>> shield.allowed(), shield.rule.describe()
    (['go'], 'max-risk δ=0.1, horizon 3')
    """
    if model is None:
        model = mdp
    elif mdp is not None:
        raise UserError("give the model once (model= or mdp=)")
    if model is None:
        raise UserError("synthesize needs a model: an MDP, Counts or counts file")
    the_rule = make_rule(
        rule, mode=mode, horizon=horizon, delta=delta, lam=lam, confidence=confidence,
        support=support,
    )  # fmt: skip
    stages = _Stages(progress, 6)
    try:
        with stages.stage("spec"):
            synth = Synthesizer(
                spec, the_rule, initial_states=initial_states, action_props=action_props,
                strict=strict, support=support,
            )  # fmt: skip
        synth.state = solver_state(warm_start)
        table = synth.run(model, changed_rows=changed_rows, stages=stages)
    finally:
        stages.close()
    return Shield(table, on_unknown=on_unknown)


class Synthesizer:
    """The spec's monitor, the rule, and the solver state of the last synthesis.

    ``run(model)`` synthesizes a new ``ShieldTable`` from an MDP or counts, warm-started from
    the previous run's solver state (``state``) when it fits (same MDP states and automaton;
    finite horizons: point estimates). The tables it returns are immutable; cursors over an
    old table keep working while a new one is built.

    >>> from ltlshield.mdp.counts import counts_from_transitions
    >>> counts = counts_from_transitions(["a", "b"], ["go"], "a", {"b": ["hot"]},
    ...                                  [("a", "go", "b", 1), ("b", "go", "a", 1)])
    >>> synth = Synthesizer("G !(hot & X hot)", Rule.max_risk(0.1, horizon=3))
    >>> synth.run(counts).allowed_in("a", 0)
    ['go']
    >>> synth.state is not None
    True
    """

    def __init__(
        self,
        spec: SpecLike | SpecParts,
        rule: Rule | None = None,
        *,
        initial_states: Sequence[Hashable] | None = None,
        action_props: dict[str, frozenset[str]] | None = None,
        strict: bool = False,
        warn_unlabelled: bool = True,
        support: Any = None,
    ) -> None:
        """``warn_unlabelled=False`` keeps quiet about spec propositions no label sets yet
        (an online shield finds its states, and their labels, later). ``support``: the
        possible successors for robust estimation when ``rule.support`` is "possible" (a
        function or mapping; a string names the kind, default the rule's)."""
        self.warn_unlabelled = warn_unlabelled
        if support is None and rule is not None and rule.support not in (None, "possible"):
            support = rule.support
        if (
            rule is not None
            and rule.support == "possible"
            and not (callable(support) or isinstance(support, Mapping))
        ):
            raise UserError(
                "support 'possible' needs the possible successors: pass support= a function "
                "or mapping (state, action) -> successors"
            )
        self.support = support
        self.rule = Rule.almost_sure() if rule is None else make_rule(rule)
        if isinstance(initial_states, str):  # a string would be read letter by letter
            raise UserError(
                f"initial_states must be a list of MDP state names, got {initial_states!r}"
            )
        self.parts = load_spec_parts(spec)
        self.initial_states: tuple[str, ...] | None = (
            None if initial_states is None else tuple(state_name(s) for s in initial_states)
        )
        self.action_props = action_props
        self.strict = strict
        self.state: SolverState | None = None
        self._warned: set[str] = set()
        self._assembled: tuple[ShieldData, DocumentParts] | None = None  # the last table's

    @property
    def automaton(self) -> SafetyAutomaton:
        return self.parts.automaton

    def run(
        self,
        model: ModelLike,
        *,
        changed_rows: Sequence[int] | np.ndarray | None = None,
        warm: bool = True,
        progress: bool = False,
        stages: _Stages | None = None,
        settled_rows: np.ndarray | None = None,
    ) -> ShieldTable:
        """A new table from ``model`` (MDP, Counts or counts path); ``warm=False`` solves from
        scratch. ``changed_rows``: MDP rows with new data, a hint for the warm start.
        ``settled_rows``: sorted rows among them whose estimate the solver state's MDP already
        holds bit for bit (an online shield's absorbed skips: ``mdp.estimate_rows``)."""
        own = stages is None
        st = _Stages(progress, 5) if stages is None else stages
        rule = self.rule
        props = self.action_props  # a value, not the (mutable) dict: compared next run
        frozen = None if props is None else frozenset((k, frozenset(v)) for k, v in props.items())
        built = (self.parts.automaton, self.initial_states, frozen)
        reuse = warm and self.parts.monitor is None and not rule.robust
        try:
            with st.stage("mdp"):
                if isinstance(model, str | os.PathLike) and not _is_model_path(model):
                    from ltlshield.mdp.counts import load_counts

                    model = load_counts(model)
                mdp, rule, step = self._estimate(
                    model, rule, changed_rows, built, reuse, settled_rows
                )
            with st.stage("product"):
                product, same, update = self._product_of(mdp, built, reuse, step)
            levels: LevelResult | None = None
            with st.stage("solve"):
                if self.parts.monitor is None:
                    prev = self.state if warm else None
                    graph_of = None if same is None else prev  # the same graph: W, actions
                    solved = _solve(product, rule, prev, changed_rows, graph_of, update)
                else:  # prioritized lines: level by level, no warm start
                    levels = solve_levels(product, self.parts.monitor, rule)
                    solved = _solved_of_levels(levels)
            redo = None  # the states whose decision and table rows were recomputed
            with st.stage("rule"):
                if levels is not None:
                    decision = levels.decision
                elif rule.robust:
                    point = model if isinstance(model, MDP) else load_mdp(model, None)
                    decision = self._robust_decision(point, rule, product, solved)
                else:
                    got = incremental_decision(rule, self.state, solved)
                    decision, redo = (
                        got if got is not None else (decide(rule, *solved.rule_in), None)
                    )
            with st.stage("table"):
                arrays = None if redo is None else table_update(self.state, mdp, product, solved.Q,
                                                                decision, redo)  # fmt: skip
                known = None if arrays is None else _grown_labels(self.state, mdp)
                data, document = _assemble(
                    self.parts, mdp, product, rule, decision, solved, self.action_props, levels,
                    arrays, known,
                )  # fmt: skip
                self._assembled = (data, document)
                table = _table_of(data, document)
        finally:
            if own:
                st.close()
        timings = dict(st.timings)
        timings.setdefault("spec", 0.0)
        start = time.perf_counter()  # the stats stage: reachable set, sizes, solver state
        shielded = _same_reachable(self.state if same is not None else None, decision)
        if shielded is None and redo is not None and solved.increment is not None:
            shielded = reachable_update(
                product, self.state, decision.allowed, solved.increment, redo
            )
        if shielded is None:
            shielded = reachable_under(product, decision.allowed)
        stats = _stats(product, solved, decision, mdp, timings, shielded)
        if levels is not None:
            stats["levels"] = level_stats(levels, self.parts.monitor, int(product.initial))
        stats["warnings"] = self._warn_vacuity(rule, decision, product, stats)
        stats["timings"]["stats"] = round(time.perf_counter() - start, 6)
        stats["timings"]["total"] = round(stats["timings"]["total"] + stats["timings"]["stats"], 6)
        table.stats.update(stats)
        self.state = SolverState(
            mdp.states, self.parts.automaton, product.s_of, product.q_of, solved.V, solved.Q,
            solved.region, product, rule.horizon, rule.robust, solved.reverse, built,
            None if same is None else same[1], decision.allowed, shielded, solved.error,
            model if isinstance(model, Counts) and rule.confidence is None else None,
            solved.action_mask, decision.fallback, data.arrays, solved.positive,
            (document.head["labels"], data.labels),
        )  # fmt: skip
        _STATES[table] = self.state
        return table

    def retabled(self, state: SolverState, recomputed: int) -> ShieldTable:
        """The table of ``state`` -- a solver state whose values, decision, table arrays
        and reachable set are all set, e.g. an online shield's absorbed skip test that
        found decisions changing (shield/absorb.py: ``retable``; ``recomputed``: the states
        whose decision it recomputed) -- with ``run``'s stats and warnings; ``state``
        becomes the solver state. ``run``'s last stages only: the values were solved by
        the caller, on this synthesizer's model (same MDP states, automaton, start states
        and rule: the last synthesis's), and the state's counts stay the ones it was
        synthesized from (the caller hands the next ``run`` every row changed since)."""
        product, rule = state.product, self.rule
        assert product is not None and state.table is not None and state.shielded is not None
        assert state.allowed is not None and state.fallback is not None
        assert state.action_mask is not None
        start = time.perf_counter()
        mdp = product.mdp
        decision = Decision(state.allowed, state.fallback)
        info = {"used": True, "recomputed_states": recomputed, "absorbed": True}
        solved = _Solved(
            state.V, state.Q, state.almost_sure, state.action_mask, int(rule.horizon or 0),
            True, info, state.reverse, state.error, None, None, state.positive,
        )  # fmt: skip
        last = self._assembled
        if last is not None and _same_document(last[1], product):
            data, document = _reassembled(last, mdp, state.table)
        else:
            data, document = _assemble(
                self.parts, mdp, product, rule, decision, solved, self.action_props, None,
                state.table, state.labels,
            )  # fmt: skip
        self._assembled = (data, document)
        table = _table_of(data, document)
        table_seconds = round(time.perf_counter() - start, 6)
        start = time.perf_counter()
        timings = {"spec": 0.0, "mdp": 0.0, "product": 0.0, "solve": 0.0, "rule": 0.0,
                   "table": table_seconds}  # fmt: skip
        stats = _stats(product, solved, decision, mdp, timings, state.shielded)
        stats["warnings"] = self._warn_vacuity(rule, decision, product, stats)
        stats["timings"]["stats"] = round(time.perf_counter() - start, 6)
        stats["timings"]["total"] = round(stats["timings"]["total"] + stats["timings"]["stats"], 6)
        table.stats.update(stats)
        self.state = replaced(state, labels=(document.head["labels"], data.labels))
        _STATES[table] = self.state
        return table

    def _warn_vacuity(
        self, rule: Rule, decision: Decision, product: ProductMDP, stats: dict[str, Any]
    ) -> list[str]:
        """The table's vacuity warnings (``stats["warnings"]``), each kind warned once per
        synthesizer (online: not per re-synthesis)."""
        messages = vacuity(
            rule,
            initial_fallback=bool(decision.fallback[int(product.initial)]),
            fallback=stats["shielded_fallback_states"],
            states=stats["shielded_reachable_states"],
        )
        for message in messages:
            key = message.split(":", 1)[0]
            if key not in self._warned:
                self._warned.add(key)
                warnings.warn(message, ShieldWarning, stacklevel=4)
        return messages

    def _estimate(
        self,
        model: ModelLike,
        rule: Rule,
        changed_rows: Sequence[int] | np.ndarray | None,
        built: tuple[Any, ...],
        reuse: bool,
        settled: np.ndarray | None = None,
    ) -> tuple[MDP, Rule, ModelStep | None]:
        """The MDP (and the rule, told about a robust model's support), checked against the
        spec; only the changed rows estimated when the run can be incremental (resynth.py)."""
        step = None
        if reuse and rule.confidence is None:
            step = model_step(self.state, model, changed_rows, built, settled)
        if step is None:
            mdp = named_states(load_mdp(model, rule.confidence, self.support))
            rule = _support_of_model(rule, mdp)
        else:
            mdp = step.mdp
        prev = None if self.state is None else self.state.product
        if step is None or prev is None or mdp.label_sets != prev.mdp.label_sets:
            check_fit(self.parts, mdp, strict=self.strict, warn=self.warn_unlabelled)
        return mdp, rule, step

    def _product_of(
        self, mdp: MDP, built: tuple[Any, ...], reuse: bool, step: ModelStep | None
    ) -> tuple[ProductMDP, tuple[ProductMDP, np.ndarray] | None, ProductUpdate | None]:
        """The product: the previous one updated (incremental run: the update returned), the
        previous one with new probabilities (same graph: returned with its MDP entries), or
        built."""
        same = None
        if step is not None and self.state is not None:
            if reuse and small_same_graph(self.state, step):
                same = _same_graph_product(self.state, mdp, built)
            if same is None:
                update = product_step(self.state, step, self.action_props)
                if update is not None:
                    return update.product, None, update
        if same is None and reuse:
            same = _same_graph_product(self.state, mdp, built)
        if same is not None:
            return same[0], same, None
        automaton, starts = self.parts.automaton, self.initial_states
        return _product(automaton, mdp, self.action_props, starts), None, None

    def _robust_decision(
        self, point: MDP, rule: Rule, product: ProductMDP, solved: _Solved
    ) -> Decision:
        """Certified actions, else the plain rule on the point estimate (shield/certified.py)."""
        from ltlshield.shield.certified import certified_decision
        from ltlshield.solve import almost_sure_actions, almost_sure_region, safety_values

        plain = _product(self.parts.automaton, point, self.action_props, self.initial_states)
        region = np.asarray(almost_sure_region(plain), dtype=bool)
        q = safety_values(plain, rule.horizon, region=region).Q.reshape(-1, plain.n_actions)
        mask = np.asarray(almost_sure_actions(plain, region), dtype=bool).reshape(q.shape)
        idx = plain.index_of(product.s_of, product.q_of)
        found = idx >= 0
        at = np.where(found, idx, 0)
        return certified_decision(rule, solved.Q, solved.action_mask, q[at], mask[at], found)


def _product(
    automaton: SafetyAutomaton,
    mdp: MDP,
    action_props: dict[str, frozenset[str]] | None,
    initial_states: Sequence[str] | None,
) -> ProductMDP:
    """The reachable product from the initial states *and every restart*: after a violation
    the runtime restarts the automaton in the MDP state reached, so (s', q0) is covered for
    every successor s' of a violating (s, a) (issue 9, defect 1; one breadth-first search,
    ``build_product(restarts=True)``, by the compiled ``product_rows`` when built)."""
    from ltlshield.product import build_product
    from ltlshield.solve import native

    starts = None
    if initial_states is not None:
        index = {n: i for i, n in enumerate(mdp.states)}
        unknown = [s for s in initial_states if s not in index]
        if unknown:
            raise ModelError(f"initial_states: unknown MDP state {unknown[0]!r}")
        starts = [index[s] for s in initial_states]
    return build_product(
        automaton, mdp, action_props=action_props, initial_states=starts, restarts=True,
        kernel=native.kernels(),
    )  # fmt: skip


def _mdp_entries(product: ProductMDP) -> np.ndarray | None:
    """Per product transition, the MDP entry it copies (``build_product`` gathers
    ``mdp.prob`` of the rows that neither violate nor lack data, in product-row order)."""
    from ltlshield.automata.safety import SINK

    n_a = product.n_actions
    rows = (product.s_of.astype(np.int64)[:, None] * n_a + np.arange(n_a)).ravel()
    live = (product.next_q != SINK) & product.known
    pos, _ = entries_of_rows(product.mdp.row_ptr, rows[live])
    return pos if pos.shape[0] == product.n_transitions else None


def _same_graph_product(
    prev: SolverState | None, mdp: MDP, built: tuple[Any, ...]
) -> tuple[ProductMDP, np.ndarray] | None:
    """The previous product with ``mdp``'s probabilities, when ``mdp`` has the previous
    model's graph (states, actions, labels, initial state, known rows, successors) and the
    product is built the same way (``built``: automaton, start states, action props). Then
    ``build_product`` would return the same states, rows and successors, with ``mdp.prob``
    gathered into them: the gather's indices are returned too (kept for the next run). An
    online shield's counts often only move probabilities; this skips the product build and
    (same graph, same almost-sure region) the qualitative solve. None otherwise."""
    if prev is None or prev.product is None or prev.built != built:
        return None
    old = prev.product.mdp
    if old.l1_radius is not None or mdp.l1_radius is not None:
        return None
    if old.states != mdp.states or old.actions != mdp.actions or old.initial != mdp.initial:
        return None
    if old.label_sets != mdp.label_sets or not np.array_equal(old.label_of, mdp.label_of):
        return None
    same = (
        np.array_equal(old.known, mdp.known)
        and np.array_equal(old.row_ptr, mdp.row_ptr)
        and np.array_equal(old.succ, mdp.succ)
    )
    if not same:
        return None
    entries = _mdp_entries(prev.product) if prev.entries is None else prev.entries
    if entries is None:
        return None
    prob = mdp.prob[entries].astype(np.float64, copy=False)
    return dataclasses.replace(prev.product, mdp=mdp, prob=prob), entries


@dataclass(frozen=True)
class _Solved:
    V: np.ndarray
    Q: np.ndarray
    region: np.ndarray  # bool[n]: almost-sure-safe region W
    action_mask: np.ndarray  # bool[n, n_actions]: actions keeping the product in W
    iterations: int
    exact: bool
    warm: dict[str, Any]  # {"used": bool, "recomputed_states": int, "swept_states": int}
    reverse: Any = None  # reverse graph of the product (warm path only)
    error: float = 0.0  # bound of |V - value| (SafetyValues.error)
    affected: np.ndarray | None = None  # int64: states whose V/Q were recomputed (warm paths)
    increment: Increment | None = None  # the incremental path's graph analyses
    positive: np.ndarray | None = None  # the positive region, if the solve computed it

    @property
    def rule_in(self) -> tuple[np.ndarray, np.ndarray]:
        """What the rule decides from: Q and the almost-sure action mask."""
        return self.Q, self.action_mask


def _warm_init(product: ProductMDP, prev: SolverState | None) -> np.ndarray | None:
    """The previous values mapped onto the new product (same MDP states and automaton only)."""
    if prev is None:
        return None
    if prev.states != product.mdp.states or prev.automaton != product.automaton:
        return None
    old = product.index_of(prev.s_of, prev.q_of)
    init = np.ones(product.n_states, dtype=np.float64)
    hit = old >= 0
    init[old[hit]] = prev.V[hit]
    return init


def _comparable(product: ProductMDP, rule: Rule, prev: SolverState | None) -> bool:
    """Whether the previous solve can seed this one: same horizon, point estimates on both
    sides, and the previous MDP's states a prefix of this one's (states found online are
    appended)."""
    if prev is None or prev.product is None or prev.horizon != rule.horizon:
        return False
    if rule.robust or prev.robust:
        return False
    return states_extend(product.mdp.states, prev.states)


def _warm_finite(
    product: ProductMDP,
    rule: Rule,
    prev: SolverState | None,
    region: np.ndarray,
    changed_rows: Sequence[int] | np.ndarray | None,
    **known: Any,
) -> Any:
    """The finite-horizon warm solve (solve/warm.py), or None when it does not apply."""
    if rule.horizon is None or not _comparable(product, rule, prev):
        return None  # (a cold synthesis does not import solve/warm.py)
    from ltlshield.solve.warm import warm_safety_values

    assert prev is not None and prev.product is not None
    hint = None if changed_rows is None else np.asarray(changed_rows, dtype=np.int64)
    return warm_safety_values(
        product,
        rule.horizon,
        prev.product,
        prev.V,
        prev.Q,
        region=region,
        previous_region=prev.almost_sure,
        changed_rows=hint,
        previous_reverse=prev.reverse,
        **known,
    )


def _warm_unbounded(
    product: ProductMDP,
    rule: Rule,
    prev: SolverState | None,
    region: np.ndarray,
    changed_rows: Sequence[int] | np.ndarray | None,
    **known: Any,
) -> Any:
    """The incremental unbounded update (solve/incremental.py), or None when it does not apply."""
    if rule.horizon is not None or not _comparable(product, rule, prev):
        return None
    from ltlshield.solve.incremental import incremental_unbounded

    assert prev is not None and prev.product is not None
    if "known" in known and prev.positive is not None:  # the positive region, updated
        from ltlshield.solve.region_update import update_positive

        n_old, changed = known["known"]
        positive = update_positive(
            product, n_old, prev.positive, prev.almost_sure, region, changed, known["reverse"]
        )
        if positive is not None:
            known = {**known, "positive": positive}
    hint = None if changed_rows is None else np.asarray(changed_rows, dtype=np.int64)
    return incremental_unbounded(
        product, prev.product, prev.V, prev.Q, prev.error, region=region,
        previous_region=prev.almost_sure, changed_rows=hint, previous_reverse=prev.reverse,
        **known,
    )  # fmt: skip


def _solve(
    product: ProductMDP,
    rule: Rule,
    prev: SolverState | None,
    changed_rows: Sequence[int] | np.ndarray | None = None,
    graph_of: SolverState | None = None,
    update: ProductUpdate | None = None,
) -> _Solved:
    """Values, region and action mask; ``graph_of``: a previous solve of this product's graph
    (its almost-sure region and actions are this one's: they depend on the graph only).
    ``update``: the incremental path's product update
    (shield/resynth.py: the graph analyses are updated, not recomputed). Otherwise one
    fixpoint gives both (``almost_sure_region_actions``)."""
    from ltlshield.solve import almost_sure_actions, safety_values

    extra: dict[str, Any] = {}
    region = None if graph_of is None else graph_of.almost_sure
    mask = None if graph_of is None else graph_of.action_mask
    inc = None if update is None or prev is None else graph_step(prev, update)
    if inc is not None:
        region, mask = inc.region, inc.actions
        extra = {"known": (inc.update.n_old, inc.update.changed), "reverse": inc.reverse}
    if region is None and (rule.horizon is not None or _comparable(product, rule, prev)):
        region, mask = _region_actions(product)
    info: dict[str, Any] = {"used": False, "recomputed_states": product.n_states}
    fast = None  # (no warm path without W: a cold unbounded solve)
    if region is not None:
        fast = _warm_finite(product, rule, prev, region, changed_rows, **extra)
    if fast is None and region is not None:
        fast = _warm_unbounded(product, rule, prev, region, changed_rows, **extra)
    reverse = None if inc is None else inc.reverse
    if fast is not None:
        reverse = fast.reverse
        values = fast.values
        if hasattr(fast, "swept"):  # the finite-horizon warm path
            info = {"used": True, "recomputed_states": fast.affected, "swept_states": fast.swept}
        else:  # the incremental unbounded update
            info = {"used": False, "incremental": True, "recomputed_states": fast.affected,
                    "swept_states": fast.iterated}  # fmt: skip
    else:
        values = safety_values(
            product,
            rule.horizon,
            robust=rule.robust,
            init=_warm_init(product, prev),
            region=region,
        )
    if region is None:  # a cold unbounded solve: W and its actions came from the solver
        region, mask = values.region, values.actions
    if inc is not None:
        info["incremental_run"] = True  # estimate, product and graph analyses incremental
    if mask is None:
        mask = np.asarray(almost_sure_actions(product, region), dtype=bool)
    mask = mask.reshape(product.n_states, product.n_actions)
    Q = np.asarray(values.Q, dtype=np.float64).reshape(product.n_states, product.n_actions)
    V = np.asarray(values.V, dtype=np.float64)
    iterations, exact = int(values.iterations), bool(values.exact)
    affected = None if fast is None else fast.affected_states
    positive = getattr(fast, "positive", None)
    return _Solved(V, Q, region, mask, iterations, exact, info, reverse, float(values.error),
                   affected, inc, positive)  # fmt: skip


def _region_actions(product: ProductMDP) -> tuple[np.ndarray, np.ndarray]:
    """W and its almost-sure actions: by the compiled fixpoint over the reverse graph when the
    kernels are built and the product is not small (the graph is dropped right after: kept
    alive through the solve it would cost more in fresh memory than its build), else numpy's
    frontier rounds (which build the graph only for small frontiers). A cold unbounded solve
    does not come here: it builds the graph anyway and gives W and the actions back
    (``SafetyValues.actions``)."""
    from ltlshield.solve import native
    from ltlshield.solve.qualitative import almost_sure_region_actions
    from ltlshield.solve.rows import is_small, reverse_graph

    if native.kernels() is None or is_small(product):
        return almost_sure_region_actions(product)
    return almost_sure_region_actions(product, reverse_graph(product))


def _table_of(data: ShieldData, document: DocumentParts) -> ShieldTable:
    """The runtime table of an assembled synthesis; shield.json's dict and text are built
    from ``document`` only when asked for."""
    return ShieldTable(
        data, None, doc_builder=partial(document_dict, document),
        text_builder=partial(document_pieces, document),
    )  # fmt: skip


def _assemble(
    parts: SpecParts,
    mdp: MDP,
    product: ProductMDP,
    rule: Rule,
    decision: Decision,
    solved: _Solved,
    action_props: dict[str, frozenset[str]] | None,
    levels: LevelResult | None = None,
    arrays: Table | None = None,
    known_labels: Labels | None = None,
) -> tuple[ShieldData, DocumentParts]:
    """The table's data (runtime entries now) and the parts of the shield.json document
    (``shield/document.py`` builds or writes it when asked for). ``levels``: a prioritized
    spec's lexicographic solve (values are level 1's, allowed lists ranked by every level,
    ``levels`` and ``level_values`` added). ``arrays``: the table's arrays if already made,
    ``known_labels`` the labels (the incremental path: ``_grown_labels``)."""
    table = arrays
    if table is None:
        table = make_table(
            actions=mdp.actions,
            state_names=mdp.states,
            s_of=product.s_of,
            q_of=product.q_of,
            q_values=solved.Q,
            decision=decision,
            label_of=mdp.label_of,
            label_sets=mdp.label_sets,
        )
    if levels is not None:
        table = rerank(table, levels)
    labels, frozen = _labels_pair(mdp) if known_labels is None else known_labels
    init_p = int(product.initial)
    init_state = mdp.states[int(product.s_of[init_p])]
    init_q = int(product.q_of[init_p])
    props = {a: frozenset((a,)) for a in mdp.actions}
    if action_props:
        props.update({a: frozenset(v) for a, v in action_props.items()})
    present = np.zeros(mdp.n_states, dtype=bool)  # (marks: half a bincount's time)
    present[product.s_of] = True
    support_states = present.nonzero()[0]
    cache: list[Support] = []

    def support() -> Support:
        if not cache:
            cache.append(support_of(mdp, support_states))
        return cache[0]

    head: dict[str, Any] = {
        "format": FORMAT if levels is None else FORMAT_LEVELS,
        "spec": parts.text,
        "mode": rule.to_json_obj(),
        "actions": list(mdp.actions),
        "states": mdp.states,  # (a tuple: the document lists it when made)
        "labels": labels,
        "automaton": parts.automaton.to_json_obj(),
        "initial": {"state": init_state, "q": init_q},
    }
    tail: dict[str, Any] = {}
    if action_props:
        tail["action_props"] = {a: sorted(v) for a, v in props.items()}
    level_values = None
    if levels is not None:
        tail["levels"] = list(parts.levels)
        level_values = np.round(np.clip(levels.level_values, 0.0, 1.0), DECIMALS)
    document = DocumentParts(head, table, mdp, support_states, support, tail, level_values)
    data = ShieldData(
        spec=parts.text,
        mode=rule,
        actions=tuple(mdp.actions),
        states=tuple(mdp.states),
        labels=frozen,
        automaton=parts.automaton,
        action_props=props,
        initial_state=init_state,
        initial_q=init_q,
        support=support,
        arrays=table,
        **({} if levels is None else level_fields(levels, list(parts.levels), product, mdp)),
    )
    return data, document


Labels = tuple[dict[str, list[str]], dict[str, frozenset[str]]]


def _same_document(last: DocumentParts, product: ProductMDP) -> bool:
    """Whether the last table's document fits a table of ``product`` but for its arrays
    and MDP rows: the same product states and MDP states and labels (the same arrays: an
    absorbed state's), no priority levels (``Synthesizer.retabled``)."""
    mdp = product.mdp
    return (
        last.table.s_of is product.s_of
        and last.mdp.states is mdp.states
        and last.mdp.label_of is mdp.label_of
        and last.level_values is None
        and "levels" not in last.tail
    )


def _reassembled(
    last: tuple[ShieldData, DocumentParts], mdp: MDP, arrays: Table
) -> tuple[ShieldData, DocumentParts]:
    """``_assemble``'s data and document for new table ``arrays`` and ``mdp`` (new rows)
    from the last ones (``_same_document``): the head (spec, mode, states, labels,
    automaton, initial) and the tail are theirs; the support is read from ``mdp``."""
    data, document = last
    cache: list[Support] = []
    states = document.support_states

    def support() -> Support:
        if not cache:
            cache.append(support_of(mdp, states))
        return cache[0]

    new = replaced(document, table=arrays, mdp=mdp, support=support)
    return replaced(data, support=support, arrays=arrays), new


def _labels_pair(mdp: MDP, first: int = 0) -> Labels:
    """``_labels(mdp)`` and the same as frozensets (the file's and the runtime's), of the
    states from ``first`` on. One sorted list and one frozenset per label code, shared by the
    states of that code (nothing mutates them), so building the dicts is C-level."""
    codes, at = _labelled(mdp, first)
    if not at.size:
        return {}, {}
    names = _pick(mdp.states, at + first)
    sets = mdp.label_sets
    lists = [sorted(ls) for ls in sets]
    frozen = [ls if isinstance(ls, frozenset) else frozenset(ls) for ls in sets]
    used = codes[at].tolist()
    labels = dict(zip(names, map(lists.__getitem__, used), strict=True))
    return labels, dict(zip(names, map(frozen.__getitem__, used), strict=True))


def _grown_labels(prev: SolverState | None, mdp: MDP) -> Labels | None:
    """The previous run's labels with those of the states ``mdp`` appended (the incremental
    path checked that the previous states kept their labels); None without them."""
    if prev is None or prev.labels is None or prev.product is None:
        return None
    labels, frozen = prev.labels
    more, more_frozen = _labels_pair(mdp, prev.product.mdp.n_states)
    return {**labels, **more}, {**frozen, **more_frozen}


def _pick(items: Sequence[str], at: np.ndarray) -> list[str]:
    """``[items[i] for i in at]`` by one C-level ``itemgetter`` call."""
    if at.size == 1:
        return [items[int(at[0])]]
    return list(operator.itemgetter(*at.tolist())(items))


def _labelled(mdp: MDP, first: int) -> tuple[np.ndarray, np.ndarray]:
    """The label codes of the states from ``first`` on and the positions of the labelled
    ones (the unlabelled majority is skipped in bulk)."""
    nonempty = np.asarray([bool(ls) for ls in mdp.label_sets], dtype=bool)
    codes = np.asarray(mdp.label_of[first:], dtype=np.int64)  # (the appended states only)
    return codes, (np.flatnonzero(nonempty[codes]) if codes.size else codes)


def _labels(mdp: MDP, first: int = 0) -> dict[str, list[str]]:
    """``{state: sorted labels}`` of the labelled states (from state ``first`` on), in state
    order."""
    return _labels_pair(mdp, first)[0]


def _solved_of_levels(levels: LevelResult) -> _Solved:
    """Level 1's values in the shape of an ordinary solve (what stats and the solver state keep)."""
    top = levels.primary
    iterations = sum(lv.iterations for lv in levels.levels)
    info = {"used": False, "recomputed_states": int(top.V.shape[0])}
    return _Solved(top.V, top.Q, top.region, top.action_mask, iterations, True, info)


def _names(product: ProductMDP, mdp: MDP, mask: np.ndarray) -> list[list[Any]]:
    idx = _first_true(mask, MAX_EXAMPLES)
    states = mdp.states
    pairs = zip(product.s_of[idx].tolist(), product.q_of[idx].tolist(), strict=True)
    return [[states[s], q] for s, q in pairs]


def _first_true(mask: np.ndarray, k: int) -> np.ndarray:
    """``np.flatnonzero(mask)[:k]``, searching growing windows from the start (the first k
    of ~10^4 unsafe states are usually in the first few hundred: no index of them all), by
    the array's own ``nonzero`` (``flatnonzero``'s Python wrappers cost ~10 µs a call in a
    trigger, cold: more than its work on a window)."""
    flat, window = mask.reshape(-1), 64 * max(k, 1)
    found = flat[:window].nonzero()[0]
    while found.size < k and window < flat.size:
        window *= 8
        found = flat[:window].nonzero()[0]
    return found[:k]


def _same_reachable(prev: SolverState | None, decision: Decision) -> np.ndarray | None:
    """The previous reachable set when the product is the previous one's graph (``prev``
    given) and the allowed actions are the same; None otherwise."""
    if prev is None or prev.shielded is None or prev.allowed is None:
        return None
    return prev.shielded if np.array_equal(prev.allowed, decision.allowed) else None


def _stats(
    product: ProductMDP,
    solved: _Solved,
    decision: Decision,
    mdp: MDP,
    timings: dict[str, float],
    shielded: np.ndarray,
) -> dict[str, Any]:
    """``shielded``: the product states reachable under the allowed actions."""
    count = np.count_nonzero  # (a bool array's sum converts it to integers first)
    n_pairs = decision.allowed.size
    unsafe = ~solved.region
    return {
        "mdp_states": mdp.n_states,
        "mdp_transitions": mdp.n_transitions,
        "actions": mdp.n_actions,
        "automaton_states": product.automaton.n_states,
        "product_states": product.n_states,
        "product_transitions": product.n_transitions,
        "unsafe_states": int(count(unsafe)),
        "unsafe_examples": _names(product, mdp, unsafe),
        "fallback_states": int(count(decision.fallback)),
        "fallback_examples": _names(product, mdp, decision.fallback),
        "shielded_reachable_states": int(count(shielded)),
        "shielded_unsafe_states": int(count(unsafe & shielded)),
        "shielded_fallback_states": int(count(decision.fallback & shielded)),
        "blocked_pairs": n_pairs - int(count(decision.allowed)),
        "unknown_pairs": int(product.known.size - count(product.known)),
        "initial_value": float(solved.V[int(product.initial)]),
        "solver_iterations": solved.iterations,
        "warm_start": solved.warm,
        "timings": {**timings, "total": round(sum(timings.values()), 6)},
    }
