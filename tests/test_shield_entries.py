"""The runtime entries compiled in bulk from synthesis's arrays (shield/entries.py) equal the
entries compiled from the same table's shield.json document, entry by entry and in order."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.errors import RuntimeShieldError
from ltlshield.mdp.generate import random_mdp
from ltlshield.shield import entries
from ltlshield.shield.entries import label_index_from_codes
from ltlshield.shield.rule import Rule
from ltlshield.shield.runtime import ShieldTable, _label_classes
from ltlshield.shield.synthesis import Synthesizer


def assert_same_entries(a: ShieldTable, b: ShieldTable) -> None:
    assert a.label_index == b.label_index
    assert a.next_by_label == b.next_by_label
    assert a.doomed_by_label == b.doomed_by_label
    assert len(a.entries) == len(b.entries)
    for row_a, row_b in zip(a.entries, b.entries, strict=True):
        assert list(row_a) == list(row_b)  # same states, same order
        for name, ea in row_a.items():
            eb = row_b[name]
            assert ea[0] == eb[0] and ea[1] == eb[1] and list(ea[2]) == list(eb[2])
            assert ea[3] == eb[3] and ea[4] == eb[4] and ea[6] == eb[6]
            np.testing.assert_array_equal(ea[5], eb[5])
            assert not ea[5].flags.writeable


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("horizon", [3, None])
def test_bulk_entries_equal_the_document_entries(seed: int, horizon: int | None) -> None:
    mdp = random_mdp(120, 3, seed=seed, unknown=0.05, label_density=0.3)
    synth = Synthesizer("G !(p & X p) & G !(r & X X r)", Rule.max_risk(0.2, horizon=horizon))
    table = synth.run(mdp)
    assert table.data.arrays is not None and table.data.arrays.label_of is not None
    reread = ShieldTable.from_dict(table.to_dict())
    assert_same_entries(table, reread)
    # shared objects, as in the file path: one tuple / frozenset / mask per allowed list
    masks = {id(e[5]) for row in table.entries for e in row.values()}
    assert len(masks) == len(table.data.arrays.patterns)


def test_label_classes_from_codes_match_the_mapping_path() -> None:
    states = ("a", "b", "c", "d", "e", "f")
    sets = (frozenset({"x"}), frozenset(), frozenset({"y"}), frozenset({"x"}))
    codes = np.array([2, 1, 0, 3, 1, 2], dtype=np.int32)  # code 3 names the same set as 0
    index, classes = label_index_from_codes(states, codes, sets)
    labels = {s: sets[int(k)] for s, k in zip(states, codes, strict=True) if sets[int(k)]}
    assert (index, classes) == _label_classes(states, labels)
    assert classes == [frozenset(), frozenset({"y"}), frozenset({"x"})]
    assert label_index_from_codes((), np.zeros(0, dtype=np.int32), ()) == ({}, [frozenset()])


@pytest.mark.parametrize("seed", range(6))
def test_label_classes_of_grown_codes_equal_a_fresh_classification(seed: int) -> None:
    """Codes extending a kept answer's (states and label sets appended, as an online model's)
    are classified from it: the same classes as from scratch."""
    rng = np.random.default_rng(seed)
    pool = [frozenset(), frozenset({"x"}), frozenset({"y"}), frozenset({"x", "y"}),
            frozenset({"z"})]  # fmt: skip
    sets: tuple[frozenset[str], ...] = tuple(pool[i] for i in rng.integers(len(pool), size=2))
    codes = rng.integers(len(sets), size=int(rng.integers(0, 30))).astype(np.int32)
    entries._CLASSES.clear()
    for _ in range(6):
        got = entries.label_classes_from_codes(codes, sets)
        want = entries._label_classes_from_codes(codes, sets)
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1] == want[1] and not got[0].flags.writeable
        if rng.random() < 0.5:  # a new label set (maybe one already named by another code)
            sets = (*sets, pool[int(rng.integers(len(pool)))])
        tail = rng.integers(len(sets), size=int(rng.integers(0, 8))).astype(np.int32)
        codes = np.concatenate([codes, tail])
    assert entries._grown_classes(codes[:0], sets, codes, sets, want) is None  # shorter: no


@pytest.mark.parametrize("n_actions", [1, 2, 5, 8, 9])
def test_descending_order_is_the_stable_argsort(n_actions: int) -> None:
    from ltlshield.shield.table import descending_order

    rng = np.random.default_rng(n_actions)
    q = np.round(rng.random((500, n_actions)), 1)  # many ties
    q[:7] = 0.0
    q[7:12] = -0.0
    expected = np.argsort(-q, axis=1, kind="stable")
    np.testing.assert_array_equal(descending_order(q), expected)


def _table(seed: int = 0) -> ShieldTable:
    mdp = random_mdp(200, 3, seed=seed, unknown=0.05, label_density=0.3)
    return Synthesizer("G !(p & X p)", Rule.max_risk(0.2, horizon=4)).run(mdp)


def test_building_a_table_compiles_no_entry_and_a_lookup_compiles_one() -> None:
    table = _table()
    assert all(not cache for cache in table.caches)  # decisions stay arrays until asked
    assert table.n_product_states == sum(len(row) for row in table.entries)
    cursor = table.cursor()
    assert sum(map(len, table.caches)) == 1  # the initial product state only
    name = next(iter(table.entries[0]))
    assert name in table.entries[0] and table.covers(name, 0)
    entry = table.entries[0][name]
    assert table.entries[0].get(name) is entry  # compiled once, then cached
    assert table.entries[0].get("no such state") is None
    assert cursor.allowed()


def test_lazy_entries_equal_the_bulk_ones_and_keep_their_objects() -> None:
    lazy, bulk = _table(1), _table(1)
    for row in bulk.entries:
        dict(row.items())  # whole rows in bulk
    for row_l, row_b in zip(lazy.entries, bulk.entries, strict=True):
        names = list(row_l)
        assert names == list(row_b)
        one_by_one = {name: row_l[name] for name in names[::2]}  # half of them, one by one
        for name, eb in row_b.items():
            ea = row_l[name]
            assert ea[:5] == eb[:5] and ea[6] == eb[6]
            np.testing.assert_array_equal(ea[5], eb[5])
        items = dict(row_l.items())  # the rest in bulk: the earlier entries are kept
        assert list(items) == names
        assert all(items[name] is e for name, e in one_by_one.items())
    assert_same_entries(lazy, bulk)


def test_a_cursor_steps_across_a_row_compiled_in_bulk_meanwhile() -> None:
    table = _table(2)
    cursor = table.cursor()
    start = cursor.state, cursor.q
    a = cursor.allowed()[0]
    succ = table.support[cursor.state][a]
    dict(table.entries[table.next_q(cursor.state, cursor.q, a)].items())  # replaces a cache
    cursor.step(a, succ[0])
    assert cursor.state == succ[0] and cursor.known
    assert cursor.allowed() == table.allowed_in(cursor.state, cursor.q)
    cursor.reset(*start)
    assert (cursor.state, cursor.q) == start


@pytest.mark.parametrize("n_actions", [1, 2, 3, 5, 8, 9])
def test_ranked_patterns_are_the_distinct_stably_ranked_allowed_lists(n_actions: int) -> None:
    from ltlshield.shield.table import ranked_patterns

    rng = np.random.default_rng(n_actions)
    q = np.round(rng.random((400, n_actions)), 1)  # many ties
    allowed = rng.random((400, n_actions)) < 0.6
    allowed[np.arange(400), rng.integers(0, n_actions, 400)] = True
    actions = [f"a{i}" for i in range(n_actions)]
    patterns, of_row = ranked_patterns(q, allowed, actions)
    expected = [
        [actions[a] for a in np.argsort(-q[r], kind="stable") if allowed[r, a]] for r in range(400)
    ]
    assert [patterns[k] for k in of_row.tolist()] == expected
    assert len({tuple(p) for p in patterns}) == len(patterns)  # one index per distinct list


@pytest.mark.parametrize("n_actions", [1, 2, 3, 5, 8])
def test_compiled_ranked_keys_are_the_numpy_ones(n_actions: int) -> None:
    from ltlshield.shield import table as table_module
    from ltlshield.solve import native

    if native.kernels() is None:
        pytest.skip("compiled kernels not built")
    rng = np.random.default_rng(n_actions)
    q = np.round(rng.random((500, n_actions)), 1)  # many ties
    q[rng.random(q.shape) < 0.05] = np.nan  # compared like numpy (never before, never after)
    allowed = rng.random((500, n_actions)) < 0.6
    compiled = table_module.ranked_keys(q, allowed)
    with native.disabled():
        plain = table_module.ranked_keys(q, allowed)
    assert compiled.dtype == plain.dtype == np.int64
    np.testing.assert_array_equal(compiled, plain)
    kernel = native.kernels()
    assert kernel is not None
    with pytest.raises(ValueError, match="n_actions"):
        kernel.ranked_keys(q.reshape(-1), allowed.reshape(-1), n_actions + 1, compiled)
    with pytest.raises(TypeError, match="float64"):
        kernel.ranked_keys(q.reshape(-1).astype(np.float32), allowed.reshape(-1), n_actions,
                           compiled)  # fmt: skip


def test_few_lookups_build_no_row_index_and_many_build_it() -> None:
    from ltlshield.shield.entries import SCANS_BEFORE_INDEX

    table = _table(3)
    lazy = table._lazy
    names = list(table.entries[0])
    assert table.entries[0].get(names[0]) is not None  # answered by a scan
    assert table.entries[0].get("not a state") is None and "not a state" not in table.entries[0]
    assert lazy._index[0] is None
    for name in names[1 : SCANS_BEFORE_INDEX + 2]:
        assert name in table.entries[0]
    assert lazy._index[0] is not None  # past the scans: the row's index
    table.build_index()
    assert all(index is not None for index in lazy._index)
    reread = ShieldTable.from_dict(table.to_dict())
    assert_same_entries(table, reread)


def test_tables_of_the_same_letters_share_their_successor_lists() -> None:
    """Re-syntheses' runtime tables share ``next_by_label`` (kept by the automaton and letters;
    never mutated); other letters get their own."""
    mdp = random_mdp(40, 3, seed=3, label_density=0.3)
    synth = Synthesizer("G !(p & X p)", Rule.max_risk(0.2, horizon=3))
    a, b = synth.run(mdp), synth.run(mdp, warm=False)
    assert a.next_by_label is b.next_by_label and a.doomed_by_label is b.doomed_by_label
    other = Synthesizer("G !(p & X p)", Rule.max_risk(0.2, horizon=3)).run(mdp)
    assert other.next_by_label == a.next_by_label and other.next_by_label is not a.next_by_label


@pytest.mark.parametrize("recent", [1, 3, 1024])
def test_scans_search_the_newest_states_first_with_the_same_answers(recent: int) -> None:
    """A lookup answered by a scan (the newest RECENT_STATES names first, then the rest) finds
    every covered (state, q) the document path finds, and nothing else."""
    table = _table(4)
    reread = ShieldTable.from_dict(table.to_dict())
    old = entries.RECENT_STATES
    entries.RECENT_STATES = recent
    try:
        for q, row in enumerate(reread.entries):
            names = list(row)
            for name in [*names[-3:], *names[:3], "not a state"]:
                fresh = ShieldTable.from_dict(table.to_dict())._lazy  # no index yet: scans
                got = fresh._scan(q, name)
                want = None if name not in row else fresh.index(q)[name]
                assert got == want
    finally:
        entries.RECENT_STATES = old
    assert entries._index_recent_first(("a", "b", "c"), "a") == 0
    assert entries._index_recent_first(("a", "b", "c"), "c") == 2
    assert entries._index_recent_first((), "c") is None


@pytest.mark.parametrize("size", [0, 1, 7, 300, 5000])
def test_first_appearances_are_numpy_unique_with_first_indices(size: int) -> None:
    values = np.random.default_rng(size).integers(0, 6, size=size).astype(np.int64)
    present, first = entries._first_appearances(values, 9)
    want = np.unique(values, return_index=True)
    np.testing.assert_array_equal(present, want[0])
    np.testing.assert_array_equal(first, want[1])


def test_a_table_over_the_same_arrays_shares_the_row_indexes() -> None:
    """A runtime table made over the very arrays of the newest one (an online shield's
    re-tabled table: same product, same document head) shares its per-q indexes (entries
    ``_SHARED``): lookups need no scan, and answer as a table of its own does."""
    table = _table(5)
    names = list(table.entries[0])
    table.build_index()
    again = ShieldTable(table.data, table.to_dict())
    assert again._lazy._index is table._lazy._index  # shared, already built
    assert all(again.entries[0].get(name) is not None for name in names)
    assert_same_entries(again, ShieldTable.from_dict(table.to_dict()))  # (its own arrays)
    other = _table(6)
    assert other._lazy._index is not table._lazy._index
    assert all(index is None for index in other._lazy._index)


@pytest.mark.parametrize("seeds", [(7, 7), (7, 8)])
def test_entries_carried_from_an_earlier_table_equal_a_lookup(seeds: tuple[int, int]) -> None:
    """``carried`` (a rebind's lookup by the earlier table's product index) compiles only the
    entry a lookup finds: the same (state, q), or nothing when the earlier index is not built,
    names another state there, or (state, q) is not covered; a rebind lands on the same entry."""
    old = _table(seeds[0])
    new = ShieldTable.from_dict(_table(seeds[1]).to_dict())  # (its own arrays: no shared index)
    names = [name for row in old.entries for name in row] + ["not a state"]
    fresh = new._lazy
    assert not any(fresh.carried(0, name, old._lazy) for name in names)  # old index not built
    old.build_index()
    for q in (-1, 0, 1, len(new.entries)):
        for name in names:
            want = ShieldTable.from_dict(new.to_dict())._lazy.get(q, name) if 0 <= q < len(
                new.entries) else None  # fmt: skip
            done = fresh.carried(q, name, old._lazy)
            assert done <= (want is not None)
            if done:
                assert want is not None
                got = fresh.caches[q][name]
                assert (
                    got[:2] == want[:2] and list(got[2]) == list(want[2]) and got[3:5] == want[3:5]
                )
                np.testing.assert_array_equal(got[5], want[5])
                assert got[6] == want[6]
    entries._SHARED.clear()  # (a table over the same arrays, the same product order:
    same = ShieldTable(old.data, old.to_dict())._lazy  # every covered entry carried)
    assert same._index is not old._lazy._index
    assert all(
        same.carried(q, name, old._lazy) for q, row in enumerate(old.entries) for name in row
    )
    assert sum(map(len, same.caches)) == old.n_product_states
    cursor = old.cursor()
    state, q = cursor.state, cursor.q
    cursor.rebind(new)
    assert (cursor.state, cursor.q) == (state, q) and cursor.table is new
    with pytest.raises(RuntimeShieldError):
        cursor.rebind(old, q=len(old.entries))
    assert cursor.table is new
