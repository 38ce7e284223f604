"""``region_update.update_positive`` when states left W: the positive region of the new
product (the states with a path into the new W) from the previous one, equal to
``positive_region``'s whenever it answers, and it answers when the leavers still reach W.
Counts grow a few observations at a time on random models (rows gain successors, so W
shrinks now and then), with the product updated incrementally as an online shield does."""

from __future__ import annotations

import numpy as np
import pytest
from incremental_cases import GrowingCounts, re_estimated

from ltlshield.automata.translate import translate
from ltlshield.mdp.estimate import estimate
from ltlshield.product import build_product
from ltlshield.product_update import update_product
from ltlshield.solve import almost_sure_region, positive_region, region_update
from ltlshield.solve.region_update import extend_reverse, update_positive, update_region
from ltlshield.solve.rows import reverse_graph

SPEC = "G !(bad & X bad) & G (p -> X !p)"


@pytest.mark.parametrize("hidden", [0, 8])
def test_the_positive_region_is_updated_when_states_leave_w(
    hidden: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    aut = translate(SPEC)
    left = answered = 0
    for seed in range(16):
        case = GrowingCounts(seed, hidden=hidden)
        counts = case.counts()
        mdp = estimate(counts)
        product = build_product(aut, mdp, restarts=True)
        reverse = reverse_graph(product)
        region = almost_sure_region(product)
        positive = positive_region(product, region)
        for _ in range(8):
            rows = case.step(int(case.rng.integers(1, 6)))
            new_counts = case.counts()
            new_mdp, changed = re_estimated(counts, mdp, new_counts, rows)
            up = update_product(product, new_mdp, changed)
            assert up is not None
            new = up.product
            reverse = extend_reverse(reverse, new.n_states, up.added)
            new_region = update_region(new, up.n_old, region, up.changed, reverse, up.opened)
            pos = update_positive(new, up.n_old, positive, region, new_region, up.changed,
                                  reverse)  # fmt: skip
            args = (new, up.n_old, positive, region, new_region, up.changed, reverse)
            _same_as_numpy(pos, args, monkeypatch)
            _random_masks_as_numpy(args, np.random.default_rng(seed), monkeypatch)
            want = positive_region(new, new_region)
            assert pos is None or np.array_equal(pos, want)
            if (region & ~new_region[: up.n_old]).any():
                left += 1
                leavers = np.flatnonzero(region & ~new_region[: up.n_old])
                found = region_update._leavers_positive(new, leavers, new_region)
                with monkeypatch.context() as m:  # the numpy rounds: the same answer
                    m.setattr(region_update, "online", lambda: None)
                    assert region_update._leavers_positive(new, leavers, new_region) == found
                answered += pos is not None
            positive = want
            counts, mdp, product, region = new_counts, new_mdp, new, new_region
    assert left > 0 and answered > 0  # states left W, and the update answered there too


def _numpy(args: tuple, monkeypatch: pytest.MonkeyPatch) -> np.ndarray | None:
    with monkeypatch.context() as m:
        m.setattr(region_update, "online", lambda: None)
        return update_positive(*args)


def _same_as_numpy(pos: np.ndarray | None, args: tuple, monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled ``positive_update`` (when built) gives the numpy lines' answer."""
    want = _numpy(args, monkeypatch)
    assert (pos is None) == (want is None)
    assert pos is None or (pos.dtype == np.bool_ and np.array_equal(pos, want))


def _random_masks_as_numpy(
    args: tuple, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Arbitrary masks (not a solve's: previous positive, W, W' and changed at random, W'
    also a subset of W) give the same answer both ways."""
    product, n_old, _, _, _, _, reverse = args
    n = product.n_states
    for _ in range(3):
        prev_pos, prev_w = rng.random(n_old) < 0.5, rng.random(n_old) < 0.4
        w = rng.random(n) < 0.4
        if rng.random() < 0.5:
            w[:n_old] &= prev_w
        changed = rng.random(n) < 0.3
        masks = (prev_pos, prev_w, w, changed)
        case = (product, n_old, *masks, reverse)
        _same_as_numpy(update_positive(*case), case, monkeypatch)


def test_positive_update_refuses_bad_input() -> None:
    """``positive_update`` refuses wrong lengths, dtypes and indices out of range
    (ValueError / TypeError), never reads past its arrays."""
    from ltlshield.solve.native import online

    kernel = online()
    if kernel is None:
        pytest.skip("compiled kernels not built")
    n, n_a = 3, 2
    ptr = np.array([0, 1, 1, 2, 2, 3, 3], dtype=np.int64)
    succ = np.array([1, 2, 0], dtype=np.int32)
    rptr, rrows = np.array([0, 1, 2, 3], dtype=np.int64), np.array([4, 0, 2], dtype=np.int32)
    t, f = np.ones(n, bool), np.zeros(n, bool)
    good = [ptr, succ, f, t, f, t, rptr, rrows, n_a, np.empty(n, bool)]
    assert kernel.positive_update(*good) is False  # (every state left W, none reaches it)
    good[4] = np.array([True, False, False])
    assert kernel.positive_update(*good) in (True, False)
    bad_cases = [
        (0, ptr[:-1]),
        (1, np.array([1, 7, 0], dtype=np.int32)),
        (2, np.zeros(n + 1, bool)),
        (3, np.zeros(n - 1, bool)),
        (5, np.zeros(n + 1, bool)),
        (6, rptr[:-1]),
        (7, np.array([4, 0, 99], dtype=np.int32)),
        (8, 0),
        (9, np.empty(n - 1, bool)),
        (0, np.array([0, 1, 1, 9, 2, 3, 3], dtype=np.int64)),
    ]
    for i, value in bad_cases:
        args = list(good)
        args[i] = value
        with pytest.raises(ValueError):
            kernel.positive_update(*args)
    for i, value in [(0, ptr.astype(np.float64)), (2, f.astype(np.int8).astype(np.float64)),
                     (9, np.empty(n, bool)[::-1].copy().astype(np.int64))]:  # fmt: skip
        args = list(good)
        args[i] = value
        with pytest.raises((TypeError, ValueError)):
            kernel.positive_update(*args)
    with pytest.raises(ValueError):  # out is one of the inputs
        kernel.positive_update(*good[:9], good[4])
    ro = np.empty(n, bool)
    ro.flags.writeable = False
    with pytest.raises((TypeError, ValueError)):
        kernel.positive_update(*good[:9], ro)
