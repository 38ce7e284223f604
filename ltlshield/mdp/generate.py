"""Synthetic MDPs for tests and benchmarks: random models and slippery grids with hazards.

Both generators are vectorized (no Python loop over states), so a grid with 10^6 cells is
built in about a second.
"""

from __future__ import annotations

import numpy as np

from ltlshield.mdp.csr import canonical_coo, row_pointer
from ltlshield.mdp.model import MDP

GRID_ACTIONS = ("right", "down", "left", "up", "stay")


def _from_coo(
    states: tuple[str, ...],
    actions: tuple[str, ...],
    label_sets: tuple[frozenset[str], ...],
    label_of: np.ndarray,
    row: np.ndarray,
    succ: np.ndarray,
    prob: np.ndarray,
) -> MDP:
    n_rows = len(states) * len(actions)
    row, succ32, prob = canonical_coo(row, succ, prob, len(states), np.float64)
    total = np.bincount(row, weights=prob, minlength=n_rows)
    return MDP(
        states=states,
        actions=actions,
        initial=0,
        label_sets=label_sets,
        label_of=label_of.astype(np.int32),
        row_ptr=row_pointer(row, n_rows),
        succ=succ32,
        prob=prob / total[row],
        known=total > 0,
    )


def random_mdp(
    n_states: int,
    n_actions: int,
    *,
    seed: int = 0,
    max_succ: int = 3,
    props: tuple[str, ...] = ("p", "r"),
    label_density: float = 0.3,
    unknown: float = 0.0,
) -> MDP:
    """A seeded random MDP for tests and benchmarks: up to ``max_succ`` successors per row, state
    labels drawn from ``props`` with ``label_density``, and a fraction ``unknown`` of rows left
    without data.

    Examples
    --------
    >>> mdp = random_mdp(50, 3, seed=1)
    >>> mdp.n_states, mdp.n_actions, bool(mdp.known.all())
    (50, 3, True)
    >>> random_mdp(50, 3, seed=1).prob.tolist() == mdp.prob.tolist()
    True
    """
    rng = np.random.default_rng(seed)
    n_rows = n_states * n_actions
    k = rng.integers(1, max_succ + 1, size=n_rows)
    known = rng.random(n_rows) >= unknown
    k = np.where(known, k, 0)
    row = np.repeat(np.arange(n_rows, dtype=np.int64), k)
    succ = rng.integers(0, n_states, size=row.size)
    weight = rng.integers(1, 10, size=row.size).astype(np.float64)
    bits = rng.random((n_states, len(props))) < label_density
    codes = bits.astype(np.int64) @ (1 << np.arange(len(props), dtype=np.int64))
    label_sets = tuple(
        frozenset(p for i, p in enumerate(props) if c >> i & 1) for c in range(1 << len(props))
    )
    return _from_coo(
        tuple(f"s{i}" for i in range(n_states)),
        tuple(f"a{i}" for i in range(n_actions)),
        label_sets, codes, row, succ, weight,
    )  # fmt: skip


_DX = np.array([1, 0, -1, 0, 0])  # right, down, left, up, stay
_DY = np.array([0, 1, 0, -1, 0])


def _hazards_and_shelters(
    rng: np.random.Generator, n_cells: int, hazard_density: float, shelter_density: float
) -> tuple[np.ndarray, np.ndarray]:
    """Random hazard and shelter cells (disjoint; the corner cell 0 is neither)."""
    draw = rng.random(n_cells)
    hazard = draw < hazard_density
    shelter = (draw >= hazard_density) & (draw < hazard_density + shelter_density)
    hazard[0] = shelter[0] = False
    return hazard, shelter


def _moved(cell: np.ndarray, d: np.ndarray, width: int, height: int) -> np.ndarray:
    """The cell reached from each ``cell`` (rows) in direction ``d`` (columns); off-grid moves
    stay at the border."""
    x, y = cell % width, cell // width
    tx = np.clip(x[:, None] + _DX[d], 0, width - 1)
    ty = np.clip(y[:, None] + _DY[d], 0, height - 1)
    return ty * width + tx


