"""Grid map files: the DESIGN.md map, the Fig. 2 map, and file:line:col errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from design_grid import DESIGN_GRID

from ltlshield.envs.gridmap import ORIGINAL_ORDER, REPORT_ORDER, load_map, parse_map, with_order
from ltlshield.errors import FormatError, UserError

SPECS = Path(__file__).resolve().parents[1] / "specs"


def test_the_design_map_is_exactly_the_one_in_design_md():
    m = load_map(SPECS / "gridworld.map")
    assert (m.width, m.height, m.start) == (9, 9, (0, 0))
    assert m.bombs == {(4, 2), (0, 3), (7, 4), (3, 5)}
    assert dict(m.goals) == {
        "pink": {(8, 0)},
        "blue": {(0, 1), (1, 1), (0, 2), (1, 2)},
        "green": {(2, 7)},
        "yellow": {(7, 7), (7, 8)},
    }
    expected_walls = {
        (x, y)
        for y, row in enumerate(DESIGN_GRID.splitlines())
        for x, ch in enumerate(row.split())
        if ch == "#"
    }
    assert m.walls == expected_walls and len(m.walls) == 19
    assert m.order == REPORT_ORDER
    assert all(m.fail_of((x, y)) == 0.0 for x in range(9) for y in range(9))


def test_fig2_map_regions_and_barrier():
    m = load_map(SPECS / "gridworld-fig2.map")
    assert m.bombs == {(1, 4), (6, 4)}
    assert m.region_of((1, 4)) == "cyan" and m.fail_of((1, 4)) == 0.4
    assert m.region_of((6, 4)) == "purple" and m.fail_of((6, 4)) == 0.2
    assert m.fail_of((4, 2)) == 0.0 and m.region_of((4, 2)) is None
    # row 4 is a barrier: only the two bomb cells are not walls
    assert {x for x in range(9) if (x, 4) not in m.walls} == {1, 6}


def _reachable(m, sources, obstacles):
    """Cells reachable from ``sources`` by moves that avoid ``obstacles`` (BFS)."""
    seen, todo = set(sources), list(sources)
    while todo:
        x, y = todo.pop()
        for nxt in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if m.in_bounds(nxt) and nxt not in obstacles and nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


@pytest.mark.parametrize("name", ["gridworld-fig2.map", "gridworld-fig2-long.map"])
def test_every_path_from_blue_to_green_crosses_a_bomb(name):
    m = load_map(SPECS / name)
    blue, green = m.goal_cells("blue"), m.goal_cells("green")
    assert not _reachable(m, blue, m.walls | m.bombs) & green  # bombs removed: no path
    assert green <= _reachable(m, blue, m.walls)  # with them: green is reachable
    for bomb in m.bombs:  # and each bomb alone opens a route
        others = m.bombs - {bomb}
        assert green <= _reachable(m, blue, m.walls | others), bomb
    # moves succeed outside the two regions
    free = {(x, y) for x in range(m.width) for y in range(m.height)} - m.walls
    assert {c for c in free if m.fail_of(c) > 0} == {
        c for r in m.regions for c in r.cells if c not in m.walls
    }


def test_long_map_is_fig2_with_the_middle_stretched():
    short, long_ = (
        load_map(SPECS / "gridworld-fig2.map"),
        load_map(SPECS / "gridworld-fig2-long.map"),
    )
    assert (long_.width, long_.height) == (21, 9) and long_.order == short.order == REPORT_ORDER
    assert long_.bombs == {(1, 4), (18, 4)} and long_.start == short.start
    assert long_.region_of((1, 4)) == "cyan" and long_.fail_of((1, 4)) == 0.4
    assert long_.region_of((18, 4)) == "purple" and long_.fail_of((18, 4)) == 0.2
    k = long_.width - short.width  # extra columns, copies of column x=3

    def column(m, x):
        return [
            ("#" if (x, y) in m.walls else "*" if (x, y) in m.bombs else m.goal_of((x, y)) or ".",
             m.fail_of((x, y)))
            for y in range(m.height)
        ]  # fmt: skip

    for x in range(short.width):
        assert column(long_, x if x < 4 else x + k) == column(short, x), x
    for x in range(4, 4 + k):
        assert column(long_, x) == column(short, 3), x


def test_default_order_and_the_original_order_is_selectable():
    m = parse_map("grid:\n S P B G Y\n")
    assert m.order == REPORT_ORDER
    m2 = parse_map("order: original\ngrid:\n S P B G Y\n")
    assert m2.order == ORIGINAL_ORDER
    assert with_order(m, ORIGINAL_ORDER).order == ORIGINAL_ORDER
    with pytest.raises(UserError):
        with_order(m, ("pink", "red"))


def test_comments_custom_goals_and_regions():
    text = """\
// a comment
name: tiny   // trailing comment
goal R: red
region f: fog 0.25
fail: 0.1
order: red
grid:
  S . R
  # * .
regions:
  . f f
  . . .
"""
    m = parse_map(text, "tiny.map")
    assert m.name == "tiny" and m.order == ("red",)
    assert m.fail_of((1, 0)) == 0.25 and m.fail_of((0, 0)) == 0.1
    assert m.walls == {(0, 1)} and m.bombs == {(1, 1)}


@pytest.mark.parametrize(
    ("text", "where", "what"),
    [
        ("grid:\n S . x\n", "m.map:2:6", "unknown cell 'x'"),
        ("grid:\n S . .\n . .\n", "m.map:3:", "expected 3 cells"),
        ("grid:\n . . P\n", "m.map:1:1", "start cell"),
        ("grid:\n S S P\n", "m.map:2:4", "second start"),
        ("fail: 1.5\ngrid:\n S P\n", "m.map:1:7", "probability in [0, 1)"),
        ("fail: abc\ngrid:\n S P\n", "m.map:1:7", "probability"),
        ("colour: red\ngrid:\n S P\n", "m.map:1:1", "unknown key 'colour'"),
        ("order: pink, red\ngrid:\n S P\n", "m.map:1:8", "goal 'red'"),
        ("region c: cyan 0.4\ngrid:\n S P\n", "m.map:1:1", "no 'regions:' section"),
        ("grid:\n S P\nregions:\n . z\n", "m.map:4:4", "undeclared region letter 'z'"),
        ("region cc: cyan 0.4\ngrid:\n S P\n", "m.map:1:", "single letter"),
        ("name: a\n", "m.map:2:1", "'grid:' section"),
        ("just words\n", "m.map:1:1", "key: value"),
        ("grid:\n S .\n", "m.map:1:1", "at least one goal"),
    ],
)
def test_map_errors_name_file_line_and_column(text, where, what):
    with pytest.raises(FormatError) as err:
        parse_map(text, "m.map")
    message = str(err.value)
    assert message.startswith(where), message
    assert what in message
    assert "\n" not in message


def test_missing_map_file_is_a_user_error(tmp_path):
    with pytest.raises(FormatError, match="cannot read map file"):
        load_map(tmp_path / "nope.map")
