"""The deployed runtime must not pull in the synthesis stack (DESIGN.md, Runtime API)."""

from __future__ import annotations

import json
import subprocess
import sys

from test_shield_support import bomb_monitor

HEAVY = ("lark", "dd", "scipy", "networkx", "gymnasium", "matplotlib", "click", "rich")


def test_shield_load_imports_only_stdlib_and_numpy(tmp_path):
    import numpy as np
    from test_shield_support import random_mdp

    from ltlshield.shield.synthesis import synthesize

    path = tmp_path / "shield.json"
    mdp = random_mdp(np.random.default_rng(1))
    synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.2).save(path)
    code = (
        "import sys, json\n"
        "from ltlshield import Shield\n"
        f"sh = Shield.load({str(path)!r})\n"
        "a = sh.choose(sh.actions)\n"
        "sh.step(a, sh.state)\n"
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == []
