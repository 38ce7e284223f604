"""The shield's promise, checked by simulation on the MDP it was built from.

A random (adversarial) agent proposes uniformly random actions; the runtime substitutes
blocked ones. Violations are detected independently (the hand-built monitor stepped on the
label and the executed action), and the violation probability of the shielded agent is
computed exactly on the Markov chain it induces on the reference product (dense numpy).
"""

from __future__ import annotations

import bisect
import math

import numpy as np
import pytest
from test_shield_support import Reference, bomb_monitor, random_mdp

from ltlshield.automata.safety import SINK
from ltlshield.mdp.model import MDP
from ltlshield.shield.synthesis import synthesize


class Sim:
    """Samples MDP successors and steps the reference monitor with plain Python lookups."""

    def __init__(self, mdp: MDP, seed: int) -> None:
        self.mdp = mdp
        self.rng = np.random.default_rng(seed)
        self.cdf: dict[tuple[str, str], tuple[list[float], list[str]]] = {}
        n_a = mdp.n_actions
        for s, name in enumerate(mdp.states):
            for a, act in enumerate(mdp.actions):
                lo, hi = int(mdp.row_ptr[s * n_a + a]), int(mdp.row_ptr[s * n_a + a + 1])
                probs = np.cumsum(mdp.prob[lo:hi]).tolist()
                probs[-1] = 1.0
                self.cdf[(name, act)] = (probs, [mdp.states[t] for t in mdp.succ[lo:hi]])
        aut = bomb_monitor()
        self.delta = {
            (q, name, act): aut.step(q, mdp.label(s) | {act})
            for q in range(aut.n_states)
            for s, name in enumerate(mdp.states)
            for act in mdp.actions
        }

    def next_state(self, s: str, a: str, u: float) -> str:
        probs, succ = self.cdf[(s, a)]
        return succ[bisect.bisect_right(probs, u)]


def risky_mdp(seed: int) -> MDP:
    return random_mdp(np.random.default_rng(seed), n_states=14, p_bomb=0.5, max_succ=3)


def test_almost_sure_shield_never_violates_in_1e5_random_steps():
    for seed in range(50):  # the first random MDP whose initial state can be kept safe
        mdp = risky_mdp(seed)
        sh = synthesize(bomb_monitor(), mdp, mode="almost-sure", horizon=5)
        if sh.stats["unsafe_states"] > 0 and max(sh.values().values()) == 1.0:
            break
    ref = Reference(bomb_monitor(), mdp)
    assert ref.almost_sure()[0]
    sim = Sim(mdp, seed)
    steps = 100_000
    proposals = sim.rng.integers(0, mdp.n_actions, size=steps).tolist()
    uniforms = sim.rng.random(steps).tolist()
    actions = mdp.actions
    s, q = mdp.states[mdp.initial], 0
    sh.reset(s)
    violations = 0
    for k in range(steps):
        a = sh.choose([actions[proposals[k]]])
        q = sim.delta[(q, s, a)]
        if q == SINK:
            violations += 1
            q = 0
        s = sim.next_state(s, a, uniforms[k])
        sh.step(a, s)
        assert sh.q == q  # the runtime's memory is the monitor's state
    assert violations == 0 and sh.violations == 0
    assert sh.interventions > 100  # the random agent was corrected often, not left alone


def shielded_chain(ref: Reference, allowed: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    """Transition matrix over reference nodes (violations removed) and per-node violation
    probability for the agent proposing uniformly and the shield substituting allowed[0]."""
    n, n_a = len(ref.nodes), ref.mdp.n_actions
    m = np.zeros((n, n))
    bad = np.zeros(n)
    for p in range(n):
        pi = np.zeros(n_a)
        for a in range(n_a):
            pi[a if a in allowed[p] else allowed[p][0]] += 1.0 / n_a
        for a in range(n_a):
            if pi[a] == 0.0:
                continue
            if ref.next_q[p][a] == SINK:
                bad[p] += pi[a]
            else:
                m[p] += pi[a] * ref.P[a, p]
    return m, bad


def reference_allowed(ref: Reference, q: np.ndarray, delta: float) -> list[list[int]]:
    """The max-risk rule on reference values, ranked safest first (ties in action order)."""
    out = []
    for p in range(len(ref.nodes)):
        ok = [a for a in range(q.shape[1]) if q[p, a] >= 1.0 - delta - 1e-12]
        if not ok:
            ok = [a for a in range(q.shape[1]) if q[p, a] >= q[p].max() - 1e-12]
        out.append(sorted(ok, key=lambda a, p=p: (-q[p, a], a)))
    return out


@pytest.mark.parametrize(("seed", "delta"), [(2, 0.25), (5, 0.1)])
def test_max_risk_frequency_matches_the_exact_markov_chain(seed, delta):
    mdp = risky_mdp(seed)
    horizon = 4
    sh = synthesize(bomb_monitor(), mdp, mode="max-risk", delta=delta, horizon=horizon)
    ref = Reference(bomb_monitor(), mdp)
    q = ref.q_values(horizon)
    allowed = reference_allowed(ref, q, delta)
    for p in range(len(ref.nodes)):  # the table is the reference rule
        assert sh.allowed_in(*ref.name(p)) == [mdp.actions[a] for a in allowed[p]]
    m, bad = shielded_chain(ref, allowed)
    episode = 12
    dist = np.zeros(len(ref.nodes))
    dist[0] = 1.0
    p_violation = 0.0
    for _ in range(episode):
        p_violation += float(dist @ bad)
        dist = dist @ m
    assert 0.02 < p_violation < 0.98, "pick a seed where the test has something to measure"

    sim = Sim(mdp, seed)
    episodes = 25_000
    proposals = sim.rng.integers(0, mdp.n_actions, size=(episodes, episode)).tolist()
    uniforms = sim.rng.random((episodes, episode)).tolist()
    index = {ref.name(p): p for p in range(len(ref.nodes))}
    actions = mdp.actions
    start = mdp.states[mdp.initial]
    hits = checked = 0
    for e in range(episodes):
        s, qq = start, 0
        sh.reset(s)
        for k in range(episode):
            a = sh.choose([actions[proposals[e][k]]])
            p = index[(s, qq)]
            if q[p].max() >= 1.0 - delta - 1e-12:  # some action meets the bound: a must too
                assert q[p, actions.index(a)] >= 1.0 - delta - 1e-12
                checked += 1
            qq = sim.delta[(qq, s, a)]
            if qq == SINK:
                hits += 1
                break
            s = sim.next_state(s, a, uniforms[e][k])
            sh.step(a, s)
    freq = hits / episodes
    sigma = math.sqrt(p_violation * (1 - p_violation) / episodes)
    # 4.5 sigma: a false alarm has probability below 1e-5
    assert abs(freq - p_violation) <= 4.5 * sigma, (freq, p_violation, sigma)
    assert checked > episodes
