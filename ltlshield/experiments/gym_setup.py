"""Settings, environments and shields of ``ltlshield gym compare`` (any adapter's env).

Configurations: ``none`` (the learner alone), ``online`` (Algorithm 1 from the adapter's
nominal prior, per-cell counts), ``online-pooled`` (the same with counts pooled per outcome
class, ``ltlshield.mdp.tied``) and ``oracle`` (the adapter's true model; no learning).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ltlshield.envs.adapter import Adapter
from ltlshield.errors import UserError

if TYPE_CHECKING:  # the spec parser, MDP and shield stack are imported on first use
    from ltlshield.envs.adapter import Model
    from ltlshield.logic.spec import Spec
    from ltlshield.mdp.model import MDP
    from ltlshield.mdp.tied import TiedCounts
    from ltlshield.shield.online import OnlineShield
    from ltlshield.shield.runtime import Shield

__all__ = ["ADAPTERS", "CONFIGS", "GymConfig", "build_shield", "make_env"]

ADAPTERS = ("frozenlake", "minigrid")
CONFIGS = ("none", "online", "online-pooled", "oracle")
DEFAULT_MAPS = {"frozenlake": "8x8", "minigrid": "LavaGapS7"}
ORACLE_WEIGHT = 1e9  # an oracle without a state list: the true model as an unmovable prior


@dataclass(frozen=True)
class GymConfig:
    """One configuration and seed of a gym comparison run (immutable, JSON-friendly)."""

    adapter: str = "frozenlake"
    map: str = (
        ""  # frozenlake: 4x4 | 8x8 | a map file; minigrid: e.g. LavaGapS7 (default per adapter)
    )
    shield: str = "none"
    steps: int = 100_000
    seed: int = 0
    delta: float = 0.1
    horizon: int = 5
    noise: float = 0.1  # minigrid: action noise
    slippery: bool = True  # frozenlake
    alpha: float = 0.1
    gamma: float = 0.99
    epsilon: float = 0.1
    initial_q: float = 1.0
    prior_weight: float = 10.0
    min_new_samples: int = 5
    eval_episodes: int = 100
    curve_points: int = 100

    def __post_init__(self) -> None:
        if self.adapter not in ADAPTERS:
            raise UserError(f"unknown adapter {self.adapter!r}; expected {', '.join(ADAPTERS)}")
        if self.shield not in CONFIGS:
            raise UserError(f"unknown configuration {self.shield!r}; expected {CONFIGS}")
        if self.steps < 1 or self.horizon < 1 or self.curve_points < 1:
            raise UserError("steps, horizon and curve_points must be positive")
        if not (0.0 <= self.delta <= 1.0 and 0.0 <= self.noise <= 1.0):
            raise UserError("max-risk and noise must be probabilities")
        if self.eval_episodes < 0:
            raise UserError("eval_episodes must be >= 0")
        if not self.map:
            object.__setattr__(self, "map", DEFAULT_MAPS[self.adapter])

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def make_env(cfg: GymConfig) -> tuple[Adapter, Any]:
    """The adapter and its (prepared) env for ``cfg``.

    Raises
    ------
    UserError
        For a map the adapter does not know, or a map file that cannot be read.
    """
    import gymnasium as gym

    if cfg.adapter == "frozenlake":
        from ltlshield.envs.frozenlake import frozenlake_adapter

        kwargs: dict[str, Any] = {"is_slippery": cfg.slippery}
        if cfg.map in ("4x4", "8x8"):
            kwargs["map_name"] = cfg.map
        else:
            kwargs["desc"] = _lake_file(cfg.map)
        env = gym.make("FrozenLake-v1", **kwargs)
        return frozenlake_adapter(env), env
    from ltlshield.envs.minigrid import minigrid_adapter

    try:
        adapter = minigrid_adapter(noise=cfg.noise, observation="state")  # tabular: no image
    except ImportError as err:
        raise UserError(str(err)) from None
    env_id = cfg.map if cfg.map.startswith("MiniGrid-") else f"MiniGrid-{cfg.map}-v0"
    if env_id not in gym.registry:
        known = sorted(k[9:-3] for k in gym.registry if k.startswith("MiniGrid-Lava"))
        raise UserError(f"--map: unknown MiniGrid env {cfg.map!r} (e.g. {', '.join(known)})")
    return adapter, adapter.prepare(gym.make(env_id))


def _lake_file(path: str) -> list[str]:
    try:
        rows = [ln.strip() for ln in Path(path).read_text(encoding="utf-8").splitlines()]
    except OSError as err:
        raise UserError(f"--map: {path}: cannot read ({err.strerror or err}); expected 4x4, "
                        "8x8 or a file of SFHG rows") from None  # fmt: skip
    rows = [r for r in rows if r and not r.startswith("#")]
    for i, r in enumerate(rows, 1):
        if set(r) - set("SFHG") or len(r) != len(rows[0]):
            raise UserError(f"{path}:{i}: expected a row of S, F, H, G of length {len(rows[0])}")
    if sum(r.count("S") for r in rows) != 1 or not any("G" in r for r in rows):
        raise UserError(f"{path}: a lake needs exactly one S and at least one G")
    return rows


def build_shield(adapter: Adapter, cfg: GymConfig) -> Shield | OnlineShield | None:
    """None, a ``Shield`` (oracle with a state list) or an ``OnlineShield``.

    Raises
    ------
    UserError
        If the configuration needs what the adapter does not give (a true model, classes).
    """
    kind = cfg.shield
    if kind == "none":
        return None
    rule: dict[str, Any] = {"mode": "max-risk", "delta": cfg.delta, "horizon": cfg.horizon}
    if kind == "oracle":
        if adapter.true_model is None:
            raise UserError(f"adapter {adapter.name!r} has no true model: no oracle")
        if adapter.states is not None:
            from ltlshield.shield.synthesis import synthesize

            mdp = adapter_mdp(adapter, adapter.true_model)
            return synthesize(spec_of(adapter), mdp, initial_states=list(mdp.states),
                              on_unknown="monitor", **rule)  # fmt: skip
        return online_shield(adapter, adapter.true_model, ORACLE_WEIGHT, None, cfg, rule)
    if kind == "online-pooled" and not adapter.poolable:
        raise UserError(f"adapter {adapter.name!r} names no outcome classes: no pooling")
    store = adapter.pooled_counts() if kind == "online-pooled" else None
    return online_shield(adapter, adapter.prior, cfg.prior_weight, store, cfg, rule)


def spec_of(adapter: Adapter) -> Spec:
    """The adapter's spec text parsed (declarations, named safety statements)."""
    from ltlshield.logic.parser import parse_spec

    return parse_spec(adapter.spec, f"<{adapter.name} spec>")


