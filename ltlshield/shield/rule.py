"""The shield's rule as a value: which actions a shield allows, decided in one place.

A ``Rule`` is almost-sure, max-risk δ or threshold λ, with the solver's horizon and the
robust confidence (DESIGN.md, Semantics: shield modes). ``Rule.admits`` is the *one* definition
of "allowed" that synthesis (over the whole product at once), the shield table and the online
re-check (one action, one product state) all call, with one tolerance (``Rule.tie``):

- almost-sure: the action keeps the product in the almost-sure-safe region W;
- max-risk δ: its safety value Q ≥ 1 − δ;
- threshold λ: Q ≥ λ · V, V the best action's value in that state (Jansen et al. 2020).

If no action meets the rule the shield allows the safest ones (``table.decide``, ties within
the same ``Rule.tie``); that fallback is not the rule's business.

**The tolerance is above the solver's error.** Finite horizons: ``TIE`` = 1e-12 (their values
are exact up to rounding, ``skipbound.rounding(H)`` < TIE / 2 up to H = 30). Unbounded rules:
``UNBOUNDED_TIE`` = 1e-9, ten times the unbounded solver's tolerance (every solve states
|V - value| <= error <= 1e-10). With a tolerance below that error a *true* tie (two actions of
equal value, or Q exactly on 1 - δ) was decided by the solver's noise: a cold solve returned
0.75 + 1.8e-11 and 0.75 for two tied actions, the incremental solve 0.75 for both, and the
two paths allowed different sets. Above it a true tie is a tie in every solve (two solves'
values differ by at most 2e-10 < 1e-9); what is left path-dependent is a band of width
~4e-10 around the boundary moved by 1e-9, which the skip tests treat as uncertain (their
widths: error + the full solve's tolerance per value).

Standard library and numpy only: the runtime imports it.

>>> rule = Rule.max_risk(0.1, horizon=5)
>>> rule.describe()
'max-risk δ=0.1, horizon 5'
>>> rule.allows(0.95, best=1.0)
True
>>> Rule.from_options("threshold", lam=0.9) == Rule.threshold(0.9)
True
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlshield.errors import UserError

TIE = 1e-12  # values closer than this count as equal (rules and "safest" ties), finite H
UNBOUNDED_TIE = 1e-9  # the same for unbounded rules: 10x the unbounded solver's tolerance
KINDS = ("almost-sure", "max-risk", "threshold")
SUPPORTS = ("observed", "unknown", "possible")  # what robust estimation assumes of successors
DEFAULT_HORIZON = 10


def _is_number(x: object) -> bool:
    """A real number (int, float or numpy scalar) that is not a bool (True is not 1.0 here)."""
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


@dataclass(frozen=True)
class Rule:
    """Almost-sure, max-risk δ or threshold λ, with horizon (None: unbounded) and confidence.

    Build it with ``Rule.almost_sure()``, ``Rule.max_risk(delta)``, ``Rule.threshold(lam)``
    or ``Rule.from_options(mode, delta=..., lam=...)`` (the old keyword spelling).

    Raises
    ------
    UserError
        On a kind outside ``KINDS``, a missing or extra δ/λ, a value outside [0, 1], a negative
        or non-integer horizon, or a confidence outside (0, 1).
    """

    kind: str = "almost-sure"
    delta: float | None = None
    lam: float | None = None
    horizon: int | None = DEFAULT_HORIZON
    confidence: float | None = None
    # robust estimation's assumption about unseen successors (mdp.estimate's ``support``);
    # None: the default, "observed" (absent from shield.json files written before it existed)
    support: str | None = None

    def __post_init__(self) -> None:
        kind, delta, lam = self.kind, self.delta, self.lam
        if kind not in KINDS:
            raise UserError(f"mode must be almost-sure, max-risk or threshold, got {kind!r}")
        if kind == "max-risk" and delta is None:
            raise UserError("max-risk mode needs delta (the allowed risk) in [0, 1]")
        if kind == "threshold" and lam is None:
            raise UserError("threshold mode needs lam (the fraction of the best value) in [0, 1]")
        if kind != "max-risk" and delta is not None:
            raise UserError(f"delta is only for max-risk mode, not {kind}")
        if kind != "threshold" and lam is not None:
            raise UserError(f"lam is only for threshold mode, not {kind}")
        for name, attr, x in (("delta", "delta", delta), ("lambda", "lam", lam)):
            if x is None:
                continue
            if not (_is_number(x) and 0.0 <= x <= 1.0):
                raise UserError(f"{name} must be a number in [0, 1], got {x!r}")
            object.__setattr__(self, attr, float(x))
        h = self.horizon
        if h is not None and (isinstance(h, bool) or not isinstance(h, int | np.integer)):
            raise UserError(f"horizon must be a non-negative integer or None, got {h!r}")
        if h is not None and h < 0:
            raise UserError(f"horizon must be >= 0, got {h}")
        if h is not None:
            object.__setattr__(self, "horizon", int(h))
        c = self.confidence
        if c is not None:
            if not (_is_number(c) and 0.0 < c < 1.0 and math.isfinite(c)):
                raise UserError(f"confidence must be in (0, 1), got {c!r}")
            object.__setattr__(self, "confidence", float(c))
        if self.support is not None and self.support not in SUPPORTS:
            raise UserError(
                f"support must be one of {', '.join(SUPPORTS)} or None, got {self.support!r}"
            )
        if self.support is not None and self.confidence is None:
            raise UserError("support only applies to robust shields: give a confidence too")

    # ------------------------------------------------------------------ constructors

    @classmethod
    def almost_sure(
        cls, *, horizon: int | None = DEFAULT_HORIZON, confidence: float | None = None
    ) -> Rule:
        """Allow an action iff it keeps the product in the almost-sure-safe region."""
        return cls("almost-sure", None, None, horizon, confidence)

    @classmethod
    def max_risk(
        cls,
        delta: float,
        *,
        horizon: int | None = DEFAULT_HORIZON,
        confidence: float | None = None,
    ) -> Rule:
        """Allow an action iff its risk of violating within ``horizon`` steps is at most δ."""
        return cls("max-risk", delta, None, horizon, confidence)

    @classmethod
    def threshold(
        cls, lam: float, *, horizon: int | None = DEFAULT_HORIZON, confidence: float | None = None
    ) -> Rule:
        """Allow an action iff its safety value is at least λ times the best one's."""
        return cls("threshold", None, lam, horizon, confidence)

    @classmethod
    def from_options(
        cls,
        mode: str = "almost-sure",
        *,
        delta: float | None = None,
        lam: float | None = None,
        horizon: int | None = DEFAULT_HORIZON,
        confidence: float | None = None,
    ) -> Rule:
        """The rule of the old keywords ``mode=``, ``delta=``, ``lam=`` (CLI and API)."""
        return cls(mode, delta, lam, horizon, confidence)

    def replace(self, **changes: Any) -> Rule:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ the rule

    @property
    def robust(self) -> bool:
        """True when the values are worst cases over confidence intervals."""
        return self.confidence is not None

    @property
    def tie(self) -> float:
        """The tolerance of every comparison the rule and the fallback make: ``TIE`` for a
        horizon, ``UNBOUNDED_TIE`` (above the unbounded solver's error) for None."""
        return TIE if self.horizon is not None else UNBOUNDED_TIE

    def admits(self, q: Any, best: Any, almost_sure: Any) -> np.ndarray:
        """The rule, elementwise: may an action of value ``q`` be allowed, where ``best`` is
        the best action's value in its state and ``almost_sure`` whether it keeps the product
        in the almost-sure-safe region (numpy broadcasting; bool array out)."""
        if self.kind == "almost-sure":
            return np.array(almost_sure, dtype=bool)
        if self.kind == "max-risk":
            assert self.delta is not None
            return np.asarray(np.asarray(q) >= 1.0 - self.delta - self.tie, dtype=bool)
        assert self.lam is not None
        return np.asarray(np.asarray(q) >= self.lam * np.asarray(best) - self.tie, dtype=bool)

    def mask(self, q_values: np.ndarray, almost_sure: np.ndarray | None = None) -> np.ndarray:
        """bool[n, n_actions]: which actions meet the rule, from Q (n x n_actions) and the
        almost-sure action mask (needed by almost-sure rules only). Rows may be empty."""
        if self.kind == "almost-sure" and almost_sure is None:
            raise ValueError("almost-sure mode needs the almost-sure action mask")
        best = q_values.max(axis=1, initial=0.0)[:, None] if self.kind == "threshold" else 0.0
        return self.admits(q_values, best, almost_sure)

    def allows(self, value: float, best: float = 1.0, almost_sure: bool = True) -> bool:
        """``admits`` for one action (what the online re-check asks)."""
        return bool(self.admits(value, best, almost_sure))

    # ------------------------------------------------------------------ printing

    def to_json_obj(self) -> dict[str, object]:
        """The ``mode`` object of shield.json."""
        return {
            "kind": self.kind,
            "delta": self.delta,
            "lambda": self.lam,
            "horizon": self.horizon,
            "confidence": self.confidence,
            **({} if self.support is None else {"support": self.support}),
        }

    def describe(self) -> str:
        """One line such as ``max-risk δ=0.1, horizon 10``."""
        rule = {"max-risk": f"max-risk δ={self.delta}", "threshold": f"threshold λ={self.lam}"}
        parts = [rule.get(self.kind, self.kind)]
        parts.append("unbounded horizon" if self.horizon is None else f"horizon {self.horizon}")
        if self.confidence is not None:
            parts.append(
                f"robust, confidence {self.confidence}, support {self.support or 'observed'}"
            )
        return ", ".join(parts)


Mode = Rule  # the name shield.json's reader and older code use
