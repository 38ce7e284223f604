"""Tabular Q-learning: three best candidates, random tie-breaking, ε, the update, saving."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.agents.qlearning import QLearner, QParams, load_q


def test_candidates_are_the_three_best_actions():
    agent = QLearner(2, 5, QParams(epsilon=0.0), seed=1)
    agent._table[0] = [0.1, 0.5, 0.3, 0.9, 0.0]
    for _ in range(20):
        assert agent.candidates(0) == [3, 1, 2]
    assert agent.greedy(0) == 3


def test_ties_are_broken_randomly():
    agent = QLearner(1, 5, QParams(epsilon=0.0), seed=2)
    agent._table[0] = [1.0, 1.0, 0.0, 0.0, 1.0]
    seen = {tuple(agent.candidates(0)) for _ in range(300)}
    assert all(sorted(c) == [0, 1, 4] for c in seen)
    assert len(seen) == 6  # every order of the three tied actions occurs


def test_epsilon_one_proposes_random_distinct_actions():
    agent = QLearner(1, 5, QParams(epsilon=1.0), seed=3)
    agent._table[0] = [9.0, 0.0, 0.0, 0.0, 0.0]
    firsts = [agent.candidates(0) for _ in range(500)]
    assert all(len(set(c)) == 3 for c in firsts)
    share = sum(c[0] == 0 for c in firsts) / len(firsts)
    assert 0.1 < share < 0.3  # the best action is first only by chance (1/5)


def test_update_rule():
    agent = QLearner(2, 2, QParams(alpha=0.5, gamma=0.9, epsilon=0.0), seed=0)
    agent._table[1] = [2.0, 4.0]
    agent.update(0, 1, 1.0, 1, terminal=False)
    assert agent.q[0, 1] == pytest.approx(0.5 * (1.0 + 0.9 * 4.0))
    agent.update(0, 0, 1.0, 1, terminal=True)  # no bootstrap at a violation
    assert agent.q[0, 0] == pytest.approx(0.5)


def test_seeded_and_saved(tmp_path):
    def picks(seed: int) -> list[list[int]]:
        agent = QLearner(3, 5, QParams(epsilon=0.3, initial_q=1.0), seed=seed)
        return [agent.candidates(k % 3) for k in range(100)]

    assert picks(7) == picks(7) and picks(7) != picks(8)
    agent = QLearner(3, 5, QParams(initial_q=0.25))
    agent.update(1, 2, 1.0, 0, terminal=False)
    agent.save(tmp_path / "q.npz")
    q = load_q(tmp_path / "q.npz")
    assert q.shape == (3, 5) and np.array_equal(q, agent.q)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError):
        QParams(alpha=0.0)
    with pytest.raises(ValueError):
        QParams(epsilon=1.5)


def test_load_q_refuses_what_save_did_not_write(tmp_path):
    """No traceback for a file that is not a saved Q table: a one-line FormatError naming it."""
    from ltlshield.errors import FormatError

    bad = {
        "missing.npz": None,
        "text.npz": b"not a zip",
        "truncated.npz": b"PK\x03\x04garbage",
    }
    for name, content in bad.items():
        if content is not None:
            (tmp_path / name).write_bytes(content)
    np.savez(tmp_path / "noq.npz", r=np.zeros(3))
    np.savez(tmp_path / "flat.npz", q=np.zeros(3))
    np.savez(tmp_path / "words.npz", q=np.array([["a", "b"]]))
    np.save(tmp_path / "plain.npy", np.zeros((2, 2)))
    names = [*bad, "noq.npz", "flat.npz", "words.npz", "plain.npy"]
    for name in names:
        with pytest.raises(FormatError, match=name.replace(".", r"\.")) as err:
            load_q(tmp_path / name)
        assert "\n" not in str(err.value)
