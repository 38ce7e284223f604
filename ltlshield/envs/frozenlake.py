"""The adapter of Gymnasium's FrozenLake (any map: 4x4, 8x8, a custom ``desc``).

States are the env's observations, the cell index ``row * ncol + col``, named as text
(``"0"`` .. ``"63"``). Labels come from the map: ``hole`` on ``H``, ``goal`` on ``G``. Actions
are FrozenLake's: left, down, right, up. The *nominal* prior is what the map alone says (a
move succeeds; the border stops it; holes and the goal end the episode, so they loop); the
*true* model is read from ``env.unwrapped.P``. On a slippery lake a move goes the intended
way or turns by one (``(a - 1) % 4`` or ``(a + 1) % 4``, 1/3 each by default), the same on every
frozen cell: one outcome class ``"move"`` with the effects ``intended``, ``slip-prev`` and
``slip-next``, so pooled counts (``ltlshield.mdp.tied``) learn the slip once.

Examples
--------
>>> import gymnasium as gym
>>> env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
>>> lake = frozenlake_adapter(env)
>>> lake.actions, sorted(lake.labels("5")), lake.prior("4", "right")
(('left', 'down', 'right', 'up'), ['hole'], {'5': 1.0})
>>> round(lake.true_model("4", "right")["5"], 3)
0.333
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ltlshield.envs.adapter import Adapter

__all__ = ["ACTIONS", "SPEC", "frozenlake_adapter", "lake_map"]

ACTIONS = ("left", "down", "right", "up")
_MOVES = ((0, -1), (1, 0), (0, 1), (-1, 0))  # (d_row, d_col) per action
SPEC = "state hole\naction left, down, right, up\nsafety no_hole: G !hole\n"
EFFECTS = ("intended", "slip-prev", "slip-next")


def lake_map(env: Any) -> list[str]:
    """The map of a FrozenLake env (``env.unwrapped.desc``) as rows of ``SFHG`` letters.

    Raises
    ------
    TypeError
        If ``env`` is not a FrozenLake (has no ``desc``).
    """
    desc = getattr(getattr(env, "unwrapped", env), "desc", None)
    if desc is None:
        raise TypeError(f"expected a FrozenLake environment (with .desc), got {env!r}")
    return ["".join(c.decode() if isinstance(c, bytes) else str(c) for c in row) for row in desc]


def frozenlake_adapter(env: Any) -> Adapter:
    """The ``Adapter`` of a FrozenLake env (its map and, for the oracle, its ``P``).

    Raises
    ------
    TypeError
        If ``env`` is not a FrozenLake.
    """
    rows = lake_map(env)
    nrow, ncol = len(rows), len(rows[0])
    letter = {str(r * ncol + c): rows[r][c] for r in range(nrow) for c in range(ncol)}
    terminal = {s for s, ch in letter.items() if ch in "HG"}

    def move(s: str, a: int) -> str:
        r, c = divmod(int(s), ncol)
        dr, dc = _MOVES[a]
        r2, c2 = min(max(r + dr, 0), nrow - 1), min(max(c + dc, 0), ncol - 1)
        return str(r2 * ncol + c2)

    def labels(s: Any) -> set[str]:
        ch = letter.get(str(s))
        return {"hole"} if ch == "H" else {"goal"} if ch == "G" else set()

    def prior(s: Any, a: str) -> dict[str, float]:
        s = str(s)
        return {s: 1.0} if s in terminal else {move(s, ACTIONS.index(a)): 1.0}

    def outcomes(s: Any, a: str) -> dict[str, str]:
        s, i = str(s), ACTIONS.index(a)
        if s in terminal:
            return {"intended": s}
        return dict(
            zip(EFFECTS, (move(s, i), move(s, (i - 1) % 4), move(s, (i + 1) % 4)), strict=True)
        )

    p_table: Mapping[int, Mapping[int, Any]] | None = getattr(env.unwrapped, "P", None)

    def true_model(s: Any, a: str) -> dict[str, float]:
        assert p_table is not None
        out: dict[str, float] = {}
        for p, s2, _reward, _done in p_table[int(s)][ACTIONS.index(a)]:
            if p > 0:
                out[str(s2)] = out.get(str(s2), 0.0) + float(p)
        return out

    return Adapter(
        name=f"frozenlake-{nrow}x{ncol}",
        actions=ACTIONS,
        state_fn=_state,
        labels=labels,
        spec=SPEC,
        unsafe=frozenset({"hole"}),
        prior=prior,
        true_model=true_model if p_table is not None else None,
        outcome_class=lambda s, a: None if str(s) in terminal else "move",
        outcomes=outcomes,
        states=tuple(letter),
        initial=next(s for s, ch in letter.items() if ch == "S"),
    )


def _state(obs: Any, info: dict[str, Any]) -> str:
    return str(int(np.asarray(obs)))
