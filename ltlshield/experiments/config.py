"""Settings of one training run of the Grid-world case study (immutable, JSON-friendly)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from ltlshield.errors import UserError

SHIELDS = ("none", "offline", "online", "oracle")

# Fig. 2 map: stepping onto the cyan bomb risks (1 - 0.4) * 0.4^2 = 0.096, onto the purple one
# (1 - 0.2) * 0.2^2 = 0.032 (docs/gridworld.md); the default bound lies between the two.
DEFAULT_DELTA = 0.06
DEFAULT_HORIZON = 5  # >= 3 is needed to see the three-step bomb violation at all


@dataclass(frozen=True)
class TrainConfig:
    """One configuration and seed: which shield, how long, the learner's parameters."""

    shield: str = "none"  # none | offline (nominal model) | online (Algorithm 1) | oracle (true)
    steps: int = 100_000
    seed: int = 0
    delta: float = DEFAULT_DELTA
    horizon: int = DEFAULT_HORIZON
    max_episode_steps: int = 500
    alpha: float = 0.1
    gamma: float = 0.99
    epsilon: float = 0.1
    initial_q: float = 1.0  # optimistic: systematic exploration of a sparse-reward task
    prior_weight: float = 10.0  # nominal pseudo-counts per row (docs/gridworld.md: why 10)
    min_new_samples: int = 5
    # what a proposal the shield rejected learns: None = the transition that actually happened
    # (the learner lives in the shielded world); a number = that reward as a terminal target
    shield_penalty: float | None = None
    observe_q: bool = False  # the agent also sees the automaton state (report §2.2.4)
    curve_points: int = 100
    trip_from: str = "blue"
    trip_to: str = "green"
    eval_episodes: int = 20  # deployment: greedy episodes with the final Q table and shield

    def __post_init__(self) -> None:
        if self.shield not in SHIELDS:
            raise UserError(f"unknown shield {self.shield!r}; expected one of {', '.join(SHIELDS)}")
        if self.steps < 1:
            raise UserError(f"steps must be positive, got {self.steps}")
        if not 0.0 <= self.delta <= 1.0:
            raise UserError(f"max-risk must be in [0, 1], got {self.delta}")
        if self.horizon < 1:
            raise UserError(f"horizon must be positive, got {self.horizon}")
        if self.max_episode_steps < 1:
            raise UserError("the episode step limit must be positive")
        if self.eval_episodes < 0:
            raise UserError("eval_episodes must be >= 0")
        if self.curve_points < 1:
            raise UserError("curve_points must be positive")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
