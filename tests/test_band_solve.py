"""The incremental cone solve's compiled parts (solve/incremental.py): ``band_solve`` (the
policy runner's chain solve) against a dense solve and scipy's, its input checks, and the
compiled cone backups (``max_backup`` over the product's rows) against the layout's sweeps:
the same floats, so the cone solve returns the same values with the kernels on and off
when the chain solve is scipy's."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import ltlshield.solve.incremental as incremental
from ltlshield.solve import native

kernels = native.kernels()
needs_kernels = pytest.mark.skipif(kernels is None, reason="compiled kernels not built")


def banded_chain(rng: np.random.Generator, m: int, band: int, leak: float) -> Any:
    """Entries of a substochastic m x m matrix within the band, each row losing ``leak``."""
    rows, cols, probs = [], [], []
    for i in range(m):
        near = np.arange(max(0, i - band), min(m, i + band + 1))
        js = rng.choice(near, size=min(3, near.size), replace=False)
        p = rng.dirichlet(np.ones(js.size)) * (1.0 - leak)
        rows += [i] * js.size
        cols += js.tolist()
        probs += p.tolist()
    return np.array(rows), np.array(cols), np.array(probs), rng.random(m) * leak


@needs_kernels
@pytest.mark.parametrize("seed", range(6))
def test_band_solve_solves_the_chain(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 80))
    leak = float(rng.choice([0.5, 1e-2, 1e-5]))
    row, col, prob, b = banded_chain(rng, m, int(rng.integers(0, 6)), leak)
    kl, ku = int((row - col).max(initial=0)), int((col - row).max(initial=0))
    x = np.empty(m)
    assert kernels.band_solve(kl, ku, row, col, prob, b, np.empty(m * (kl + ku + 1)), x)
    P = np.zeros((m, m))
    np.add.at(P, (row, col), prob)
    want = np.linalg.solve(np.eye(m) - P, b)
    assert np.abs(x - want).max() <= 1e-9 * max(1.0, float(np.abs(want).max()))
    assert np.abs(x - P @ x - b).max() <= 1e-14  # the residual: rounding only
    # the wider band stored than used, and duplicate entries adding up: the same system
    half = prob / 2
    y = np.empty(m)
    work = np.full(m * (kl + ku + 3), np.nan)  # any contents
    args = (np.concatenate([row, row]), np.concatenate([col, col]), np.concatenate([half, half]))
    assert kernels.band_solve(kl + 1, ku + 1, *args, b, work, y)
    assert np.abs(y - want).max() <= 1e-9 * max(1.0, float(np.abs(want).max()))
    # what incremental._solve_chain returns, with and without the kernel
    got = incremental._solve_chain(m, row, col, prob, b)
    assert got is not None and np.abs(got - x).max() == 0.0
    with native.disabled():
        ref = incremental._solve_chain(m, row, col, prob, b)
    assert ref is not None and np.abs(ref - want).max() <= 1e-9


@needs_kernels
def test_band_solve_refuses_singular_chains_and_bad_input() -> None:
    x, work = np.empty(2), np.empty(6)
    closed = (np.array([0, 1]), np.array([1, 0]), np.array([1.0, 1.0]))  # a closed set
    assert not kernels.band_solve(1, 1, *closed, np.zeros(2), work, x)
    with pytest.raises(ValueError, match="band"):  # an entry outside the band given
        kernels.band_solve(0, 0, *closed, np.zeros(2), work, x)
    with pytest.raises(ValueError, match="outside"):
        kernels.band_solve(1, 1, np.array([0, 2]), np.array([1, 0]), closed[2], np.zeros(2),
                           work, x)  # fmt: skip
    with pytest.raises(ValueError, match="outside"):
        kernels.band_solve(1, 1, np.array([0, -1]), np.array([1, 0]), closed[2], np.zeros(2),
                           work, x)  # fmt: skip
    with pytest.raises(ValueError, match="len"):  # work too short
        kernels.band_solve(1, 1, *closed, np.zeros(2), np.empty(5), x)
    with pytest.raises(ValueError, match="len"):  # x of another length
        kernels.band_solve(1, 1, *closed, np.zeros(2), work, np.empty(3))
    with pytest.raises(ValueError, match="len"):
        kernels.band_solve(2, 1, *closed, np.zeros(2), work, x)  # kl >= m
    with pytest.raises(ValueError, match="len"):
        kernels.band_solve(-1, 1, *closed, np.zeros(2), work, x)
    with pytest.raises(ValueError, match="len"):  # prob shorter than row
        kernels.band_solve(1, 1, closed[0], closed[1], np.ones(1), np.zeros(2), work, x)
    with pytest.raises(TypeError, match="float64"):
        kernels.band_solve(1, 1, closed[0], closed[1], closed[2].astype(np.float32),
                           np.zeros(2), work, x)  # fmt: skip
    with pytest.raises(TypeError, match="writable"):
        ro = np.empty(2)
        ro.flags.writeable = False
        kernels.band_solve(1, 1, *closed, np.zeros(2), work, ro)
    with pytest.raises(TypeError, match="int32 or int64"):
        kernels.band_solve(1, 1, closed[0].astype(float), closed[1], closed[2], np.zeros(2),
                           work, x)  # fmt: skip


@needs_kernels
def test_compiled_cone_backups_are_the_layouts_floats() -> None:
    """The cone's backup and sweeps with the kernels on and off, on a random product."""
    from ltlshield.automata.translate import translate
    from ltlshield.mdp.generate import random_mdp
    from ltlshield.product import build_product

    for seed in range(4):
        mdp = random_mdp(60, 3, seed=seed, props=("bad",), label_density=0.2)
        product = build_product(translate("G !(bad & X bad)"), mdp)
        rng = np.random.default_rng(seed)
        U = np.flatnonzero(rng.random(product.n_states) < 0.5)
        rank = rng.integers(0, 5, size=U.size)
        x0 = rng.random(product.n_states)
        todo = rng.random(product.n_states) < 0.8
        compiled = incremental._Cone(product, U, rank, todo)
        with native.disabled():
            layout = incremental._Cone(product, U, rank, todo)
        assert compiled.layout is None and layout.layout is not None
        order = np.argsort(layout.states)  # the layout's states in product order: U
        assert np.array_equal(layout.states[order], U)
        want = layout.backup(layout.vector(x0))[order]
        got = compiled.backup(compiled.vector(x0))
        assert np.array_equal(got, want)
        # the held states: the same ones, in the compiled space the successors outside U
        assert np.array_equal(compiled.held[: U.size], np.zeros(U.size, dtype=bool))
        assert compiled.held.sum() <= layout.held.sum()
        for monotone in (False, True):
            a, b = compiled.vector(x0), layout.vector(x0)
            sa, sb = compiled.sweeper(), layout.sweeper()
            for _ in range(5):
                assert sa(a, monotone) == sb(b, monotone)
            assert np.array_equal(a[compiled.states], b[U])
