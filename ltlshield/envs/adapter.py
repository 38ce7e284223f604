"""``Adapter``: what ltlshield needs to know about an environment, as one small value.

An adapter bundles the user's knowledge of an environment, all as plain functions:

- ``state_fn(obs, info)``: the abstract state the shield reasons about (any hashable; the
  shield names it by ``str()``);
- ``labels(state)``: the propositions true in a state (``{"hole"}``, ``{"lava"}``, ...);
- ``actions``: the spec's name of env action 0, 1, ... (``None``: an env action the spec
  does not name; ``ShieldWrapper`` blocks it, or passes it through with ``unnamed="pass"``);
- optionally ``prior(state, action) -> {next: weight}`` (what the user believes before any
  observation, e.g. "moves succeed"), ``true_model(state, action) -> {next: probability}``
  (the oracle configuration of ``ltlshield gym compare``), and ``outcome_class``/``outcomes``
  for counts pooled over rows with the same noise (``ltlshield.mdp.tied``);
- ``states``/``initial``: the state list and start, when known up front (FrozenLake, the grid
  world; MiniGrid's are found online);
- ``prepare(env)``: wrappers the environment needs first (e.g. MiniGrid's action subset and
  the info keys ``state_fn`` reads), and ``spec``: the default safety spec; ``unsafe``: the
  labels whose states count as violations in the metrics.

An event seen only on a *transition* (a reward, an ``info`` key) becomes a state label by
putting it into the abstract state: ``state_fn = lambda obs, info: (obs, bool(info["crash"]))``
and ``labels = lambda s: {"crash"} if s[1] else set()`` (docs/gym.md).

Ready adapters: ``ltlshield.envs.frozenlake.frozenlake_adapter``,
``ltlshield.envs.minigrid.minigrid_adapter`` (extra ``minigrid``) and
``ltlshield.envs.grid_adapter.gridworld_adapter``.

Examples
--------
A new adapter is a few lines; here for a corridor whose cell 3 is a pit:

>>> corridor = Adapter(
...     name="corridor",
...     actions=("left", "right"),
...     state_fn=lambda obs, info: int(obs),
...     labels=lambda s: {"pit"} if s == 3 else set(),
...     spec="G !pit",
...     unsafe=frozenset({"pit"}),
...     prior=lambda s, a: {max(s - 1, 0) if a == "left" else s + 1: 1.0},
... )
>>> sorted(corridor.labels(3)), corridor.prior(3, "left")
(['pit'], {2: 1.0})
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the count stores are imported on first use
    from ltlshield.mdp.tied import TiedCounts

__all__ = ["Adapter", "StateFn"]

StateFn = Callable[[Any, dict[str, Any]], Hashable]
Model = Callable[[Any, str], Mapping[Any, float]]


def _identity(env: Any) -> Any:
    return env


@dataclass(frozen=True)
class Adapter:
    """The user's knowledge of one environment (see the module docstring).

    Raises
    ------
    TypeError
        If a function field is not callable.
    ValueError
        If ``actions`` names an action twice, or names none.
    """

    name: str
    actions: tuple[str | None, ...]
    state_fn: StateFn
    labels: Callable[[Any], Iterable[str]]
    spec: str
    unsafe: frozenset[str] = frozenset()
    prior: Model | None = None
    true_model: Model | None = None
    outcome_class: Callable[[Any, str], Hashable | None] | None = None
    outcomes: Callable[[Any, str], Mapping[Any, Any]] | None = None
    prepare: Callable[[Any], Any] = field(default=_identity)
    states: tuple[Any, ...] | None = None  # every state, when known up front (else found online)
    initial: Any = None  # the initial state, when known up front

    def __post_init__(self) -> None:
        object.__setattr__(self, "actions", tuple(self.actions))
        object.__setattr__(self, "unsafe", frozenset(self.unsafe))
        named = [a for a in self.actions if a is not None]
        if not named:
            raise ValueError(f"adapter {self.name!r}: actions names no action")
        if len(set(named)) != len(named):
            raise ValueError(f"adapter {self.name!r}: an action is named twice in {named}")
        for key in ("state_fn", "labels", "prepare"):
            if not callable(getattr(self, key)):
                raise TypeError(f"adapter {self.name!r}: {key} must be a function")
        for key in ("prior", "true_model", "outcome_class", "outcomes"):
            value = getattr(self, key)
            if value is not None and not callable(value):
                raise TypeError(f"adapter {self.name!r}: {key} must be a function or None")
        if (self.outcome_class is None) != (self.outcomes is None):
            raise ValueError(
                f"adapter {self.name!r}: pooled counts need both outcome_class and outcomes"
            )

    @property
    def spec_actions(self) -> tuple[str, ...]:
        """The actions the spec and the shield know (env order, unnamed ones left out)."""
        return tuple(a for a in self.actions if a is not None)

    @property
    def poolable(self) -> bool:
        """True when the adapter names outcome classes (``pooled_counts`` works)."""
        return self.outcome_class is not None

    def pooled_counts(self) -> TiedCounts:
        """A fresh ``TiedCounts`` store over the adapter's outcome classes.

        Raises
        ------
        ValueError
            If the adapter names no outcome classes.
        """
        from ltlshield.mdp.tied import TiedCounts

        if self.outcome_class is None or self.outcomes is None:
            raise ValueError(f"adapter {self.name!r} names no outcome classes for pooling")
        return TiedCounts(self.outcome_class, self.outcomes)

    def is_unsafe(self, state: Any) -> bool:
        """True when ``state`` carries one of the ``unsafe`` labels (a violation of
        ``G !label``, what the metrics count)."""
        return not self.unsafe.isdisjoint(self.labels(state))

    def with_actions(self, actions: Sequence[str | None]) -> Adapter:
        """The same adapter for an env whose actions are named ``actions``."""
        from dataclasses import replace

        return replace(self, actions=tuple(actions))
