"""reach.reachable_after (the decremental search after allowed actions change at some
states and rows of others gain successors) gives exactly reach.reachable_under's set,
compiled and numpy paths, on random products and allowed sets; given the added transitions
themselves instead of the grown states too, and reach.reachable_added (the same allowed
actions, transitions added) likewise."""

from __future__ import annotations

import contextlib
from types import SimpleNamespace

import numpy as np
import pytest

from ltlshield.shield.reach import reachable_added, reachable_after, reachable_under
from ltlshield.solve import native


def _product(rng: np.random.Generator, n: int, n_a: int) -> SimpleNamespace:
    lens = rng.integers(0, 4, size=n * n_a)
    row_ptr = np.zeros(n * n_a + 1, dtype=np.int64)
    np.cumsum(lens, out=row_ptr[1:])
    m = int(row_ptr[-1])
    # mostly local successors (long chains, cycles), some far ones
    owner = np.repeat(np.arange(n * n_a) // n_a, lens)
    near = (owner + rng.integers(-2, 4, size=m)) % n
    far = rng.integers(0, n, size=m)
    succ = np.where(rng.random(m) < 0.1, far, near).astype(np.int32)
    starts = rng.integers(0, n, size=int(rng.integers(1, 4)))
    return SimpleNamespace(
        n_states=n, n_actions=n_a, n_transitions=m, row_ptr=row_ptr, succ=succ,
        initial_states=starts,
    )  # fmt: skip


def _reverse(product: SimpleNamespace, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Predecessor rows per state, with some stale (edge-less) rows added: a superset."""
    rows = np.repeat(np.arange(product.n_states * product.n_actions), np.diff(product.row_ptr))
    to = product.succ.astype(np.int64)
    k = rows.size // 10 + 1
    rows = np.concatenate([rows, rng.integers(0, product.n_states * product.n_actions, k)])
    to = np.concatenate([to, rng.integers(0, product.n_states, k)])
    order = np.argsort(to, kind="stable")
    ptr = np.zeros(product.n_states + 1, dtype=np.int64)
    np.cumsum(np.bincount(to, minlength=product.n_states), out=ptr[1:])
    return ptr, rows[order].astype(np.int32)


def _shrunk(
    product: SimpleNamespace, grown: np.ndarray, rng: np.random.Generator
) -> SimpleNamespace:
    """``product`` with some successors of the ``grown`` states' rows taken out (``added``:
    those transitions, successor and row, in random order)."""
    rows = np.repeat(np.arange(product.n_states * product.n_actions), np.diff(product.row_ptr))
    keep = ~(grown[rows // product.n_actions] & (rng.random(rows.size) < 0.5))
    order = rng.permutation(int((~keep).sum()))
    added = (product.succ[~keep][order].astype(np.int64), rows[~keep][order])
    row_ptr = np.zeros_like(product.row_ptr)
    np.cumsum(np.bincount(rows[keep], minlength=row_ptr.size - 1), out=row_ptr[1:])
    return SimpleNamespace(**{
        **vars(product), "row_ptr": row_ptr, "succ": product.succ[keep],
        "n_transitions": int(keep.sum()), "added": added,
    })  # fmt: skip


@pytest.mark.parametrize("compiled", [True, False])
def test_reachable_after_equals_a_search_from_the_starts(compiled: bool) -> None:
    rng = np.random.default_rng(7)
    for trial in range(300):
        n, n_a = int(rng.integers(1, 60)), int(rng.integers(1, 4))
        product = _product(rng, n, n_a)
        reverse = _reverse(product, rng)
        old = rng.random((n, n_a)) < 0.7
        states = np.unique(rng.integers(0, n, size=int(rng.integers(1, n + 1))))
        new = old.copy()
        flip = rng.random((states.size, n_a)) < (0.5 if trial % 2 else 0.2)
        new[states] ^= flip
        grown = rng.random(n) < (0.2 if trial % 3 else 0.0)
        before = _shrunk(product, grown, rng)
        want = reachable_under(product, new)
        with contextlib.nullcontext() if compiled else native.disabled():
            seen = reachable_under(before, old)
            got = reachable_after(product, reverse, old, seen, new, states, grown)
            # the added transitions themselves instead of the grown states
            by_edges = reachable_after(product, reverse, old, seen, new, states, ~grown,
                                       before.added)  # fmt: skip
            # the same allowed actions: reachable_added from the old set
            same = reachable_added(product, old, seen, before.added)
        assert np.array_equal(got, want), trial
        assert np.array_equal(by_edges, want), trial
        assert np.array_equal(same, reachable_under(product, old)), trial
