"""A warm unbounded solve whose guess lies above the value on a nearly closed set.

In miniature what made two MiniGrid LavaCrossingS9N1 re-syntheses take ~9 s each
(docs/solver.md, "A slow unbounded re-synthesis, eighth session"): a ring of states was an end
component (in the almost-sure region W, value 1); new counts give its "stay" action a tiny
leak, so the ring leaves W, but the previous values (1 on the ring) are still the warm guess.
Plain Gauss-Seidel from that guess descends by about the leak per sweep (~0.01 / EPS sweeps
here); optimistic value iteration from below certifies within a few. The race of the two
(values._race) stops with the faster one.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from ltlshield.automata.translate import translate
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.product import ProductMDP, build_product
from ltlshield.solve import almost_sure_region, safety_values, transfer_values
from ltlshield.solve.incremental import incremental_unbounded
from ltlshield.solve.race import HEAD, Runner, race

EPS = 1e-7  # the ring's leak per lap (the old warm path: ~10^5 sweeps)
RING = 4


def ring_product(leak: float) -> ProductMDP:
    """``r0 .. r{RING-1}``: ``stay`` walks the ring (r0's step leaks ``leak`` into the pit),
    ``go`` leaves for the absorbing ``home``: from r0 safely w.p. 0.99, elsewhere w.p. 0.5."""
    names = [f"r{i}" for i in range(RING)] + ["home", "pit"]
    rows = [("home", a, "home", 1.0) for a in ("stay", "go")]
    rows += [("pit", a, "pit", 1.0) for a in ("stay", "go")]
    for i in range(RING):
        nxt, safe = f"r{(i + 1) % RING}", 0.99 if i == 0 else 0.5
        leak_i = leak if i == 0 else 0.0
        rows.append((f"r{i}", "stay", nxt, 1.0 - leak_i))
        if leak_i:
            rows.append((f"r{i}", "stay", "pit", leak_i))
        rows += [(f"r{i}", "go", "home", safe), (f"r{i}", "go", "pit", 1.0 - safe)]
    mdp = mdp_from_transitions(names, ["stay", "go"], "r1", {"pit": ["pit"]}, rows)
    return build_product(translate("G !pit"), mdp)


def exact_values(product: ProductMDP, q: np.ndarray, region: np.ndarray) -> np.ndarray:
    """The value of the greedy policy of ``q`` by one sparse linear solve: x = P x + b on
    the states outside W of positive value, W at 1 (the reference the docs' precision means)."""
    n, n_a = product.n_states, product.n_actions
    choice = q.argmax(axis=1)
    rows = np.arange(n) * n_a + choice
    out = region.astype(np.float64)
    todo = np.flatnonzero(~region & (q.max(axis=1) > 0.0))
    pos = np.full(n, -1)
    pos[todo] = np.arange(todo.size)
    r, c, v, b = [], [], [], np.zeros(todo.size)
    for i, p in enumerate(todo.tolist()):
        lo, hi = int(product.row_ptr[rows[p]]), int(product.row_ptr[rows[p] + 1])
        for s, pr in zip(product.succ[lo:hi].tolist(), product.prob[lo:hi].tolist(), strict=True):
            if region[s]:
                b[i] += pr
            elif pos[s] >= 0:
                r.append(i)
                c.append(int(pos[s]))
                v.append(pr)
    mat = sp.identity(todo.size, format="csr") - sp.csr_matrix((v, (r, c)), (todo.size,) * 2)
    out[todo] = spsolve(mat.tocsc(), b)
    return out


def test_warm_guess_above_a_nearly_closed_set_stops_with_the_cold_bound() -> None:
    before, after = ring_product(0.0), ring_product(EPS)
    old = safety_values(before, None)
    ring = np.flatnonzero(np.isin(before.s_of, np.arange(RING)))
    assert old.region is not None and old.region[ring].all()  # the closed ring: W, value 1
    init = transfer_values(before, old.V, after)
    warm = safety_values(after, None, init=init)
    cold = safety_values(after, None)
    assert warm.region is not None and not warm.region[ring].any()
    # the old warm path swept ~0.01 / EPS times; the race stops with optimistic iteration
    assert warm.iterations <= HEAD + 2 * cold.iterations, (warm.iterations, cold.iterations)
    assert warm.exact and warm.error <= 1e-10
    reference = exact_values(after, warm.Q, warm.region)
    np.testing.assert_allclose(warm.V, reference, atol=warm.error + 1e-14, rtol=0)
    np.testing.assert_allclose(warm.V[ring], 0.99, atol=1e-10)  # walk to r0, then go
    np.testing.assert_allclose(warm.V, cold.V, atol=2e-10, rtol=0)


def test_incremental_cone_with_the_old_guess_certifies_from_below() -> None:
    """The incremental unbounded update (solve/incremental.py) of the same change: the cone
    is the ring; plain sweeps from the old values (1) stalled there (10^5 sweeps, then None:
    a full solve), the monotone runner from 0 certifies within a few."""
    before, after = ring_product(0.0), ring_product(EPS)
    old = safety_values(before, None)
    region = almost_sure_region(after)
    assert old.region is not None
    got = incremental_unbounded(
        after, before, old.V, old.Q, old.error, region=region, previous_region=old.region
    )
    assert got is not None and got.iterated == RING
    assert got.values.iterations <= HEAD + 20, got.values.iterations
    reference = exact_values(after, got.values.Q, region)
    np.testing.assert_allclose(got.values.V, reference, atol=got.values.error + 1e-14, rtol=0)
    np.testing.assert_allclose(got.values.V, safety_values(after, None).V, atol=2e-10, rtol=0)


def test_a_good_warm_guess_still_wins_the_race() -> None:
    """The exact previous values of the same model: the warm runner certifies first."""
    product = ring_product(0.3)
    cold = safety_values(product, None)
    warm = safety_values(product, None, init=cold.V)
    assert warm.iterations < cold.iterations, (warm.iterations, cold.iterations)
    np.testing.assert_allclose(warm.V, cold.V, atol=2e-10, rtol=0)


def test_race_order_head_start_and_give_up() -> None:
    """The first runner alone for ``head`` sweeps, then turns; a runner that gives up
    leaves the race; the sweeps of all runners are counted; losers are closed."""
    made: list[str] = []
    closed: list[str] = []

    def runner(
        name: str, wins_after: int | None, gives_up_after: int | None = None
    ) -> Runner[tuple[str, int]]:
        try:
            k = 0
            while gives_up_after is None or k < gives_up_after:
                k += 1
                made.append(name)
                yield (name, k) if k == wins_after else None
        finally:
            closed.append(name)

    out, sweeps = race([runner("warm", None), runner("cold", 3)], 100, head=2)
    assert out == ("cold", 3) and sweeps == 2 + 2 * 3
    assert made == ["warm", "warm"] + ["warm", "cold"] * 3
    assert sorted(closed) == ["cold", "warm"]
    made.clear()
    out, sweeps = race([runner("warm", None, gives_up_after=1), runner("cold", 2)], 100, head=5)
    assert out == ("cold", 2) and made == ["warm", "cold", "cold"] and sweeps == 3
    assert race([runner("a", None)], 7) == (None, 7)


EXIT = 1e-3  # the slow ring's exit home per lap (both sweeping runners: ~10^4 sweeps)


def slow_ring_product(leak: float) -> ProductMDP:
    """A ring whose value is near 1 but approached slowly from both sides (docs/solver.md,
    "At 300 000 steps"): ``stay`` walks the ring, r0's step reaching ``home`` w.p. EXIT and
    the pit w.p. ``leak``; ``go`` is a coin toss between home and the pit. With ``leak`` 0
    the ring is in W; with a leak its value is EXIT / (EXIT + leak), and sweeps from 1 or
    from 0 move it by about EXIT per lap."""
    names = [f"r{i}" for i in range(RING)] + ["home", "pit"]
    rows = [(s, a, s, 1.0) for s in ("home", "pit") for a in ("stay", "go")]
    for i in range(RING):
        nxt = f"r{(i + 1) % RING}"
        if i == 0:
            rows += [("r0", "stay", nxt, 1.0 - EXIT - leak), ("r0", "stay", "home", EXIT)]
            rows += [("r0", "stay", "pit", leak)] if leak else []
        else:
            rows.append((f"r{i}", "stay", nxt, 1.0))
        rows += [(f"r{i}", "go", "home", 0.5), (f"r{i}", "go", "pit", 0.5)]
    mdp = mdp_from_transitions(names, ["stay", "go"], "r1", {"pit": ["pit"]}, rows)
    return build_product(translate("G !pit"), mdp)


def test_incremental_cone_near_one_from_both_sides_by_policy_iteration() -> None:
    """Both sweeping runners of the cone solve need ~10^4 sweeps (the warm guess 1 descends
    and the sweeps from 0 climb by ~EXIT per lap); the policy-iteration runner solves the
    greedy policy's chain exactly and certifies within a few steps once it joins the race
    (after its 64 turns of waiting)."""
    leak = 1e-6
    before, after = slow_ring_product(0.0), slow_ring_product(leak)
    old = safety_values(before, None)
    ring = np.flatnonzero(np.isin(before.s_of, np.arange(RING)))
    assert old.region is not None and old.region[ring].all()
    region = almost_sure_region(after)
    assert not region[ring].any()
    got = incremental_unbounded(
        after, before, old.V, old.Q, old.error, region=region, previous_region=old.region
    )
    assert got is not None and got.iterated == RING
    assert got.values.iterations <= HEAD + 3 * (64 + 8), got.values.iterations  # (its wait)
    reference = exact_values(after, got.values.Q, region)
    np.testing.assert_allclose(got.values.V, reference, atol=got.values.error + 1e-14, rtol=0)
    np.testing.assert_allclose(got.values.V[ring], EXIT / (EXIT + leak), atol=1e-10, rtol=0)
    np.testing.assert_allclose(got.values.V, safety_values(after, None).V, atol=2e-10, rtol=0)
