"""Absorbing a skip: the solver state after new row estimates that changed no decision.

When the skip test (shield/skipbound.py, shield/skipunbounded.py) finds that new estimates
of some MDP rows change no allowed set, the table is kept. Before this module the rows
stayed *pending*: the synthesizer's state was the last synthesis's, so every later test
compared all rows changed since then with it, at a cost growing with them. ``absorb``
instead commits the skip into the ``SolverState`` the next test and the next (warm or
incremental) re-synthesis start from:

- the MDP with those rows replaced by the new estimates, and its product rewritten on the
  product rows built from them, from the skip test's product rows (``apply_rows``: the rows
  ``build_product`` would write, in the MDP row's order; no product growth, which the skip
  test refuses);
- the graph analyses of that product (``resynth.graph_step``: reverse graph, almost-sure
  region W and actions; supports may only grow, as counts do);
- the values: V and Q of the states whose values can change (the test's cone) replaced by
  the new ones the test computed (finite horizons: Q'_H on the cone, equal up to rounding
  to what a full solve gives there; unbounded: the incremental solve's certified values),
  copied elsewhere (unchanged there);
- the decision (allowed actions, fallback states) unchanged: the test proved it equal to
  a full synthesis's, which is why the table stays; the table *arrays* the next incremental
  re-synthesis starts from get the new values and ranked lists on the cone
  (``resynth.table_update``), and the reachable set under the allowed actions grows along
  the rows' new successors (``resynth.reachable_update``).

The counts the state remembers stay the last synthesis's: the caller hands the next
re-synthesis every row changed since then (``changed_rows``), and ``estimate_rows`` checks
the counts against them and finds which rows' estimates still differ from the absorbed ones.

The installed table is not rebuilt: its allowed sets and fallback flags are those of a full
synthesis from the current counts; its values (and the ranking of its allowed actions)
are those of the last synthesis that built a table.

``absorb_deferred`` leaves the table arrays and the reachable set to ``settle``, which does
them once for a run of skips (before the next re-synthesis; docs/solver.md, "Deferred table
and reachable set").

A skip test whose exact check found decisions changing computed a re-synthesis's values
all the same: ``OnlineSkipper`` absorbs them too and ``retable`` is ``settle`` with the
decision recomputed where values moved, so the new table is built without a re-synthesis
(docs/shield.md, "Failed skip tests finish the re-synthesis, eighth session").

Cost: the changed rows, their cone and the arrays the state keeps. The first absorption after
a re-synthesis copies them (the state a synthesis left is shared with its table, which must
never change); with the compiled kernels (solve/native.py: ``online``) the copies get room
for more entries (``Buffers``), and the absorptions that follow rewrite those arrays in
place (``apply_rows(owned=)``, ``Held.owned``): nothing else holds them, the state absorbed
from is replaced. Once the held work is consumed (``settle``, ``retable``), ``release`` hands
those buffers to ``mdp.appended``, so a new-state re-synthesis appends to them instead of
copying the CSR arrays. ~0.25 ms at 7 400 product states (MiniGrid), ~0.9 ms with the numpy paths,
a few ms at 10^5 (docs/solver.md, "Absorbing a skip"; docs/shield.md, "Skip tests, seventh
session"). On ``OnlineSkipper``'s common path (finite horizons) ``apply_rows`` and
``absorb_deferred`` run fused with the skip test in one compiled call, which gives the same
state and ``Held`` (shield/skipfused.py; docs/shield.md, "Skip tests, ninth session"); there
rows that grow are written past the entries in use (``Held.ends``) and the state is built
plain CSR when read ("Skip tests, tenth session"). The unbounded test copies (its model is
needed before it decides), into the buffers of the absorbed state its absorption replaces
(``spare_of``, ``apply_rows(spare=)``; docs/solver.md, "Unbounded skip test, eleventh
session").
"""

from __future__ import annotations

