"""``OnlineShield``: shield synthesis while the agent learns (report Algorithm 1).

It starts from the shield of the spec with a prior model (typically the nominal one: moves
succeed) given as pseudo-counts, records every observed transition, and re-synthesizes from
prior + counts (Eq. 7), warm-started from the previous values (which only an unbounded horizon
uses), only when an *unsafe state* is reached. A step reaches an unsafe state when

1. the action violated the specification (the automaton hit its rejecting sink, or reached a
   product state where every action does: the third step on a bomb), or
2. the action just taken in (s, q) met the shield's rule (it was allowed and (s, q) is not a
   fallback state) but no longer meets it once its row P(s, a, .) is re-estimated from the
   updated counts, using the current shield's values of the successors (a one-step Bellman
   backup; a successor its table does not cover counts as unsafe, value 0): the value of
   (s, q) under that action fell below the threshold. To bound work, this check runs only
   once ``min_new_samples`` new observations of that row have arrived since the row was last
   checked or the shield last re-synthesized.

Between re-syntheses stepping costs what ``Shield`` costs plus a dictionary update.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ltlshield.atomic import write_text_atomic
from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.errors import ModelError, UserError
from ltlshield.mdp.counts import Counts
from ltlshield.shield.runtime import Shield


@dataclass(frozen=True)
class Resynthesis:
    """One entry of the re-synthesis log."""

    step: int  # the OnlineShield's step counter when it happened
    reason: str  # "violation" or "value" (see the module docstring)
    state: str  # the MDP state and automaton state where the unsafe state was detected
    q: int
    action: str
    seconds: float  # wall time of estimate + synthesize
    changed: int  # product states whose allowed set changed (or that are newly covered)
    observations: int  # total recorded transitions at that point
    warm: bool = False  # the finite-horizon warm path was used (else a full solve)
    recomputed: int = 0  # product states whose values were recomputed (all of them if not warm)


class OnlineShield:
    """Report Algorithm 1 around a ``Shield``: same stepping API plus ``record``.

    ``prior`` holds the prior model as counts and/or pseudo-counts (e.g.
    ``envs.abstraction.nominal_prior``); both are used as pseudo-counts scaled by
    ``prior_weight`` (a prior of weight w is as strong as w observations per row in the
    point estimate; never in a confidence set). The other keyword arguments are
    ``synthesize``'s, except the default of ``support``: with a ``confidence`` an online
    shield assumes nothing about successors it has not seen (``support="unknown"``: their
    mass is a violation; docs/solver.md, "What the robust bound guarantees"); pass
    ``support="observed"`` for the known-graph assumption or a function / mapping of possible
    successors.
    """

    def __init__(
        self,
        spec: Any,
        prior: Counts,
        *,
        mode: str = "max-risk",
        delta: float | None = None,
        lam: float | None = None,
        horizon: int | None = 10,
        confidence: float | None = None,
        support: Any = None,
        prior_weight: float = 1.0,
        initial_states: Sequence[str] | None = None,
        min_new_samples: int = 5,
        value_check: bool = True,
    ) -> None:
        from ltlshield.shield.synthesis import load_spec_parts

        if not prior_weight > 0:
            raise UserError(f"prior_weight must be positive, got {prior_weight!r}")
        if min_new_samples < 1:
            raise UserError("min_new_samples must be at least 1")
        parts = load_spec_parts(spec)
        self.automaton: SafetyAutomaton = parts.automaton
        self.spec_text = parts.text
        self._spec_arg: Any = spec if not isinstance(spec, SafetyAutomaton) else self.automaton
        self.prior = prior
        self.prior_weight = float(prior_weight)
        self.options: dict[str, Any] = {
            "mode": mode, "delta": delta, "lam": lam, "horizon": horizon,
            "confidence": confidence,
            "support": support if support is not None or confidence is None else "unknown",
        }  # fmt: skip
        self.initial_states = tuple(initial_states) if initial_states is not None else None
        self.min_new_samples = int(min_new_samples)
        self.value_check = bool(value_check)
        self.states = prior.states
        self.actions = prior.actions
        self._s_index = {name: i for i, name in enumerate(self.states)}
        self._a_index = {name: i for i, name in enumerate(self.actions)}
        n_rows = len(self.states) * len(self.actions)
        # pseudo-counts per row: {successor: weight}, from the prior's counts and prior
        self._prior_rows: list[dict[int, float]] = [{} for _ in range(n_rows)]
        for rows, succ, val in (
            (prior.row, prior.succ, prior.count.astype(np.float64)),
            (prior.prior_row, prior.prior_succ, prior.prior_value),
        ):
            for r, s2, v in zip(rows.tolist(), succ.tolist(), val.tolist(), strict=True):
                d = self._prior_rows[r]
                d[s2] = d.get(s2, 0.0) + v * self.prior_weight
        self._obs: list[dict[int, int]] = [{} for _ in range(n_rows)]
        # observations of the row since it was last value-checked or the shield re-synthesized
        self._since: list[int] = [0] * n_rows
        # rows with new observations since the last synthesis (the warm start's hint)
        self._dirty: set[int] = set()
        self.observations = 0
        self.t = 0
        self.log: list[Resynthesis] = []
        self._doomed_cache: dict[tuple[str, int], bool] = {}
        self.shield = self._synthesize(None)
        self.shield.reset_counters()
        # the product states the current table covers: looking up any other one goes through
        # the runtime's on_unknown path, which counts it as a visit
        self._covered = set(self.shield.product_states())

    # ------------------------------------------------------------------ learning

    def record(self, s: str, a: str, s2: str) -> None:
        """Count one observed transition (s, a) -> s2 (names of MDP states and actions)."""
        try:
            r = self._s_index[s] * len(self.actions) + self._a_index[a]
            j = self._s_index[s2]
        except KeyError as err:
            raise ModelError(f"record: unknown state or action {err.args[0]!r}") from None
        row = self._obs[r]
        row[j] = row.get(j, 0) + 1
        self._since[r] += 1
        self._dirty.add(r)
        self.observations += 1

    def estimate_row(self, s: str, a: str) -> dict[str, float]:
        """The current estimate of P(s, a, .) (Eq. 7 with the prior as pseudo-counts)."""
        r = self._s_index[s] * len(self.actions) + self._a_index[a]
        weights = self._row_weights(r)
        total = sum(weights.values())
        return {self.states[j]: w / total for j, w in weights.items()} if total else {}

    def counts(self) -> Counts:
        """Observations and (weighted) prior as a ``Counts`` value (what synthesis estimates)."""
        from ltlshield.mdp.counts import canonical_coo

        obs = [(r, j, n) for r, row in enumerate(self._obs) for j, n in row.items()]
        pri = [(r, j, w) for r, row in enumerate(self._prior_rows) for j, w in row.items()]
        n_s = len(self.states)

        def arrays(items: list[Any], dtype: type) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            if not items:
                e = np.zeros(0, dtype=np.int64)
                return e, e.astype(np.int32), np.zeros(0, dtype=dtype)
            r, j, v = zip(*items, strict=True)
            return canonical_coo(
                np.array(r, np.int64), np.array(j, np.int64), np.array(v, dtype), n_s, dtype
            )

        r, j, c = arrays(obs, np.int64)
        pr, pj, pv = arrays(pri, np.float64)
        p = self.prior
        return Counts(
            p.states, p.actions, p.initial, p.label_sets, p.label_of,
            r, j.astype(np.int32), c, pr, pj.astype(np.int32), pv,
        )  # fmt: skip

    # ------------------------------------------------------------------ stepping (Shield API)

    def reset(self, state: str | None = None, q: int | None = None) -> None:
        self.shield.reset(state, q)

    def allowed(self) -> list[str]:
        return self.shield.allowed()

    def is_allowed(self, action: str) -> bool:
        return self.shield.is_allowed(action)

    def choose(self, candidates: Sequence[str]) -> str:
        return self.shield.choose(candidates)

    def value(self, action: str) -> float:
        return self.shield.value(action)

    def values(self) -> dict[str, float]:
        return self.shield.values()

    def allowed_in(self, state: str, q: int) -> list[str]:
        return self.shield.allowed_in(state, q)

    def values_in(self, state: str, q: int) -> dict[str, float]:
        return self.shield.values_in(state, q)

    @property
    def state(self) -> str:
        return self.shield.state

    @property
    def q(self) -> int:
        return self.shield.q

    def step(self, action: str, next_state: str) -> bool:
        """Advance like ``Shield.step``; re-synthesize if an unsafe state was reached.

        Returns True when a re-synthesis happened (the new shield continues from the reached
        product state, or from the automaton's initial state after a violation).
        """
        self.t += 1
        sh = self.shield
        s, q = sh.state, sh.q
        q2 = sh.next_q(s, q, action)
        reason = None
        if q2 == SINK or self._doomed(next_state, q2):
            reason = "violation"
        elif self.value_check and not sh.fallback and sh.is_allowed(action):
            r = self._s_index[s] * len(self.actions) + self._a_index[action]
            if self._since[r] >= self.min_new_samples and self._fails_rule(r, s, q, action, q2):
                reason = "value"
        sh.step(action, next_state)
        if reason is None:
            return False
        self._resynthesize(reason, s, q, action)
        # continue from where the agent is (the new table covers it via initial_states)
        self.shield.reset(next_state, sh.q)
        return True

    def resynthesize(self, reason: str = "manual") -> None:
        """Re-synthesize now from prior + counts (also logged), staying in the current state."""
        sh = self.shield
        s, q = sh.state, sh.q
        self._resynthesize(reason, s, q, "")
        self.shield.reset(s, q)

    # ------------------------------------------------------------------ internals

    def _doomed(self, state: str, q: int) -> bool:
        """True when every action in (state, q) violates at once: the spec is already lost
        (e.g. the third consecutive step on a bomb), so this counts as the violation."""
        key = (state, q)
        hit = self._doomed_cache.get(key)
        if hit is None:
            sh = self.shield
            hit = all(sh.next_q(state, q, a) == SINK for a in self.actions)
            self._doomed_cache[key] = hit
        return hit

    def _row_weights(self, r: int) -> dict[int, float]:
        weights = dict(self._prior_rows[r])
        for j, n in self._obs[r].items():
            weights[j] = weights.get(j, 0.0) + n
        return weights

    def _fails_rule(self, r: int, s: str, q: int, action: str, q2: int) -> bool:
        """One-step re-evaluation of (s, q, action) with the updated row estimate."""
        sh = self.shield
        weights = self._row_weights(r)
        total = sum(weights.values())
        if total <= 0:
            return False
        value = 0.0
        for j, w in weights.items():
            succ = self.states[j]
            if (succ, q2) in self._covered:  # else a state the shield never considered: unsafe
                value += w / total * max(sh.values_in(succ, q2).values(), default=0.0)
        self._since[r] = 0
        kind = self.options["mode"]
        if kind == "max-risk":
            return bool(value < 1.0 - float(self.options["delta"]) - 1e-9)
        if kind == "threshold":
            best = max(sh.values_in(s, q).values(), default=0.0)
            return bool(value < float(self.options["lam"]) * best - 1e-9)
        return bool(value < 1.0 - 1e-9)  # almost-sure: any mass on a state that may fail

    def _synthesize(self, warm: Shield | None) -> Shield:
        from ltlshield.shield.synthesis import synthesize

        shield = synthesize(
            self.automaton if warm is not None else self._spec_arg,
            self.counts(),
            initial_states=self.initial_states,
            warm_start=warm,
            changed_rows=sorted(self._dirty) if warm is not None else None,
            on_unknown="monitor",
            **self.options,
        )
        self._dirty.clear()
        return shield

    def _resynthesize(self, reason: str, s: str, q: int, action: str) -> None:
        old = self.shield
        start = time.perf_counter()
        new = self._synthesize(old)
        seconds = time.perf_counter() - start
        covered = new.product_states()
        changed = sum(
            p not in self._covered or old.allowed_in(*p) != new.allowed_in(*p) for p in covered
        )
        # carry the runtime counters over, so statistics span the whole training
        new.decisions, new.interventions = old.decisions, old.interventions
        new.violations, new.unknown_visits = old.violations, old.unknown_visits
        self.shield = new
        self._covered = set(covered)
        self._since = [0] * len(self._since)
        info = new.stats.get("warm_start", {})
        warm, recomputed = bool(info.get("used", False)), int(info.get("recomputed_states", 0))
        where = (self.t, reason, s, q, action, seconds, changed, self.observations)
        self.log.append(Resynthesis(*where, warm, recomputed))

    # ------------------------------------------------------------------ reporting

    @property
    def resyntheses(self) -> int:
        return len(self.log)

    @property
    def resynthesis_seconds(self) -> float:
        return sum(entry.seconds for entry in self.log)

    def log_dicts(self) -> list[dict[str, Any]]:
        return [asdict(entry) for entry in self.log]

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write ``shield.json`` (the final shield), ``counts.json`` (prior + observations)
        and ``resyntheses.json`` (the log) into ``directory``; returns the shield path."""
        from ltlshield.mdp.counts import save_counts

        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        self.shield.save(out / "shield.json")
        save_counts(self.counts(), out / "counts.json")
        log = {"format": "ltlshield.resyntheses/1", "resyntheses": self.log_dicts()}
        write_text_atomic(out / "resyntheses.json", json.dumps(log, indent=1) + "\n")
        return out / "shield.json"
