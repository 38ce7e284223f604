"""The incremental re-synthesis: every stage of ``Synthesizer.run`` from the previous run's
results and the rows that changed, at a cost proportional to what changed.

When the model is a ``Counts`` that differs from the previous run's counts only in the rows
``changed_rows`` names (checked, not trusted: ``mdp.estimate_rows``; states found online
may be appended, and start states added):

1. estimate (``model_step``): only those rows are estimated again (the rows whose data
   differ result exactly);
2. product (``product_step``): only the product rows built from them are rewritten, new
   product states are appended (``product_update.update_product``);
3. graph analyses (``graph_step``): the reverse graph, the almost-sure region and actions are
   updated (``solve.region_update``);
4. values: the warm finite-horizon cone or the incremental unbounded update, seeded with the
   changed states (no comparison of the products);
5. rule (``incremental_decision``): the decision is recomputed for the states whose values or
   almost-sure actions were recomputed (the rule is row-local: ``Rule.mask``), copied
   elsewhere;
6. table (``table_update``): those states' rows of the table arrays are rewritten (values
   rounded, ranked allowed lists), the others copied;
7. stats (``reachable_update``): the states reachable under the allowed actions grow from the
   changed states when no reachable state lost an allowed action (else the search runs
   again from the start states: ``reach.reachable_under``).

Each result is what the full pipeline gives on the same counts (as (s, q) pairs: new product
states are numbered after the previous ones, not breadth-first); tests/test_resynth.py pins
it to a fresh synthesis. Products below ``MIN_PRODUCT_STATES`` states whose graph stayed
the same (only probabilities moved) take the full pipeline after stage 1, faster there.
Anything else that does not fit (another kind of model, robust or prioritized rules, a
changed automaton or action props, a dropped start state) makes stage 1 return None and
the full pipeline run; a row that lost a successor makes stage 2 return None and the
product be built from the (incrementally estimated) MDP.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ltlshield.mdp.counts_value import Counts
from ltlshield.mdp.csr import grown, ranges
from ltlshield.mdp.estimate_rows import estimate_rows
from ltlshield.mdp.model import MDP
from ltlshield.shield.reach import reachable_under
from ltlshield.shield.rule import Rule
from ltlshield.shield.table import (
    DECIMALS,
    RANK_BY_COMPARISONS,
    Decision,
    Table,
    decide,
    pattern_of_key,
    patterns_of_keys,
    ranked_patterns,
)
from ltlshield.solve.native import growth

if TYPE_CHECKING:
    from ltlshield.product import ProductMDP
    from ltlshield.product_update import ProductUpdate

__all__ = [
    "Increment",
    "ModelStep",
    "Previous",
    "decide_update",
    "graph_step",
    "incremental_decision",
    "model_step",
    "product_step",
    "reachable_update",
    "small_same_graph",
    "table_update",
]

Reverse = tuple[np.ndarray, np.ndarray]

# Below this many product states the warm full pipeline is faster than the incremental one
# from the product on when the graph stayed the same (its stages cost a few dozen small
# array operations each, whatever the size; the full pipeline then reuses the product and
# W): measured crossover ~1 200-2 400 states on pit grids, H = 10, k = 3 (Fig. 2's 102
# states: 2.5 vs 1.7 ms). When states were appended or a row gained a successor the full
# pipeline builds the product and W again, so the incremental run is taken at any size
# (MiniGrid's runs at 183-2 014 product states: 1.2-2.6 vs 2.5-7.2 ms CPU). The estimate is
# incremental at any size (``small_same_graph``). Tests set it to 0.
MIN_PRODUCT_STATES = 2048


class Previous(Protocol):
    """What the incremental path reads of the previous run (``synthesis.SolverState``)."""

    @property
    def product(self) -> ProductMDP | None: ...

    @property
    def almost_sure(self) -> np.ndarray: ...

    @property
    def reverse(self) -> Any: ...

    @property
    def built(self) -> tuple[Any, ...] | None: ...

    @property
    def allowed(self) -> np.ndarray | None: ...

    @property
    def shielded(self) -> np.ndarray | None: ...

    @property
    def counts(self) -> Any: ...

    @property
    def action_mask(self) -> np.ndarray | None: ...

    @property
    def fallback(self) -> np.ndarray | None: ...

    @property
    def table(self) -> Table | None: ...


class Solved(Protocol):
    """What the incremental decision reads of the solve (``synthesis._Solved``)."""

    @property
    def increment(self) -> Increment | None: ...

    @property
    def Q(self) -> np.ndarray: ...

    @property
    def action_mask(self) -> np.ndarray: ...

    @property
    def affected(self) -> np.ndarray | None: ...


@dataclass(frozen=True)
class ModelStep:
    """Stage 1: the new MDP, its rows whose data differ from the previous MDP's, and the
    start states added (MDP indices; None: none)."""

    mdp: MDP
    rows: np.ndarray
    starts: np.ndarray | None


@dataclass(frozen=True)
class Increment:
    """Stages 2-3: the product update and the new graph analyses."""

    update: ProductUpdate
    reverse: Reverse
    region: np.ndarray  # bool[n]: the almost-sure region
    actions: np.ndarray  # bool[n, n_actions]: the almost-sure actions
    redo: np.ndarray  # bool[n]: states whose almost-sure actions were recomputed


def model_step(
    prev: Previous | None,
    model: Any,
    changed_rows: Sequence[int] | np.ndarray | None,
    built: tuple[Any, ...],
    settled: np.ndarray | None = None,
) -> ModelStep | None:
    """Stage 1 (module docstring), or None when the incremental path does not apply.
    ``settled``: rows whose estimate ``prev``'s MDP already holds (``estimate_rows``)."""
    if changed_rows is None or not isinstance(model, Counts):
        return None
    if prev is None or prev.counts is None or prev.product is None or prev.built is None:
        return None
    if prev.action_mask is None or prev.table is None or prev.allowed is None:
        return None
    starts = _new_starts(prev.built, built)
    if starts is None:
        return None
    from ltlshield.solve.native import growth

    got = estimate_rows(
        prev.counts, prev.product.mdp, model, np.asarray(changed_rows), kernel=growth(),
        settled=settled,
    )  # fmt: skip
    if got is None:
        return None
    mdp, rows = got
    if not set(map(type, mdp.states[prev.product.mdp.n_states :])) <= {str}:  # (C-level)
        return None
    start_idx = None
    if starts:
        start_idx = _state_indices(mdp.states, starts, prev.product.mdp.n_states)
        if start_idx is None:
            return None
    return ModelStep(mdp, rows, start_idx)


