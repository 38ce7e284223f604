"""What a warm online re-synthesis costs: the row mat-vec of solve/warm.py gives scipy's floats
with numpy alone on small products (so the first warm re-synthesis of a small model does not
pay a tenth of a second importing scipy), and the warm path still equals a full solve."""

from __future__ import annotations

import numpy as np
import pytest
from test_product_build import action_monitor, bomb_monitor

import ltlshield.solve.rows as rows_mod
from ltlshield.mdp.counts import Counts
from ltlshield.mdp.generate import random_mdp
from ltlshield.product import ProductMDP, build_product
from ltlshield.solve.rows import rows_matvec, transition_matrix


def products() -> list[ProductMDP]:
    out = []
    for seed in range(5):
        mdp = random_mdp(30, 3, seed=seed, label_density=0.35, unknown=0.1 * (seed % 2))
        out.append(build_product((action_monitor, bomb_monitor)[seed % 2](), mdp))
    return out


def test_rows_matvec_gives_scipys_floats(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    for p in products():
        n_rows = p.n_states * p.n_actions
        rows = np.sort(rng.choice(n_rows, size=max(1, n_rows // 3), replace=False))
        rows = rows.astype(np.int64)
        values = rng.random(p.n_states)
        assert rows_mod.is_small(p)
        small = rows_matvec(p)(rows)(values)
        reference = np.asarray(transition_matrix(p)[rows].dot(values))
        assert small.shape == (rows.size,)
        np.testing.assert_array_equal(small.view(np.int64), reference.view(np.int64))
        monkeypatch.setattr(rows_mod, "SMALL", -1)
        big = rows_matvec(p)(rows)(values)
        monkeypatch.setattr(rows_mod, "SMALL", 1 << 16)
        np.testing.assert_array_equal(big.view(np.int64), reference.view(np.int64))
        empty = rows_matvec(p)(np.zeros(0, dtype=np.int64))(values)
        assert empty.shape == (0,)


def test_warm_online_resynthesis_of_a_small_model_imports_no_scipy() -> None:
    """An OnlineShield on the Fig. 2 grid world re-synthesizes warm (the H-cone path) without
    importing scipy; the cold first table did not import it either."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    code = (
        "import sys\n"
        "from ltlshield.envs.gridmap import load_map\n"
        "from ltlshield.experiments.config import TrainConfig\n"
        "from ltlshield.experiments.train import train\n"
        "from ltlshield.logic.parser import load_spec_or_formula\n"
        f"gmap = load_map({str(root / 'specs/gridworld-fig2.map')!r})\n"
        f"spec = load_spec_or_formula({str(root / 'specs/gridworld.ltl')!r})\n"
        "r = train(gmap, spec, TrainConfig(shield='online', steps=400, seed=0))\n"
        "assert any(e['warm'] for e in r.resynthesis_log), r.resynthesis_log\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'scipy')\n"
        "assert not bad, bad[:5]\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, cwd=root)


def counts_of(weights: dict[tuple[str, str, str], int]) -> Counts:
    from ltlshield.mdp.counts import counts_from_transitions

    states = ["a", "b", "c", "hole"]
    labels = {"hole": ["hot"]}
    return counts_from_transitions(
        states, ["go", "stay"], "a", labels, [(s, a, t, n) for (s, a, t), n in weights.items()]
    )


BASE = {
    ("a", "go", "b"): 5, ("a", "go", "hole"): 1, ("a", "stay", "a"): 3,
    ("b", "go", "c"): 4, ("b", "go", "hole"): 2, ("b", "stay", "b"): 2,
    ("c", "go", "a"): 3, ("c", "stay", "c"): 1, ("hole", "go", "a"): 1,
    ("hole", "stay", "hole"): 1,
}  # fmt: skip


def same_solve(warm: object, cold: object) -> None:
    from ltlshield.shield.synthesis import solver_state

    w, c = solver_state(warm), solver_state(cold)  # type: ignore[arg-type]
    assert w is not None and c is not None
    for name in ("s_of", "q_of", "next_q", "known", "row_ptr", "succ", "prob"):
        np.testing.assert_array_equal(getattr(w.product, name), getattr(c.product, name))
    np.testing.assert_array_equal(w.almost_sure, c.almost_sure)
    np.testing.assert_array_equal(w.V.view(np.int64), c.V.view(np.int64))
    np.testing.assert_array_equal(w.Q.view(np.int64), c.Q.view(np.int64))
    a, b = warm.to_dict(), cold.to_dict()  # type: ignore[attr-defined]
    sa, sb = a.pop("stats"), b.pop("stats")
    assert a == b
    for key in ("timings", "warm_start", "solver_iterations"):  # a warm solve runs all H
        sa.pop(key), sb.pop(key)
    assert sa == sb  # shielded_reachable_states etc. (reused or not)


@pytest.mark.parametrize("horizon", [3, None])
def test_counts_that_only_move_probabilities_reuse_the_product(horizon: int | None) -> None:
    """Same graph: the warm run reuses the previous product's arrays (only ``prob`` is new)
    and gives what a fresh synthesis gives; a new successor builds the product again."""
    from ltlshield.shield.rule import Rule
    from ltlshield.shield.synthesis import Synthesizer, solver_state

    rule = Rule.max_risk(0.2, horizon=horizon)
    synth = Synthesizer("G !(hot & X hot)", rule)
    first = synth.run(counts_of(BASE))
    more = dict(BASE)
    more[("a", "go", "hole")] += 3  # same successors, new probabilities
    second = synth.run(more_counts := counts_of(more), changed_rows=[0])
    p1, p2 = solver_state(first).product, solver_state(second).product  # type: ignore[union-attr]
    assert p2 is not p1 and p2.succ is p1.succ and p2.row_ptr is p1.row_ptr
    assert not np.array_equal(p2.prob, p1.prob)
    same_solve(second, Synthesizer("G !(hot & X hot)", rule).run(more_counts, warm=False))
    more[("c", "stay", "hole")] = 1  # a new successor: a new graph
    third = synth.run(new_counts := counts_of(more))
    p3 = solver_state(third).product  # type: ignore[union-attr]
    assert p3.succ is not p2.succ and p3.n_transitions == p2.n_transitions + 1
    same_solve(third, Synthesizer("G !(hot & X hot)", rule).run(new_counts, warm=False))
    fourth = synth.run(new_counts, warm=False)  # warm=False never reuses
    assert solver_state(fourth).product.succ is not p3.succ  # type: ignore[union-attr]
    fifth = synth.run(new_counts)  # same graph, same allowed actions: same reachable set
    s4, s5 = solver_state(fourth), solver_state(fifth)
    assert s4 is not None and s5 is not None and s5.shielded is s4.shielded
    same_solve(fifth, fourth)


def test_action_props_changed_in_place_rebuild_the_product() -> None:
    from ltlshield.shield.rule import Rule
    from ltlshield.shield.synthesis import Synthesizer, solver_state

    rule = Rule.max_risk(0.2, horizon=3)
    props = {"go": frozenset({"go"}), "stay": frozenset({"stay"})}
    synth = Synthesizer("G !(hot & X hot)", rule, action_props=props)
    first = synth.run(counts := counts_of(BASE))
    props["stay"] = frozenset({"stay", "hot"})  # staying now reads "hot": other letters
    second = synth.run(counts)
    s1, s2 = solver_state(first), solver_state(second)
    assert s1 is not None and s2 is not None and s2.product is not None
    assert s1.product is not None and s2.product.succ is not s1.product.succ
    fresh = Synthesizer("G !(hot & X hot)", rule, action_props=dict(props)).run(counts)
    same_solve(second, fresh)
