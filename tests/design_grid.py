"""DESIGN.md's 9x9 Grid-world map, copied by hand: the independent reference for the tests.

The map file parser and the brute-force shield check both compare against this text, never
against specs/gridworld.map.
"""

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
