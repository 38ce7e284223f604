"""Which route the learner alone should take (exact route values), and the shields' per-action
risks on both Fig. 2 maps: the default bound lies between the cyan and the purple step."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from ltlshield.envs.gridmap import load_map, parse_map
from ltlshield.experiments.config import DEFAULT_DELTA, TrainConfig
from ltlshield.experiments.risks import bomb_risks
from ltlshield.experiments.routes import entry_cell, route_values

SPECS = Path(__file__).resolve().parents[1] / "specs"
MAPS = ["gridworld-fig2.map", "gridworld-fig2-long.map"]


@pytest.mark.parametrize("name", MAPS)
def test_shield_risks_put_the_default_bound_between_cyan_and_purple(name):
    gmap = load_map(SPECS / name)
    risks = bomb_risks(gmap, SPECS / "gridworld.ltl", TrainConfig())
    by_region: dict[str, list[float]] = {}
    for r in risks:
        by_region.setdefault(r.region, []).append(r.risk_true)
        assert r.risk_nominal == pytest.approx(0.0, abs=1e-12)  # moves succeed: no risk
    # (1 - p_c) * p^2 for the step onto the bomb (docs/gridworld.md)
    assert by_region["cyan"] == pytest.approx([0.6 * 0.16] * 2)
    assert by_region["purple"] == pytest.approx([0.8 * 0.04] * 2)
    assert max(by_region["purple"]) < DEFAULT_DELTA < min(by_region["cyan"])


def test_purple_is_reward_optimal_on_fig2_and_cyan_on_the_long_map():
    fig2 = route_values(load_map(SPECS / "gridworld-fig2.map"), 0.99)
    long_ = route_values(load_map(SPECS / "gridworld-fig2-long.map"), 0.99)
    assert fig2.best == "purple" and long_.best == "cyan"
    for c in (fig2, long_):
        assert c.of("cyan").start == (1, 1)  # entered from pink along row 0
        assert c.of("cyan").survival == pytest.approx(0.84)  # 1 - 0.4^2
        assert c.of("purple").survival == pytest.approx(0.96)  # 1 - 0.2^2
        assert c.break_even("cyan", "purple") == pytest.approx(
            math.log(0.84 / 0.96) / math.log(0.99)
        )
    detour = long_.of("purple").steps - long_.of("cyan").steps
    assert detour > 2 * long_.break_even("cyan", "purple")  # a clear margin
    short_detour = fig2.of("purple").steps - fig2.of("cyan").steps
    assert short_detour < fig2.break_even("cyan", "purple")
    # the cyan route is the same on both maps
    assert long_.of("cyan").value == pytest.approx(fig2.of("cyan").value)


def test_route_value_of_a_corridor_is_exact():
    # S B . * . G in a row: from blue, 4 moves; the bomb cell's move fails with 0.5
    m = parse_map(
        "order: blue, green\nregion r: red 0.5\ngrid:\n S B . * . G\nregions:\n . . . r . .\n"
    )
    c = route_values(m, 0.9)
    (only,) = c.routes
    assert entry_cell(m, "green", "blue") == (1, 0)
    # on the bomb: leave at once (1/2) or after one failure (1/4); a second failure violates
    assert only.survival == pytest.approx(0.75)
    assert only.value == pytest.approx(0.9**4 * 0.5 + 0.9**5 * 0.25)
    assert only.expected_steps == pytest.approx((4 * 0.5 + 5 * 0.25) / 0.75)
