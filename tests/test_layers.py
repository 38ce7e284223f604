"""The package's import layering (issue 10): no cycles, no imports up the layer list, and the
module-graph script of docs/architecture.md draws from the same reading of the code."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _module_graph():
    spec = importlib.util.spec_from_file_location(
        "module_graph", ROOT / "docs/tools/module_graph.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["module_graph"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_no_upward_imports_and_no_cycles() -> None:
    mg = _module_graph()
    edges = mg.import_graph(ROOT / "ltlshield")
    up = sorted((s, d) for s, ds in edges.items() for d in ds if mg.layer_of(d) > mg.layer_of(s))
    assert up == []
    # iterative DFS colouring: a back edge is a cycle
    colour: dict[str, int] = {}
    for root in edges:
        if root in colour:
            continue
        stack = [(root, iter(sorted(edges[root])))]
        colour[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                colour[node] = 2
                stack.pop()
            elif colour.get(nxt) == 1:
                raise AssertionError(f"import cycle through {node} -> {nxt}")
            elif nxt not in colour:
                colour[nxt] = 1
                stack.append((nxt, iter(sorted(edges[nxt]))))


def test_module_graph_writes_dot(tmp_path: Path) -> None:
    mg = _module_graph()
    assert (
        mg.main(["--package", str(ROOT / "ltlshield"), "--out", str(tmp_path), "--dot-only"]) == 0
    )
    modules = (tmp_path / "modules.dot").read_text()
    layers = (tmp_path / "layers.dot").read_text()
    assert '"ltlshield.logic.ast" -> "ltlshield.logic.printer"' in modules
    assert "color=red" not in modules and "color=red" not in layers
    assert modules.startswith("digraph modules {") and layers.startswith("digraph layers {")
