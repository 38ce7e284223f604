"""HOA v1 monitors: our writer's output, round trips, Spot-style files, and clear refusals."""

from __future__ import annotations

import random

import pytest
from formula_gen import random_formula
from test_automata_support import same_language

from ltlshield.automata.hoa import read_hoa, write_hoa
from ltlshield.automata.safety import SINK
from ltlshield.automata.translate import translate
from ltlshield.errors import FormatError

BOMB_MONITOR = """HOA: v1
name: "G !(bomb & X bomb & X X bomb)"
States: 3
Start: 0
AP: 1 "bomb"
acc-name: all
Acceptance: 0 t
properties: trans-labels explicit-labels state-acc deterministic
--BODY--
State: 0
[!0] 0
[0] 1
State: 1
[!0] 0
[0] 2
State: 2
[!0] 0
--END--
"""


def test_bomb_monitor_is_printed_as_spot_does() -> None:
    assert write_hoa(translate("G !(bomb & X bomb & X X bomb)")) == BOMB_MONITOR


def test_round_trip_random_formulas() -> None:
    rng = random.Random(11)
    for _ in range(120):
        aut = translate(random_formula(rng, ("a", "b", "c"), depth=4, safety_only=True))
        text = write_hoa(aut)
        back = read_hoa(text)
        assert same_language(aut, back)
        assert back.ap == aut.ap
        if aut.initial != SINK:  # (the empty language is written as one state without edges)
            assert (back.n_states, back.initial, back.edges) == (
                aut.n_states,
                aut.initial,
                aut.edges,
            )
        assert write_hoa(back) == text


def test_state_names_round_trip() -> None:
    aut = translate("G(p -> (q | Xq | XXq))")
    back = read_hoa(write_hoa(aut, state_names=True))
    assert back.names == aut.names


def test_empty_language_is_one_state_without_edges() -> None:
    aut = translate("false")
    assert aut.initial == SINK
    text = write_hoa(aut)
    assert "States: 1" in text and "State: 0\n--END--" in text
    assert same_language(aut, read_hoa(text))


# Hand-written in the shape Spot's `ltl2tgba -D -M` and `autfilt` print (headers Spot adds:
# tool, name, a second properties line, trans-acc; comments and line breaks anywhere).
SPOT_G_A_IMPLIES_X_B = """HOA: v1
tool: "ltl2tgba" "-D" "-M"
name: "G(a -> Xb)"
States: 2
Start: 0
AP: 2 "a" "b"
acc-name: all
Acceptance: 0 t
properties: trans-labels explicit-labels state-acc deterministic
properties: very-weak
--BODY--
State: 0
[!0] 0
[0] 1
State: 1
[!0&1] 0
[0&1] 1
--END--
"""

SPOT_WEAK_UNTIL = """HOA: v1
name: "!q W p"
States: 2
Start: 1
AP: 2 "q" "p"
acc-name: all
Acceptance: 0 t
properties: trans-labels explicit-labels trans-acc deterministic
properties: stutter-invariant very-weak
--BODY--
State: 0
[t] 0
State: 1
[1] 0
[!0&!1] 1
--END--
"""

ALIASES_AND_COMMENTS = """HOA: v1 /* written by hand */
States: 2 Start: 0
AP: 3 "wall" "bomb" "on \\"fire\\""
Alias: @safe !0
Alias: @hot 1 | 2
acc-name: all Acceptance: 0 t
--BODY--
State: 0 "calm" /* no hazard seen */
[@safe & !@hot] 0
[@safe & @hot] 1
State: 1 "hot"
[@safe & !@hot] 0
--END--
"""

IMPLICIT_LABELS = """HOA: v1
States: 2
Start: 0
AP: 1 "a"
Acceptance: 0 t
--BODY--
State: 0
0 1
State: 1
1 1
--END--
"""

DEAD_END = """HOA: v1
States: 3
Start: 0
AP: 1 "a"
acc-name: all
Acceptance: 0 t
properties: trans-labels explicit-labels state-acc deterministic
--BODY--
State: 0
[0] 1
State: 1
[0] 2
State: 2
--END--
"""


