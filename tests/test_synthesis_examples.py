"""The stats' example states (``synthesis._first_true``): the first k marked states, as
``np.flatnonzero(mask)[:k]``, for any density and size."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.shield.synthesis import _first_true


@pytest.mark.parametrize("n", [0, 1, 7, 1_300, 20_000])
@pytest.mark.parametrize("share", [0.0, 1e-4, 0.01, 0.5, 1.0])
def test_first_true_is_the_head_of_flatnonzero(n: int, share: float) -> None:
    rng = np.random.default_rng(n)
    mask = rng.random(n) < share
    for k in (0, 1, 20, 25_000):
        assert np.array_equal(_first_true(mask, k), np.flatnonzero(mask)[:k])
