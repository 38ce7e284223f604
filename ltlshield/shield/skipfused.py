"""A finite-horizon skip test and its absorption in one compiled call (the common path).

``OnlineSkipper`` (shield/skipunbounded.py) absorbs every skip it can: after the first
absorption following a re-synthesis, the solver state is one the skipper installed itself,
whose arrays it holds alone (``absorb.Held.owned``, ``absorb.Buffers``). On that state a test
that skips runs four stages — the changed product rows (``skipbound._changed_product_rows``),
the exact check (``skipbound._exact_compiled``), the rows rewritten in place
(``absorb.apply_rows``) and the new values written into V and Q (``absorb.absorb_deferred``)
— which exchanged ~30 arrays through Python, each stage allocating its outputs afresh.
Measured in the training run (MiniGrid LavaCrossingS9N1, H = 5, 300 000 steps; docs/shield.md
"Skip tests, ninth session"), more than half of a skip's CPU was that glue, not the kernels.

``fused_skip`` runs the four in one ``_online.skip_absorb`` call, into work arrays kept on
the skipper (``Workspace``: grown when a test needs more, never shrunk), and builds only the
objects the absorbed state consists of. The arithmetic is the stages' own (the kernel calls
the same C passes in the same order), so the absorbed state, its ``Held`` and the ``Check``
are those the four stages give, bit for bit (tests/test_skip_fused.py).

Rows that grow are not made room for: in a CSR array every later row would move (at
300 000 MiniGrid steps ~1 MB per skip for the MDP, the product and the reverse graph, 727 of
784 skips gain successors). The fused call writes a row that grows past the entries in use
instead and keeps the rows' ends apart (``Held.ends``: a layout with gaps, row r is
``[ptr[r], end[r])``), so only the rewritten rows are written. No reader but
``skip_absorb`` knows that layout, so the state a fused skip installs is a ``Pending`` one:
its ``product`` and ``reverse`` are built on first read (``_online.gap_compact``: the held
buffers made plain CSR where they lie, one pass that moves what the skips since did not),
and ``OnlineSkipper`` builds it before the stages, ``settle`` and ``retable``
(``plain``). Between two re-syntheses (~8 skips at 300 000 steps) the rows move once.

It answers only when the outcome is one of: skipped and absorbed, or a reason to give up
that the stages give before writing anything. Otherwise — a decision changes (the
re-synthesis, or ``check_rows(finish=True)``'s re-tabling, needs the stages' ``Check.rows``),
an old successor lost all its mass, no room left in the held buffers — nothing was written
and it returns None: the caller runs the stages as before.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.automata.safety import SINK
from ltlshield.mdp.appended import locked_buffer
from ltlshield.shield.absorb import Buffers, Held, _lies_in, _ptr_with_room, _room
from ltlshield.shield.online_arrays import Estimated
from ltlshield.shield.online_base import NO_ROWS
from ltlshield.shield.replaced import replaced
from ltlshield.shield.rule import Rule
from ltlshield.shield.skipbound import (
    _GIVE_UP,
    _KINDS,
    _LARGE_CONE,
    _REASONS,
    MAX_CONE_SHARE,
    MIN_CONE,
    Check,
    NewRows,
    _give_up,
    _state_starts,
    rounding,
)
from ltlshield.shield.synthesis import SolverState
from ltlshield.solve.native import online

if TYPE_CHECKING:
    from ltlshield.product import ProductMDP

__all__ = ["Pending", "Workspace", "fused_skip", "is_built", "model_of", "plain"]

# skip_absorb's statuses (ltlshield/_online.c)
_ABSORBED, _ASK_SAFE, _DIFFERS, _LOST_MASS, _NO_ROOM, _SMALL = 0, 11, 20, 21, 22, 30
_CHANGED_ROWS = {
    1: "a changed row had no data or has none now",
    2: "a new successor is not in the product (product growth)",
}


class Workspace:
    """The work arrays of ``skip_absorb`` (the stages' outputs): per product row (``cap_p``),
    per union entry (``cap_e``), per product state and row, and the cone's Q'_H. Kept across
    tests (no fresh arrays per test); grown by half again when a test needs more. The row
    and entry arrays do not depend on the product's size, so a product that grew keeps them
    (only the per-state ones are made anew): at 300 000 MiniGrid steps 33 of the 45 calls
    the kernel refused as too small came right after a re-synthesis grew the product."""

    def __init__(self) -> None:
        self.cap_p = self.cap_e = self.n = self.n_a = -1
        self.arrays: tuple[np.ndarray, ...] = ()
        self._rows: tuple[np.ndarray, ...] = ()  # (per row and per entry: cap_p, cap_e)
        self._states: tuple[np.ndarray, ...] = ()  # (per product state and row: n, n_a)
        self.frame: _Frame | None = None  # (the inputs that stay between two tests: _frame)

    def fit(self, n: int, n_a: int, cap_p: int, cap_e: int, max_cone: int) -> tuple[Any, ...]:
        """The work tuple for ``n`` product states of ``n_a`` actions and at least
        ``cap_p`` rows / ``cap_e`` entries (reallocated only when something grew)."""
        if n == self.n and n_a == self.n_a and cap_p <= self.cap_p and cap_e <= self.cap_e:
            return self.arrays
        i64, f64 = np.int64, np.float64
        if cap_p > self.cap_p or cap_e > self.cap_e:  # (room for the next few tests)
            cap_p, cap_e = max(cap_p, self.cap_p, _MIN_ROWS), max(cap_e, self.cap_e, _MIN_ENTRIES)
            cap_p, cap_e = cap_p + cap_p // 2, cap_e + cap_e // 2
            self._rows = (
                np.empty(cap_p, i64), np.empty(cap_p, i64), np.empty(cap_p, f64),
                np.empty(cap_p, f64), np.empty(cap_e, i64), np.empty(cap_e, i64),
                np.empty(cap_e, bool), np.empty(cap_e, f64), np.empty(cap_e, i64),
                np.empty(cap_e, f64), np.empty(cap_e, i64), np.empty(cap_e, i64),
            )  # fmt: skip
            self.cap_p, self.cap_e = cap_p, cap_e
        if n != self.n or n_a != self.n_a:
            self._states = (
                np.zeros(n * n_a, bool), np.empty(n * n_a + 1, i64), np.empty(n, i64),
                np.empty(min(n, max_cone) * n_a, f64), np.empty(n, bool), np.empty(n, bool),
            )  # fmt: skip
            self.n, self.n_a = n, n_a
        r, s = self._rows, self._states
        self.arrays = (*r[:8], s[0], s[1], r[8], r[9], *s[2:], r[10], r[11])
        return self.arrays


# The work arrays' first sizes (rows, entries; grown by half again past them): at 300 000
# MiniGrid steps most tests need a few hundred rows, up to ~2 600 rows / ~8 900 entries.
_MIN_ROWS, _MIN_ENTRIES = 512, 1024


class _Frame:
    """The inputs and parameters of ``skip_absorb`` that stay the same from one fused test
    to the next (the skeleton of the product, the held buffers, marks and row ends, V, Q,
    the rule's parameters): built once per state a re-synthesis installed, not per test.
    The entry arrays in use are passed as None (the kernel cuts the held buffers at their
    row pointers' last items), so only the test's new rows change from one call to the next."""

    __slots__ = ("bare", "buffers", "ends", "head", "max_cone", "n", "n_a", "owned", "params",
                 "product", "rule", "tail", "who")  # fmt: skip

    def __init__(self, product: ProductMDP, held: Held, rule: Rule, state: SolverState) -> None:
        buffers = held.buffers
        assert buffers is not None and rule.horizon is not None
        n, n_a = product.n_states, product.n_actions
        n_q = max(product.automaton.n_states, 1)
        kind = _KINDS[rule.kind]
        threshold = 1.0 - rule.delta - rule.tie if kind == 0 and rule.delta is not None else 0.0
        lam = float(rule.lam) if kind == 1 and rule.lam is not None else 0.0
        V, Q = state.V, state.Q
        ends = held.ends if held.ends is not None else _ends(buffers)
        self.product, self.rule, self.buffers, self.ends = product, rule, buffers, ends
        self.who = (held.states, held.grown, V, Q)  # (what serves() compares)
        self.n, self.n_a, self.owned = n, n_a, (V, Q)
        self.max_cone = int(max(MAX_CONE_SHARE * n, MIN_CONE))
        starts = _state_starts(product, n_q)
        self.head = (buffers.mdp[0], None, None, product.mdp.known)  # (then the new rows)
        self.tail = (
            product.sorted_keys, product.sorted_index, product.next_q, V, Q.reshape(-1), starts,
            buffers.product[0], None, None, buffers.region, buffers.actions, buffers.reverse[0],
            None, buffers.mdp[1], buffers.mdp[2], buffers.product[1], buffers.product[2],
            buffers.reverse[1], held.states, held.grown, *ends,
        )  # fmt: skip
        self.bare = (*self.head, None, None, None, None, *self.tail)  # (estimate_absorb's)
        self.params = (n_q, n_a, int(product.automaton.initial), rule.horizon, kind, threshold,
                       lam, rule.tie, rounding(rule.horizon))  # fmt: skip

    def serves(self, product: ProductMDP, held: Held, rule: Rule, state: SolverState) -> bool:
        """Whether this frame holds ``product``'s, ``held``'s, ``rule``'s and ``state``'s
        inputs (the same objects: none of them is rebound between fused tests)."""
        who = self.who
        return (
            product is self.product and rule is self.rule and held.buffers is self.buffers
            and held.ends is self.ends and held.states is who[0] and held.grown is who[1]
            and state.V is who[2] and state.Q is who[3]
        )  # fmt: skip


def fused_skip(
    kernel: Any,
    state: SolverState,
    held: Held,
    rule: Rule,
    new: NewRows | Estimated,
    work: Workspace,
    safe: bool | None,
    ask_safe: Any,
    bound_first: bool,
    finish: Callable[[Check], bool] | None = None,
) -> tuple[Check, SolverState | None, Held | None] | None:
    """The skip test of ``new`` against ``state`` (the state ``held`` came with, its arrays
    ``held.buffers``, its V and Q ``held.owned``; the caller checked all of it) and, when
    no decision changes, its absorption in place: (check, absorbed state, its Held); or
    (check, None, None) when the test gave up; or None when the caller must run the stages
    (module docstring; nothing was written). ``safe``: ``is_rounding_safe``'s answer when
    known, else ``ask_safe()`` gives it when needed. A test whose exact check finds
    decisions changing gives its failed check (with its cone and Q'_H, as the stages'),
    absorbed all the same when ``finish(check)`` (``OnlineSkipper.check_rows(finish=True)``:
    ``finishable``; the kernel resumes from its work arrays, the test is not run again)."""
    product = model_of(state)  # (its CSR arrays may be stale: the buffers' are read)
    assert product is not None and held.buffers is not None and rule.horizon is not None
    frame = work.frame
    if frame is None or not frame.serves(product, held, rule, state):
        frame = work.frame = _Frame(product, held, rule, state)
    n, n_a, ends = frame.n, frame.n_a, frame.ends
    flag = -1 if safe is None else int(safe)
    rows = new.rows.size * frame.params[0]  # (the product rows the kernel needs: at least)
    arrays = work.fit(n, n_a, rows, rows, frame.max_cone)
    # (the entries in use are the kernel's to read, each call: ask_safe may build a Pending
    # state, which moves rows in the held buffers)
    # (an Estimated's estimates are made by the first call and read where they lie, in the
    # estimate's work arrays, by any re-call: their NewRows only made then)
    first = isinstance(new, Estimated) and not new.ran_yet
    inputs = None if first else _inputs(frame, _viewed(new))
    while True:
        params = (*frame.params, flag, SINK, frame.max_cone, bound_first)
        if first:
            assert isinstance(new, Estimated)
            m, k, out = kernel.estimate_absorb(new.args, frame.bare, arrays, params)
            new.ran(m, k)
            first = False
            if out is None:  # (no room for the estimates: made apart, tested alone)
                continue
        else:
            inputs = _inputs(frame, _viewed(new)) if inputs is None else inputs
            out = kernel.skip_absorb(inputs, arrays, params)
        status = out[0]
        if status == _SMALL:
            arrays = work.fit(n, n_a, out[1], out[2], frame.max_cone)
        elif status == _ASK_SAFE:
            flag = int(ask_safe())
        else:
            break
    if status in _CHANGED_ROWS:
        return _give_up(_CHANGED_ROWS[status]), None, None
    if status in _GIVE_UP:
        return _give_up(_GIVE_UP[status]), None, None
    if status == _LARGE_CONE:
        return Check(False, float("inf"), out[3], "the cone is most of the product"), None, None
    failed = None
    if status == _DIFFERS:  # (decisions change: the stages' failed check, from the work arrays)
        size, code = out[3], out[4]
        cone, q = arrays[12][:size].copy(), arrays[13][: size * n_a].reshape(size, n_a).copy()
        bound = out[6] if bound_first else float("nan")
        failed = Check(False, bound, size, _REASONS[code], exact=True, states=cone, q=q)
        if finish is None or not finish(failed):
            return failed, None, None
        more = (out[1], out[2], size, int(arrays[9][n * n_a]))
        inputs = _inputs(frame, _viewed(new)) if inputs is None else inputs
        out = kernel.skip_absorb(inputs, arrays, params, more)  # (absorbed all the same)
        status = out[0]
    if status in (_LOST_MASS, _NO_ROOM):
        return None
    assert status == _ABSORBED
    n_added = out[11]
    size, code, by_bound, bound = out[3:7]
    added = held.added
    if n_added:  # (the transitions gained, copied out of the work arrays: Held.added)
        added = (*added, (arrays[16][:n_added].copy(), arrays[17][:n_added].copy()))
    mine = replaced(held, owned=frame.owned, added=added, ends=ends)
    absorbed = _pending(state, mine, product)
    if failed is not None:
        return replaced(failed, absorbed=True), absorbed, mine
    if not size:  # no value moved (skipbound._unmoved)
        no_q = np.zeros((0, n_a))
        return Check(True, 0.0, 0, states=NO_ROWS, q=no_q, absorbed=True), absorbed, mine
    cone, q = arrays[12][:size].copy(), arrays[13][: size * n_a].reshape(size, n_a).copy()
    bound = bound if bound_first else float("nan")
    why, exact = ("", False) if by_bound else (_REASONS[code], True)
    assert not why
    check = Check(True, bound, size, why, exact=exact, states=cone, q=q, absorbed=True)
    return check, absorbed, mine


def _viewed(new: NewRows | Estimated) -> NewRows:
    """``new``'s estimates as views where they lie (an ``Estimated`` the kernel ran on)."""
    return new if isinstance(new, NewRows) else new.viewed()


def _inputs(frame: _Frame, new: NewRows) -> tuple[Any, ...]:
    """``skip_absorb``'s inputs: ``frame``'s with the test's new rows."""
    return (*frame.head, new.rows, new.owner, new.succ, new.prob, *frame.tail)


def _absorbed_state(
    state: SolverState, held: Held, graph: int, m_mdp: int, m_prod: int, m_rev: int
) -> SolverState:
    """The state the in-place absorption left: the MDP's and the product's entry arrays
    (views of the held buffers, cut to their new lengths), and when some row gained a
    successor (``graph`` 0) the reverse graph, W and the actions from the buffers; V and Q
    are the state's own arrays (written in place); no table arrays or reachable set
    (``absorb_deferred``: ``settle`` gives them)."""
    product, buffers = state.product, held.buffers
    assert product is not None and buffers is not None
    mdp = replaced(product.mdp, row_ptr=buffers.mdp[0], succ=buffers.mdp[1][:m_mdp],
                    prob=buffers.mdp[2][:m_mdp])  # fmt: skip
    rewritten = replaced(
        product, mdp=mdp, row_ptr=buffers.product[0], succ=buffers.product[1][:m_prod],
        prob=buffers.product[2][:m_prod],
    )  # fmt: skip
    reverse, region, actions = state.reverse, state.almost_sure, state.action_mask
    if graph != 3:
        reverse = (buffers.reverse[0], buffers.reverse[1][:m_rev])
        region, actions = buffers.region, buffers.actions.reshape(product.n_states, -1)
    return replaced(
        state, product=rewritten, almost_sure=region, reverse=reverse, entries=None,
        action_mask=actions, table=None, shielded=None,
    )  # fmt: skip


class Pending(SolverState):
    """The state a fused skip left: its MDP, product and reverse graph lie in the held
    buffers laid out with gaps (``Held.ends``: the rows that grew were moved past the entries
    in use, so nothing else moved), which no CSR reader knows. ``product`` and ``reverse``
    are built on first read (``_build``: the rows copied in order into fresh buffers with
    room, one pass), so every reader sees plain CSR arrays; the next fused skip reads the
    held buffers and never builds them. The other fields are plain ones."""

    @property
    def product(self) -> ProductMDP | None:
        fields = vars(self)
        if "product" not in fields:
            _build(self)
        return fields["product"]

    @product.setter
    def product(self, value: ProductMDP | None) -> None:
        vars(self)["product"] = value

    @property
    def reverse(self) -> Any:
        fields = vars(self)
        if "reverse" not in fields:
            _build(self)
        return fields["reverse"]

    @reverse.setter
    def reverse(self, value: Any) -> None:
        vars(self)["reverse"] = value


def model_of(state: SolverState) -> ProductMDP | None:
    """``state.product`` without building a ``Pending`` state's: for one not built yet the
    product of the state its fused skips started from (its automaton, keys, next_q and sizes
    are the absorbed state's; its CSR arrays are not)."""
    fields = vars(state)
    if isinstance(state, Pending) and "product" not in fields:
        return fields["_gaps"][1]
    return state.product


def is_built(state: SolverState) -> bool:
    """Whether ``state.product`` is there to read without building it (``Pending``)."""
    return not isinstance(state, Pending) or "product" in vars(state)


def _pending(state: SolverState, held: Held, template: ProductMDP) -> Pending:
    """The ``Pending`` state ``held`` holds the model of (``state`` with V, Q written in
    place; W and the actions the buffers'; no table arrays or reachable set: ``settle``)."""
    buffers = held.buffers
    assert buffers is not None
    out = object.__new__(Pending)
    fields, old = vars(out), vars(state)
    gaps = old.get("_gaps") if type(state) is Pending and "product" not in old else None
    if gaps is not None and gaps[0].buffers is buffers and gaps[1] is template:
        # (the last fused skip's state, not built: W, the actions and the rest the same)
        fields.update(old)
        fields["_gaps"] = (held, template)
        return out
    fields.update(old)
    for name in ("product", "reverse", "_gaps"):
        fields.pop(name, None)
    fields.update(
        almost_sure=buffers.region, action_mask=buffers.actions.reshape(template.n_states, -1),
        entries=None, table=None, shielded=None, _gaps=(held, template),
    )  # fmt: skip
    return out


def _build(state: Pending) -> None:
    """A ``Pending`` state's product and reverse graph: the held buffers made plain CSR where
    they lie (``_online.gap_compact``: the rows in order, the moved ones back in their
    places; ``Held.ends`` rewritten to match, so the held work stays valid and the next
    fused skip moves rows from there), and the state's arrays views of them."""
    fields = vars(state)
    held, template = fields["_gaps"]
    buffers, ends = held.buffers, held.ends
    kernel = online()
    assert buffers is not None and ends is not None and kernel is not None
    (m_ptr, m_succ, m_prob), (p_ptr, p_succ, p_prob) = buffers.mdp, buffers.product
    r_ptr, r_rows = buffers.reverse
    m = int(kernel.gap_compact(m_ptr, ends[0], m_succ, m_prob))
    m_prod = int(kernel.gap_compact(p_ptr, ends[1], p_succ, p_prob))
    m_rev = int(kernel.gap_compact(r_ptr, ends[2], r_rows, None))
    mdp = replaced(template.mdp, row_ptr=m_ptr, succ=m_succ[:m], prob=m_prob[:m])
    product = replaced(
        template, mdp=mdp, row_ptr=p_ptr, succ=p_succ[:m_prod], prob=p_prob[:m_prod]
    )  # fmt: skip
    fields.update(product=product, reverse=(r_ptr, r_rows[:m_rev]))
    del fields["_gaps"]  # (its fields alone again: replaced() copies them)


def _ends(buffers: Buffers) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The row ends of plain CSR buffers (``Held.ends`` before any row moved)."""
    return buffers.mdp[0][1:].copy(), buffers.product[0][1:].copy(), buffers.reverse[0][1:].copy()


def plain(state: SolverState, held: Held) -> tuple[SolverState, Held]:
    """For the stages, ``settle`` and ``retable``, which read plain CSR arrays and rewrite
    the held buffers in place: ``state`` built (when ``Pending``: the held buffers made
    plain CSR in place) and the ``Held`` of plain buffers (``ends`` None)."""
    if held.ends is None:
        return state, held
    if isinstance(state, Pending) and "product" not in vars(state):
        _build(state)
    return state, replaced(held, ends=None)


def copied(state: SolverState, new: NewRows) -> tuple[SolverState, Held] | None:
    """For the first absorption from ``state`` (a synthesis's, shared with its table: never
    written): ``state`` with its model, V and Q copied into buffers with room past their
    entries (``absorb.ROOM``, as ``apply_rows``' copy leaves), and the ``Held`` that owns
    them, for ``fused_skip``; None when the state lacks what it needs."""
    product = state.product
    if product is None or state.reverse is None or state.action_mask is None:
        return None
    V, Q = np.asarray(state.V), np.asarray(state.Q)
    if V.dtype != np.float64 or Q.dtype != np.float64 or Q.size != V.size * product.n_actions:
        return None
    mdp, (rev_ptr, rev_rows) = product.mdp, state.reverse
    more = new.succ.size * max(product.automaton.n_states, 1)  # (new entries: at most)
    m_succ, p_succ = _with_room(mdp.succ, new.succ.size), _with_room(product.succ, more)
    buffers = Buffers(
        (_ptr_copy(mdp.row_ptr), m_succ, _with_room(mdp.prob, 0, m_succ)),
        (_ptr_copy(product.row_ptr), p_succ, _with_room(product.prob, 0, p_succ)),
        (_ptr_copy(rev_ptr), _with_room(rev_rows, more)),
        state.almost_sure.copy(),
        state.action_mask.reshape(-1).copy(),
    )  # fmt: skip
    n = product.n_states
    held = Held(state.table, state.shielded, np.zeros(n, bool), np.zeros(n, bool))
    own = _absorbed_state(state, replaced(held, buffers=buffers), 0, mdp.succ.size,
                          product.succ.size, rev_rows.size)  # fmt: skip
    v, q = V.copy(), np.array(Q, dtype=np.float64, copy=True).reshape(n, -1)
    own = replaced(own, V=v, Q=q)
    return own, replaced(held, owned=(v, q), buffers=buffers)


def _with_room(x: np.ndarray, more: int, like: np.ndarray | None = None) -> np.ndarray:
    """A copy of the entry array ``x`` with room for ``more`` entries and ``absorb.ROOM``'s
    share past its end (``like``: as long as that one), in a locked ``mdp.appended`` buffer
    (as ``apply_rows``' copies: ``absorb.release`` hands it over once the held work is
    consumed, so a re-synthesis appending rows grows it in place)."""
    out = locked_buffer(_room(x.size + more) if like is None else like.size, x.dtype)
    out[: x.size] = x
    return out


def _ptr_copy(ptr: np.ndarray) -> np.ndarray:
    """A copy of a row pointer, the first items of a locked buffer with room past them."""
    out = _ptr_with_room(ptr.size)
    out[:] = ptr
    return out


def fusable(state: SolverState | None, held: Held | None, held_for: Any, built: Any = None) -> bool:
    """Whether ``fused_skip`` may run on ``state``: the skipper's last absorption installed
    it (``held_for``) and its model, V and Q lie in what ``held`` owns. ``built``: the state
    the last ``fused_skip`` built with ``held`` (it does by construction: not checked)."""
    if state is None or held is None or state is not held_for or held.buffers is None:
        return False
    if state is built:
        return True
    product = state.product
    if product is None or state.reverse is None or state.action_mask is None:
        return False
    own_v, own_q = held.owned
    if own_v is None or own_q is None or state.V is not own_v or state.Q is not own_q:
        return False
    for x in (own_v, own_q):  # (written in place through flat views)
        if x.dtype != np.float64 or not x.flags.c_contiguous or not x.flags.writeable:
            return False
    n = product.n_states
    if held.states.shape != (n,) or held.grown.shape != (n,):
        return False
    return _lies_in(state, product, held.buffers)
