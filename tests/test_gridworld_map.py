"""Grid map files: the DESIGN.md map, the Fig. 2 map, and file:line:col errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltlshield.envs.gridmap import ORIGINAL_ORDER, REPORT_ORDER, load_map, parse_map, with_order
from ltlshield.errors import FormatError, UserError

SPECS = Path(__file__).resolve().parents[1] / "specs"

DESIGN_GRID = """\
S . . . . . . . P
B B # # # # # # #
B B . . * . . . .
* . # # . . . . .
. . . . . . . * .
. . . * . # . # #
. # # # . # . . .
. # G # . . # Y .
. . . . . . . Y .
"""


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