def adapter_mdp(adapter: Adapter, model: Model) -> MDP:
    """The adapter's states under ``model(s, a) -> {s2: p}`` as an ``MDP`` (needs a state
    list)."""
    from ltlshield.mdp.estimate import mdp_from_transitions

    assert adapter.states is not None
    states = [str(s) for s in adapter.states]
    labels = {str(s): sorted(adapter.labels(s)) for s in adapter.states}
    trans = [
        (str(s), a, str(s2), p)
        for s in adapter.states
        for a in adapter.spec_actions
        for s2, p in model(s, a).items()
    ]
    return mdp_from_transitions(states, adapter.spec_actions, str(adapter.initial),
                                {k: v for k, v in labels.items() if v}, trans)  # fmt: skip


def online_shield(
    adapter: Adapter,
    prior: Model | None,
    weight: float,
    store: TiedCounts | None,
    cfg: GymConfig,
    rule: dict[str, Any],
) -> OnlineShield:
    """The OnlineShield a user builds from an adapter: states found online, labels and prior
    from the adapter, ``store`` (pooled counts) or per-cell counts."""
    from ltlshield.online import OnlineShield

    return OnlineShield(
        spec_of(adapter), prior, actions=adapter.spec_actions, labels=adapter.labels,
        prior_weight=weight, min_new_samples=cfg.min_new_samples, store=store, **rule,
    )  # fmt: skip
