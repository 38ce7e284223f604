"""Table and cursors apart (issue 10): one immutable table, independent cursors, ``mask()``,
the protocols a wrapper drives, and ``Shield`` as a table plus one cursor."""

from __future__ import annotations

import numpy as np
from test_runtime_api import hand_doc
from test_shield_support import bomb_monitor, random_mdp

from ltlshield.shield.online import OnlineShield
from ltlshield.shield.protocols import CountStore, DrivableShield, Learner
from ltlshield.shield.runtime import Shield, ShieldCursor, ShieldTable
from ltlshield.shield.store import CellCounts
from ltlshield.shield.synthesis import synthesize


def test_cursors_share_one_table_and_keep_their_own_state():
    shield = Shield.from_dict(hand_doc())
    other = shield.cursor()
    assert isinstance(other, ShieldCursor) and other.table is shield.table
    shield.step("go", "b")
    shield.step("stay", "b")
    assert (shield.state, shield.q) == ("b", 1)
    assert (other.state, other.q) == ("a", 0)  # untouched
    other.choose(["stay"])
    assert (other.decisions, shield.decisions) == (1, 0)
    third = shield.table.cursor()
    assert third.table is shield.table and third.state == "a"


def test_mask_follows_the_action_order_and_is_shared_and_read_only():
    shield = Shield.from_dict(hand_doc())
    shield.reset("b", 1)
    mask = shield.mask()
    assert mask.tolist() == [True, False]  # go allowed, stay not
    assert not mask.flags.writeable
    shield.reset("a")
    assert shield.mask().tolist() == [True, True]
    assert shield.cursor().mask() is shield.mask()  # one array per allowed list


def test_the_table_is_what_the_file_holds(tmp_path):
    mdp = random_mdp(np.random.default_rng(2), n_states=10)
    shield = synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.2, horizon=4)
    path = tmp_path / "shield.json"
    shield.table.save(path)
    table = ShieldTable.load(path)
    assert table.product_states() == shield.product_states()
    for s, q in table.product_states():
        assert table.allowed_in(s, q) == shield.allowed_in(s, q)
        assert table.values_in(s, q) == shield.values_in(s, q)
    assert Shield(table).table is table  # a Shield wraps a table without compiling again


def test_protocols():
    shield = Shield.from_dict(hand_doc())
    assert isinstance(shield, DrivableShield) and isinstance(shield.cursor(), DrivableShield)
    assert not isinstance(shield, Learner)
    online = OnlineShield("G !hot", actions=["go"], labels=lambda s: set(), delta=0.1)
    assert isinstance(online, Learner)
    online.reset("s0")  # states are found online; before the first one, nothing to drive
    assert isinstance(online, DrivableShield) and isinstance(online.cursor(), DrivableShield)
    assert isinstance(CellCounts(), CountStore)


def test_cursor_refs_hold_each_live_cursor_once_in_order():
    """``CursorRefs`` (the cursors an online shield rebinds): each cursor once, in the order
    added, weakly (a dropped cursor is gone from ``live`` and its reference with it)."""
    import gc

    from ltlshield.shield.online_retable import CursorRefs

    class Cur:
        pass

    a, b, c = Cur(), Cur(), Cur()
    refs = CursorRefs()
    for cur in (a, b, a, c, b):
        refs.add(cur)  # type: ignore[arg-type]
    assert refs.live() == [a, b, c]
    del b, cur
    gc.collect()
    assert refs.live() == [a, c] and len(refs._refs) == 2
    refs.add(a)  # type: ignore[arg-type]
    assert refs.live() == [a, c]
