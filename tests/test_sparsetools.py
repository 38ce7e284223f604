"""scipy's compiled CSR kernels without importing scipy.sparse (mdp/sparsetools.py, issue 14)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("scipy")

from ltlshield.automata.translate import translate
from ltlshield.mdp.generate import pit_grid_mdp
from ltlshield.product import ProductMDP, build_product
from ltlshield.solve import rows


def _product() -> ProductMDP:
    mdp = pit_grid_mdp(70, 70, seed=3)  # > rows.SMALL product transitions
    product = build_product(translate("G !crash & G !(hazard & X hazard)"), mdp)
    assert product.n_transitions > rows.SMALL
    return product


def test_kernels_give_scipys_floats_and_arrays() -> None:
    import scipy.sparse as sp

    product = _product()
    x = np.random.default_rng(0).random(product.n_states)
    matrix = rows.transition_matrix(product)
    got = rows.matvec(product)(x)
    assert np.array_equal(got, np.asarray(matrix @ x))  # same floats, bit for bit
    hit = x > 0.7
    assert np.array_equal(rows.rows_reaching(product, hit), np.asarray(matrix @ hit) > 0)
    ptr, pred = rows.reverse_graph(product)
    csc = sp.csr_matrix(
        (np.ones(product.n_transitions, dtype=np.int8), product.succ, product.row_ptr),
        shape=matrix.shape,
    ).tocsc()
    assert np.array_equal(ptr, csc.indptr) and np.array_equal(pred, csc.indices)


def test_large_finite_horizon_synth_imports_no_scipy_sparse() -> None:
    """A product over 2^16 transitions (compiled kernels in the product build, the region,
    the sweeps and the reachability) without scipy.sparse's package import (~0.2 s), nor
    numpy.ma (which numpy 2.4's plain ``np.unique`` imports)."""
    code = textwrap.dedent(
        """
        import sys
        from ltlshield.mdp.generate import pit_grid_mdp
        from ltlshield.mdp.sparsetools import kernel
        from ltlshield.shield.rule import Rule
        from ltlshield.shield.synthesis import Synthesizer
        from ltlshield.solve.rows import SMALL
        assert kernel("csr_matvec") is not None and kernel("no_such_kernel") is None
        spec = "state hazard, crash\\nsafety s: G !crash & G !(hazard & X hazard)\\n"
        synth = Synthesizer(spec, Rule.max_risk(0.1, horizon=10))
        table = synth.run(pit_grid_mdp(70, 70, seed=3))
        assert table.stats["product_transitions"] > SMALL
        heavy = ("scipy", "numpy.ma.")
        print(sorted(m for m in sys.modules if m.startswith(heavy) or m == "numpy.ma"))
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"


def test_scipy_sparse_imports_normally_after_the_kernel_file_was_loaded() -> None:
    """The extension module loaded from its file first, then ``import scipy.sparse`` the
    ordinary way: the package and its own kernels work, and give the same floats."""
    code = textwrap.dedent(
        """
        import numpy as np
        from ltlshield.mdp.sparsetools import kernel
        matvec = kernel("csr_matvec")
        import scipy.sparse as sp
        import scipy.sparse._sparsetools as st
        a = sp.random(50, 40, density=0.2, format="csr", random_state=1)
        x = np.arange(40, dtype=np.float64)
        y = np.zeros(50)
        matvec(50, 40, a.indptr, a.indices, a.data, x, y)
        z = np.zeros(50)
        st.csr_matvec(50, 40, a.indptr, a.indices, a.data, x, z)
        assert np.array_equal(y, a @ x) and np.array_equal(z, y)
        print("ok")
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "ok"
