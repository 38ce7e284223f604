"""Saving an online shield: ``shield.json``, ``counts.json``, ``resyntheses.json``, ``online.json``.

``OnlineSaving`` (a base of ``OnlineShield``, shield/online.py) writes what the learner knows
so that ``OnlineShield.load`` resumes it exactly: options, states, labels, the prior and the
observations kept apart, the log, counters and position (the format is read back by
shield/online_file.py).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ltlshield.atomic import write_text_atomic
from ltlshield.errors import RuntimeShieldError
from ltlshield.shield import online_base
from ltlshield.shield.online_check import OnlineRecheck
from ltlshield.shield.online_cursor import Resynthesis
from ltlshield.shield.online_file import FORMAT
from ltlshield.shield.runtime import Shield
from ltlshield.shield.store import CellCounts

if TYPE_CHECKING:
    from ltlshield.shield.synthesis import SpecParts

__all__ = ["OnlineSaving"]


class OnlineSaving(OnlineRecheck):
    """``save`` and the ``online.json`` object (module docstring)."""

    spec_text: str
    _parts: SpecParts
    initial_states: tuple[str, ...] | None
    min_new_samples: int
    value_check: bool
    skip_unchanged: bool
    t: int
    log: list[Resynthesis]
    shield: Shield

    def log_dicts(self) -> list[dict[str, Any]]:
        return [asdict(entry) for entry in self.log]

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write ``shield.json`` (the current shield), ``counts.json`` (prior + observations),
        ``resyntheses.json`` (the log) and ``online.json`` (everything ``load`` needs to
        resume: options, states, labels, prior and counts kept apart, log, counters) into
        ``directory``; returns the shield path."""
        from ltlshield.mdp.counts import save_counts

        if self.table is None:
            raise RuntimeShieldError("nothing to save yet: the online shield knows no state")
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        self.table.save(out / "shield.json")
        save_counts(self.counts(), out / "counts.json")
        log = {"format": "ltlshield.resyntheses/1", "resyntheses": self.log_dicts()}
        write_text_atomic(out / "resyntheses.json", json.dumps(log, indent=1) + "\n")
        write_text_atomic(out / "online.json", json.dumps(self._state_obj(), indent=1) + "\n")
        return out / "shield.json"

    def _labels_obj(self) -> dict[str, list[str]]:
        sets = self._label_sets
        pairs = zip(self._states, self._state_label, strict=True)
        return {s: sorted(sets[k]) for s, k in pairs if sets[k]}

    def _state_obj(self) -> dict[str, Any]:
        states, actions, n_a = self._states, self._actions, len(self._actions)
        prior: dict[str, dict[str, dict[str, float]]] = {}
        for r, row in self._prior_rows.items():
            if row:
                by = prior.setdefault(states[r // n_a], {})
                by[actions[r % n_a]] = {states[j]: w for j, w in row.items()}
        to_json = getattr(self.store, "to_json_obj", None)
        if callable(to_json):
            store_obj = to_json()
        else:
            cells = CellCounts()
            for s1, a1, counted in self.store.rows(self._states, self._actions):
                for s2, n in counted.items():
                    for _ in range(int(n)):
                        cells.record(s1, a1, s2)
            store_obj = cells.to_json_obj()
        return {
            "format": FORMAT,
            "spec": self.spec_text,
            "automaton": self.automaton.to_json_obj(),
            "state_props": list(self._parts.state_props),
            "action_props": list(self._parts.action_props),
            "rule": self.rule.to_json_obj(),
            "actions": list(actions),
            "states": list(states),
            "labels": self._labels_obj(),
            "starts": list(self._starts),
            "initial_states": None if self.initial_states is None else list(self.initial_states),
            "options": {
                "prior_weight": self.prior_weight, "min_new_samples": self.min_new_samples,
                "value_check": self.value_check, "unknown": self.unknown,
                "skip_unchanged": self.skip_unchanged,
                "initial": self._initial_name,
            },
            "prior": prior,
            "store": store_obj,
            "t": self.t,
            "observations": self.observations,
            "counters": self.shield.counters(),
            "at": [self.shield.state, self.shield.q],
            "base": online_base.saved_obj(self._base),
            "dirty": self._pending.with_rows(self._dirty.rows()).tolist(),
            "new_states": self._new_states,
            "log": self.log_dicts(),
        }  # fmt: skip
