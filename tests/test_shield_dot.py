"""DOT views: they render with Graphviz and show what the table says."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest
from test_shield_gridworld import grid
from test_shield_support import bomb_monitor, grid_monitor, random_mdp

from ltlshield.errors import UserError
from ltlshield.shield.export import automaton_dot, product_dot, select_region, shield_dot
from ltlshield.shield.synthesis import synthesize

needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz dot not installed")


def render(text: str, tmp_path) -> bytes:
    src = tmp_path / "x.dot"
    src.write_text(text)
    out = subprocess.run(["dot", "-Tpng", str(src)], capture_output=True, check=True, timeout=60)
    assert out.stdout.startswith(b"\x89PNG") and not out.stderr.strip(), out.stderr
    return out.stdout


@pytest.fixture(scope="module")
def grid_shield():
    mdp, _, _ = grid()
    return synthesize(grid_monitor(), mdp)


@needs_dot
def test_grid_views_render(grid_shield, tmp_path):
    render(shield_dot(grid_shield), tmp_path)
    render(shield_dot(grid_shield, product=True), tmp_path)
    render(shield_dot(grid_shield, product=True, region="state:4,2", radius=1), tmp_path)


@needs_dot
def test_random_product_view_renders_with_labels(tmp_path):
    mdp = random_mdp(np.random.default_rng(2), n_states=8, p_bomb=0.5)
    sh = synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.1, horizon=4)
    text = shield_dot(sh, product=True)
    render(text, tmp_path)
    assert "layout=neato" not in text  # not a grid: plain dot layout with action labels
    blocked = sum(len(sh.actions) - len(sh.allowed_in(s, q)) for s, q in sh.product_states())
    assert blocked > 0 and ("color=red" in text or "✗" in text)


def test_automaton_view_has_every_state_and_edge():
    aut = grid_monitor()
    text = automaton_dot(aut, title="t")
    for q in range(aut.n_states):
        assert re.search(rf"\b{q}\b", text)
    assert text.count("->") >= len(aut.edges) + 1  # edges plus the initial arrow


def test_product_view_marks_blocked_actions(grid_shield):
    text = product_dot(grid_shield)
    # (4,2) is a bomb: in q1 staying is blocked (third step) and up runs into a wall
    line = next(x for x in text.splitlines() if '"4,2 | q1' in x)
    assert "✗ up,stay" in line
    start = next(x for x in text.splitlines() if '"0,0 | q0' in x)
    assert "✗ left,up" in start and "peripheries=2" in start
    nodes = re.findall(r"^\s+p\d+ \[", text, flags=re.M)
    outside = [n for n in grid_shield.product_states() if n[0] == "outside"]
    assert len(nodes) == len(grid_shield.product_states()) - len(outside)  # no grid cell


def test_regions(grid_shield):
    everything = select_region(grid_shield, "reachable", 1)
    assert everything == grid_shield.product_states()
    one = select_region(grid_shield, "state:4,2", 0)
    assert {s for s, _ in one} == {"4,2"}
    around = select_region(grid_shield, "state:4,2", 1)
    assert set(one) < set(around) and {"3,2", "5,2", "4,3"} <= {s for s, _ in around}
    assert select_region(grid_shield, "fallback", 0) == [
        n for n in grid_shield.product_states() if grid_shield.fallback_in(*n)
    ]
    with pytest.raises(UserError, match="contains no product state"):
        select_region(grid_shield, "state:9,9", 1)
    with pytest.raises(UserError, match="unknown region"):
        select_region(grid_shield, "bogus", 1)
    with pytest.raises(UserError, match="limit 10"):
        product_dot(grid_shield, max_nodes=10)
