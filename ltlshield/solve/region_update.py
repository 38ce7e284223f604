"""The graph analyses after an incremental product update (``product_update.update_product``:
the previous states kept their indices, some of their rows gained successors or became known,
new states were appended), recomputed only where they can change.

- The reverse graph: the previous one with the added transitions spliced in.
- The almost-sure region W' (the greatest fixpoint of "some enabled action keeps every
  successor in W'"): a previous state outside W can be in W' only if it reaches a state
  with a row enabled now that was not (a row that became known): a strategy staying in W'
  that never meets such a row would also have stayed safe in the previous product, whose
  rows had fewer successors and which it never leaves. So W' is the greatest fixpoint below
  W ∪ new states ∪ the states reaching an opened row, found by removing states from that
  set: first the changed, new and joining states that have no action into it, then,
  backwards, predecessors of removed states only.
- The almost-sure actions: rewritten for the changed and new states and the predecessors of
  the states that left or joined W.
- The positive region (states with a path into W, the unbounded solve's states of positive
  value) when W lost no state: it only grows, backwards from the states that joined W and
  the changed states with a new way into it.

Each costs the changed rows' entries and the predecessors of what changed, not the product.
"""

from __future__ import annotations

import numpy as np

from ltlshield.mdp.appended import appended, growable
from ltlshield.mdp.csr import distinct, entries_of_rows, grown
from ltlshield.mdp.splice import splice_rows
from ltlshield.product import ProductMDP
from ltlshield.solve.native import growth, online
from ltlshield.solve.qualitative import affected_depth
from ltlshield.solve.rows import gather

__all__ = ["extend_reverse", "update_actions", "update_positive", "update_region"]

Reverse = tuple[np.ndarray, np.ndarray]


def extend_reverse(
    reverse: Reverse, n_states: int, added: tuple[np.ndarray, np.ndarray]
) -> Reverse:
    """``reverse`` (predecessor rows per state, rows ascending) of a product that gained the
    transitions ``added`` = (successor states, rows) and grew to ``n_states`` states."""
    ptr, rows = reverse
    targets, new_rows = (np.asarray(a, dtype=np.int64) for a in added)
    n_old = int(ptr.shape[0]) - 1
    if not targets.size and n_states == n_old:
        return reverse
    into_new = not targets.size or n_old <= int(targets.min()) <= int(targets.max()) < n_states
    if into_new and growable(ptr, n_states - n_old) and growable(rows, targets.size):
        # (a new layout: transitions into new states only, onto arrays grown in place)
        return _append_reverse(reverse, n_states, targets, new_rows)
    kernel = online()
    if kernel is not None:  # one merge pass (the same arrays)
        # by (successor, row): one stable sort of a combined key (lexsort's order; rows and
        # states fit 32 bits below the kernel's int64 arrays, else lexsort)
        small = targets.size and max(int(targets.max()), int(new_rows.max())) < 2**31
        order = (
            np.argsort((targets << 32) | new_rows, kind="stable")
            if small
            else np.lexsort((new_rows, targets))
        )
        new_ptr = np.empty(n_states + 1, dtype=np.int64)
        out = np.empty(rows.size + targets.size, dtype=rows.dtype)
        kernel.extend_reverse(ptr, rows, targets[order], new_rows[order], new_ptr, out)
        return new_ptr, out
    hit = distinct(targets)
    old_hit = hit[hit < n_old]
    pos, length = entries_of_rows(ptr, old_hit)
    owner = np.concatenate([np.repeat(np.searchsorted(hit, old_hit), length),
                            np.searchsorted(hit, targets)])  # fmt: skip
    preds = np.concatenate([rows[pos].astype(np.int64), new_rows])
    order = np.lexsort((preds, owner))
    lengths = np.bincount(owner, minlength=hit.size)
    new_ptr, (out,) = splice_rows(
        ptr, [rows], hit, lengths, [preds[order].astype(rows.dtype)], n_states, growth()
    )
    return new_ptr, out


