"""The built-in Grid-world on the same ``Adapter`` interface as FrozenLake and MiniGrid.

States are the cells ``"x,y"`` (``info["state"]``) of the map abstraction
(``envs.abstraction``: a move may enter a wall cell or leave the grid, to ``outside``, which
the spec's ``G !wall & G !outside`` forbids); labels ``wall``, ``bomb``, ``outside`` and the goal
colours. The nominal prior: moves succeed. The true model: a move fails (the agent stays) with
its cell's probability. Pooled counts: the outcome class of a move is the failure *region* of
its cell (``cyan``, ``purple``, or ``"default"`` for the rest), with effects ``moved`` and
``stayed``; ``stay`` and the absorbing wall/outside rows are learned alone.

Examples
--------
>>> from ltlshield.envs.gridmap import load_map
>>> from ltlshield.envs.gridworld import default_map_path
>>> grid = gridworld_adapter(load_map(default_map_path("gridworld-fig2.map")))
>>> grid.prior("1,3", "down"), grid.true_model("1,3", "down")
({'1,4': 1.0}, {'1,4': 0.6, '1,3': 0.4})
>>> grid.outcome_class("1,3", "down"), grid.outcome_class("4,4", "down")
('cyan', None)
"""

from __future__ import annotations

from typing import Any

from ltlshield.envs.abstraction import ACTIONS, OUTSIDE, labels, state_names, transitions
from ltlshield.envs.adapter import Adapter
from ltlshield.envs.gridmap import GridMap, cell_name

__all__ = ["gridworld_adapter"]

SPEC = (
    "state bomb, wall, outside\n"
    "action right, down, left, up, stay\n"
    "define on_bomb3 = bomb & X bomb & X X bomb\n"
    "safety walls: G !wall & G !outside\n"
    "safety bombs: G !on_bomb3\n"
)


def gridworld_adapter(gmap: GridMap) -> Adapter:
    """The ``Adapter`` of ``GridWorld(gmap)`` (see the module docstring)."""
    label_of = {s: frozenset(v) for s, v in labels(gmap).items()}
    nominal: dict[tuple[str, str], dict[str, float]] = {}
    true: dict[tuple[str, str], dict[str, float]] = {}
    for table, model in ((nominal, "nominal"), (true, "true")):
        for s, a, s2, p in transitions(gmap, model):  # type: ignore[arg-type]
            row = table.setdefault((s, a), {})
            row[s2] = row.get(s2, 0.0) + p
    region = {cell_name(c): r.name for r in gmap.regions for c in r.cells}
    absorbing = {cell_name(c) for c in gmap.walls} | {OUTSIDE}

    def outcome_class(s: Any, a: str) -> str | None:
        s = str(s)
        if a == "stay" or s in absorbing:
            return None
        return region.get(s, "default")

    def outcomes(s: Any, a: str) -> dict[str, str]:
        (moved,) = nominal[(str(s), a)]
        return {"moved": moved, "stayed": str(s)} if moved != str(s) else {"stayed": moved}

    return Adapter(
        name=gmap.name,
        actions=ACTIONS,
        state_fn=lambda obs, info: info["state"],
        labels=lambda s: label_of.get(str(s), frozenset()),
        spec=SPEC,
        unsafe=frozenset({"wall", "outside"}),
        prior=lambda s, a: dict(nominal[(str(s), a)]),
        true_model=lambda s, a: dict(true[(str(s), a)]),
        outcome_class=outcome_class,
        outcomes=outcomes,
        states=state_names(gmap),
        initial=cell_name(gmap.start),
    )
