"""A deep agent under the shield: sb3-contrib's ``MaskablePPO`` fed with the shield's masks.

The environment is a (single) Gymnasium env whose outermost wrapper has ``action_masks()`` —
``ShieldWrapper`` has it, and so does ``experiments.continuous.RunRecorder`` around one —
so the policy only samples actions the shield allows: with masks, the shield never has to
replace a proposal. ``masked=False`` trains the same algorithm without masks (the learner
alone, or a shield that replaces proposals after the fact).

Needs the optional extra ``deep`` (PyTorch + sb3-contrib). Install the CPU build of PyTorch
first (``pip install torch==2.13.0``; a plain ``torch`` requirement pulls a CUDA build of
several GB), then ``pip install -e .[deep]``.

Examples
--------
>>> from ltlshield.agents.ppo import deep_available
>>> isinstance(deep_available(), bool)
True
"""

from __future__ import annotations

from typing import Any

__all__ = ["deep_available", "make_ppo", "train_ppo"]

MISSING = (
    "PPO needs the optional extra 'deep': pip install torch==2.13.0 (the CPU build), "
    "then pip install -e .[deep] (sb3-contrib)"
)


def deep_available() -> bool:
    """True when torch and sb3-contrib can be imported."""
    try:
        import sb3_contrib  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


def make_ppo(env: Any, *, seed: int = 0, gamma: float = 0.99, **kwargs: Any) -> Any:
    """A ``MaskablePPO`` on ``env`` (``MultiInputPolicy`` for Dict observations), CPU only,
    small defaults for short runs (``n_steps=512``, ``batch_size=64``); ``kwargs`` override.

    Raises
    ------
    ImportError
        The ``deep`` extra is not installed (the message says how to install it).
    """
    if not deep_available():
        raise ImportError(MISSING)
    import gymnasium as gym
    import torch
    from sb3_contrib import MaskablePPO

    torch.set_num_threads(1)  # the machines this runs on are small and shared
    policy = (
        "MultiInputPolicy" if isinstance(env.observation_space, gym.spaces.Dict) else ("MlpPolicy")
    )
    options: dict[str, Any] = {
        "n_steps": 512,
        "batch_size": 64,
        "n_epochs": 4,
        "learning_rate": 3e-4,
        "ent_coef": 0.01,
    }
    options.update(kwargs)
    return MaskablePPO(policy, env, gamma=gamma, seed=seed, device="cpu", verbose=0, **options)


def train_ppo(
    env: Any,
    steps: int,
    *,
    seed: int = 0,
    gamma: float = 0.99,
    masked: bool = True,
    **kwargs: Any,
) -> Any:
    """Train ``make_ppo(env)`` for ``steps`` environment steps; returns the model.

    ``masked``: use ``env.action_masks()`` (the shield's mask) when sampling actions.
    """
    model = make_ppo(env, seed=seed, gamma=gamma, **kwargs)
    model.learn(total_timesteps=int(steps), use_masking=masked)
    return model