import dataclasses
import operator
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.automata.safety import SINK
from ltlshield.mdp.appended import locked_buffer, unlock
from ltlshield.mdp.csr import entries_of_rows, rows_differ
from ltlshield.mdp.model import MDP
from ltlshield.mdp.splice import splice_rows
from ltlshield.product_update import ProductUpdate
from ltlshield.shield.online_base import NO_EDGES, NO_ROWS
from ltlshield.shield.reach import reachable_added, reachable_after, reachable_under
from ltlshield.shield.replaced import replaced
from ltlshield.shield.resynth import (
    Increment,
    decide_update,
    graph_step,
    reachable_update,
    table_update,
)
from ltlshield.shield.rule import Rule
from ltlshield.shield.skipbound import NewRows, _Rows
from ltlshield.shield.table import Decision, Table
from ltlshield.solve.native import growth, online

if TYPE_CHECKING:
    from ltlshield.product import ProductMDP
    from ltlshield.shield.synthesis import SolverState

__all__ = [
    "Applied",
    "Buffers",
    "Held",
    "absorb",
    "absorb_deferred",
    "apply_rows",
    "release",
    "retable",
    "settle",
    "spare_of",
    "with_rows",
]


@dataclasses.dataclass(frozen=True)
class Buffers:
    """The arrays one compiled absorption wrote (``absorb_rows``' outputs): the MDP's and the
    product's row pointers and entry arrays (with room past the used entries), the reverse
    graph's, W and the almost-sure actions (flat); the absorbed state's arrays are these or
    views of them. Nothing else holds them (the state a synthesis left is never written), so
    the next absorption from that state rewrites them in place (``apply_rows(owned=)``)."""

    mdp: tuple[np.ndarray, np.ndarray, np.ndarray]
    product: tuple[np.ndarray, np.ndarray, np.ndarray]
    reverse: tuple[np.ndarray, np.ndarray]
    region: np.ndarray
    actions: np.ndarray


@dataclasses.dataclass(frozen=True)
class Applied:
    """The solver state's model with the new rows: MDP, product update and graph analyses
    (``buffers``: what they lie in, when a compiled absorption wrote all of them)."""

    mdp: MDP
    increment: Increment
    buffers: Buffers | None = None


def with_rows(mdp: MDP, new: NewRows) -> MDP:
    """``mdp`` with the rows ``new.rows`` replaced by ``new``'s estimates (known stays: the
    skip test refuses rows that had no data or have none now)."""
    lengths = np.bincount(new.owner, minlength=new.rows.size)
    kernel = online()
    if kernel is not None:  # one pass (the arrays _replace_rows gives)
        old_len = mdp.row_ptr[new.rows + 1] - mdp.row_ptr[new.rows]
        size = int(mdp.row_ptr[-1]) + new.succ.size - int(old_len.sum())
        new_ptr = np.zeros(new.rows.size + 1, dtype=np.int64)
        np.cumsum(lengths, out=new_ptr[1:])
        ptr = np.empty(mdp.row_ptr.size, dtype=np.int64)
        succ, prob = np.empty(size, dtype=mdp.succ.dtype), np.empty(size)
        kernel.rewrite_rows(
            mdp.row_ptr, mdp.succ, mdp.prob, new.rows, new_ptr, new.succ, new.prob, ptr, succ,
            prob, np.empty(new.rows.size, dtype=bool),
        )  # fmt: skip
    else:
        ptr, succ, prob = _replace_rows(
            mdp.row_ptr, mdp.succ, mdp.prob, new.rows, lengths, new.succ, new.prob
        )
    return dataclasses.replace(mdp, row_ptr=ptr, succ=succ, prob=prob)