def _state_indices(states: Sequence[str], names: Sequence[str], first: int) -> np.ndarray | None:
    """Indices of ``names`` in ``states`` (None if one is missing): searched among the states
    from ``first`` on (those appended since the last run, where new start states usually are),
    then from the start (C-level scans of the tuple, no dict of its states)."""
    out = np.empty(len(names), dtype=np.int64)
    index = states.index
    for k, name in enumerate(names):  # the start states added since the last run: few
        try:
            out[k] = index(name, first)
        except ValueError:
            try:
                out[k] = index(name)
            except ValueError:
                return None
    return out


def small_same_graph(prev: Previous, step: ModelStep) -> bool:
    """Whether the warm full pipeline is the faster one from stage 2 on: a product below
    ``MIN_PRODUCT_STATES`` states whose MDP kept its states and, in every changed row, its
    known flag and successors (only probabilities moved: the full pipeline reuses the
    product and W, ``synthesis._same_graph_product``)."""
    assert prev.product is not None
    old = prev.product.mdp
    if prev.product.n_states >= MIN_PRODUCT_STATES or step.mdp.n_states != old.n_states:
        return False
    rows, new = step.rows, step.mdp
    if not np.array_equal(old.known[rows], new.known[rows]):
        return False
    lo, hi = old.row_ptr[rows], old.row_ptr[rows + 1]
    if not np.array_equal(hi - lo, new.row_ptr[rows + 1] - new.row_ptr[rows]):
        return False
    at = ranges(lo, hi)
    return bool(
        np.array_equal(old.succ[at], new.succ[ranges(new.row_ptr[rows], new.row_ptr[rows + 1])])
    )


def product_step(prev: Previous, step: ModelStep, action_props: Any) -> ProductUpdate | None:
    """Stage 2: the previous product updated for ``step`` (None: build it again)."""
    from ltlshield.product_update import update_product

    assert prev.product is not None
    from ltlshield.solve.native import growth

    return update_product(
        prev.product, step.mdp, step.rows, action_props=action_props, starts=step.starts,
        kernel=growth(),
    )  # fmt: skip


