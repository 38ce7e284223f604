"""Per-action risks of stepping onto each bomb, read off the oracle and offline shields.

This is how the default risk bound is justified: it must lie between the risks of the two
routes' bomb steps (DESIGN.md: (1 - p_c) * p^2 for a move that itself fails with p_c).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ltlshield.envs.abstraction import ACTIONS, MOVES
from ltlshield.envs.gridmap import GridMap, cell_name
from ltlshield.experiments.config import TrainConfig
from ltlshield.experiments.report import BombRisk

if TYPE_CHECKING:  # the shield stack is imported on first use
    from ltlshield.shield.inputs import SpecLike


def bomb_risks(gmap: GridMap, spec: SpecLike | Path, cfg: TrainConfig) -> list[BombRisk]:
    """For every bomb and every free neighbour: 1 - value of the move onto the bomb."""
    from ltlshield.experiments.train import build_shield

    if isinstance(spec, str | Path):
        from ltlshield.logic.parser import load_spec_or_formula

        spec = load_spec_or_formula(str(spec))
    true_shield = build_shield("oracle", gmap, spec, cfg)
    nominal_shield = build_shield("offline", gmap, spec, cfg)
    assert true_shield is not None and nominal_shield is not None  # kinds with a shield
    q0 = true_shield.automaton.initial
    out = []
    for bomb in sorted(gmap.bombs, key=lambda c: (c[1], c[0])):
        for a, (dx, dy) in enumerate(MOVES[:4]):
            cell = (bomb[0] - dx, bomb[1] - dy)
            if not gmap.in_bounds(cell) or cell in gmap.walls or cell in gmap.bombs:
                continue
            name = cell_name(cell)
            out.append(
                BombRisk(
                    region=gmap.region_of(bomb) or "-",
                    cell=name,
                    action=ACTIONS[a],
                    bomb=cell_name(bomb),
                    risk_true=1.0 - true_shield.values_in(name, q0)[ACTIONS[a]],
                    risk_nominal=1.0 - nominal_shield.values_in(name, q0)[ACTIONS[a]],
                )
            )
    return out