def _replace_rows(
    row_ptr: np.ndarray,
    succ: np.ndarray,
    prob: np.ndarray,
    rows: np.ndarray,
    lengths: np.ndarray,
    new_succ: np.ndarray,
    new_prob: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The CSR with ``rows`` (sorted) replaced: in place of copies when every row keeps its
    length (the row pointer shared; the usual case, new counts on known successors), else
    ``splice_rows``."""
    old_len = row_ptr[rows + 1] - row_ptr[rows]
    if np.array_equal(old_len, lengths):
        at, _ = entries_of_rows(row_ptr, rows)
        out_succ = succ
        if not np.array_equal(succ[at], new_succ):
            out_succ = succ.copy()
            out_succ[at] = new_succ
        out_prob = prob.copy()
        out_prob[at] = new_prob
        return row_ptr, out_succ, out_prob
    ptr, (out_succ, out_prob) = splice_rows(
        row_ptr, [succ, prob], rows, lengths,
        [new_succ.astype(succ.dtype), new_prob.astype(np.float64)], row_ptr.size - 1,
        growth(),
    )  # fmt: skip
    return ptr, out_succ, out_prob


def apply_rows(
    state: SolverState,
    new: NewRows,
    rows: _Rows,
    owned: Buffers | None = None,
    spare: Buffers | None = None,
) -> Applied | None:
    """The state's MDP and product with the rows ``new`` (``rows``: their product rows, as
    the skip test found them: ``skipbound._changed_product_rows``) and the updated graph
    analyses; None when that is not a plain rewrite (a row lost a successor: W could grow).

    The product rows built from the changed MDP rows are replaced by the new entries (in
    the MDP row's order, as ``build_product`` writes them; violating rows stay empty), the
    transitions they gained are spliced into the reverse graph and W and the almost-sure
    actions are updated from the rewritten states (``resynth.graph_step``).

    ``owned``: the ``Buffers`` the state's arrays lie in, when the caller holds them alone
    (``OnlineSkipper``: the state its last absorption installed, the table and the test
    already decided); the compiled path then rewrites them in place (the state passed in is
    consumed) unless a row shrinks or the room runs out. ``spare``: buffers nothing reads any
    more (``spare_of``), which the compiled copy writes instead of fresh ones when they have
    room (the state passed in is kept)."""
    product = state.product
    if product is None or state.action_mask is None or not new.rows.size:
        return None
    kernel = online()
    if kernel is not None and state.reverse is not None:
        if owned is not None and _lies_in(state, product, owned):
            done = _apply_compiled(kernel, state, product, new, rows, owned)
            if not isinstance(done, str):
                return done  # (else no room: nothing written, copy)
        copied = _apply_compiled(kernel, state, product, new, rows, spare=spare)
        assert not isinstance(copied, str)
        return copied
    live = product.next_q[rows.prow[rows.e_row]] != SINK
    if (live & ~rows.support_grows & (rows.e_prob <= 0)).any():
        return None  # an old successor lost all its mass
    mdp = with_rows(product.mdp, new)
    order = np.argsort(rows.prow, kind="stable")
    prow = rows.prow[order]
    lengths = rows.new_ptr[prow + 1] - rows.new_ptr[prow]
    n = product.n_states
    changed = np.zeros(n, dtype=bool)
    kernel = online()
    if kernel is not None:  # one pass: the rows replaced and which really differ
        ptr, succ, prob, differs = _rewrite_compiled(kernel, product, prow, lengths, rows)
        changed[prow[differs] // product.n_actions] = True
    else:
        changed[prow[_rewritten(product, prow, lengths, rows)] // product.n_actions] = True
        ptr, succ, prob = _replace_rows(
            product.row_ptr, product.succ, product.prob, prow, lengths, rows.new_col,
            rows.new_prob,
        )  # fmt: skip
    rewritten = dataclasses.replace(product, mdp=mdp, row_ptr=ptr, succ=succ, prob=prob)
    grows = rows.support_grows
    added = (rows.e_succ[grows], rows.prow[rows.e_row[grows]])
    up = ProductUpdate(rewritten, n, changed, np.zeros(n, dtype=bool), added)
    if not grows.any() and state.reverse is not None:  # same graph: same analyses
        redo = np.zeros(n, dtype=bool)
        same = Increment(up, state.reverse, state.almost_sure, state.action_mask, redo)
        return Applied(mdp, same)
    return Applied(mdp, graph_step(state, up))


def _apply_compiled(
    kernel: Any,
    state: SolverState,
    product: ProductMDP,
    new: NewRows,
    rows: _Rows,
    owned: Buffers | None = None,
    spare: Buffers | None = None,
) -> Applied | str | None:
    """``apply_rows`` by one ``absorb_rows`` call (the same arrays as ``with_rows``, the
    product rewrite and ``resynth.graph_step``): into new buffers with room past the used
    entries (``ROOM``) or into ``spare`` when it has the room, or into ``owned`` in place
    (``_NO_ROOM`` when they cannot take it: nothing written)."""
    mdp, n, n_a = product.mdp, product.n_states, product.n_actions
    assert state.reverse is not None and state.action_mask is not None
    rev_ptr, rev_rows = state.reverse
    n_e = rows.e_row.size
    i64 = np.int64
    small = (np.empty(n, bool), np.empty(n, bool), np.empty(n_e, i64), np.empty(n_e, i64))
    sizes = (mdp.succ.size + new.succ.size, product.succ.size + rows.new_col.size,
             rev_rows.size + n_e)  # fmt: skip
    if spare is not None and not _fits(spare, product, sizes, state):
        spare = None
    if owned is not None:
        big = (*owned.mdp, *owned.product, *owned.reverse, owned.region, owned.actions)
    elif spare is not None:
        big = (*spare.mdp, *spare.product, *spare.reverse, spare.region, spare.actions)
    else:
        cap_m, cap_p = _room(sizes[0]), _room(sizes[1])
        # (locked: mdp.appended grows them once the held work is consumed, ``release``)
        big = (
            _ptr_with_room(mdp.row_ptr.size), locked_buffer(cap_m, mdp.succ.dtype),
            locked_buffer(cap_m, np.float64), _ptr_with_room(product.row_ptr.size),
            locked_buffer(cap_p, product.succ.dtype), locked_buffer(cap_p, np.float64),
            _ptr_with_room(n + 1), locked_buffer(_room(sizes[2]), rev_rows.dtype),
            np.empty(n, bool), np.empty(n * n_a, bool),
        )  # fmt: skip
    out = (*big[:6], small[0], *big[6:], small[1], small[2], small[3])
    inputs = (
        mdp.row_ptr, mdp.succ, mdp.prob, new.rows, new.owner, new.succ, new.prob,
        product.row_ptr, product.succ, product.prob, product.next_q, rows.prow, rows.e_row,
        rows.e_succ, rows.support_grows, rows.e_prob, rows.new_ptr, rows.new_col,
        rows.new_prob, rev_ptr, rev_rows, state.almost_sure, state.action_mask.ravel(), n_a,
        SINK,
    )  # fmt: skip
    code, m_mdp, m_prod, m_rev, n_added = kernel.absorb_rows(inputs, out, owned is not None)
    if code == 1:
        return None  # an old successor lost all its mass
    if code == 4:
        return _NO_ROOM
    mdp = replaced(mdp, row_ptr=out[0], succ=out[1][:m_mdp], prob=out[2][:m_mdp])
    rewritten = replaced(
        product, mdp=mdp, row_ptr=out[3], succ=out[4][:m_prod], prob=out[5][:m_prod]
    )
    added = (out[12][:n_added], out[13][:n_added])
    up = ProductUpdate(rewritten, n, out[6], np.zeros(n, dtype=bool), added)
    if code == 3 and spare is not None:  # same graph: the same analyses, copied into spare
        m_rev = rev_rows.size
        out[7][:] = rev_ptr
        out[8][:m_rev] = rev_rows
        out[9][:] = state.almost_sure
        out[10][:] = state.action_mask.ravel()
        out[11][:] = False
        code = 0
    if code == 3:  # same graph: same analyses (in place: still the owned ones)
        same = Increment(up, state.reverse, state.almost_sure, state.action_mask, np.zeros(n, bool))
        mine = None if owned is None else Buffers(out[0:3], out[3:6], owned.reverse,
                                                  owned.region, owned.actions)  # fmt: skip
        return Applied(mdp, same, mine)
    reverse = (out[7], out[8][:m_rev])
    inc = Increment(up, reverse, out[9], out[10].reshape(n, n_a), out[11])
    return Applied(mdp, inc, Buffers(out[0:3], out[3:6], out[7:9], out[9], out[10]))


def _fits(
    spare: Buffers, product: ProductMDP, sizes: tuple[int, int, int], state: SolverState
) -> bool:
    """Whether ``spare`` can take the copy of ``state``'s model (``product``) with ``sizes``
    entries (MDP, product, reverse graph): the same row pointers' lengths and dtypes, room
    for the entries, and none of its arrays the state's own."""
    mdp, rev, actions = product.mdp, state.reverse, state.action_mask
    assert rev is not None and actions is not None
    mine = (spare.mdp[0], spare.product[0], spare.reverse[0], spare.region, spare.actions)
    theirs = (mdp.row_ptr, product.row_ptr, rev[0], state.almost_sure, actions)
    if [a.size for a in mine] != [b.size for b in theirs]:
        return False
    entries = (spare.mdp[1], spare.product[1], spare.reverse[1])
    of = (mdp.succ, product.succ, rev[1])
    if any(a.dtype != b.dtype or a.size < k for a, b, k in zip(entries, of, sizes, strict=True)):
        return False
    if spare.mdp[2].size < sizes[0] or spare.product[2].size < sizes[1]:
        return False
    return not any(map(np.may_share_memory, (*mine[:4], *entries), (*theirs[:4], *of)))


def spare_of(state: SolverState, held: Held | None, applied: Applied) -> Buffers | None:
    """The buffers ``state``'s model lies in (``held.buffers``, plain CSR), free once the
    state absorbed from it with ``applied`` is installed: ``applied`` lies in buffers of its
    own and a state absorbed from is not read again (``absorb_deferred``). The next copy
    (``apply_rows(spare=)``) writes them instead of fresh buffers: no allocation, no fresh
    pages. None when they are not free."""
    old = None if held is None else held.buffers
    new = applied.buffers
    product = state.product
    if old is None or new is None or held is None or held.ends is not None or product is None:
        return None
    if not _lies_in(state, product, old):
        return None
    mine = (*old.mdp, *old.product, *old.reverse, old.region, old.actions)
    theirs = (*new.mdp, *new.product, *new.reverse, new.region, new.actions)
    return None if any(map(operator.is_, mine, theirs)) else old


ROOM = 8  # copies leave room for len // ROOM + 64 more entries, for in-place rewrites later
_NO_ROOM = "no room"  # (_apply_compiled: the owned buffers cannot take the rows)


def _room(size: int) -> int:
    return size + size // ROOM + 64


def _ptr_with_room(size: int) -> np.ndarray:
    """A row pointer of ``size`` items, the first ones of a locked ``mdp.appended`` buffer
    with room past them: once released, a re-synthesis appending rows grows it in place."""
    return locked_buffer(_room(size), np.int64)[:size]


def _lies_in(state: SolverState, product: ProductMDP, owned: Buffers) -> bool:
    """Whether the state's MDP, product, reverse graph, W and actions are ``owned``'s arrays
    (or views of them)."""
    mdp, rev = product.mdp, state.reverse
    if rev is None or state.action_mask is None:
        return False
    arrays = (mdp.row_ptr, mdp.succ, mdp.prob, product.row_ptr, product.succ, product.prob,
              state.almost_sure, rev[0], rev[1], state.action_mask.reshape(-1))  # fmt: skip
    theirs = (*owned.mdp, *owned.product, owned.region, *owned.reverse, owned.actions)
    return all(map(_is_or_views, arrays, theirs))


def _is_or_views(a: np.ndarray, b: np.ndarray) -> bool:
    return a is b or a.base is b


def _rewrite_compiled(
    kernel: Any, product: ProductMDP, prow: np.ndarray, lengths: np.ndarray, rows: _Rows
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``_replace_rows`` of the product and ``_rewritten`` by the ``rewrite_rows`` kernel
    (equal arrays; the row pointer and successors are new arrays even when unchanged)."""
    old_len = product.row_ptr[prow + 1] - product.row_ptr[prow]
    size = int(product.row_ptr[-1]) + int(lengths.sum()) - int(old_len.sum())
    ptr = np.empty(product.row_ptr.size, dtype=np.int64)
    succ, prob = np.empty(size, dtype=product.succ.dtype), np.empty(size)
    differs = np.empty(prow.size, dtype=bool)
    kernel.rewrite_rows(
        product.row_ptr, product.succ, product.prob, prow, rows.new_ptr, rows.new_col,
        rows.new_prob, ptr, succ, prob, differs,
    )  # fmt: skip
    return ptr, succ, prob, differs


def _rewritten(
    product: ProductMDP, prow: np.ndarray, lengths: np.ndarray, rows: _Rows
) -> np.ndarray:
    """bool per product row of ``prow`` (sorted): its new entries differ from the old ones
    (successors, or probabilities bit for bit), as ``update_product`` reports changes: the
    states whose values may move seed the region and value updates, no others."""
    _, old_len = entries_of_rows(product.row_ptr, prow)
    differs = old_len != lengths
    same = np.flatnonzero(~differs)
    if same.size:
        old = (product.row_ptr, product.succ, product.prob)
        new = (rows.new_ptr, rows.new_col, rows.new_prob)
        differs[same] = rows_differ(old, prow[same], new, prow[same])
    return differs


@dataclasses.dataclass(frozen=True)
class Held:
    """What deferred absorptions left to do (``absorb_deferred``): the table arrays and the
    reachable set of the last state that had them, the states whose values were replaced
    since (bool[n]) and the changed states of the skips that gained transitions (bool[n]:
    where the reachable set may grow). ``settle`` does it once for all of them."""

    table: Table | None
    shielded: np.ndarray | None
    states: np.ndarray
    grown: np.ndarray
    # the V and Q arrays absorb_deferred allocated for the state it returned with this Held
    # (None: not its own, e.g. an unbounded solve's V): nothing else holds them, so the next
    # absorption from that state writes them in place instead of copying
    owned: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
    buffers: Buffers | None = None  # the arrays the state's model lies in (apply_rows)
    # the transitions the absorbed rows gained (successor, product row; one pair of arrays
    # per absorption that added any): the reachable set grows along these alone (settle,
    # retable: reach.reachable_added / reachable_after), not along the grown states' rows
    added: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    # when ``buffers`` are laid out with gaps (shield/skipfused.py: the fused skip moves rows
    # that grow past the entries in use instead of moving every later row): the row ends of
    # the MDP, the product and the reverse graph (int64, one per row; ``buffers``' row
    # pointers hold the rows' starts and, last, the entries in use); None: plain CSR
    ends: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def absorb(
    state: SolverState,
    applied: Applied,
    states: np.ndarray,
    q_new: np.ndarray,
    *,
    V: np.ndarray | None = None,
    error: float | None = None,
    positive: np.ndarray | None = None,
) -> SolverState:
    """``state`` with the model of ``applied`` and the new Q of the product states
    ``states`` (int64, ``q_new`` one row each; V their best action, 1 in W); ``V``: the whole
    new V instead (the incremental unbounded solve's); ``error`` and ``positive``: the new
    values' error bound and positive region (unbounded)."""
    inc = applied.increment
    product = inc.update.product
    V, Q = _new_values(state, inc, states, q_new, V)
    arrays = None
    if state.table is not None and state.allowed is not None and state.fallback is not None:
        decision = Decision(state.allowed, state.fallback)
        arrays = table_update(state, applied.mdp, product, Q, decision, states)
    shielded = state.shielded  # the same graph reaches the same states
    if state.allowed is not None and inc.update.added[0].size:
        shielded = reachable_update(product, state, state.allowed, inc, NO_ROWS)
    return _replaced(state, inc, V, Q, arrays, shielded, error, positive)


def absorb_deferred(
    state: SolverState,
    applied: Applied,
    states: np.ndarray,
    q_new: np.ndarray,
    held: Held | None,
    *,
    V: np.ndarray | None = None,
    error: float | None = None,
    positive: np.ndarray | None = None,
) -> tuple[SolverState, Held]:
    """``absorb`` without its table and reachable-set stages: the state returned has
    neither (None: a re-synthesis from it builds both afresh, which is correct) and the
    ``Held`` returned (``held``: the one of the skip before, None for the first of a run of
    skips) says what ``settle`` must do to give them.

    A ``held`` is consumed: its arrays, and the state's V and Q when they are the ones it
    ``owned`` (the absorbed state it came with is replaced, and a state absorbed from is not
    read again), are written in place; so pass each Held once, with the state returned
    with it (``OnlineSkipper`` does). The first absorption after a re-synthesis copies them:
    the state a synthesis left is shared with its table (solver_state) and never written.

    Rewriting the table on the union of the skips' cones with the last values equals
    rewriting it skip by skip (a state's values change only where a skip's cone has it), and
    one search from the union of the skips' changed states over the last graph reaches what
    the searches skip by skip reach (supports only grow; the search expands every state it
    reaches), so the settled state is the one ``absorb`` gives after the same skips (the
    ranked lists may be numbered in another order)."""
    inc = applied.increment
    n = inc.update.product.n_states
    if held is None:
        held = Held(state.table, state.shielded, np.zeros(n, dtype=bool), np.zeros(n, bool))
    own_v, own_q = held.owned
    given = V is not None
    V, Q = _new_values(state, inc, states, q_new, V,
                       own_v if own_v is not None and state.V is own_v else None,
                       own_q if own_q is not None and state.Q is own_q else None)  # fmt: skip
    marked, grown = held.states, held.grown  # (the held's own: written in place)
    marked[states] = True
    added = held.added
    if inc.update.added[0].size:
        np.logical_or(grown, inc.update.changed, out=grown)
        added = (*added, inc.update.added)
    out = _replaced(state, inc, V, Q, None, None, error, positive)
    mine = (None if given else V, Q)
    return out, Held(held.table, held.shielded, marked, grown, mine, applied.buffers, added)


def _new_values(
    state: SolverState,
    inc: Increment,
    states: np.ndarray,
    q_new: np.ndarray,
    V: np.ndarray | None,
    own_v: np.ndarray | None = None,
    own_q: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """V and Q with the new Q of ``states`` (V: their best action, 1 in W): copies, or
    ``own_v`` / ``own_q`` (the state's own arrays, nothing else holds them) written in
    place."""
    n = inc.update.product.n_states
    Q = own_q if own_q is not None else np.array(state.Q, dtype=np.float64, copy=True)
    Q = Q.reshape(n, -1)
    Q[states] = q_new
    if V is None:
        V = own_v if own_v is not None else np.array(state.V, dtype=np.float64, copy=True)
        V[states] = q_new.max(axis=1, initial=0.0)
        V[states[inc.region[states]]] = 1.0
    return V, Q


def settle(state: SolverState, held: Held) -> SolverState:
    """``state`` (absorbed with ``held``) with its table arrays and reachable set: the table
    rewritten on the held states, the reachable set searched on along the transitions the
    absorbed rows gained (``Held.added``: ``reach.reachable_added``; both read the held
    table / reachable set from one copy of the state)."""
    product = state.product
    assert product is not None
    arrays = None
    base = replaced(state, table=held.table, shielded=held.shielded)
    if held.table is not None and state.allowed is not None and state.fallback is not None:
        decision = Decision(state.allowed, state.fallback)
        Q = np.asarray(state.Q, dtype=np.float64).reshape(product.n_states, -1)
        states = np.flatnonzero(held.states)
        arrays = table_update(base, product.mdp, product, Q, decision, states)
    shielded = held.shielded
    if shielded is not None and state.allowed is not None and held.added:
        # the same allowed actions: what the added transitions reach joins the set
        shielded = reachable_added(product, state.allowed, shielded, _joined(held.added))
    return replaced(base, table=arrays, shielded=shielded)


def _joined(added: tuple[tuple[np.ndarray, np.ndarray], ...]) -> tuple[np.ndarray, np.ndarray]:
    """``Held.added``'s transitions as one (successor, product row) pair of arrays."""
    if len(added) == 1:
        return added[0]
    return np.concatenate([a[0] for a in added]), np.concatenate([a[1] for a in added])


def release(state: SolverState | None) -> None:
    """Hand the MDP, product and reverse-graph arrays of ``state`` that compiled absorptions
    wrote (``_apply_compiled``'s locked ``mdp.appended`` buffers) over to ``mdp.appended``,
    once no absorption will rewrite them in place again: the held work they belong to was
    consumed (``OnlineSkipper.settle``, ``retabled``; the next absorption copies). A later
    re-synthesis that only appends rows (a new state's: mdp/splice.py, solve/region_update.py)
    then grows them in place instead of copying them whole. The arrays become read-only;
    arrays of other origins are left alone."""
    product = None if state is None else state.product
    if state is None or product is None:
        return
    mdp = product.mdp
    arrays = [mdp.row_ptr, mdp.succ, mdp.prob, product.row_ptr, product.succ, product.prob]
    for a in arrays + list(state.reverse or ()):
        unlock(a)


def retable(
    state: SolverState, held: Held, rule: Rule, decide_on: np.ndarray | None = None
) -> tuple[SolverState, np.ndarray] | None:
    """``settle`` with a new decision: ``state`` (absorbed with ``held``, whose last skip
    test found decisions changing) with the decision recomputed on the held states (every
    state whose values the skips replaced since the last synthesis), the table arrays
    rewritten there and the reachable set updated under the new allowed actions; and those
    states (int64). None when the held work has no table or reachable set to start from.
    ``decide_on`` (int64, held states): the only states whose decision may have changed --
    the last absorption's, when it was the failed test's and every earlier one a skip, whose
    test proved its states' allowed sets and fallbacks those of the table before
    (``same_decisions``: the rule's admission of every action, the safest actions); the
    decision is recomputed there only, the table arrays still on every held state (their
    values moved). None: every held state.

    Exact: the rule is row-local (``Rule.mask``, ``table.decide``), so recomputing it where
    Q changed gives ``decide`` of the whole new Q; the almost-sure actions did not change
    (the skip test gives up when a support grows under the almost-sure rule, the only rule
    that reads them). The caller has checked that every recomputed decision of the last
    skip is certain within rounding (the earlier skips' were: they skipped), so a full
    solve, whose values differ by rounding only, decides the same."""
    product = state.product
    if product is None or held.table is None or state.action_mask is None:
        return None
    if state.allowed is None or state.fallback is None or held.shielded is None:
        return None
    n = product.n_states
    base = replaced(state, table=held.table, shielded=held.shielded)
    Q = np.asarray(state.Q, dtype=np.float64).reshape(n, -1)
    redo = held.states
    if decide_on is not None and state.allowed.shape[0] == n:  # (no state appended since)
        redo = np.zeros(n, dtype=bool)
        redo[decide_on] = True
    decision, decided = decide_update(rule, base, Q, state.action_mask, redo)
    states = decided
    if redo is not held.states:  # (nonzero: flatnonzero's wrappers cost more, cold)
        states = held.states.nonzero()[0].astype(np.int64, copy=False)
    arrays = table_update(base, product.mdp, product, Q, decision, states)
    assert state.reverse is not None
    if held.shielded.shape[0] == n and held.grown.shape[0] == n:
        # absorbed skips only add successors (to the grown states' rows): decremental search
        shielded = reachable_after(
            product, state.reverse, state.allowed, held.shielded, decision.allowed, decided,
            held.grown, _joined(held.added) if held.added else NO_EDGES,
        )  # fmt: skip
    else:
        up = ProductUpdate(product, n, held.grown, np.zeros(n, dtype=bool), NO_EDGES)
        inc = Increment(up, state.reverse, state.almost_sure, state.action_mask, up.opened)
        found = reachable_update(product, base, decision.allowed, inc, decided)
        shielded = reachable_under(product, decision.allowed) if found is None else found
    out = replaced(
        base, allowed=decision.allowed, fallback=decision.fallback, table=arrays,
        shielded=shielded,
    )  # fmt: skip
    return out, states


def _replaced(
    state: SolverState,
    inc: Increment,
    V: np.ndarray,
    Q: np.ndarray,
    arrays: Table | None,
    shielded: np.ndarray | None,
    error: float | None,
    positive: np.ndarray | None,
) -> SolverState:
    product = inc.update.product
    return replaced(
        state,
        product=product,
        V=V,
        Q=Q,
        almost_sure=inc.region,
        reverse=inc.reverse,
        entries=None,
        action_mask=inc.actions,
        table=arrays,
        shielded=shielded,
        error=state.error if error is None else error,
        positive=state.positive if positive is None else positive,
    )