def grid_mdp(
    width: int,
    height: int,
    *,
    slip: float = 0.1,
    crash: float = 0.001,
    hazard_density: float = 0.03,
    shelter_density: float = 0.02,
    seed: int = 0,
) -> MDP:
    """A slippery grid with a small per-step crash probability.

    Each of the 5 actions reaches its target cell with probability 1 - slip - crash, slips to
    a lateral cell (clockwise of the direction; for ``stay`` a random neighbour) with
    probability ``slip``, and crashes into the absorbing state
    ``crash`` (the last state, labelled ``crash``) with probability ``crash``; moves off the
    grid stay in place. In shelter cells ``stay`` is deterministic and crash-free (so the
    almost-sure region is not empty); hazard cells are labelled ``hazard``. About 15
    transitions per state; state 0 is the corner (0, 0), a plain cell.

    Examples
    --------
    >>> mdp = grid_mdp(3, 3)
    >>> mdp.n_states, mdp.actions, sorted(mdp.label(mdp.n_states - 1))
    (10, ('right', 'down', 'left', 'up', 'stay'), ['crash'])
    """
    rng = np.random.default_rng(seed)
    n_cells = width * height
    cell = np.arange(n_cells, dtype=np.int64)
    hazard, shelter = _hazards_and_shelters(rng, n_cells, hazard_density, shelter_density)
    lateral = np.array([3, 0, 1, 2])  # clockwise of right, down, left, up

    def target_of(d: np.ndarray) -> np.ndarray:  # d: direction per (cell, action)
        return _moved(cell, d, width, height)

    def target(d: np.ndarray) -> np.ndarray:
        return target_of(np.broadcast_to(d, (n_cells, d.size)))

    crash_state = n_cells
    n_a = len(GRID_ACTIONS)
    rows = cell[:, None] * n_a + np.arange(n_a)
    stay_safe = np.zeros(rows.shape, dtype=bool)
    stay_safe[:, n_a - 1] = shelter
    main = np.where(stay_safe, 1.0, 1.0 - slip - crash)
    side = np.where(stay_safe, 0.0, slip)
    side_dir = np.broadcast_to(np.concatenate([lateral, [0]]), rows.shape).copy()
    side_dir[:, n_a - 1] = rng.integers(0, 4, size=n_cells)
    p_crash = np.where(stay_safe, 0.0, crash)
    crash_rows = crash_state * n_a + np.arange(n_a)
    row = np.concatenate([rows.ravel()] * 3 + [crash_rows])
    succ = np.concatenate(
        [
            target(np.arange(n_a)).ravel(),
            target_of(side_dir).ravel(),
            np.full(rows.size, crash_state),
            np.full(n_a, crash_state),
        ]
    )
    prob = np.concatenate([main.ravel(), side.ravel(), p_crash.ravel(), np.ones(n_a)])
    label_of = np.concatenate([hazard.astype(np.int64), [2]])
    names = (*tuple(f"{i % width},{i // width}" for i in range(n_cells)), "crash")
    label_sets: tuple[frozenset[str], ...] = (
        frozenset(),
        frozenset({"hazard"}),
        frozenset({"crash"}),
    )
    return _from_coo(names, GRID_ACTIONS, label_sets, label_of, row, succ, prob)


