"""Shared cases for the incremental re-synthesis tests: counts on a random MDP that grow by
a few observations at a time (new successors, rows that become known, states found later),
and comparisons of incremental products with ``build_product``'s by (s, q)."""

from __future__ import annotations

import numpy as np

from ltlshield.mdp.counts_value import Counts
from ltlshield.mdp.csr import canonical_coo, entries_of_rows
from ltlshield.mdp.estimate_rows import estimate_rows
from ltlshield.mdp.generate import random_mdp
from ltlshield.mdp.model import MDP
from ltlshield.product import ProductMDP


class GrowingCounts:
    """Counts of observations of a random true MDP; the first ``hidden`` states exist only
    once observed (appended to the state list in the order met), like an online shield's."""

    def __init__(self, seed: int, n_states: int = 30, n_actions: int = 3, hidden: int = 0,
                 prior: bool = False) -> None:  # fmt: skip
        self.rng = np.random.default_rng(seed)
        self.true = random_mdp(n_states, n_actions, seed=seed, props=("bad", "p"),
                               label_density=0.25, unknown=0.1)  # fmt: skip
        self.n_a = n_actions
        visible = n_states - hidden
        self.order = list(range(visible))  # true state of each counts state, in counts order
        self.obs: dict[tuple[int, int], int] = {}  # (true row, true succ) -> count
        self.prior = prior
        for _ in range(3 * n_states):
            self.observe(int(self.rng.integers(visible)), int(self.rng.integers(n_actions)))

    def observe(self, s: int, a: int) -> int:
        """One observation of true row (s, a); the counts row it changed (-1: unknown row)."""
        t = self.true
        r = s * self.n_a + a
        lo, hi = int(t.row_ptr[r]), int(t.row_ptr[r + 1])
        if lo == hi:
            return -1
        j = int(t.succ[lo + self.rng.choice(hi - lo, p=t.prob[lo:hi])])
        if j not in self.order:
            self.order.append(j)
        self.obs[(r, j)] = self.obs.get((r, j), 0) + 1
        return self.order.index(s) * self.n_a + a

    def step(self, k: int) -> list[int]:
        """``k`` observations in random rows of known states; the counts rows changed."""
        rows = set()
        for _ in range(k):
            s = self.order[int(self.rng.integers(len(self.order)))]
            r = self.observe(s, int(self.rng.integers(self.n_a)))
            if r >= 0:
                rows.add(r)
        return sorted(rows)

    def counts(self) -> Counts:
        t, n_a = self.true, self.n_a
        pos = {s: i for i, s in enumerate(self.order)}
        obs = sorted(self.obs.items())
        r = np.array([pos[tr // n_a] * n_a + tr % n_a for (tr, _), _ in obs], dtype=np.int64)
        j = np.array([pos[tj] for (_, tj), _ in obs], dtype=np.int64)
        c = np.array([n for _, n in obs], dtype=np.int64)
        n = len(self.order)
        rr, jj, cc = canonical_coo(r, j, c, n, np.int64)
        names = tuple(t.states[s] for s in self.order)
        label_of = t.label_of[np.array(self.order)].astype(np.int32)
        if self.prior:  # a pseudo-count of 0.5 on staying put in every row
            pr = np.arange(n * n_a, dtype=np.int64)
            pj = (pr // n_a).astype(np.int32)
            pv = np.full(pr.size, 0.5)
        else:
            pr, pj, pv = np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0)
        return Counts(names, t.actions, 0, t.label_sets, label_of, rr, jj.astype(np.int32),
                      cc, pr, pj, pv)  # fmt: skip


def re_estimated(
    counts: Counts, mdp: MDP, new_counts: Counts, rows: list[int]
) -> tuple[MDP, np.ndarray]:
    """``estimate_rows`` of ``new_counts`` from ``counts``' MDP with ``rows`` changed (it
    must apply): the new MDP and the rows whose estimate changed."""
    got = estimate_rows(counts, mdp, new_counts, np.array(rows))
    assert got is not None
    return got


def same_mdp(a: MDP, b: MDP) -> bool:
    """The same arrays, probabilities bit for bit."""
    return (
        a.states == b.states
        and np.array_equal(a.row_ptr, b.row_ptr)
        and np.array_equal(a.succ, b.succ)
        and np.array_equal(a.known, b.known)
        and np.array_equal(a.prob.view(np.int64), b.prob.view(np.int64))
    )


def same_product(a: ProductMDP, b: ProductMDP) -> bool:
    """``a`` and ``b`` have the same (s, q) states, rows (next_q, known) and entries (in row
    order, probabilities bit for bit), whatever the numbering."""
    if a.n_states != b.n_states or a.n_actions != b.n_actions:
        return False
    perm = a.index_of(b.s_of, b.q_of)  # b's state -> a's
    if (perm < 0).any() or np.unique(perm).size != perm.size:
        return False
    n_a = a.n_actions
    rows_a = (perm[:, None] * n_a + np.arange(n_a)).ravel()
    rows_b = np.arange(b.n_states * n_a)
    if not (
        np.array_equal(a.next_q[rows_a], b.next_q) and np.array_equal(a.known[rows_a], b.known)
    ):
        return False
    pa, la = entries_of_rows(a.row_ptr, rows_a)
    pb, lb = entries_of_rows(b.row_ptr, rows_b)
    if not np.array_equal(la, lb):
        return False
    ok = np.array_equal(a.succ[pa], perm[b.succ[pb]]) and np.array_equal(
        a.prob[pa].view(np.int64), b.prob[pb].view(np.int64)
    )
    starts = sorted(
        zip(a.s_of[a.initial_states].tolist(), a.q_of[a.initial_states].tolist(), strict=True)
    )
    starts_b = sorted(
        zip(b.s_of[b.initial_states].tolist(), b.q_of[b.initial_states].tolist(), strict=True)
    )
    return ok and starts == starts_b and perm[b.initial] == a.initial


class DisjointRooms:
    """Counts of a pit grid followed by rooms (small pit grids, disjoint from everything
    before) that become visible one at a time, like an online shield's new layouts: each
    ``grow`` appends a room's states and names its first cell (a new start state)."""

    def __init__(self, seed: int, side: int = 6, room: int = 3, rooms: int = 4) -> None:
        from ltlshield.mdp.generate import pit_grid_mdp

        self.rng = np.random.default_rng(seed)
        parts = [pit_grid_mdp(side, side, seed=seed)]
        parts += [pit_grid_mdp(room, room, seed=seed + 1 + i) for i in range(rooms)]
        codes: dict[frozenset[str], int] = {}
        names: list[str] = []
        label_of, rows, succ, count, self.ends = [], [], [], [], []
        offset = 0
        for i, m in enumerate(parts):
            names += [f"r{i}/{s}" for s in m.states]
            remap = np.array([codes.setdefault(ls, len(codes)) for ls in m.label_sets])
            label_of.append(remap[np.asarray(m.label_of, dtype=np.int64)])
            row = np.repeat(np.arange(m.n_states * m.n_actions), np.diff(m.row_ptr))
            rows.append(row + offset * m.n_actions)
            succ.append(m.succ.astype(np.int64) + offset)
            count.append(self.rng.poisson(m.prob * 200) + (np.diff(m.row_ptr)[row] == 1))
            offset += m.n_states
            self.ends.append(offset)
        self.names, self.actions = names, parts[0].actions
        self.label_sets = sorted(codes, key=codes.__getitem__)
        self.label_of = np.concatenate(label_of).astype(np.int32)
        self.row, self.succ = np.concatenate(rows), np.concatenate(succ)
        self.count = np.concatenate(count).astype(np.int64)
        self.visible = 0

    def grow(self) -> str:
        first = self.ends[self.visible]
        self.visible += 1
        return self.names[first]

    def step(self, k: int) -> list[int]:
        """One more observation of an entry in each of ``k`` random visible rows."""
        n = self.ends[self.visible] * len(self.actions)
        rows = sorted(set(self.rng.choice(n, size=k).tolist()))
        for r in rows:
            lo, hi = np.searchsorted(self.row, [r, r + 1])
            self.count[lo + int(self.rng.integers(hi - lo))] += 1
        return rows

    def counts(self) -> Counts:
        n = self.ends[self.visible]
        keep = (self.row < n * len(self.actions)) & (self.count > 0)
        r, j, c = canonical_coo(self.row[keep], self.succ[keep], self.count[keep], n, np.int64)
        used = int(self.label_of[:n].max()) + 1
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0))
        return Counts(tuple(self.names[:n]), self.actions, 0, tuple(self.label_sets[:used]),
                      self.label_of[:n], r, j.astype(np.int32), c, *empty)  # fmt: skip
