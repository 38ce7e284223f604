"""Shields with prioritized safety lines (``safety[N]``) on FrozenLake, where the plain
conjunction fails: the "do not linger" line cannot be met, every action ties at 0 and the
plain shield allows stepping into a hole; the prioritized shield does not."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from ltlshield.logic.parser import parse_spec
from ltlshield.shield.synthesis import solver_state, synthesize

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from frozenlake_priorities import (  # noqa: E402  (the experiment script is the fixture)
    HOLES_ONLY,
    PLAIN,
    PRIORITIZED,
    frozenlake_mdp,
    make_env,
    run,
)

MODES = [
    {"mode": "almost-sure"},
    {"mode": "max-risk", "delta": 0.1},
    {"mode": "threshold", "lam": 0.9},
]


@pytest.fixture(scope="module")
def mdp():  # type: ignore[no-untyped-def]
    return frozenlake_mdp(make_env())


def shield(text: str, mdp, **mode):  # type: ignore[no-untyped-def]
    kw = {"horizon": 5, **mode}
    return synthesize(parse_spec(text, source="fl.ltl"), mdp, on_unknown="monitor", **kw)


def walk(sh) -> None:  # type: ignore[no-untyped-def]
    """0 -right-> 1 -right-> 2 -down-> 6: the third step lingers on the ice (1, 2 frozen)."""
    sh.reset("0")
    for action, cell in (("right", "1"), ("right", "2"), ("down", "6")):
        sh.step(action, cell)


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m["mode"])
def test_plain_conjunction_allows_a_hole_the_prioritized_shield_does_not(mdp, mode) -> None:  # type: ignore[no-untyped-def]
    plain, prio = shield(PLAIN, mdp, **mode), shield(PRIORITIZED, mdp, **mode)
    walk(plain)
    walk(prio)
    # the conjunction is violated: the plain shield restarts its monitor in (6, q0), covered
    # since issue 9 (defect 1: restarts are in the table), but every value is 0 there, so
    # every action is allowed, holes included
    assert plain.violations == 1 and plain.unknown_visits == 0 and plain.known
    assert set(plain.allowed()) == {"left", "down", "right", "up"}
    assert all(v == 0.0 for v in plain.values().values())
    # the prioritized shield knows (cell 6, holes kept, linger violated): down/up slip into a
    # hole with 2/3, left/right with 1/3, so only left and right stay
    assert prio.violations == 0 and prio.unknown_visits == 0
    assert set(prio.allowed()) == {"left", "right"}
    assert prio.value("left") > prio.value("down") > 0.0


def test_level_one_equals_the_holes_only_shield(mdp) -> None:  # type: ignore[no-untyped-def]
    """Level 1 is decided as if it were the whole spec; level 2 only orders within it."""
    prio = shield(PRIORITIZED, mdp, mode="max-risk", delta=0.1)
    holes = shield(HOLES_ONLY, mdp, mode="max-risk", delta=0.1)
    st = solver_state(prio)
    names = mdp.states
    checked = 0
    for s, q in zip(st.s_of.tolist(), st.q_of.tolist(), strict=True):
        if "holes:violated" in st.automaton.names[q]:
            continue  # level 1 already violated: nothing to compare
        prio.reset(names[s], q)
        holes.reset(names[s])
        assert set(prio.allowed()) <= set(holes.allowed())
        for a in ("left", "down", "right", "up"):
            assert prio.value(a) == pytest.approx(holes.value(a), abs=1e-12)
        checked += 1
    assert checked >= 16


def doc(sh) -> dict:  # type: ignore[no-untyped-def, type-arg]
    out = json.loads(sh.to_json())
    out.pop("stats")  # timings differ
    return out  # type: ignore[no-any-return]


def test_mixed_plain_and_ranked_lines(mdp) -> None:  # type: ignore[no-untyped-def]
    """Plain ``safety`` lines join priority 1; one level only is today's shield."""
    rule = {"mode": "max-risk", "delta": 0.1}
    mixed = PLAIN.replace("safety linger:", "safety[2] linger:")
    assert doc(shield(mixed, mdp, **rule)) == doc(shield(PRIORITIZED, mdp, **rule))
    ones = PLAIN.replace("safety ", "safety[1] ")
    assert doc(shield(ones, mdp, **rule)) == doc(shield(PLAIN, mdp, **rule))
    assert doc(shield(PLAIN, mdp, **rule))["format"] == "ltlshield.shield/1"
    prio = doc(shield(PRIORITIZED, mdp, **rule))
    assert prio["format"] == "ltlshield.shield/2"
    assert [lv["name"] for lv in prio["levels"]] == ["holes", "linger"]
    entry = prio["table"]["0"]["0"]
    assert set(entry["level_values"]) == {"left", "down", "right", "up"}
    assert all(v[0] == entry["values"][a] for a, v in entry["level_values"].items())


