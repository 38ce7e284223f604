"""Which route is reward-optimal for the learner alone? The exact discounted values per route.

A violation ends the episode (value 0), so for a learner without a shield a trip from one goal
to the next is worth ``F = E[γ^T · 1{no violation before the goal}]`` times the value of being
at the goal; the route with the larger ``F`` is the reward-optimal one. ``route_values``
computes ``F`` by value iteration on the environment's true dynamics (cells × the number of
consecutive steps on a bomb, as ``GridWorld`` counts them), once per route: the bombs of the
other routes are treated as walls. ``F = P · γ^τ`` splits it into the probability ``P`` of
getting through and the discount-equivalent number of steps ``τ`` (≈ the expected steps,
failed moves included), so cyan beats purple iff ``τ_purple − τ_cyan > ln(P_cyan/P_purple) /
ln γ`` (docs/gridworld.md).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ltlshield.envs.abstraction import MOVES
from ltlshield.envs.gridmap import Cell, GridMap
from ltlshield.envs.gridworld import BOMB_LIMIT


@dataclass(frozen=True)
class RouteValue:
    """One route's value for a trip, under the policy that maximizes it."""

    route: str  # region name of the bomb the trip must cross
    start: Cell
    value: float  # F = E[γ^T · 1{goal reached without violation}]
    survival: float  # P: probability of reaching the goal without violation
    steps: float  # τ = ln(F / P) / ln γ: discount-equivalent steps
    expected_steps: float  # E[T | goal reached], the same policy


@dataclass(frozen=True)
class RouteComparison:
    """The routes of a trip, best first, and the break-even detour of the first two."""

    trip: tuple[str, str]
    gamma: float
    routes: tuple[RouteValue, ...]

    @property
    def best(self) -> str:
        return self.routes[0].route

    def of(self, route: str) -> RouteValue:
        return next(r for r in self.routes if r.route == route)

    def break_even(self, risky: str, safe: str) -> float:
        """Extra steps of the safe route above which the risky one is worth more."""
        a, b = self.of(risky), self.of(safe)
        return math.log(a.survival / b.survival) / math.log(self.gamma)


def entry_cell(gmap: GridMap, frm: str, to: str) -> Cell:
    """The cell of goal ``to`` that a shortest walk from goal ``frm`` reaches first."""
    goal = gmap.goal_cells(to)
    queue = deque(sorted(gmap.goal_cells(frm), key=lambda c: (c[1], c[0])))
    seen = set(queue)
    while queue:
        cell = queue.popleft()
        if cell in goal:
            return cell
        for dx, dy in MOVES[:4]:
            nxt = (cell[0] + dx, cell[1] + dy)
            if gmap.in_bounds(nxt) and nxt not in gmap.walls and nxt not in seen:
                seen.add(nxt)
                queue.append(nxt)
    raise ValueError(f"goal {to!r} is not reachable from goal {frm!r}")


def _route_value(
    gmap: GridMap, start: Cell, goal: frozenset[Cell], blocked: frozenset[Cell], gamma: float
) -> tuple[float, float, float]:
    """(F, P, E[T | success]) from ``start`` with streak 0, maximizing F."""
    w, n = gmap.width, gmap.n_cells
    walls = gmap.walls | blocked
    streaks = BOMB_LIMIT  # streak 0 .. BOMB_LIMIT - 1; reaching BOMB_LIMIT is the violation
    # transition lists per (cell, action): (probability, next cell)
    succ: list[list[list[tuple[float, int]]]] = []
    for i in range(n):
        x, y = i % w, i // w
        rows = []
        for dx, dy in MOVES:
            nxt = (x + dx, y + dy)
            if nxt == (x, y) or not gmap.in_bounds(nxt) or nxt in walls:
                rows.append([(1.0, i)])
                continue
            p = gmap.fail_of((x, y))
            j = nxt[1] * w + nxt[0]
            rows.append([(1.0 - p, j), (p, i)] if p > 0 else [(1.0, j)])
        succ.append(rows)
    bomb = np.zeros(n, dtype=bool)
    for c in gmap.bombs:
        bomb[gmap.index(c)] = True
    is_goal = np.zeros(n, dtype=bool)
    for c in goal:
        is_goal[gmap.index(c)] = True

    def backup(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One Bellman optimality backup of F (discounted; the goal is worth 1 on arrival)."""
        new = np.zeros_like(v)
        best = np.zeros(v.shape, dtype=np.int64)
        for i in range(n):
            if (i % w, i // w) in walls or is_goal[i]:
                continue
            for k in range(streaks):
                top, arg = -1.0, 0
                for a in range(len(MOVES)):
                    total = 0.0
                    for p, j in succ[i][a]:
                        k2 = k + 1 if bomb[j] else 0
                        if k2 < streaks:  # else a violation: worth 0
                            total += p * gamma * (1.0 if is_goal[j] else v[j, k2])
                    if total > top:
                        top, arg = total, a
                new[i, k], best[i, k] = top, arg
        return new, best

    v = np.zeros((n, streaks))
    policy = np.zeros((n, streaks), dtype=np.int64)
    for _ in range(20_000):
        new, policy = backup(v)
        done = float(np.max(np.abs(new - v))) < 1e-13
        v = new
        if done:
            break
    # survival P and E[T · 1{success}] under that policy (policy evaluation)
    surv = np.zeros((n, streaks))
    time_mass = np.zeros((n, streaks))
    for _ in range(20_000):
        new_s = np.zeros_like(surv)
        new_t = np.zeros_like(time_mass)
        for i in range(n):
            if (i % w, i // w) in walls or is_goal[i]:
                continue
            for k in range(streaks):
                for p, j in succ[i][int(policy[i, k])]:
                    k2 = k + 1 if bomb[j] else 0
                    if k2 >= streaks:
                        continue
                    if is_goal[j]:
                        new_s[i, k] += p
                        new_t[i, k] += p  # one step, then done
                    else:
                        new_s[i, k] += p * surv[j, k2]
                        new_t[i, k] += p * (time_mass[j, k2] + surv[j, k2])
        done = (
            max(float(np.max(np.abs(new_s - surv))), float(np.max(np.abs(new_t - time_mass))))
            < 1e-11
        )
        surv, time_mass = new_s, new_t
        if done:
            break
    s0 = gmap.index(start)
    value, p_ok = float(v[s0, 0]), float(surv[s0, 0])
    expected = float(time_mass[s0, 0] / p_ok) if p_ok > 0 else math.inf
    return value, p_ok, expected


def route_values(
    gmap: GridMap, gamma: float = 0.99, trip: tuple[str, str] = ("blue", "green")
) -> RouteComparison:
    """The value of each bomb route for the trip ``frm -> to`` (best first)."""
    frm, to = trip
    start = entry_cell(gmap, _previous(gmap, frm), frm)
    goal = gmap.goal_cells(to)
    routes = sorted({gmap.region_of(b) or "other" for b in gmap.bombs})
    out = []
    for route in routes:
        blocked = frozenset(b for b in gmap.bombs if (gmap.region_of(b) or "other") != route)
        value, p_ok, expected = _route_value(gmap, start, goal, blocked, gamma)
        steps = math.log(value / p_ok) / math.log(gamma) if value > 0 else math.inf
        out.append(RouteValue(route, start, value, p_ok, steps, expected))
    out.sort(key=lambda r: -r.value)
    return RouteComparison(trip, gamma, tuple(out))


def _previous(gmap: GridMap, colour: str) -> str:
    order = gmap.order
    return order[(order.index(colour) - 1) % len(order)]
