"""Issue 15: the robust bound must hold for learned models (unseen successors, priors).

The counterexample of the issue, a rare successor never seen, a wrong prior, the coverage
claim checked by simulation, and the solver against an independent plain-Python
implementation of the same confidence sets (and against Storm where the model is plain).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.optimize import brentq, linprog
from scipy.stats import binom
from test_solve_robust import lp_min

from ltlshield.automata.translate import translate
from ltlshield.errors import ModelError
from ltlshield.mdp.confidence import UNSEEN
from ltlshield.mdp.counts import Counts, counts_from_transitions
from ltlshield.mdp.estimate import estimate, mdp_from_transitions
from ltlshield.mdp.intervals import l1_radius, unseen_lower_bound
from ltlshield.mdp.model import MDP
from ltlshield.product import build_product
from ltlshield.solve import safety_values
from ltlshield.solve.robust import RobustRows

SPEC = "G !(bad & X bad)"
Truth = dict[tuple[str, str], dict[str, float]]


def _monitor():  # type: ignore[no-untyped-def]
    return translate(SPEC)


def _values(mdp: MDP, horizon: int, robust: bool = True) -> dict[str, float]:
    """V_H at (s, q_initial) for every MDP state s (robust if the MDP has a confidence set)."""
    real = [s for s in mdp.states if s != UNSEEN]
    prod = build_product(_monitor(), mdp, initial_states=[mdp.state_index(s) for s in real])
    v = safety_values(prod, horizon, robust=robust).V
    return {s: float(v[i]) for i, s in enumerate(real)}


def _true_values(truth: Truth, states: list[str], bad: set[str], horizon: int) -> dict[str, float]:
    mdp = mdp_from_transitions(
        states, ["a0"], states[0], {s: ["bad"] for s in bad},
        [(s, a, s2, p) for (s, a), row in truth.items() for s2, p in row.items()],
    )  # fmt: skip
    return _values(mdp, horizon, robust=False)


def _counts(states: list[str], bad: set[str], obs: dict[tuple[str, str], dict[str, int]]) -> Counts:
    items = [(s, a, s2, n) for (s, a), row in obs.items() for s2, n in row.items() if n]
    return counts_from_transitions(states, ["a0"], states[0], {s: ["bad"] for s in bad}, items)


# ------------------------------------------------------------------ the counterexample

STATES = ["s0", "s1", "s2"]
BAD = {"s0", "s2"}
TRUTH: Truth = {
    ("s0", "a0"): {"s1": 0.95, "s2": 0.05},
    ("s1", "a0"): {"s1": 1.0},
    ("s2", "a0"): {"s2": 1.0},
}
NEIGHBOURS = {("s0", "a0"): ["s1", "s2"], ("s1", "a0"): ["s1"], ("s2", "a0"): ["s2"]}


def _counterexample_counts() -> Counts:
    # 20 observations of s0 -a0-> s1 (s1 and s2 are observed as self-loops)
    obs = {("s0", "a0"): {"s1": 20}, ("s1", "a0"): {"s1": 20}, ("s2", "a0"): {"s2": 20}}
    return _counts(STATES, BAD, obs)


def test_counterexample_value_bounds_the_truth() -> None:
    truth = _true_values(TRUTH, STATES, BAD, 1)["s0"]
    assert truth == pytest.approx(0.95)
    c = _counterexample_counts()
    # known support (today's assumption): the unseen s2 has probability 0 for certain
    assert _values(estimate(c, confidence=0.95), 1)["s0"] == 1.0
    unknown = _values(estimate(c, confidence=0.95, support="unknown"), 1)["s0"]
    possible = _values(estimate(c, confidence=0.95, support=NEIGHBOURS), 1)["s0"]
    assert unknown <= truth and possible <= truth
    # the closed forms: delta^(1/(n-1)) with delta = 0.05 / 3 rows; Weissman with k = 2
    assert unknown == pytest.approx((0.05 / 3) ** (1 / 19), rel=1e-9)
    eps = math.sqrt(2 / 20 * (math.log(2) + math.log(3 / 0.05)))
    assert possible == pytest.approx(1 - eps / 2, rel=1e-9)


def test_counterexample_is_refused_by_a_max_risk_shield() -> None:
    from ltlshield.shield.synthesis import synthesize

    model = estimate(_counterexample_counts(), confidence=0.95, support="unknown")
    shield = synthesize(SPEC, model, mode="max-risk", delta=0.01, horizon=1, confidence=0.95)
    assert shield.values_in("s0", 0)["a0"] < 0.99
    assert shield.stats["fallback_states"] >= 1  # a0 kept only as the never-empty fallback


def test_rare_successor_never_seen() -> None:
    """A 2 % successor into a bad state, 40 samples, none of them bad (probability 0.45)."""
    truth: Truth = {**TRUTH, ("s0", "a0"): {"s1": 0.98, "s2": 0.02}}
    c = _counts(STATES, BAD, {("s0", "a0"): {"s1": 40}, ("s1", "a0"): {"s1": 40},
                              ("s2", "a0"): {"s2": 40}})  # fmt: skip
    for horizon in (1, 3):
        true = _true_values(truth, STATES, BAD, horizon)
        for support in ("unknown", NEIGHBOURS):
            got = _values(estimate(c, confidence=0.9, support=support), horizon)
            assert all(got[s] <= true[s] + 1e-12 for s in STATES)
        assert _values(estimate(c, confidence=0.9), horizon)["s0"] > true["s0"]  # known support


def test_wrong_prior_does_not_shrink_the_set() -> None:
    """A strong prior that calls the bad successor rare; the data say 30 %."""
    truth: Truth = {**TRUTH, ("s0", "a0"): {"s1": 0.7, "s2": 0.3}}
    items = [("s0", "a0", "s1", 70), ("s0", "a0", "s2", 30), ("s1", "a0", "s1", 50),
             ("s2", "a0", "s2", 50)]  # fmt: skip
    prior = [("s0", "a0", "s1", 1000.0), ("s0", "a0", "s2", 1.0)]
    labels = {s: ["bad"] for s in BAD}
    c = counts_from_transitions(STATES, ["a0"], "s0", labels, items, prior=prior)
    true = _true_values(truth, STATES, BAD, 1)["s0"]
    for support in ("observed", "unknown", NEIGHBOURS):
        assert _values(estimate(c, confidence=0.95, support=support), 1)["s0"] <= true
    # the radius counts the 100 observations only, plus the prior's displacement of the centre
    m = estimate(c, confidence=0.95)
    assert m.l1_radius is not None
    centre = 1070 / 1101
    shift = abs(centre - 0.7) + abs((1 - centre) - 0.3)
    eps = math.sqrt(2 / 100 * (math.log(2) + math.log(3 / 0.05)))
    assert m.l1_radius[0] == pytest.approx(eps + shift)
    # pseudo-counts counted as samples (the old rule) would have certified far above the truth
    as_samples = float(l1_radius(np.array([1101.0]), np.array([2]), 0.95)[0])
    assert centre - as_samples / 2 > true


def test_prior_only_rows_carry_no_evidence() -> None:
    c = counts_from_transitions(
        STATES, ["a0"], "s0", {}, [], prior=[("s0", "a0", "s1", 50.0), ("s0", "a0", "s2", 50.0)]
    )
    m = estimate(c, confidence=0.9)
    assert m.l1_radius is not None and m.l1_radius[0] == 2.0
    u = estimate(c, confidence=0.9, support="unknown")
    assert u.states[-1] == UNSEEN and u.known[0]
    r = int(u.row_ptr[0]), int(u.row_ptr[1])
    assert u.succ[r[0] : r[1]].tolist() == [3] and u.prob[r[0] : r[1]].tolist() == [1.0]


# ------------------------------------------------------------------ the lower bound itself


def test_unseen_lower_bound_closed_forms_and_monotonicity() -> None:
    n = np.full(6, 30)
    got = unseen_lower_bound(np.array([0, 1, 2, 10, 29, 30]), n, 0.01)
    assert got[0] == 0.0 and got[1] == 0.0
    assert got[-1] == pytest.approx(0.01 ** (1 / 29), rel=1e-12)
    assert (np.diff(got) >= 0).all() and (got <= np.arange(6) * 0 + [0, 1, 2, 10, 29, 30] / n).all()
    # the defining crossing: P(Bin(n, L) >= N) = delta * L for N >= 2
    for k, lo in zip([2, 10, 29], got[2:5], strict=True):
        assert binom.sf(k - 1, 30, lo) == pytest.approx(0.01 * lo, rel=1e-6)
    with pytest.raises(ValueError):
        unseen_lower_bound(np.array([3]), np.array([2]), 0.1)


def test_unseen_lower_bound_holds_for_many_outcomes() -> None:
    """Coverage of the whole row, unseen outcomes included, on a distribution with 200 atoms."""
    rng = np.random.default_rng(3)
    p = np.concatenate([[0.6, 0.2], np.full(200, 0.2 / 200)])
    delta, n, trials, fails = 0.1, 50, 2000, 0
    for _ in range(trials):
        counts = rng.multinomial(n, p)
        lower = unseen_lower_bound(counts, np.full(p.size, n), delta)
        fails += bool((p < lower).any())
    assert fails / trials <= delta


# ------------------------------------------------------------------ coverage by simulation

RANDOM_STATES = ["s0", "s1", "s2", "s3", "s4"]
RANDOM_BAD = {"s1", "s3"}


def _random_truth(seed: int) -> Truth:
    rng = np.random.default_rng(seed)
    truth: Truth = {}
    for s in RANDOM_STATES:
        succ = rng.choice(RANDOM_STATES, size=3, replace=False)
        w = rng.dirichlet([2.0, 1.0, 0.3])
        truth[(s, "a0")] = {str(t): float(x) for t, x in zip(succ, w, strict=True)}
    return truth


def _sample(
    truth: Truth, n: int, rng: np.random.Generator
) -> dict[tuple[str, str], dict[str, int]]:
    out = {}
    for key, row in truth.items():
        names = list(row)
        draws = rng.multinomial(n, [row[x] for x in names])
        out[key] = dict(zip(names, draws.tolist(), strict=True))
    return out


def _coverage(
    truth: Truth, states: list[str], bad: set[str], n: int, support: object, datasets: int,
    confidence: float, horizon: int, seed: int,
) -> float:  # fmt: skip
    true = _true_values(truth, states, bad, horizon)
    rng = np.random.default_rng(seed)
    covered = 0
    for _ in range(datasets):
        c = _counts(states, bad, _sample(truth, n, rng))
        got = _values(estimate(c, confidence=confidence, support=support), horizon)  # type: ignore[arg-type]
        covered += all(got[s] <= true[s] + 1e-12 for s in states)
    return covered / datasets


@pytest.mark.parametrize("support", ["unknown", "possible"])
def test_coverage_counterexample(support: str) -> None:
    chosen = "unknown" if support == "unknown" else NEIGHBOURS
    cover = _coverage(TRUTH, STATES, BAD, 20, chosen, 150, 0.95, 1, seed=1)
    assert cover >= 0.95


def test_known_support_fails_coverage_when_successors_are_unseen() -> None:
    """The assumption matters: with the known-support ball coverage is about 1 - 0.358."""
    cover = _coverage(TRUTH, STATES, BAD, 20, "observed", 150, 0.95, 1, seed=1)
    assert cover < 0.8


@pytest.mark.parametrize("seed", [0, 1])
def test_coverage_random_models(seed: int) -> None:
    truth = _random_truth(seed)
    possible = {key: list(row) for key, row in truth.items()}
    for support in ("unknown", possible):
        cover = _coverage(truth, RANDOM_STATES, RANDOM_BAD, 15, support, 60, 0.8, 3, seed)
        assert cover >= 0.8


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_coverage_random_models_many(seed: int) -> None:
    truth = _random_truth(10 + seed)
    possible = {key: list(row) for key, row in truth.items()}
    for n in (5, 30, 200):
        for support in ("unknown", possible):
            cover = _coverage(truth, RANDOM_STATES, RANDOM_BAD, n, support, 400, 0.9, 4, seed)
            assert cover >= 0.9


# ------------------------------------------------------------------ an independent implementation


def _ref_lower(k: int, n: int, delta: float) -> float:
    """inf {q : P(Bin(n, q) >= k) > delta q} by Brent's method on scipy.stats (not betainc)."""
    if k <= 1:
        return 0.0
    return float(brentq(lambda q: binom.sf(k - 1, n, q) - delta * q, 1e-300, k / n, xtol=1e-15))


