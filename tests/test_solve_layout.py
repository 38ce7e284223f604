"""The solver layout (solve/layout.py): chunked sweeps against plain mat-vecs and the value."""

from __future__ import annotations

import numpy as np
import pytest
from test_product_build import action_monitor, bomb_monitor

import ltlshield.solve.layout as layout_mod
from ltlshield.automata.safety import Edge, SafetyAutomaton
from ltlshield.mdp.generate import pit_grid_mdp, random_mdp
from ltlshield.product import ProductMDP, build_product
from ltlshield.solve import almost_sure_region, positive_region, safety_values
from ltlshield.solve.layout import Iterator, layers_from, make_layout
from ltlshield.solve.rows import reverse_graph
from ltlshield.solve.values import max_over_actions, q_backup


def pit_monitor() -> SafetyAutomaton:
    """G !crash & G !(hazard & X hazard & X X hazard) (as in benchmarks/bench_solver.py)."""
    free, haz = ((0, False), (1, False)), ((0, True), (1, False))
    edges = (
        Edge(0, (free,), 0), Edge(0, (haz,), 1), Edge(1, (free,), 0),
        Edge(1, (haz,), 2), Edge(2, (free,), 0),
    )  # fmt: skip
    return SafetyAutomaton(("hazard", "crash"), 3, 0, edges)


@pytest.fixture
def small_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Chunks of a few states, so small models have many chunks (and skipping kicks in)."""
    monkeypatch.setattr(layout_mod, "MIN_CHUNK", 3)
    monkeypatch.setattr(layout_mod, "MAX_CHUNKS", 1000)


def products() -> list[ProductMDP]:
    out = []
    for seed in range(6):
        mdp = random_mdp(40, 3, seed=seed, label_density=0.35, unknown=0.05 * (seed % 3))
        out.append(build_product((action_monitor, bomb_monitor)[seed % 2](), mdp))
    out.append(build_product(pit_monitor(), pit_grid_mdp(9, 7, seed=3, hazard_density=0.2)))
    return out


def reference_values(prod: ProductMDP, horizon: int | None) -> np.ndarray:
    """DESIGN.md's recursion by plain mat-vecs (unbounded: 6000 sweeps from above)."""
    alive = prod.enabled.reshape(prod.n_states, prod.n_actions).any(axis=1)
    v = alive.astype(np.float64)
    full = q_backup(prod, False)
    for _ in range(6000 if horizon is None else horizon):
        v = max_over_actions(full(v), prod.n_actions)
    return v


def plain_iterates(prod: ProductMDP, todo: np.ndarray, x: np.ndarray, k: int) -> list[np.ndarray]:
    full = q_backup(prod, False)
    keep = np.ones(prod.n_states, dtype=bool)
    keep[todo] = False
    out = []
    for _ in range(k):
        new = max_over_actions(full(x), prod.n_actions)
        new[keep] = x[keep]
        x = new
        out.append(x)
    return out


@pytest.mark.usefixtures("small_chunks")
@pytest.mark.parametrize("ranked", [False, True])
def test_jacobi_sweeps_are_bit_identical_to_plain_mat_vecs(ranked: bool) -> None:
    for prod in products():
        rev = reverse_graph(prod)
        region = almost_sure_region(prod, rev)
        alive = prod.enabled.reshape(prod.n_states, prod.n_actions).any(axis=1)
        todo = np.flatnonzero(alive & ~region)
        lay = make_layout(prod, todo, layers_from(prod, region, rev) if ranked else None)
        assert lay.n_chunks > 1 or todo.size < 6
        it = Iterator(lay)
        v0 = alive.astype(np.float64)
        x = lay.to_internal(v0)
        for want in plain_iterates(prod, todo, v0, 30):
            x = it.jacobi(x)
            np.testing.assert_array_equal(lay.to_product(x).view(np.int64), want.view(np.int64))