def graph_step(prev: Previous, up: ProductUpdate) -> Increment:
    """Stage 3: the reverse graph, almost-sure region and actions of the updated product."""
    from ltlshield.solve.region_update import extend_reverse, update_actions, update_region
    from ltlshield.solve.rows import reverse_graph

    assert prev.product is not None and prev.action_mask is not None
    product = up.product
    reverse = prev.reverse if prev.reverse is not None else reverse_graph(prev.product)
    reverse = extend_reverse(reverse, product.n_states, up.added)
    region = update_region(product, up.n_old, prev.almost_sure, up.changed, reverse, up.opened)
    actions, redo = update_actions(
        product, up.n_old, prev.action_mask, prev.almost_sure, region, up.changed, reverse
    )
    return Increment(up, reverse, region, actions, redo)


def _new_starts(old: tuple[Any, ...], new: tuple[Any, ...]) -> tuple[str, ...] | None:
    """The start states ``new`` adds to ``old`` (same automaton and action props, old starts
    a prefix of the new ones), or None if the product was built another way."""
    if len(old) != len(new) or (old[0] is not new[0] and old[0] != new[0]) or old[2] != new[2]:
        return None
    before, after = old[1], new[1]
    if before == after:
        return ()
    if before is None or after is None or after[: len(before)] != before:
        return None
    return tuple(after[len(before) :])


def decide_update(
    rule: Rule,
    prev: Previous,
    Q: np.ndarray,
    mask: np.ndarray,
    redo: np.ndarray,
) -> tuple[Decision, np.ndarray]:
    """``decide(rule, Q, mask)`` from the previous decision, recomputed on the states of
    ``redo`` (bool[n]: values or almost-sure actions recomputed, or new); also returned."""
    assert prev.allowed is not None and prev.fallback is not None
    n, n_old = Q.shape[0], prev.allowed.shape[0]
    compiled = _decided_compiled(rule, prev, Q, redo)
    if compiled is not None:
        return compiled
    allowed = grown(np.asarray(prev.allowed, dtype=bool).reshape(n_old, -1), n, False)
    fallback = grown(np.asarray(prev.fallback, dtype=bool), n, False)
    states = redo.nonzero()[0]
    if states.size:
        sub = decide(rule, take_rows(Q, states), take_rows(mask, states))
        put_rows(allowed, states, sub.allowed)
        fallback[states] = sub.fallback
    return Decision(allowed, fallback), states


def _decided_compiled(
    rule: Rule, prev: Previous, Q: np.ndarray, redo: np.ndarray
) -> tuple[Decision, np.ndarray] | None:
    """``decide_update`` by one ``_growth.decide_rows`` call (the previous decision copied,
    the rule and its fallback on the redone states: ~10 array operations in numpy); None
    when not built or another rule or layout (the numpy path: the same arrays)."""
    kernel = growth()
    kind = _DECIDE_KINDS.get(rule.kind)
    if kernel is None or kind is None or Q.ndim != 2 or Q.dtype != np.float64:
        return None
    allowed_before, fallback_before = prev.allowed, prev.fallback
    assert allowed_before is not None and fallback_before is not None
    n, n_a = Q.shape
    if allowed_before.dtype != np.bool_ or fallback_before.dtype != np.bool_ or not n_a:
        return None
    if allowed_before.size != fallback_before.shape[0] * n_a or redo.shape != (n,):
        return None
    threshold = 1.0 - rule.delta - rule.tie if rule.delta is not None else 0.0  # (Rule.admits)
    lam = float(rule.lam) if rule.lam is not None else 0.0
    states = redo.nonzero()[0]
    allowed, fallback = np.empty((n, n_a), dtype=bool), np.empty(n, dtype=bool)
    kernel.decide_rows(
        np.ascontiguousarray(allowed_before).reshape(-1), np.ascontiguousarray(fallback_before),
        np.ascontiguousarray(Q).reshape(-1), states, n_a, kind, threshold, lam, rule.tie,
        allowed.reshape(-1), fallback,
    )  # fmt: skip
    return Decision(allowed, fallback), states


_DECIDE_KINDS = {"max-risk": 0, "threshold": 1}  # (decide_rows' kinds; almost-sure: numpy)