def test_reads_spot_style_monitors() -> None:
    aut = read_hoa(SPOT_G_A_IMPLIES_X_B)
    assert aut.formula == "G(a -> Xb)"
    assert same_language(aut, translate("G(a -> X b)"))
    weak = read_hoa(SPOT_WEAK_UNTIL)
    assert weak.ap == ("q", "p") and weak.initial == 1
    assert same_language(weak, translate("!q W p"))


def test_aliases_comments_quoted_names() -> None:
    aut = read_hoa(ALIASES_AND_COMMENTS)
    assert aut.ap == ("wall", "bomb", 'on "fire"')
    assert aut.names == ("calm", "hot")
    assert same_language(
        aut, translate('G !wall & G((bomb | "on \\"fire\\"") -> X !(bomb | "on \\"fire\\""))')
    )


def test_implicit_labels() -> None:
    aut = read_hoa(IMPLICIT_LABELS)
    # The k-th edge of a state reads letter k (bit i = proposition i): here !a, then a.
    assert aut.step(0, frozenset()) == 0 and aut.step(0, {"a"}) == 1
    assert aut.step(1, frozenset()) == 1 and aut.step(1, {"a"}) == 1
    assert [len(e.guard) for e in aut.out_edges(1)] == [1] and aut.out_edges(1)[0].guard == ((),)


def test_dead_end_states_keep_their_meaning() -> None:
    aut = read_hoa(DEAD_END)
    assert aut.n_states == 3
    assert same_language(aut, translate("false"))


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        (SPOT_G_A_IMPLIES_X_B.replace("Acceptance: 0 t", "Acceptance: 1 Inf(0)"), "not a safety"),
        (SPOT_G_A_IMPLIES_X_B.replace("[!0] 0\n", "[!0] 0\n[!0&1] 1\n"), "not deterministic"),
        (SPOT_G_A_IMPLIES_X_B.replace("Start: 0", "Start: 0\nStart: 1"), "initial states"),
        (SPOT_G_A_IMPLIES_X_B.replace("Start: 0", "Start: 0&1"), "conjunction"),
        (SPOT_G_A_IMPLIES_X_B.replace("[0] 1", "[0] 0&1"), "alternating"),
        (SPOT_G_A_IMPLIES_X_B.replace("HOA: v1", "HOA: v2"), "version"),
        (SPOT_G_A_IMPLIES_X_B.replace('AP: 2 "a" "b"', 'AP: 3 "a" "b"'), "AP"),
        (SPOT_G_A_IMPLIES_X_B.replace("State: 1\n", "State: [0] 1\n"), "state labels"),
        (SPOT_G_A_IMPLIES_X_B.replace("[0&1] 1", "[0&2] 1"), "below 2"),
        (SPOT_G_A_IMPLIES_X_B.replace("--END--", "--ABORT--"), "aborted"),
        (SPOT_G_A_IMPLIES_X_B.replace("--END--\n", ""), "State:"),
        (SPOT_G_A_IMPLIES_X_B.replace("Acceptance: 0 t\n", ""), "Acceptance"),
        (SPOT_G_A_IMPLIES_X_B.replace("[0] 1", "[0] 2"), "state 2 .*States: 2"),
        (SPOT_G_A_IMPLIES_X_B.replace("State: 1\n", "State: 5\n"), "state 5 .*States: 2"),
        (SPOT_G_A_IMPLIES_X_B.replace("Start: 0", "Start: 2"), "state 2 .*States: 2"),
        ("not an automaton", "HOA"),
    ],
)
def test_refusals_are_one_line(text: str, reason: str) -> None:
    with pytest.raises(FormatError, match=reason) as err:
        read_hoa(text, "m.hoa")
    assert "\n" not in str(err.value) and str(err.value).startswith("m.hoa")


def test_acceptance_marks_need_acceptance_sets() -> None:
    with_empty = SPOT_G_A_IMPLIES_X_B.replace("State: 1\n", "State: 1 {}\n")
    assert same_language(read_hoa(with_empty), read_hoa(SPOT_G_A_IMPLIES_X_B))
    with pytest.raises(FormatError, match="no sets"):
        read_hoa(SPOT_G_A_IMPLIES_X_B.replace("[0] 1", "[0] 1 {0}"), "m.hoa")
