"""Prioritized safety lines: the tuple monitor and the lexicographic solve, against plain Python."""

from __future__ import annotations

import random
from collections import deque
from typing import Any

import numpy as np
import pytest

from ltlshield.automata.priorities import level_monitor
from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.automata.translate import translate
from ltlshield.logic.parser import parse_formula
from ltlshield.mdp.generate import random_mdp
from ltlshield.mdp.model import MDP
from ltlshield.product import build_product
from ltlshield.solve import safety_values
from ltlshield.solve.lexicographic import lexicographic_solve

TIE = 1e-12


def monitors(*formulas: str) -> list[SafetyAutomaton]:
    return [translate(parse_formula(f)) for f in formulas]


def max_risk(delta: float) -> Any:
    """The max-risk rule with the never-empty fallback, as a ``decide`` callback."""

    def decide(level: int, q: np.ndarray, mask: np.ndarray, kept: np.ndarray) -> Any:
        allowed = (q >= 1.0 - delta - TIE) & kept
        fallback = ~allowed.any(axis=1)
        best = q.max(axis=1, keepdims=True)
        allowed[fallback] = ((q >= best - TIE) & kept)[fallback]
        return allowed, fallback

    return decide


def test_tuple_monitor_tracks_every_level_on_random_words() -> None:
    levels = monitors("G !(p & X p)", "G (r -> X X !p)", "G !(p & r)")
    mon = level_monitor(levels, ["a", "b", "c"])
    rng = random.Random(3)
    for _ in range(200):
        t = mon.automaton.initial
        alone = [aut.initial for aut in levels]
        for _ in range(12):
            letter = {p for p in ("p", "r") if rng.random() < 0.5}
            alone = [
                q if q == SINK else aut.step(q, letter)
                for aut, q in zip(levels, alone, strict=True)
            ]
            t = mon.automaton.step(t, letter)
            if all(q == SINK for q in alone):
                assert t == SINK
                break
            assert mon.components[t].tolist() == alone


def reference(
    mdp: MDP, levels: list[SafetyAutomaton], horizon: int, delta: float
) -> dict[tuple[int, tuple[int, ...]], list[tuple[list[float], set[int]]]]:
    """Per (s, tuple of level states): per level (Q of every action, allowed set), by dicts."""
    n_a = mdp.n_actions
    start = (mdp.initial, tuple(a.initial for a in levels))
    succ: dict[Any, list[Any]] = {}
    todo, seen = deque([start]), {start}
    while todo:
        s, qs = x = todo.popleft()
        succ[x] = []
        for a in range(n_a):
            letter = set(mdp.label(s)) | {mdp.actions[a]}
            nq = tuple(
                q if q == SINK else aut.step(q, letter) for aut, q in zip(levels, qs, strict=True)
            )
            r = mdp.row(s, a)
            if not mdp.known[r] or all(q == SINK for q in nq):
                succ[x].append((nq, None))
                continue
            lo, hi = int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])
            dist = {(int(mdp.succ[j]), nq): float(mdp.prob[j]) for j in range(lo, hi)}
            succ[x].append((nq, dist))
            for y in dist:
                if y not in seen:
                    seen.add(y)
                    todo.append(y)
    kept = {x: set(range(n_a)) for x in succ}
    out: dict[Any, list[Any]] = {x: [] for x in succ}
    for i in range(len(levels)):

        def ok(x: Any, a: int, i: int = i) -> bool:
            nq, dist = succ[x][a]
            return dist is not None and nq[i] != SINK

        v = {x: float(any(ok(x, a) for a in kept[x])) for x in succ}  # V_0 within kept
        for _ in range(horizon - 1):
            v = {
                x: max(
                    (sum(p * v[y] for y, p in succ[x][a][1].items()) if ok(x, a) else 0.0)
                    for a in kept[x]
                )
                for x in succ
            }
        for x in succ:
            q = [
                sum(p * v[y] for y, p in succ[x][a][1].items()) if ok(x, a) else 0.0
                for a in range(n_a)
            ]
            allowed = {a for a in kept[x] if q[a] >= 1 - delta - TIE}
            if not allowed:
                best = max(q[a] for a in kept[x])
                allowed = {a for a in kept[x] if q[a] >= best - TIE}
            out[x].append((q, allowed))
        kept = {x: out[x][-1][1] for x in succ}
    return out


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("horizon", [1, 3, 6])
def test_lexicographic_solve_equals_plain_python(seed: int, horizon: int) -> None:
    mdp = random_mdp(12, 3, seed=seed, props=("p", "r"), label_density=0.4)
    levels = monitors("G !(p & X p)", "G !r")
    mon = level_monitor(levels, ["p2", "r"])
    product = build_product(mon.automaton, mdp)
    delta = 0.2
    solved = lexicographic_solve(product, mon, horizon, max_risk(delta))
    ref = reference(mdp, levels, horizon, delta)
    assert len(ref) == product.n_states
    for p in range(product.n_states):
        key = (int(product.s_of[p]), tuple(int(c) for c in mon.components[product.q_of[p]]))
        for i, level in enumerate(solved):
            q_ref, allowed_ref = ref[key][i]
            np.testing.assert_allclose(level.Q[p], q_ref, atol=1e-12)
            assert set(np.flatnonzero(level.allowed[p]).tolist()) == allowed_ref


def test_one_level_is_the_ordinary_solve() -> None:
    mdp = random_mdp(30, 3, seed=5, props=("p", "r"), label_density=0.4)
    (aut,) = monitors("G !(p & X p) & G !r")
    mon = level_monitor([aut], ["all"])
    product = build_product(mon.automaton, mdp)
    for horizon in (0, 1, 4, None):
        (level,) = lexicographic_solve(product, mon, horizon, max_risk(0.1))
        plain = safety_values(build_product(aut, mdp), horizon)
        assert product.n_states == plain.V.shape[0]
        np.testing.assert_allclose(level.Q, plain.Q, atol=1e-9)
        np.testing.assert_allclose(level.V, plain.V, atol=1e-9)
