#!/usr/bin/env python3
"""Draw ltlshield's import graph from the code (for docs/architecture.md).

Reads every module of the package (module-level and function-level imports, as
``import_layers.py`` does), groups the modules by layer (DESIGN.md's list, bottom first) and
writes Graphviz DOT; with ``dot`` installed it also renders PNG. Two views:

- ``modules.png``: one node per module of the lower layers (up to ``--upto``, default
  ``solve``), one box per layer, an edge per import;
- ``layers.png``: one node per layer, edges labelled with the number of module imports.

An import that goes up the layer list is drawn red (there should be none).

Usage (from the project root)::

    python docs/tools/module_graph.py                  # docs/img/modules.png + layers.png
    python docs/tools/module_graph.py --dot-only       # only the .dot files
"""

from __future__ import annotations

import argparse
import ast
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

# bottom first; a module may import its own layer or lower ones
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("base", ("errors", "atomic", "jsoncheck", "jsonio", "extensions")),
    ("logic", ("logic",)),
    ("automata", ("automata",)),
    ("mdp", ("mdp",)),
    ("product", ("product", "product_update")),
    ("solve", ("solve",)),
    ("shield", ("shield",)),
    ("online", ("online",)),
    ("gym", ("gym",)),
    ("envs, agents", ("envs", "agents")),
    ("experiments", ("experiments",)),
    ("commands, cli", ("commands", "cli")),
    ("package", ("",)),
]
COLOURS = [
    "#f2f2f2", "#e3f2fd", "#e8f5e9", "#fff8e1", "#fce4ec", "#ede7f6", "#e0f7fa",
    "#f1f8e9", "#fff3e0", "#e8eaf6", "#efebe9", "#eceff1", "#ffffff",
]  # fmt: skip


def layer_of(module: str) -> int:
    top = module.split(".")[1] if "." in module else ""
    for i, (_, names) in enumerate(LAYERS):
        if top in names:
            return i
    return len(LAYERS) - 1


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph(root: Path) -> dict[str, set[str]]:
    """module -> the package modules it imports (package ``__init__`` files skipped as targets)."""
    files = {module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    _PACKAGES.update(m for m, p in files.items() if p.name == "__init__.py")
    edges: dict[str, set[str]] = {m: set() for m in files}
    for mod, path in files.items():
        pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    base = ".".join(up + ([base] if base else []))
                names = [base] + [f"{base}.{a.name}" for a in node.names]
            for n in names:
                while n and n not in files:
                    n = n.rpartition(".")[0]
                if n and n != mod and files[n].name != "__init__.py":
                    edges[mod].add(n)
    return edges


_PACKAGES: set[str] = set()


def _is_package(module: str) -> bool:
    return module in _PACKAGES


def _short(module: str) -> str:
    return module.split(".", 1)[1] if "." in module else module


def modules_dot(edges: dict[str, set[str]], top: int) -> str:
    """One node per module of the layers ``0..top``, one box per layer, an edge per import."""
    shown = {m for m in edges if layer_of(m) <= top and not _is_package(m)}
    out = [
        "digraph modules {",
        '  graph [rankdir=RL, newrank=true, nodesep=0.08, ranksep=1.2, fontname="Helvetica",'
        ' label="ltlshield: imports between the modules of the lower layers'
        ' (docs/tools/module_graph.py)",'
        " labelloc=t, fontsize=16];",
        '  node [shape=box, style="rounded,filled", fillcolor=white, fontname="Helvetica",'
        " fontsize=10, height=0.25];",
        '  edge [color="#00000040", arrowsize=0.4];',
    ]
    for i, (label, _) in enumerate(LAYERS):
        members = sorted(m for m in shown if layer_of(m) == i)
        if not members:
            continue
        out.append(f"  subgraph cluster_{i} {{")
        out.append(f'    label="{label}"; style=filled; fillcolor="{COLOURS[i]}"; color="#bbbbbb";')
        out.extend(f'    "{m}" [label="{_short(m)}"];' for m in members)
        out.append("  }")
    for src in sorted(shown):
        for dst in sorted(edges[src] & shown):
            up = layer_of(dst) > layer_of(src)
            attr = " [color=red, penwidth=2, constraint=false]" if up else ""
            out.append(f'  "{src}" -> "{dst}"{attr};')
    out.append("}")
    return "\n".join(out) + "\n"


def layers_dot(edges: dict[str, set[str]]) -> str:
    counts: Counter[tuple[int, int]] = Counter()
    sizes: Counter[int] = Counter()
    for src, dsts in edges.items():
        sizes[layer_of(src)] += 1
        for dst in dsts:
            a, b = layer_of(src), layer_of(dst)
            if a != b:
                counts[(a, b)] += 1
    out = [
        "digraph layers {",
        '  graph [rankdir=TB, fontname="Helvetica", label="ltlshield: imports between layers'
        ' (edge label: number of module imports)", labelloc=t, fontsize=14];',
        '  node [shape=box, style="rounded,filled", fontname="Helvetica", fontsize=12];',
        '  edge [fontname="Helvetica", fontsize=9, color="#555555"];',
    ]
    for i, (label, _) in enumerate(LAYERS):
        if sizes[i]:
            text = f"{label}\\n({sizes[i]} modules)"
            out.append(f'  L{i} [label="{text}", fillcolor="{COLOURS[i]}"];')
    for (a, b), n in sorted(counts.items()):
        colour = ", color=red, fontcolor=red" if b > a else ""
        out.append(f'  L{a} -> L{b} [label="{n}"{colour}];')
    out.append("}")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--package", default="ltlshield", help="package folder (default ltlshield)")
    parser.add_argument("--out", default="docs/img", help="folder for the .dot and .png files")
    parser.add_argument("--dot-only", action="store_true", help="write DOT, do not run dot")
    parser.add_argument(
        "--upto", default="solve", help="highest layer of the module view (default: solve)"
    )
    args = parser.parse_args(argv)
    root = Path(args.package)
    if not (root / "__init__.py").is_file():
        print(f"module_graph: {root}: not a package folder (run from the project root)")
        return 2
    edges = import_graph(root)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    up = [(s, d) for s, ds in edges.items() for d in ds if layer_of(d) > layer_of(s)]
    names = [label for label, _ in LAYERS]
    if args.upto not in names:
        print(f"module_graph: --upto: expected one of {names}, got {args.upto!r}")
        return 2
    top = names.index(args.upto)
    for name, text in (("modules", modules_dot(edges, top)), ("layers", layers_dot(edges))):
        dot_path = out / f"{name}.dot"
        dot_path.write_text(text, encoding="utf-8")
        written = [str(dot_path)]
        if not args.dot_only:
            if shutil.which("dot") is None:
                print("module_graph: graphviz 'dot' not found; wrote DOT only", file=sys.stderr)
            else:
                png = out / f"{name}.png"
                cmd = ["dot", "-Tpng", "-Gdpi=80", str(dot_path), "-o", str(png)]
                subprocess.run(cmd, check=True)
                written.append(str(png))
        print("wrote " + ", ".join(written))
    n_edges = sum(len(d) for d in edges.values())
    print(f"{len(edges)} modules, {n_edges} imports, {len(up)} upward")
    return 0


if __name__ == "__main__":
    sys.exit(main())
