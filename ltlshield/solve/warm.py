"""Warm start for finite horizons: after some MDP rows changed, recompute only the product
states whose horizon-H values can depend on them, and copy the previous values elsewhere.

What ``safety_values(product, H, region=W)`` computes for a state p (point estimates) reads:
the rows of p (Q_H), the values V_{H-1} of its successors, and so on down to V_0 = "alive" of
the states H steps ahead; a state's update also depends on whether it is iterated at all
(alive and not in W) and its final V on whether it is in W. So V_H(p) and Q_H(p, .) -- the
very floats, not just the real numbers -- are those of the previous solve unless some state
within H steps of p (p included) *changed*: it owns a product row whose data differ (MDP
successors or probabilities, ``known``, or the automaton successor ``next_q``) or its
membership of W differs. The affected set A is the backward closure of the changed states
within H steps (over the reverse graph); A is recomputed by the same Jacobi sweeps restricted
to N = the forward closure of A within H - 1 steps. V_0 is exact everywhere, and a state at
distance d from A is exact in V_k whenever d + k <= H (its successors, at distance <= d + 1,
are exact in V_{k-1}); that covers all A's final backup reads (successors of A, distance 1,
in V_{H-1}); states of N farther out may hold stale values that nothing needed reads.
Each row's backup is a mat-vec on a row slice of the same matrix (``rows.rows_matvec``: same
products summed in the same order as the full solve; numpy alone for small products, as the
full solve), so the result is bitwise equal to a full solve;
tests/test_solve_warm.py checks it on random models. The full solve may stop early at a
fixpoint; later iterates would be the same floats, so the restricted sweeps need no such stop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ltlshield.mdp.csr import distinct, entries_of_rows, grown
from ltlshield.mdp.model import MDP
from ltlshield.product import ProductMDP
from ltlshield.solve.native import growth
from ltlshield.solve.qualitative import affected_depth, alive_states, any_action
from ltlshield.solve.rows import reverse_graph, rows_matvec
from ltlshield.solve.values import SafetyValues, max_over_actions


@dataclass(frozen=True)
class WarmResult:
    """The values (as ``safety_values`` would give them) and how many states were recomputed
    (``affected``: A, whose V/Q were recomputed; ``swept``: N, the states the sweeps touched)."""

    values: SafetyValues
    affected: int
    swept: int
    reverse: tuple[np.ndarray, np.ndarray]  # reverse_graph(product), for the next warm start
    affected_states: np.ndarray | None = None  # int64: A, the states whose V/Q were recomputed


def changed_mdp_rows(old: MDP, new: MDP) -> np.ndarray | None:
    """bool per row of ``new``: its data (known, successors, probabilities bit for bit) differ
    from ``old``'s; every row of a state ``old`` lacks counts as changed.

    ``new`` may have more states than ``old`` (states found online are appended: ``old``'s
    states must be the first ones of ``new``, with the same labels). None if the two MDPs are
    not comparable row by row (actions, the common states or their labels differ).
    """
    n_old, n_a = old.n_states, old.n_actions
    if old.actions != new.actions or new.states[:n_old] != old.states:
        return None
    if old.label_sets == new.label_sets[: len(old.label_sets)]:
        same_labels = np.array_equal(old.label_of, new.label_of[:n_old])
    else:  # the label table was rebuilt: compare the label sets themselves
        index = {label: i for i, label in enumerate(new.label_sets)}
        conv = np.array([index.get(label, -1) for label in old.label_sets], dtype=np.int64)
        same_labels = np.array_equal(conv[old.label_of], new.label_of[:n_old])
    if not same_labels:
        return None
    rows = n_old * n_a
    changed = np.ones(new.n_states * n_a, dtype=bool)
    ptr_new = new.row_ptr[: rows + 1]
    if np.array_equal(old.row_ptr, ptr_new):  # same row lengths: compare entry by entry
        end = int(old.row_ptr[-1])
        head = old.known != new.known[:rows]
        differs = np.flatnonzero(
            (old.succ != new.succ[:end]) | (_bits(old.prob) != _bits(new.prob[:end]))
        )
        head[np.searchsorted(old.row_ptr, differs, side="right") - 1] = True
        changed[:rows] = head
        return changed
    length_old, length_new = np.diff(old.row_ptr), np.diff(ptr_new)
    head = (length_old != length_new) | (old.known != new.known[:rows])
    same = np.flatnonzero(~head)
    pos_old, length = entries_of_rows(old.row_ptr, same)
    pos_new, _ = entries_of_rows(new.row_ptr, same)
    entry_differs = (old.succ[pos_old] != new.succ[pos_new]) | (
        _bits(old.prob[pos_old]) != _bits(new.prob[pos_new])
    )
    owner = np.repeat(np.arange(same.size, dtype=np.int64), length)
    head[same[distinct(owner[entry_differs])]] = True  # (np.unique imports numpy.ma)
    changed[:rows] = head
    return changed


def _bits(x: np.ndarray) -> np.ndarray:
    """float64 values as their bit patterns (so -0.0 != 0.0 and the comparison is exact)."""
    return np.ascontiguousarray(x, dtype=np.float64).view(np.int64)


def backward_closure(
    reverse: tuple[np.ndarray, np.ndarray], n_actions: int, seeds: np.ndarray, steps: int
) -> np.ndarray:
    """bool[n]: states with a path of at most ``steps`` transitions to a seed (bool[n])."""
    return affected_depth(reverse, n_actions, seeds, None, steps) >= 0


def forward_closure(product: ProductMDP, start: np.ndarray, steps: int) -> np.ndarray:
    """bool[n]: states reachable from ``start`` (bool[n]) in at most ``steps`` transitions
    (one call of the compiled ``forward_marks`` when built: the same set)."""
    n_a = product.n_actions
    mark = start.copy()
    kernel = growth()
    if kernel is not None and mark.dtype == np.bool_ and product.row_ptr.dtype == np.int64:
        kernel.forward_marks(product.row_ptr, np.ascontiguousarray(product.succ), n_a, mark,
                             steps)  # fmt: skip
        return mark
    frontier = np.flatnonzero(start).astype(np.int64)
    for _ in range(steps):
        if not frontier.size:
            break
        rows = (frontier[:, None] * n_a + np.arange(n_a)).ravel()
        pos, _ = entries_of_rows(product.row_ptr, rows)
        states = distinct(product.succ[pos])
        frontier = states[~mark[states]].astype(np.int64)
        mark[frontier] = True
    return mark


def carry(
    product: ProductMDP,
    previous: ProductMDP,
    previous_V: np.ndarray,
    previous_Q: np.ndarray,
    region: np.ndarray | None,
    previous_region: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None] | None:
    """The previous V and Q in the new product's order, the changed states (seeds: rows whose
    data, ``known`` or ``next_q`` differ, W membership changed, or new to the product) and the
    index map new -> old (None: the same indices); None if the MDPs are not comparable."""
    n, n_a = product.n_states, product.n_actions
    mdp_changed = changed_mdp_rows(previous.mdp, product.mdp)
    if mdp_changed is None:
        return None
    same_order = (
        previous.n_states == n
        and np.array_equal(previous.s_of, product.s_of)
        and np.array_equal(previous.q_of, product.q_of)
    )
    to_old = None if same_order else previous.index_of(product.s_of, product.q_of)
    mapped = slice(None) if to_old is None else np.flatnonzero(to_old >= 0)
    src = slice(None) if to_old is None else to_old[to_old >= 0]
    old_next = np.asarray(previous.next_q).reshape(-1, n_a)[src]
    old_known = np.asarray(previous.known).reshape(-1, n_a)[src]
    mdp_rows = (product.s_of.astype(np.int64)[:, None] * n_a + np.arange(n_a)).ravel()
    row_changed = np.ones((n, n_a), dtype=bool)  # states new to the product: changed
    row_changed[mapped] = (
        mdp_changed[mdp_rows].reshape(n, n_a)[mapped]
        | (old_next != product.next_q.reshape(n, n_a)[mapped])
        | (old_known != product.known.reshape(n, n_a)[mapped])
    )
    seeds: np.ndarray = np.asarray(row_changed.any(axis=1), dtype=bool)
    if region is not None and previous_region is not None:
        seeds[mapped] |= np.asarray(previous_region, dtype=bool)[src] != region[mapped]
    V = np.zeros(n)
    V[mapped] = np.asarray(previous_V, dtype=np.float64)[src]
    Q = np.zeros((n, n_a))
    Q[mapped] = np.asarray(previous_Q, dtype=np.float64).reshape(-1, n_a)[src]
    return seeds, V, Q, to_old


def carry_known(
    n_old: int,
    changed: np.ndarray,
    previous_V: np.ndarray,
    previous_Q: np.ndarray,
    region: np.ndarray | None,
    previous_region: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, None]:
    """``carry`` when the caller knows what changed (``product_update.update_product``): the
    previous product's states are the first ``n_old`` (same indices) and ``changed`` (bool[n])
    marks the states whose rows differ or are new; seeds add the states whose W membership
    changed."""
    n = changed.shape[0]
    n_a = np.asarray(previous_Q).reshape(n_old, -1).shape[1] if n_old else 1
    seeds = changed.copy()
    if region is not None and previous_region is not None:
        seeds[:n_old] |= np.asarray(previous_region, dtype=bool) != region[:n_old]
    V = grown(np.asarray(previous_V, dtype=np.float64), n)
    Q = grown(np.asarray(previous_Q, dtype=np.float64).reshape(n_old, n_a), n)
    return seeds, V, Q, None


def warm_safety_values(
    product: ProductMDP,
    horizon: int,
    previous: ProductMDP,
    previous_V: np.ndarray,
    previous_Q: np.ndarray,
    *,
    region: np.ndarray | None = None,
    previous_region: np.ndarray | None = None,
    changed_rows: np.ndarray | None = None,
    previous_reverse: tuple[np.ndarray, np.ndarray] | None = None,
    known: tuple[int, np.ndarray] | None = None,
    reverse: tuple[np.ndarray, np.ndarray] | None = None,
) -> WarmResult | None:
    """``safety_values(product, horizon, region=region)`` from the previous solve, or None.

    ``previous_V``/``previous_Q`` must be ``safety_values(previous, horizon,
    region=previous_region)`` (point estimates; ``region`` and ``previous_region`` both given
    or both None). ``changed_rows`` (MDP row indices) may name rows known to have changed; the
    rows whose data differ are found anyway, so the hint can only widen the recomputed set.
    ``previous_reverse`` is ``reverse_graph(previous)`` if the caller kept it (reused when
    the product's graph is the same; ``WarmResult.reverse`` is the one to keep for the next
    call). The product may have gained or lost states (states found online: ``product.mdp``
    may extend ``previous.mdp``'s states, see ``changed_mdp_rows``); product states are
    matched by (s, q), and new ones are recomputed. None (fall back to the full solve) if the
    horizon is < 1, the automaton differs, or the MDPs are not comparable.

    ``known`` = (n_old, changed) says what changed instead of comparing the products (the
    product is ``previous`` with rows rewritten and states appended: ``carry_known``);
    ``reverse`` is ``reverse_graph(product)`` if the caller has it.
    """
    if horizon < 1 or (region is None) != (previous_region is None):
        return None
    if previous.automaton is not product.automaton and previous.automaton != product.automaton:
        return None
    start = warm_start(
        product, previous, previous_V, previous_Q, region, previous_region,
        changed_rows, previous_reverse, known, reverse,
    )  # fmt: skip
    if start is None:
        return None
    seeds, V, Q, reverse = start
    n_a = product.n_actions
    affected = backward_closure(reverse, n_a, seeds, horizon)
    a_idx = affected.nonzero()[0]
    if not a_idx.size:
        values = SafetyValues(V, Q, horizon, 0, True, 0.0, False, region)
        return WarmResult(values, 0, 0, reverse, a_idx)
    alive = alive_states(product)
    values_k = alive.astype(np.float64)
    swept = forward_closure(product, affected, horizon - 1)
    todo = swept & alive if region is None else swept & alive & ~region
    upd = todo.nonzero()[0].astype(np.int64)
    q_a = _sweeps(product, horizon, upd, values_k, a_idx)
    Q[a_idx] = q_a
    V[a_idx] = q_a.max(axis=1)
    if region is not None:
        V[a_idx[region[a_idx]]] = 1.0
    result = SafetyValues(V, Q, horizon, horizon, True, 0.0, False, region)
    return WarmResult(result, int(a_idx.size), int(np.count_nonzero(swept)), reverse, a_idx)


MAX_KERNEL_HORIZON = 2**31  # warm_sweeps takes its sweep count as a C int


def _sweeps(
    product: ProductMDP, horizon: int, upd: np.ndarray, values_k: np.ndarray, a_idx: np.ndarray
) -> np.ndarray:
    """The restricted Jacobi sweeps on ``upd`` (``values_k`` in place, V_0 on entry; at most
    ``horizon - 1``, up to a fixpoint) and the final backup Q of the states ``a_idx``
    (len(a_idx), n_a). One call of the compiled ``warm_sweeps`` when built (each row summed
    in entry order from 0.0, as ``rows_matvec``: the same floats)."""
    n_a = product.n_actions
    kernel = growth()
    fits = product.row_ptr.dtype == np.int64 and product.prob.dtype == np.float64
    if kernel is not None and fits and horizon <= MAX_KERNEL_HORIZON:
        q = np.empty(a_idx.size * n_a)
        kernel.warm_sweeps(
            product.row_ptr, np.ascontiguousarray(product.succ), np.ascontiguousarray(product.prob),
            n_a, upd, values_k, max(horizon - 1, 0), np.ascontiguousarray(a_idx), q,
        )  # fmt: skip
        return q.reshape(-1, n_a)
    rows_of = rows_matvec(product)
    if horizon >= 2 and upd.size:
        sweep = rows_of((upd[:, None] * n_a + np.arange(n_a)).ravel())
        for _ in range(horizon - 1):
            nxt = max_over_actions(sweep(values_k), n_a)
            if np.array_equal(nxt, values_k[upd]):
                break  # a fixpoint: every later sweep gives the same floats (huge horizons)
            values_k[upd] = nxt
    rows_a = (a_idx.astype(np.int64)[:, None] * n_a + np.arange(n_a)).ravel()
    return rows_of(rows_a)(values_k).reshape(-1, n_a)


def warm_start(
    product: ProductMDP,
    previous: ProductMDP,
    previous_V: np.ndarray,
    previous_Q: np.ndarray,
    region: np.ndarray | None,
    previous_region: np.ndarray | None,
    changed_rows: np.ndarray | None,
    previous_reverse: tuple[np.ndarray, np.ndarray] | None,
    known: tuple[int, np.ndarray] | None,
    reverse: tuple[np.ndarray, np.ndarray] | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]] | None:
    """What a warm solve starts from: the seed states (what changed, widened by the
    ``changed_rows`` hint), the carried V and Q, and the new product's reverse graph (given,
    or the previous one when the graph is the same); None if the products are not comparable."""
    if known is not None:
        seeds, V, Q, to_old = carry_known(*known, previous_V, previous_Q, region, previous_region)
    else:
        carried = carry(product, previous, previous_V, previous_Q, region, previous_region)
        if carried is None:
            return None
        seeds, V, Q, to_old = carried
    n_a = product.n_actions
    if changed_rows is not None and known is None:
        hint = np.zeros(product.mdp.n_states * n_a, dtype=bool)
        hint[np.asarray(changed_rows, dtype=np.int64)] = True
        mdp_rows = (product.s_of.astype(np.int64)[:, None] * n_a + np.arange(n_a)).ravel()
        seeds |= any_action(hint[mdp_rows], n_a)
    if reverse is None:
        reverse = _same_reverse(product, previous, to_old, previous_reverse)
    return seeds, V, Q, reverse


def _same_reverse(
    product: ProductMDP,
    previous: ProductMDP,
    to_old: np.ndarray | None,
    previous_reverse: tuple[np.ndarray, np.ndarray] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """``previous_reverse`` when the product has the previous one's graph, else built."""
    same_graph = (
        to_old is None
        and previous_reverse is not None
        and np.array_equal(previous.row_ptr, product.row_ptr)
        and np.array_equal(previous.succ, product.succ)
    )
    if same_graph and previous_reverse is not None:
        return previous_reverse
    return reverse_graph(product)
