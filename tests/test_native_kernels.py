"""The compiled kernels (ltlshield._kernels) against numpy on the product's own arrays."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.automata.translate import translate
from ltlshield.mdp.generate import pit_grid_mdp
from ltlshield.product import build_product
from ltlshield.solve import native

_k = native.kernels()
pytestmark = pytest.mark.skipif(_k is None, reason="compiled kernels not built")


def _reference(product, order, x):
    """Jacobi max backup of the states ``order`` with numpy."""
    n_a = product.n_actions
    rows = np.repeat(np.arange(product.n_states * n_a), np.diff(product.row_ptr))
    q = np.bincount(rows, product.prob * x[product.succ], minlength=product.n_states * n_a)
    return q.reshape(-1, n_a).max(axis=1)[order]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_max_backup_matches_numpy(seed):
    product = build_product(translate("G !crash"), pit_grid_mdp(9, 7, seed=seed))
    rng = np.random.default_rng(seed)
    x = rng.random(product.n_states)
    order = rng.permutation(product.n_states)
    out = np.empty(order.size)
    top = _k.max_backup(order, product.row_ptr, product.succ, product.prob, product.n_actions,
                        x, out)  # fmt: skip
    want = _reference(product, order, x)
    np.testing.assert_allclose(out, want, rtol=0, atol=1e-15)
    assert top == pytest.approx(float((want - x[order]).max()), abs=1e-15)
    # in place: a Gauss-Seidel sweep; each state sees the values updated before it
    y = x.copy()
    _k.max_backup(order, product.row_ptr, product.succ, product.prob, product.n_actions, y)
    z = x.copy()
    for p in order.tolist():
        z[p] = max(z[p], _reference(product, np.array([p]), z)[0])
    np.testing.assert_allclose(y, z, rtol=0, atol=1e-15)


def test_max_backup_rejects_bad_input():
    product = build_product(translate("G !crash"), pit_grid_mdp(4, 4))
    x = np.zeros(product.n_states)
    args = (product.row_ptr, product.succ, product.prob, product.n_actions)
    with pytest.raises(ValueError, match="out of range"):
        _k.max_backup(np.array([product.n_states]), *args, x)
    with pytest.raises(TypeError, match="float64"):
        _k.max_backup(np.array([0]), *args, x.astype(np.float32))
    with pytest.raises(TypeError, match="writable"):
        x.flags.writeable = False
        _k.max_backup(np.array([0]), *args, x)
    bad = product.succ.copy()
    bad[0] = product.n_states + 5
    with pytest.raises(ValueError, match="out of range"):
        _k.max_backup(np.arange(product.n_states), product.row_ptr, bad, product.prob,
                      product.n_actions, np.zeros(product.n_states))  # fmt: skip
    with pytest.raises(ValueError, match="row_ptr"):
        _k.max_backup(np.array([0]), product.row_ptr[:-1], *args[1:], np.zeros(product.n_states))


def test_disabled_turns_kernels_off():
    with native.disabled():
        assert native.kernels() is None
    assert native.kernels() is _k
