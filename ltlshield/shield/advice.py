"""Warnings that matter (issue 9): a shield that is legal but probably not what its user wants.

- An almost-sure shield is *vacuous* when its initial product state is outside the
  almost-sure-safe region (every decision there is a fallback: "the safest actions", however
  unsafe) or when most product states are fallbacks: nothing is almost surely safe, so the
  shield promises nothing. A max-risk rule says what risk is accepted instead.
- A shield that overrides most of the agent's proposals (``runtime.ShieldWarning`` at run
  time, see ``ShieldCursor``) usually means wrong labels, a wrong model or too strict a rule.

``vacuity`` gives the messages; synthesis warns with them once (``ShieldWarning``) and keeps
them in ``stats["warnings"]``; ``ltlshield show`` prints them for any shield.json.
Standard library only.

>>> from ltlshield.shield.rule import Rule
>>> vacuity(Rule.almost_sure(), initial_fallback=True, fallback=3, states=10)[0][:40]
'almost-sure shield is vacuous: the initia'
>>> vacuity(Rule.max_risk(0.1), initial_fallback=True, fallback=9, states=10)
[]
"""

from __future__ import annotations

from ltlshield.shield.rule import Rule

__all__ = ["vacuity"]

HINT = "use a max-risk rule instead (--max-risk D on the command line, Rule.max_risk(delta))"


def vacuity(rule: Rule, *, initial_fallback: bool, fallback: int, states: int) -> list[str]:
    """Why an almost-sure shield promises nothing, with what to do (empty if it does)."""
    if rule.kind != "almost-sure":
        return []
    out = []
    if initial_fallback:
        out.append(
            "almost-sure shield is vacuous: the initial state is outside the almost-sure-safe "
            "region (no behaviour is safe with probability 1 from there), so the shield only "
            f"allows the safest actions; {HINT}"
        )
    elif states and 2 * fallback > states:
        out.append(
            f"almost-sure shield is nearly vacuous: {fallback} of {states} reachable product "
            f"states are fallbacks (no action is almost surely safe there); {HINT}"
        )
    return out
