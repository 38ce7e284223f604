"""The deep agent path: MaskablePPO driven through ShieldWrapper (skipped without the extra)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ltlshield.agents.ppo import MISSING, deep_available

SPECS = Path(__file__).resolve().parents[1] / "specs"
needs_deep = pytest.mark.skipif(not deep_available(), reason="needs the 'deep' extra (torch, sb3)")


def test_missing_extra_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import ltlshield.agents.ppo as ppo

    monkeypatch.setattr(ppo, "deep_available", lambda: False)
    with pytest.raises(ImportError, match=r"pip install torch==2.13.0"):
        ppo.make_ppo(object())
    assert "deep" in MISSING


@needs_deep
def test_masked_ppo_only_takes_allowed_actions() -> None:
    from ltlshield.envs.gridmap import load_map
    from ltlshield.experiments.continuous import ContinuousConfig, train_run
    from ltlshield.logic.parser import load_spec_or_formula

    gmap = load_map(SPECS / "gridworld-fig2.map")
    spec = load_spec_or_formula(str(SPECS / "gridworld.ltl"))
    cfg = ContinuousConfig(
        shield="offline", agent="ppo", steps=512, seed=0, curve_points=5, eval_episodes=1, noise=0.0
    )
    result, _shield, _rec = train_run(gmap, spec, cfg)
    assert result.steps >= 512
    # the policy samples from the shield's mask, so the shield never replaces a proposal,
    # and (without noise) moves into walls or off the map, which the mask forbids, never happen
    assert result.interventions == 0
    assert result.wall_hits == 0


@needs_deep
def test_action_masks_reach_sb3_through_the_wrappers() -> None:
    from sb3_contrib.common.maskable.utils import get_action_masks
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ltlshield.envs.gridmap import load_map
    from ltlshield.experiments.continuous import ContinuousConfig, make_training_env
    from ltlshield.logic.parser import load_spec_or_formula

    gmap = load_map(SPECS / "gridworld-fig2.map")
    spec = load_spec_or_formula(str(SPECS / "gridworld.ltl"))
    env, _base, _shield = make_training_env(gmap, spec, ContinuousConfig(shield="offline"))
    vec = DummyVecEnv([lambda: env])
    vec.reset()
    masks = get_action_masks(vec)
    # at the start (0, 0): up and left leave the map
    assert masks.shape == (1, 5) and masks[0].tolist() == [True, True, False, False, True]
    assert np.array_equal(masks[0], env.action_masks())