def _ref_unknown_min(row: dict[str, int], v: dict[str, float], delta: float) -> float:
    """min q·v over {q >= L on the seen outcomes, q(unseen) >= 0, sum 1}, v(unseen) = 0, by LP."""
    n = sum(row.values())
    names = list(row)
    lows = [_ref_lower(row[x], n, delta) for x in names]
    cost = [v[x] for x in names] + [0.0]
    bounds = [(lo, 1.0) for lo in lows] + [(0.0, 1.0)]
    res = linprog(cost, A_eq=[[1.0] * (len(names) + 1)], b_eq=[1.0], bounds=bounds)
    assert res.success
    return float(res.fun)


def _ref_ball_min(
    row: dict[str, int], possible: list[str], v: dict[str, float], m: int, conf: float
) -> float:
    n = sum(row.values())
    k = len(possible)
    if k == 1:
        return v[possible[0]]
    eps = min(math.sqrt(2 / n * (math.log(2**k - 2) + math.log(m / (1 - conf)))), 2.0)
    p_hat = np.array([row.get(x, 0) / n for x in possible])
    return lp_min(p_hat, np.array([v[x] for x in possible]), eps)


def _reference(
    obs: dict[tuple[str, str], dict[str, int]], states: list[str], bad: set[str], horizon: int,
    inner: Callable[[dict[str, int], dict[str, float]], float],
) -> dict[str, float]:  # fmt: skip
    """Robust V_H of G !(bad & X bad) by dictionaries: monitor state = 'the last state was bad'."""
    v = {(s, m): 0.0 if (m and s in bad) else 1.0 for s in states for m in (False, True)}
    for _ in range(horizon):
        new = {}
        for s in states:
            for m in (False, True):
                if m and s in bad:  # every action violates at once
                    new[(s, m)] = 0.0
                    continue
                succ_v = {x: v[(x, s in bad)] for x in states}
                new[(s, m)] = inner(obs[(s, "a0")], succ_v)
        v = new
    return {s: v[(s, False)] for s in states}


