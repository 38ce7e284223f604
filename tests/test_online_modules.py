"""shield/online.py split into modules of one concept each (issue 10): the public names keep
their import paths, old pickles of log entries load, and each part stays small."""

from __future__ import annotations

import pickle
from pathlib import Path

import ltlshield.shield.online as online
from ltlshield.shield import online_check, online_cursor, online_model, online_save

ROOT = Path(__file__).resolve().parents[1] / "ltlshield"


def test_public_names_keep_their_paths() -> None:
    from ltlshield.online import OnlineCursor, OnlineShield, Resynthesis
    from ltlshield.shield.online import FORMAT, NotStartedError

    assert OnlineShield is online.OnlineShield and OnlineCursor is online_cursor.OnlineCursor
    assert Resynthesis is online_cursor.Resynthesis and FORMAT == "ltlshield.online/1"
    assert issubclass(NotStartedError, AttributeError)
    for name in online.__all__:
        assert hasattr(online, name), name
    assert online.MAX_PRIOR_STATES == online_model.MAX_PRIOR_STATES
    bases = OnlineShield.__mro__
    for part in (online_model.OnlineModel, online_check.OnlineRecheck, online_save.OnlineSaving):
        assert part in bases


def test_a_log_entry_pickled_under_the_old_module_path_loads() -> None:
    entry = online.Resynthesis(7, "violation", "1,3", 0, "down", 0.002, 3, 40, True, 12)
    data = pickle.dumps(entry, protocol=0)  # text opcodes: the module path can be edited
    old = data.replace(b"ltlshield.shield.online_cursor", b"ltlshield.shield.online")
    assert old != data
    assert pickle.loads(old) == entry == pickle.loads(data)


def test_each_part_is_small() -> None:
    for name in ("online", "online_model", "online_check", "online_save", "online_cursor",
                 "online_diff", "online_retable"):  # fmt: skip
        lines = (ROOT / "shield" / f"{name}.py").read_text(encoding="utf-8").count("\n")
        assert lines < 520, (name, lines)
