"""The decision of a robust shield: certified actions where there are any, else the plain rule.

A robust value is a lower bound that holds with the stated confidence (docs/solver.md, "What
the robust bound guarantees"). Where some action meets the rule on robust values, only such
*certified* actions are allowed. Where none does -- early in learning, or under
``support="unknown"`` with few samples, nothing is certified -- the state is a fallback, and
the shield applies the rule to the *point estimate* instead (with its own never-empty
fallback), i.e. it does what the plain shield would do. Robust values are below point values,
so in max-risk mode a certified action also meets the rule on the point estimate: a robust
max-risk shield never allows an action the plain shield of the same counts blocks. (The
threshold rule is relative to the best value, so there a certified set can differ.)

The obvious alternative, allowing the actions of highest robust value, was measured first and
rejected: with no data every robust value is 0 (so every action is allowed), and with some
data the highest lower bound belongs to the most-sampled action, not the safest one (on
FrozenLake 8x8 it tripled the falls into holes; docs/results.md, "Robust shields").
"""

from __future__ import annotations

import numpy as np

from ltlshield.shield.rule import Rule
from ltlshield.shield.table import Decision, decide, rule_mask


def certified_decision(
    mode: Rule,
    q_robust: np.ndarray,
    mask_robust: np.ndarray,
    point_q: np.ndarray,
    point_mask: np.ndarray,
    found: np.ndarray,
) -> Decision:
    """Certified actions per robust product state, the plain rule where none is certified.

    ``q_robust``/``mask_robust``: robust Q and almost-sure action mask (n x n_actions) of the
    robust product. ``point_q``/``point_mask``: the same from the point estimate's product,
    already mapped onto the robust product's states (rows where ``found`` is False -- a state
    only the robust product reaches -- are ignored; those fall back to the highest robust Q).
    """
    certified = rule_mask(mode, q_robust, mask_robust)
    fallback = np.logical_not(certified.any(axis=1))
    if not fallback.any():
        return Decision(certified, fallback)
    plain = decide(mode, point_q, point_mask).allowed
    robust_best = decide(mode, q_robust, mask_robust).allowed
    use_plain = fallback & found
    allowed = certified.copy()
    allowed[use_plain] = plain[use_plain]
    rest = fallback & ~found
    allowed[rest] = robust_best[rest]
    return Decision(allowed, fallback)