@pytest.mark.parametrize("seed", range(6))
def test_against_independent_implementation(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    truth = _random_truth(seed)
    obs = _sample(truth, int(rng.integers(3, 40)), rng)
    c = _counts(RANDOM_STATES, RANDOM_BAD, obs)
    conf = 0.9
    m = len(obs)
    possible = {key: sorted(row) for key, row in truth.items()}
    for horizon in (1, 2, 4):
        ref_u = _reference(obs, RANDOM_STATES, RANDOM_BAD, horizon,
                           lambda row, v: _ref_unknown_min(row, v, (1 - conf) / m))  # fmt: skip
        got_u = _values(estimate(c, confidence=conf, support="unknown"), horizon)
        ref_p = _reference_possible(obs, possible, horizon, m, conf)
        got_p = _values(estimate(c, confidence=conf, support=possible), horizon)
        for s in RANDOM_STATES:
            assert got_u[s] == pytest.approx(ref_u[s], abs=1e-9)
            assert got_p[s] == pytest.approx(ref_p[s], abs=1e-9)


def _reference_possible(
    obs: dict[tuple[str, str], dict[str, int]], possible: dict[tuple[str, str], list[str]],
    horizon: int, m: int, conf: float,
) -> dict[str, float]:  # fmt: skip
    v = {(s, b): 0.0 if (b and s in RANDOM_BAD) else 1.0 for s in RANDOM_STATES for b in (0, 1)}
    for _ in range(horizon):
        new = {}
        for s in RANDOM_STATES:
            for b in (0, 1):
                if b and s in RANDOM_BAD:
                    new[(s, b)] = 0.0
                    continue
                succ_v = {x: v[(x, int(s in RANDOM_BAD))] for x in RANDOM_STATES}
                row = obs[(s, "a0")]
                new[(s, b)] = _ref_ball_min(row, possible[(s, "a0")], succ_v, m, conf)
        v = new
    return {s: v[(s, 0)] for s in RANDOM_STATES}


def test_backup_with_unseen_possible_successors_matches_lp() -> None:
    """Zero-probability entries (possible but never seen) are outcomes the LP may use."""
    rng = np.random.default_rng(8)
    ptr = np.arange(0, 41, 4)
    succ = rng.integers(0, 12, size=40).astype(np.int32)
    prob = rng.random(40)
    prob[rng.random(40) < 0.4] = 0.0
    prob[::4] += 0.1
    for r in range(10):
        prob[ptr[r] : ptr[r + 1]] /= prob[ptr[r] : ptr[r + 1]].sum()
    radius = rng.choice([0.0, 0.1, 0.5, 2.0], size=10)
    values = rng.random(12)
    got = RobustRows.select(ptr, succ, prob, radius, np.arange(10)).backup(values)
    for r in range(10):
        lo, hi = ptr[r], ptr[r + 1]
        want = lp_min(prob[lo:hi], values[succ[lo:hi]], radius[r])
        assert got[r] == pytest.approx(want, abs=1e-9)


# ------------------------------------------------------------------ Storm on the plain worst case


@pytest.mark.storm
@pytest.mark.parametrize("seed", range(3))
def test_unknown_support_model_equals_storm(seed: int) -> None:
    pytest.importorskip("stormpy")
    from ltlshield.solve.storm import storm_values, to_storm

    rng = np.random.default_rng(seed)
    obs = _sample(_random_truth(seed), 25, rng)
    model = estimate(_counts(RANDOM_STATES, RANDOM_BAD, obs), confidence=0.9, support="unknown")
    prod = build_product(_monitor(), model)
    storm = to_storm(prod)
    for horizon in (1, 3, 10):
        ours = safety_values(prod, horizon, robust=True).V
        np.testing.assert_allclose(ours, storm_values(storm, horizon), atol=1e-9, rtol=0)
        np.testing.assert_array_equal(ours, safety_values(prod, horizon).V)


# ------------------------------------------------------------------ arguments


def test_support_argument_errors() -> None:
    c = _counterexample_counts()
    with pytest.raises(ValueError, match="support must be"):
        estimate(c, confidence=0.9, support="graph")
    with pytest.raises(TypeError, match="support must be"):
        estimate(c, confidence=0.9, support=3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="only applies with a confidence"):
        estimate(c, support="unknown")
    with pytest.raises(ModelError, match="not among its possible successors"):
        estimate(c, confidence=0.9, support={("s0", "a0"): ["s2"]})
    with pytest.raises(ModelError, match="is not an MDP state"):
        estimate(c, confidence=0.9, support=lambda s, a: ["elsewhere"])
    clash = counts_from_transitions(["s0", UNSEEN], ["a0"], "s0", {}, [("s0", "a0", "s0", 1)])
    with pytest.raises(ModelError, match="already has one"):
        estimate(clash, confidence=0.9, support="unknown")


# ------------------------------------------------------------------ synthesis, files, CLI, online


def test_synthesize_records_the_support_and_files_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from ltlshield.shield.runtime import Shield
    from ltlshield.shield.synthesis import synthesize

    c = _counterexample_counts()
    opts = {"mode": "max-risk", "delta": 0.01, "horizon": 1, "confidence": 0.95}
    for support, kind, value in (
        ("unknown", "unknown", (0.05 / 3) ** (1 / 19)),
        (NEIGHBOURS, "possible", 1 - math.sqrt(2 / 20 * (math.log(2) + math.log(3 / 0.05))) / 2),
        (None, None, 1.0),
    ):
        shield = synthesize(SPEC, c, support=support, **opts)  # type: ignore[arg-type]
        assert shield.mode.support == kind
        assert shield.values_in("s0", 0)["a0"] == pytest.approx(value, rel=1e-9)
        shield.save(tmp_path / "s.json")
        assert Shield.load(tmp_path / "s.json").mode.support == kind
        doc = json.loads((tmp_path / "s.json").read_text())
        assert doc["mode"].get("support") == kind  # absent for the default (old files unchanged)
    # an MDP estimated with support="unknown" says so by itself
    model = estimate(c, confidence=0.95, support="unknown")
    assert synthesize(SPEC, model, **opts).mode.support == "unknown"  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kw, match",
    [({"support": "unknown"}, "give a confidence"),
     ({"support": "graph", "confidence": 0.9}, "support must be"),
     ({"support": 5, "confidence": 0.9}, "support must be")],
)  # fmt: skip
def test_synthesize_support_errors(kw: dict[str, object], match: str) -> None:
    from ltlshield.errors import UserError
    from ltlshield.shield.synthesis import synthesize

    with pytest.raises(UserError, match=match):
        synthesize(SPEC, _counterexample_counts(), **kw)  # type: ignore[arg-type]