@pytest.mark.filterwarnings("ignore:the shield overrode")  # a random agent: expected
def test_holes_per_episode_through_the_shield_wrapper(mdp) -> None:  # type: ignore[no-untyped-def]
    """The issue's measurement, smaller: a random agent through ShieldWrapper."""
    episodes = 600
    none = run(None, episodes, seed=1)
    plain = run(shield(PLAIN, mdp, mode="max-risk", delta=0.1), episodes, seed=1)
    prio = run(shield(PRIORITIZED, mdp, mode="max-risk", delta=0.1), episodes, seed=1)
    assert plain["holes"] > 0.9 and none["holes"] > 0.9  # the plain shield does not help
    assert prio["holes"] < 0.35 and prio["goals"] > 0.3
    assert np.isfinite(prio["linger"])


def test_prioritized_file_round_trips_and_matches_the_json_schema(mdp, tmp_path) -> None:  # type: ignore[no-untyped-def]
    from ltlshield.errors import FormatError
    from ltlshield.shield.runtime import Shield

    sh = shield(PRIORITIZED, mdp, mode="max-risk", delta=0.1)
    path = tmp_path / "prio.json"
    path.write_text(sh.to_json())
    back = Shield.load(path)
    assert back.levels == ("holes", "linger")
    for cursor in (sh, back):
        walk(cursor)
    assert back.allowed() == sh.allowed() == ["left", "right"]
    assert back.level_values() == sh.level_values()
    assert back.level_values()["left"][0] == back.value("left")
    good = json.loads(path.read_text())
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((ROOT / "docs" / "schemas" / "shield.schema.json").read_text())
    jsonschema.validate(good, schema)
    bad = json.loads(path.read_text())
    bad["table"]["0"]["0"]["level_values"]["left"][1] = 1.5
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)
    with pytest.raises(FormatError, match=r"level_values\.left\[1\]: expected a probability"):
        Shield.from_dict(bad)
    bad = json.loads(path.read_text())
    del bad["levels"]
    with pytest.raises(FormatError, match=r"\$: missing required key 'levels'"):
        Shield.from_dict(bad)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_cli_synth_and_show_a_prioritized_spec(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("stormpy")
    from ltlshield.cli import main

    spec = tmp_path / "grid.ltl"
    spec.write_text(
        "state hole, ice, goal\naction right, down, left, up\n"
        "safety[1] holes: G !hole\nsafety[2] ice: G !(ice & X ice & X X ice)\n"
    )
    out = tmp_path / "s.json"
    model = str(ROOT / "specs" / "slippery-grid.prism")
    argv = ["synth", str(spec), "--model", model, "--const", "W=8,H=8", "--max-risk", "0.05"]
    assert main([*argv, "-o", str(out)]) == 0
    assert "level 2 ice: initial value" in capsys.readouterr().out
    assert main(["show", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "[1] holes: G !hole; initial value 1" in shown and "[2] ice:" in shown
    assert json.loads(out.read_text())["format"] == "ltlshield.shield/2"


def test_export_prism_uses_the_conjunction_of_prioritized_lines(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from ltlshield.cli import main

    counts = str(ROOT / "specs" / "gridworld.counts.json")
    plain = (
        "state bomb, wall, outside\nsafety a: G !wall & G !outside\nsafety b: G !(bomb & X bomb)\n"
    )
    ranked = plain.replace("safety a:", "safety[1] a:").replace("safety b:", "safety[2] b:")
    texts = []
    for i, text in enumerate((plain, ranked)):
        spec = tmp_path / f"s{i}.ltl"
        spec.write_text(text)
        assert main(["export-prism", counts, "--spec", str(spec)]) == 0
        texts.append(capsys.readouterr().out)
    assert texts[0] == texts[1]