def pit_grid_mdp(
    width: int,
    height: int,
    *,
    slip: float = 0.1,
    crash: float = 0.01,
    hazard_density: float = 0.02,
    shelter_density: float = 0.02,
    seed: int = 0,
) -> MDP:
    """A hard slippery grid: safety values strictly between 0 and 1 almost everywhere.

    Independent of ``grid_mdp``: a move (right, down, left, up) reaches its target cell with
    probability 1 - 2 slip - crash, slips to *each* of the two side cells (perpendicular to
    the move) with probability ``slip``, and falls into the absorbing pit (the last state,
    labelled ``crash``) with probability ``crash``; ``stay`` keeps the cell with probability
    1 - crash. Moves off the grid stay in place. Every move of every cell can crash, except
    ``stay`` in a shelter (deterministic), so a state is safe forever only in a shelter and
    everywhere else its value is the chance of reaching one without crashing (about
    0.99^distance): graph analysis decides almost nothing. Hazard cells are labelled
    ``hazard``. About 19 transitions per cell; state 0, the corner (0, 0), is a plain cell.
    """
    if not 0.0 <= crash < 1.0 or not slip >= 0.0 or 2.0 * slip + crash > 1.0:
        raise ValueError("need 0 <= crash < 1, slip >= 0 and 2 * slip + crash <= 1")
    rng = np.random.default_rng(seed)
    n_cells = width * height
    cell = np.arange(n_cells, dtype=np.int64)
    hazard, shelter = _hazards_and_shelters(rng, n_cells, hazard_density, shelter_density)
    n_a = len(GRID_ACTIONS)

    def target(d: np.ndarray) -> np.ndarray:  # d: one direction per action column
        return _moved(cell, d, width, height).ravel()

    moves = np.arange(n_a)
    side_a = np.array([1, 0, 1, 0, 4])  # right/left slip down and up, down/up slip right/left
    side_b = np.array([3, 2, 3, 2, 4])
    is_move = moves < n_a - 1
    safe_stay = np.zeros((n_cells, n_a), dtype=bool)
    safe_stay[:, n_a - 1] = shelter
    p_main = np.where(safe_stay, 1.0, np.where(is_move, 1.0 - 2.0 * slip - crash, 1.0 - crash))
    p_side = np.where(is_move & ~safe_stay, slip, 0.0)
    p_crash = np.where(safe_stay, 0.0, crash)
    pit = n_cells
    rows = (cell[:, None] * n_a + moves).ravel()
    row = np.concatenate([rows] * 4 + [pit * n_a + moves])
    succ = np.concatenate(
        [target(moves), target(side_a), target(side_b), np.full(rows.size, pit), np.full(n_a, pit)]
    )
    prob = np.concatenate(
        [p_main.ravel(), p_side.ravel(), p_side.ravel(), p_crash.ravel(), np.ones(n_a)]
    )
    label_of = np.concatenate([hazard.astype(np.int64), [2]])
    names = (*tuple(f"{i % width},{i // width}" for i in range(n_cells)), "pit")
    label_sets: tuple[frozenset[str], ...] = (
        frozenset(),
        frozenset({"hazard"}),
        frozenset({"crash"}),
    )
    return _from_coo(names, GRID_ACTIONS, label_sets, label_of, row, succ, prob)


def edge_pit_mdp() -> MDP:
    """The three-state example of the docstrings: ``safe`` can ``move`` to ``edge``, where
    ``move`` falls into the absorbing ``pit`` (labelled ``pit``) with probability 0.3.

    Examples
    --------
    >>> mdp = edge_pit_mdp()
    >>> mdp.states, mdp.actions, mdp.n_transitions
    (('safe', 'edge', 'pit'), ('stay', 'move'), 7)
    """
    from ltlshield.mdp.estimate import mdp_from_transitions

    return mdp_from_transitions(
        ["safe", "edge", "pit"],
        ["stay", "move"],
        "safe",
        {"pit": ["pit"]},
        [
            ("safe", "stay", "safe", 1.0),
            ("safe", "move", "edge", 1.0),
            ("edge", "stay", "edge", 1.0),
            ("edge", "move", "pit", 0.3),
            ("edge", "move", "safe", 0.7),
            ("pit", "stay", "pit", 1.0),
            ("pit", "move", "pit", 1.0),
        ],
    )
