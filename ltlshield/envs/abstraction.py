"""The MDP abstraction of a grid map: the states, labels and transitions a shield reasons about.

States are the cells ``"x,y"`` (row-major, walls included and labelled ``wall``) plus
``"outside"``. Unlike the environment, the abstraction lets a move *enter* a wall cell or leave
the grid (to ``outside``), so the spec's ``G !wall & G !outside`` is what blocks such moves.
Wall cells and ``outside`` are absorbing (every action loops); they are never left anyway,
since any action taken there violates the spec.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING, Any, Literal

from ltlshield.envs.gridmap import Cell, GridMap, cell_name

if TYPE_CHECKING:
    from ltlshield.mdp.counts import Counts
    from ltlshield.mdp.model import MDP

ACTIONS = ("right", "down", "left", "up", "stay")
MOVES: tuple[tuple[int, int], ...] = ((1, 0), (0, 1), (-1, 0), (0, -1), (0, 0))
OUTSIDE = "outside"
Model = Literal["nominal", "true"]


def state_names(gmap: GridMap) -> tuple[str, ...]:
    """All abstract states: cells row-major (index ``y * width + x``), then ``outside``."""
    cells = (cell_name(gmap.cell_of(i)) for i in range(gmap.n_cells))
    return (*cells, OUTSIDE)


def labels(gmap: GridMap, *, goal_labels: bool = True) -> dict[str, list[str]]:
    """State labels: ``wall``, ``bomb``, ``outside`` and (optionally) the goal colour."""
    out: dict[str, list[str]] = {cell_name(c): ["wall"] for c in sorted(gmap.walls)}
    for c in sorted(gmap.bombs):
        out[cell_name(c)] = ["bomb"]
    if goal_labels:
        for colour, cells in gmap.goals:
            for c in sorted(cells):
                out.setdefault(cell_name(c), []).append(colour)
    out[OUTSIDE] = [OUTSIDE]
    return out


def target(gmap: GridMap, cell: Cell, action: int) -> str:
    """The abstract state a successful move reaches: a cell (maybe a wall) or ``outside``."""
    dx, dy = MOVES[action]
    nxt = (cell[0] + dx, cell[1] + dy)
    return cell_name(nxt) if gmap.in_bounds(nxt) else OUTSIDE


def transitions(gmap: GridMap, model: Model = "nominal") -> Iterator[tuple[str, str, str, float]]:
    """``(s, a, s', p)`` of the abstraction: ``nominal`` moves succeed; ``true`` moves fail
    (the agent stays) with the cell's failure probability."""
    for i in range(gmap.n_cells):
        cell = gmap.cell_of(i)
        s = cell_name(cell)
        absorbing = cell in gmap.walls
        fail = 0.0 if model == "nominal" else gmap.fail_of(cell)
        for a, name in enumerate(ACTIONS):
            dest = s if absorbing else target(gmap, cell, a)
            if dest == s or fail == 0.0:
                yield s, name, dest, 1.0
            else:
                yield s, name, dest, 1.0 - fail
                yield s, name, s, fail
    for name in ACTIONS:
        yield OUTSIDE, name, OUTSIDE, 1.0


def nominal_counts(gmap: GridMap, *, weight: int = 1, goal_labels: bool = True) -> Counts:
    """The nominal model as counts: ``weight`` per deterministic transition (``export-mdp``)."""
    return _counts(gmap, goal_labels, _nominal_items(gmap, weight))


def nominal_prior(gmap: GridMap, *, weight: float = 1.0, goal_labels: bool = True) -> Counts:
    """The nominal model as *prior pseudo-counts* with no observations (OnlineShield's start)."""
    return _counts(gmap, goal_labels, (), prior=_nominal_items(gmap, weight))


def _nominal_items(gmap: GridMap, weight: Any) -> Iterator[tuple[str, str, str, Any]]:
    return ((s, a, s2, weight) for s, a, s2, _ in transitions(gmap, "nominal"))


def _counts(
    gmap: GridMap,
    goal_labels: bool,
    counts: Iterable[tuple[str, str, str, Any]],
    prior: Iterable[tuple[str, str, str, float]] | None = None,
) -> Counts:
    """``counts_from_transitions`` over the map's states, actions, start and labels."""
    from ltlshield.mdp.counts import counts_from_transitions

    return counts_from_transitions(
        state_names(gmap),
        ACTIONS,
        cell_name(gmap.start),
        labels(gmap, goal_labels=goal_labels),
        counts,
        prior=prior,
        source=gmap.source,
    )


def true_counts(gmap: GridMap, *, scale: int = 100, goal_labels: bool = True) -> Counts:
    """The true model as integer counts (``scale`` samples per row, rounded exactly when the
    failure probabilities have at most log10(scale) decimals)."""
    items = ((s, a, s2, round(p * scale)) for s, a, s2, p in transitions(gmap, "true"))
    return _counts(gmap, goal_labels, items)


def map_mdp(gmap: GridMap, model: Model = "nominal", *, goal_labels: bool = True) -> MDP:
    """The abstraction as an MDP with exact probabilities (the oracle uses ``model='true'``)."""
    from ltlshield.mdp.estimate import mdp_from_transitions

    return mdp_from_transitions(
        state_names(gmap),
        ACTIONS,
        cell_name(gmap.start),
        labels(gmap, goal_labels=goal_labels),
        transitions(gmap, model),
        source=gmap.source,
    )