def _append_reverse(
    reverse: Reverse, n_states: int, targets: np.ndarray, new_rows: np.ndarray
) -> Reverse:
    """``extend_reverse`` when every added transition leads to a state past the old ones:
    the old arrays followed by the new states' predecessor rows (by state, rows ascending),
    grown in place (the caller checked: ``mdp.appended.growable``)."""
    ptr, rows = reverse
    n_old = int(ptr.shape[0]) - 1
    order = np.lexsort((new_rows, targets))
    tail = np.cumsum(np.bincount(targets - n_old, minlength=n_states - n_old))
    tail += int(ptr[-1])
    return appended(ptr, tail), appended(rows, new_rows[order])


def update_region(
    product: ProductMDP,
    n_old: int,
    previous_region: np.ndarray,
    changed: np.ndarray,
    reverse: Reverse,
    opened: np.ndarray | None = None,
) -> np.ndarray:
    """The almost-sure region of ``product`` from the previous product's (module docstring);
    ``changed``: bool[n] states whose rows changed (new states included); ``opened``:
    bool[n] previous states with a row enabled now that was not (None: no such row)."""
    n, n_a = product.n_states, product.n_actions
    region = grown(np.asarray(previous_region, dtype=bool), n, True)
    if opened is not None and opened.any():  # states that may join W: those reaching one
        joins = affected_depth(reverse, n_a, opened) >= 0
        joins[:n_old] &= ~previous_region
        region |= joins
        changed = changed | joins
    check = (changed & region).nonzero()[0]
    kernel = growth()
    if kernel is not None and check.size and product.row_ptr.dtype == np.int64:
        # one worklist pass: the same greatest fixpoint as the rounds below
        kernel.region_fixpoint(
            product.row_ptr, np.ascontiguousarray(product.succ), reverse[0],
            np.ascontiguousarray(reverse[1]), n_a, region, check,
        )  # fmt: skip
        return region
    while check.size:
        fail = check[~_kept_in(product, check, region)]
        if not fail.size:
            break
        region[fail] = False
        preds = distinct(gather(reverse[0], reverse[1], fail) // n_a)
        check = preds[region[preds]]
    return region


def _kept_in(product: ProductMDP, states: np.ndarray, region: np.ndarray) -> np.ndarray:
    """bool per state of ``states``: some enabled action has every successor in ``region``."""
    return np.asarray(_safe_rows(product, states, region).any(axis=1), dtype=bool)


def _safe_rows(product: ProductMDP, states: np.ndarray, region: np.ndarray) -> np.ndarray:
    """bool (len(states), n_actions): the action is enabled and keeps the product in
    ``region``."""
    n_a = product.n_actions
    rows = (states[:, None] * n_a + np.arange(n_a)).ravel()
    kernel = online()
    if kernel is not None:  # one pass over the rows (the same flags)
        out, enabled = np.empty(rows.size, dtype=bool), np.empty(rows.size, dtype=bool)
        kernel.row_leaves(product.row_ptr, product.succ, region, rows, out, enabled)
        return (enabled & ~out).reshape(-1, n_a)
    pos, length = entries_of_rows(product.row_ptr, rows)
    leaves = np.zeros(rows.size, dtype=bool)
    owner = np.repeat(np.arange(rows.size), length)
    leaves[owner[~region[product.succ[pos]]]] = True
    return ((length > 0) & ~leaves).reshape(-1, n_a)


def update_actions(
    product: ProductMDP,
    n_old: int,
    previous_actions: np.ndarray,
    previous_region: np.ndarray,
    region: np.ndarray,
    changed: np.ndarray,
    reverse: Reverse,
) -> tuple[np.ndarray, np.ndarray]:
    """``almost_sure_actions(product, region)`` from the previous product's, and the states
    whose row of it was recomputed (bool[n]: changed, new, or a successor left or joined W)."""
    n, n_a = product.n_states, product.n_actions
    mask = grown(np.asarray(previous_actions, dtype=bool).reshape(n_old, n_a), n, False)
    redo = changed.copy()
    flipped = (previous_region != region[:n_old]).nonzero()[0]
    if flipped.size:
        redo[gather(reverse[0], reverse[1], flipped) // n_a] = True
    states = redo.nonzero()[0]
    if states.size:
        mask[states] = _safe_rows(product, states, region)
    return mask, redo


def update_positive(
    product: ProductMDP,
    n_old: int,
    previous_positive: np.ndarray,
    previous_region: np.ndarray,
    region: np.ndarray,
    changed: np.ndarray,
    reverse: Reverse,
) -> np.ndarray | None:
    """``positive_region(product, region)`` (the states with a path into W) from the previous
    product's; None when it cannot tell (the caller computes it).

    Transitions were only added, so the positive region only grows: by the states that
    joined W and the changed or new states with a successor in it, then backwards from
    those. States that left W (a violation's skip test: a row of W leaks now) keep that
    argument when each of them still reaches the new W, checked on their own rows
    (``_leavers_positive``): every old path into W then ends in the new W or in a leaver
    that reaches it; otherwise None."""
    n, n_a = product.n_states, product.n_actions
    kernel = online()
    if kernel is not None and previous_positive.size == n_old:  # one call, the same answer
        pos = np.empty(n, dtype=bool)
        try:
            masks = (previous_positive, previous_region, region, changed)
            done = kernel.positive_update(product.row_ptr, product.succ, *masks, *reverse, n_a, pos)
        except (TypeError, ValueError):  # (other dtypes or layouts: the numpy lines)
            pass
        else:
            return pos if done else None
    left = np.flatnonzero(np.asarray(previous_region, dtype=bool) > region[:n_old])  # (W, not W')
    if left.size and not _leavers_positive(product, left, region):
        return None
    pos = np.zeros(n, dtype=bool)
    pos[:n_old] = previous_positive
    fresh = region > pos  # (bools: region & ~pos)
    pos |= region
    check = np.flatnonzero(changed > pos)
    if check.size:
        rows = (check[:, None] * n_a + np.arange(n_a)).ravel()
        at, length = entries_of_rows(product.row_ptr, rows)
        hit = np.zeros(rows.size, dtype=bool)
        hit[np.repeat(np.arange(rows.size), length)[pos[product.succ[at]]]] = True
        fresh[check[hit.reshape(-1, n_a).any(axis=1)]] = True
    frontier = np.flatnonzero(fresh)
    pos[frontier] = True
    while frontier.size:
        states = distinct(gather(reverse[0], reverse[1], frontier) // n_a)
        frontier = states[~pos[states]]
        pos[frontier] = True
    return pos


def _leavers_positive(product: ProductMDP, leavers: np.ndarray, region: np.ndarray) -> bool:
    """Whether every state of ``leavers`` has a path into ``region`` (W) through leavers:
    rounds of "some row has a successor in W or in a leaver found so far" (violating rows
    have no successors). Leavers whose paths into W leave the set are not found (False:
    the caller computes the positive region in full)."""
    n_a = product.n_actions
    kernel = online()
    unsure = ~np.asarray(region, dtype=bool)  # (outside W and not found yet)
    todo = leavers
    while todo.size:
        rows = (todo[:, None] * n_a + np.arange(n_a)).ravel()
        hit = np.empty(rows.size, dtype=bool)
        if kernel is not None:  # hit: a successor outside ``unsure`` (the same flags)
            kernel.row_leaves(product.row_ptr, product.succ, unsure, rows, hit,
                              np.empty(rows.size, dtype=bool))  # fmt: skip
        else:
            at, length = entries_of_rows(product.row_ptr, rows)
            hit[:] = False
            hit[np.repeat(np.arange(rows.size), length)[~unsure[product.succ[at]]]] = True
        ok = hit.reshape(-1, n_a).any(axis=1)
        if not ok.any():
            return False
        unsure[todo[ok]] = False
        todo = todo[~ok]
    return True
