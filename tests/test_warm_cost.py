"""What a warm online re-synthesis costs: the row mat-vec of solve/warm.py gives scipy's floats
with numpy alone on small products (so the first warm re-synthesis of a small model does not
pay a tenth of a second importing scipy), and the warm path still equals a full solve."""

from __future__ import annotations

import numpy as np
import pytest
from test_product_build import action_monitor, bomb_monitor

import ltlshield.solve.rows as rows_mod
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
