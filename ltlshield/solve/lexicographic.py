"""Lexicographic safety values for prioritized safety lines (docs/spec-language.md, priorities).

The product is built with the tuple monitor of ``automata/priorities.py``, so every product
state knows each level's own monitor state. Levels are solved most important first:

* level i's *view* of the product keeps a row iff it does not violate level i and its action
  is still allowed after levels 1 .. i-1 (``keep``); every other row is emptied (value 0);
* on that view: the almost-sure region W_i and its actions, and the values -- V_{H-1} (or the
  unbounded limit) of the view, i.e. the best chance of keeping level i when the future also
  obeys the levels above; Q_i(p, a) is one backup of those values through a's row (for every
  action, so that actions the levels above removed still show their level-i value);
* the caller's rule (``decide``) turns Q_i, restricted to the kept actions, into the actions
  kept after level i -- never none: if no kept action meets the rule, the best kept ones by
  Q_i stay (the fallback), so a line that cannot be met never undoes the lines above it.

With one level this is exactly the ordinary solve (the view drops only violating rows).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ltlshield.automata.priorities import LevelMonitor
from ltlshield.automata.safety import SINK
from ltlshield.product import ProductMDP
from ltlshield.solve.qualitative import almost_sure_actions, almost_sure_region
from ltlshield.solve.values import max_over_actions, q_backup, safety_values

# decide(level, Q[n, n_a] (-1 where not kept), almost-sure actions[n, n_a], kept[n, n_a])
#   -> (allowed[n, n_a] subset of kept and never empty where kept is not, fallback[n])
Decide = Callable[[int, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True, eq=False)
class LevelSolution:
    """One level's values and decision (arrays over product states / rows)."""

    V: np.ndarray  # float64[n]: best level value among the actions kept by the levels above
    Q: np.ndarray  # float64[n, n_a]: level value of every action (the future obeys the above)
    region: np.ndarray  # bool[n]: almost-sure region of this level within the kept actions
    action_mask: np.ndarray  # bool[n, n_a]: kept actions keeping this level almost surely
    allowed: np.ndarray  # bool[n, n_a]: the actions kept after this level
    fallback: np.ndarray  # bool[n]: no kept action met this level's rule
    iterations: int


def level_view(product: ProductMDP, drop: np.ndarray) -> ProductMDP:
    """The product with the rows ``drop`` (bool per row) emptied: no successors, value 0."""
    length = np.diff(product.row_ptr)
    keep_entry = np.repeat(~drop, length)
    row_ptr = np.zeros_like(product.row_ptr)
    np.cumsum(np.where(drop, 0, length), out=row_ptr[1:])
    next_q = np.where(drop, SINK, product.next_q).astype(product.next_q.dtype)
    return replace(
        product,
        row_ptr=row_ptr,
        succ=product.succ[keep_entry],
        prob=product.prob[keep_entry],
        next_q=next_q,
    )


def lexicographic_solve(
    product: ProductMDP,
    monitor: LevelMonitor,
    horizon: int | None,
    decide: Decide,
    *,
    robust: bool = False,
) -> list[LevelSolution]:
    """Every level's values and kept actions, most important first (module docstring)."""
    n, n_a = product.n_states, product.n_actions
    violates = monitor.violates(product.next_q)  # [rows, levels]
    kept = np.ones((n, n_a), dtype=bool)  # level 1 chooses among all actions, as today
    out: list[LevelSolution] = []
    for level in range(monitor.n_levels):
        bad = violates[:, level] | ~product.enabled
        full = level_view(product, bad)  # level i's rows, every action
        view = level_view(product, bad | ~kept.reshape(-1))  # ... and only the kept actions
        region = almost_sure_region(view)
        mask = almost_sure_actions(view, region)
        if horizon == 0:
            q = full.enabled.reshape(n, n_a).astype(np.float64)
            iterations = 0
        else:
            ahead = safety_values(
                view, None if horizon is None else horizon - 1, robust=robust, region=region
            )
            q = q_backup(full, robust)(ahead.V).reshape(n, n_a)
            iterations = ahead.iterations + 1
        masked = np.where(kept, q, -1.0)
        v = np.maximum(max_over_actions(masked.reshape(-1), n_a), 0.0)
        if horizon is None:
            v[region] = 1.0
        allowed, fallback = decide(level, masked, mask & kept, kept)
        allowed = allowed & kept
        out.append(LevelSolution(v, q, region, mask, allowed, fallback, iterations))
        kept = allowed
    return out