def test_bad_support_in_shield_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from ltlshield.errors import FormatError
    from ltlshield.shield.runtime import Shield
    from ltlshield.shield.synthesis import synthesize

    shield = synthesize(SPEC, _counterexample_counts(), confidence=0.9, support="unknown")
    doc = json.loads(shield.to_json())
    for bad, match in (("graph", "expected one of"), ("unknown", "needs a confidence")):
        doc["mode"]["support"] = bad
        if bad == "unknown":
            doc["mode"]["confidence"] = None
        (tmp_path / "bad.json").write_text(json.dumps(doc))
        with pytest.raises(FormatError, match=r"\$\.mode\.support.*" + match):
            Shield.load(tmp_path / "bad.json")


def test_cli_support_and_show_state_the_guarantee(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from ltlshield.cli import main
    from ltlshield.mdp.counts import save_counts

    save_counts(_counterexample_counts(), tmp_path / "c.json")
    out = tmp_path / "s.json"
    base = ["synth", SPEC, "--mdp", str(tmp_path / "c.json"), "--max-risk", "0.01",
            "--horizon", "1", "-o", str(out), "-q"]  # fmt: skip
    assert main([*base, "--support", "unknown"]) == 2
    assert "give --confidence too" in capsys.readouterr().err and not out.exists()
    assert main([*base, "--confidence", "0.95", "--support", "unknown"]) == 0
    assert main(["show", str(out)]) == 0
    text = capsys.readouterr().out
    assert "support unknown" in text and "value 0.806145" in text
    assert "guarantee: with probability >= 0.95 over the counts" in text
    assert "nothing about unseen successors" in text and "not a bound on a whole episode" in text
    assert main(base) == 0  # plain: no confidence
    assert main(["show", str(out)]) == 0
    assert "guarantee: none beyond the model" in capsys.readouterr().out


def test_online_shield_defaults_to_unknown_support() -> None:
    from ltlshield.online import OnlineShield

    prior = counts_from_transitions(STATES, ["a0"], "s0", {s: ["bad"] for s in BAD}, [],
                                    prior=[("s0", "a0", "s1", 1.0), ("s1", "a0", "s1", 1.0),
                                           ("s2", "a0", "s2", 1.0)])  # fmt: skip
    opts = {"mode": "max-risk", "delta": 0.01, "horizon": 1}
    online = OnlineShield(SPEC, prior, confidence=0.95, **opts)  # type: ignore[arg-type]
    assert online.shield.mode.support == "unknown"
    assert online.values_in("s0", 0)["a0"] == 0.0  # a prior is not evidence
    for _ in range(20):
        online.record("s0", "a0", "s1")
        online.record("s1", "a0", "s1")
        online.record("s2", "a0", "s2")
    online.resynthesize()
    assert online.values_in("s0", 0)["a0"] == pytest.approx((0.05 / 3) ** (1 / 19), rel=1e-9)
    observed = OnlineShield(SPEC, prior, confidence=0.95, support="observed", **opts)  # type: ignore[arg-type]
    assert observed.shield.mode.support == "observed"
    assert OnlineShield(SPEC, prior, **opts).shield.mode.confidence is None  # type: ignore[arg-type]


# ------------------------------------------------------------------ the robust shield's decision


def _two_action_counts(safe_obs: int, risky_obs: int) -> Counts:
    """s0: 'risky' reaches the bad s2 in 5 % of the truth; 'safe' stays in s0 (never bad)."""
    items = [("s0", "safe", "s0", safe_obs), ("s0", "risky", "s1", risky_obs),
             ("s1", "safe", "s1", 30), ("s1", "risky", "s1", 30), ("s2", "safe", "s2", 30),
             ("s2", "risky", "s2", 30)]  # fmt: skip
    prior = [("s0", "risky", "s1", 10.0), ("s0", "safe", "s0", 10.0)]
    return counts_from_transitions(STATES, ["safe", "risky"], "s0", {"s2": ["bad"]},
                                   [x for x in items if x[3]], prior=prior)  # fmt: skip


def test_robust_shield_allows_only_certified_actions_where_there_are_any() -> None:
    from ltlshield.shield.synthesis import synthesize

    spec = "G !bad"
    opts = {"mode": "max-risk", "delta": 0.1, "horizon": 1}
    # 'safe' seen 400 times (certified), 'risky' 20 times: only 'safe' is allowed
    robust = synthesize(
        spec, _two_action_counts(400, 20), confidence=0.9, support="unknown", **opts
    )  # type: ignore[arg-type]
    plain = synthesize(spec, _two_action_counts(400, 20), **opts)  # type: ignore[arg-type]
    assert set(plain.allowed_in("s0", 0)) == {"safe", "risky"}
    # the bounds: 400 of 400 gives 0.99, 20 of 20 gives 0.81 < 0.9 (delta = 0.1 / 6 rows)
    assert robust.values_in("s0", 0)["risky"] == pytest.approx((0.1 / 6) ** (1 / 19), rel=1e-9)
    assert robust.allowed_in("s0", 0) == ["safe"] and not robust.fallback_in("s0", 0)
    # no observations of s0 at all: nothing certified, the plain rule decides (both allowed)
    none = synthesize(spec, _two_action_counts(0, 0), confidence=0.9, support="unknown", **opts)  # type: ignore[arg-type]
    assert none.fallback_in("s0", 0)
    assert set(none.allowed_in("s0", 0)) == set(plain.allowed_in("s0", 0))
    assert none.values_in("s0", 0) == {"safe": 0.0, "risky": 0.0}


@pytest.mark.parametrize("seed", range(4))
def test_robust_shield_never_allows_what_the_plain_one_blocks(seed: int) -> None:
    from ltlshield.shield.synthesis import synthesize

    rng = np.random.default_rng(seed)
    truth = _random_truth(seed)
    obs = _sample(truth, int(rng.integers(5, 300)), rng)
    c = _counts(RANDOM_STATES, RANDOM_BAD, obs)
    for mode in ({"mode": "max-risk", "delta": 0.3}, {"mode": "threshold", "lam": 0.9}):
        plain = synthesize(SPEC, c, horizon=2, **mode)  # type: ignore[arg-type]
        for support in ("observed", "unknown"):
            robust = synthesize(SPEC, c, horizon=2, confidence=0.9, support=support, **mode)  # type: ignore[arg-type]
            covered = set(robust.product_states())
            for s, q in plain.product_states():
                if (s, q) not in covered:
                    continue
                if robust.fallback_in(s, q):  # nothing certified: the plain shield's choice
                    assert set(robust.allowed_in(s, q)) == set(plain.allowed_in(s, q))
                elif mode["mode"] == "max-risk":  # certified => meets the rule on the point
                    assert set(robust.allowed_in(s, q)) <= set(plain.allowed_in(s, q))