@pytest.mark.usefixtures("small_chunks")
def test_gauss_seidel_from_below_stays_below_and_reaches_the_value() -> None:
    for prod in products():
        rev = reverse_graph(prod)
        region = almost_sure_region(prod, rev)
        layers = layers_from(prod, region, rev)
        np.testing.assert_array_equal(layers >= 0, positive_region(prod, region, rev))
        todo = np.flatnonzero((layers >= 0) & ~region)
        if not todo.size:
            continue
        value = reference_values(prod, None)
        lay = make_layout(prod, todo, layers)
        it = Iterator(lay)
        x = lay.to_internal(region.astype(np.float64))
        previous = x.copy()
        for _ in range(3000):
            delta = it.gauss_seidel(x, monotone=True)
            assert (x >= previous).all()  # monotone from below
            assert (lay.to_product(x) <= value + 1e-12).all()  # below the value
            previous = x.copy()
            if delta == 0.0:
                break
        np.testing.assert_allclose(lay.to_product(x), value, atol=1e-9)


@pytest.mark.usefixtures("small_chunks")
def test_unbounded_and_finite_values_with_many_chunks() -> None:
    """The whole solver with chunk skipping forced on: same values as the reference."""
    for prod in products():
        np.testing.assert_allclose(
            safety_values(prod, None).V, reference_values(prod, None), atol=1e-9
        )
        for h in (1, 2, 7):
            np.testing.assert_allclose(
                safety_values(prod, h).V, reference_values(prod, h), atol=1e-12
            )


def test_many_chunks_change_no_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    prod = build_product(pit_monitor(), pit_grid_mdp(20, 20, seed=5))
    one = [safety_values(prod, h) for h in (3, 40)]
    monkeypatch.setattr(layout_mod, "MIN_CHUNK", 7)
    monkeypatch.setattr(layout_mod, "MAX_CHUNKS", 500)
    many = [safety_values(prod, h) for h in (3, 40)]
    for a, b in zip(one, many, strict=True):
        np.testing.assert_array_equal(a.V, b.V)
        np.testing.assert_array_equal(a.Q, b.Q)


def test_pit_grid_is_hard() -> None:
    """Rows sum to 1, shelters' stay is deterministic, and graph analysis decides little."""
    mdp = pit_grid_mdp(30, 30, seed=2)
    known = np.flatnonzero(mdp.known)
    sums = np.add.reduceat(mdp.prob, mdp.row_ptr[known])
    np.testing.assert_allclose(sums, 1.0, atol=1e-12)
    assert mdp.known.all()
    prod = build_product(pit_monitor(), mdp)
    v = safety_values(prod, None).V
    inner = (v > 1e-9) & (v < 1 - 1e-9)
    assert inner.mean() > 0.9
    with pytest.raises(ValueError):
        pit_grid_mdp(3, 3, slip=0.5, crash=0.1)


def test_numpy_and_scipy_paths_agree_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    """Small products use numpy only (no scipy import); the floats are scipy's."""
    import ltlshield.solve.rows as rows_mod

    prods = products()
    small = [(safety_values(p, 6), safety_values(p, None), reverse_graph(p)) for p in prods]
    monkeypatch.setattr(rows_mod, "SMALL", -1)
    monkeypatch.setattr(layout_mod, "SMALL", -1)
    for p, (h6, unb, rev) in zip(prods, small, strict=True):
        big_rev = reverse_graph(p)
        np.testing.assert_array_equal(rev[0], big_rev[0])
        np.testing.assert_array_equal(rev[1], big_rev[1])
        for a, b in ((h6, safety_values(p, 6)), (unb, safety_values(p, None))):
            np.testing.assert_array_equal(a.V.view(np.int64), b.V.view(np.int64))
            np.testing.assert_array_equal(a.Q.view(np.int64), b.Q.view(np.int64))


def test_cold_synth_of_a_small_model_imports_no_scipy(tmp_path: object) -> None:
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    out = Path(str(tmp_path)) / "shield.json"
    code = (
        "import sys; from ltlshield.cli import main\n"
        "try:\n"
        f"    main(['synth', {str(root / 'specs/gridworld.ltl')!r}, '--mdp',"
        f" {str(root / 'specs/gridworld.counts.json')!r}, '-o', {str(out)!r}])\n"
        "except SystemExit as e:\n"
        "    assert not e.code, e.code\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'networkx'))\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, cwd=root)
    assert out.exists()