def take_rows(a: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``a[rows]`` (a new array): ``take`` along the first axis copies whole rows, ~5x
    numpy's fancy indexing of a 2-D array by a row index (3 054 of 7 630 rows x 3 actions:
    5 against 29 µs)."""
    return a.take(rows, axis=0)


def put_rows(dst: np.ndarray, rows: np.ndarray, src: np.ndarray) -> None:
    """``dst[rows] = src`` for a C-contiguous 2-D ``dst``: each row written as one item (a
    void view; ~2x numpy's 2-D fancy assignment), the same bytes."""
    if dst.ndim != 2 or not dst.flags.c_contiguous or not dst.shape[1]:
        dst[rows] = src
        return
    item = np.dtype((np.void, dst.dtype.itemsize * dst.shape[1]))
    whole = np.ascontiguousarray(src, dtype=dst.dtype).reshape(-1, dst.shape[1])
    dst.view(item).reshape(-1)[rows] = whole.view(item).reshape(-1)


def incremental_decision(
    rule: Rule, prev: Previous | None, solved: Solved
) -> tuple[Decision, np.ndarray] | None:
    """Stage 5: ``decide_update`` on the states whose values or almost-sure actions were
    recomputed (or new), when the run is incremental; None otherwise."""
    inc = solved.increment
    if inc is None or prev is None or solved.affected is None:
        return None
    mark = inc.redo.copy()
    mark[solved.affected] = True
    return decide_update(rule, prev, solved.Q, solved.action_mask, mark)


def table_update(
    prev: Previous | None,
    mdp: MDP,
    product: ProductMDP,
    Q: np.ndarray,
    decision: Decision,
    states: np.ndarray,
) -> Table | None:
    """Stage 6: ``make_table`` from the previous table, rewriting the rows of ``states``
    (int64; every state past the previous table's must be among them); None without one."""
    previous = None if prev is None else prev.table
    if previous is None:
        return None
    s_of, q_of = product.s_of, product.q_of
    n = Q.shape[0]
    got = _table_rows(previous.values, Q, decision.allowed, states)
    coded = None if got is None else _numbered_compiled(previous, got[1], states, n, mdp.actions)
    if got is None:
        values = np.empty(Q.shape, dtype=np.float64)
        values[: previous.values.shape[0]] = previous.values
        sub_values = np.asarray(take_rows(Q, states), dtype=np.float64)  # (a copy: rounded)
        sub_values.clip(0.0, 1.0, out=sub_values)  # (np.clip / np.round: these methods)
        sub_values.round(DECIMALS, out=sub_values)
        put_rows(values, states, sub_values)
        sub_allowed = take_rows(decision.allowed, states)
        sub_patterns, inverse = ranked_patterns(sub_values, sub_allowed, mdp.actions)
    else:
        values = got[0]
        if coded is None:
            sub_patterns, inverse = patterns_of_keys(got[1], Q.shape[1], mdp.actions)
    if coded is None:
        patterns = list(previous.patterns)
        index = {tuple(p): i for i, p in enumerate(patterns)}
        code = np.empty(len(sub_patterns), dtype=np.int64)
        for i, p in enumerate(sub_patterns):  # distinct ranked lists: few
            code[i] = index.setdefault(tuple(p), len(index))
            if code[i] == len(patterns):
                patterns.append(p)
        pattern_of = grown(previous.pattern_of, n, 0, np.int64)
        pattern_of[states] = code[inverse]
    else:
        patterns, pattern_of = coded
    return Table(
        tuple(mdp.actions), tuple(mdp.states), s_of, q_of, values, patterns, pattern_of,
        decision.fallback, mdp.label_of, tuple(mdp.label_sets),
    )  # fmt: skip


def _table_rows(
    previous: np.ndarray, Q: np.ndarray, allowed: np.ndarray, states: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """``table_update``'s values (``previous`` on its rows, 0 past them, the rows of
    ``states`` from ``Q`` clipped and rounded) and the ranked lists' keys of ``states``
    (``ranked_keys``) by one ``_growth.table_rows`` call (the values copied, rounded and
    ranked in one pass instead of ~10 array operations and three copies); None: not built,
    or a layout it does not take (the numpy path runs: the same arrays, bit for bit)."""
    kernel = growth()
    n, n_a = Q.shape
    if kernel is None or not states.size or not 1 <= n_a <= RANK_BY_COMPARISONS:
        return None
    if Q.dtype != np.float64 or previous.dtype != np.float64 or previous.shape[1:] != (n_a,):
        return None
    values = np.empty((n, n_a), dtype=np.float64)
    keys = np.empty(states.shape[0], dtype=np.int64)
    kernel.table_rows(
        np.ascontiguousarray(previous).reshape(-1), np.ascontiguousarray(Q).reshape(-1),
        states, np.ascontiguousarray(allowed, dtype=bool).reshape(-1), n_a, 10.0**DECIMALS,
        values.reshape(-1), keys,
    )  # fmt: skip
    return values, keys


KEY_SPACE = 1 << 16  # _numbered_compiled: ranked keys below this (n_actions <= 5)


def _numbered_compiled(
    previous: Table, keys: np.ndarray, states: np.ndarray, n: int, actions: Sequence[str]
) -> tuple[list[list[str]], np.ndarray] | None:
    """``table_update``'s patterns and pattern index from the rewritten states' ranked keys
    by ``_growth.key_codes`` (each key's number looked up, new lists numbered in key order
    after the previous ones, as the dict of lists does: ``patterns_of_keys``' pass, the
    numbering loop and the index writes in one call); None when not built, the key space
    is large or a previous list is no ranked key of ``actions`` (the Python path runs)."""
    kernel = growth()
    base = len(actions) + 1
    if kernel is None or base ** len(actions) > KEY_SPACE:
        return None
    digit = {a: d for d, a in enumerate(actions, start=1)}
    code_of = np.full(base ** len(actions), -1, dtype=np.int64)
    for i, p in enumerate(previous.patterns):
        key, weight = 0, 1
        for a in p:
            d = digit.get(a)
            if d is None or weight >= code_of.shape[0]:
                return None
            key, weight = key + d * weight, weight * base
        if code_of[key] >= 0:  # (a list twice, or an action twice in one)
            return None
        code_of[key] = i
    pattern_of = grown(previous.pattern_of, n, 0, np.int64)
    new_keys = np.empty(code_of.shape[0], dtype=np.int64)
    n_new = kernel.key_codes(keys, states, code_of, new_keys, pattern_of)
    added = [pattern_of_key(k, base, actions) for k in new_keys[:n_new].tolist()]
    return [*previous.patterns, *added], pattern_of


def reachable_update(
    product: ProductMDP,
    prev: Previous | None,
    allowed: np.ndarray,
    inc: Increment,
    redo: np.ndarray,
) -> np.ndarray | None:
    """Stage 7: the states reachable under ``allowed`` from the previous reachable set when
    no previously reachable state lost an allowed action (searching on from the states whose
    rows or decisions were recomputed: ``inc.update.changed``, ``redo``); else the search
    again from the start states (``reach.reachable_under``, compiled when built)."""
    from ltlshield.mdp.csr import distinct

    previous = None if prev is None else prev.shielded
    if prev is None or previous is None or prev.allowed is None:
        return None
    previous_allowed = prev.allowed
    changed = inc.update.changed.copy()
    changed[redo] = True
    n_old = previous.shape[0]
    old = redo[redo < n_old]  # only these states' allowed actions were recomputed
    was = take_rows(np.asarray(previous_allowed, dtype=bool), old)
    lost = (was & ~take_rows(allowed, old)).any(axis=1) & previous[old]
    if lost.any():
        return reachable_under(product, allowed)
    seen = grown(np.asarray(previous, dtype=bool), product.n_states, False)
    starts = np.asarray(product.initial_states, dtype=np.int64)
    added = starts[~seen[starts]]  # start states added since, not reachable before
    seen[added] = True
    frontier = distinct(np.concatenate([(seen & changed).nonzero()[0], added]))
    return _search(product, allowed, seen, frontier)


def _search(
    product: ProductMDP, allowed: np.ndarray, seen: np.ndarray, frontier: np.ndarray
) -> np.ndarray:
    """Breadth-first from ``frontier`` (marked in ``seen``) over allowed actions, marking
    ``seen`` (in place; compiled by ``_kernels.reach_rows``, the stats' search, when built:
    the same set)."""
    from ltlshield.mdp.csr import distinct, entries_of_rows
    from ltlshield.solve.native import kernels

    n_a = product.n_actions
    flat = allowed.reshape(-1)
    kernel = kernels()
    if kernel is not None and frontier.size and product.succ.dtype == np.int32:
        seen[frontier] = False  # (reach_rows expands the starts it marks, not marked ones)
        kernel.reach_rows(
            np.ascontiguousarray(product.row_ptr, dtype=np.int64),
            np.ascontiguousarray(product.succ), np.ascontiguousarray(flat, dtype=bool), n_a,
            np.ascontiguousarray(frontier), seen,
        )  # fmt: skip
        return seen
    while frontier.size:
        rows = (frontier[:, None] * n_a + np.arange(n_a)).ravel()
        idx, _ = entries_of_rows(product.row_ptr, rows[flat[rows]])
        nxt = distinct(product.succ[idx].astype(np.int64))
        frontier = nxt[~seen[nxt]]
        seen[frontier] = True
    return seen
