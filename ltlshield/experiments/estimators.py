"""Plain counts vs kernel pseudo-counts on the same data: both fed every transition of a run.

Each run of the continuous study feeds its abstract transitions to a plain count store
(``GridKernel(decay=0)``: exactly the counts) and to the kernel pseudo-count store of the
``pseudo`` configuration, whatever shield drives the run. At a few checkpoints it records
both stores' estimate of the row that makes each bomb dangerous, P(stay | bomb, down), and
the (pseudo-)samples behind it, so the two estimators are compared on identical data.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ltlshield.mdp.pseudocounts import GridKernel, KernelPseudoCounts

CHECKPOINTS = (0.1, 0.25, 0.5, 1.0)  # shares of the run's steps


@dataclass
class SameDataEstimates:
    """Two stores fed the same transitions and their bomb-row estimates at checkpoints."""

    cells: tuple[int, ...]
    walls: frozenset[str]
    bombs: tuple[tuple[str, str], ...]  # (label, cell name), e.g. ("cyan", "1,4")
    steps: int
    decay: float = 0.25
    radius: int = 1
    snapshots: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.plain = KernelPseudoCounts(GridKernel(self.cells, decay=0.0), outside=None)
        kernel = GridKernel(self.cells, radius=self.radius, decay=self.decay, exclude=self.walls)
        self.kernel = KernelPseudoCounts(kernel, outside=None)
        self._at = sorted({max(1, round(share * self.steps)) for share in CHECKPOINTS})

    def record(self, t: int, s: str, a: str, s2: str) -> None:
        self.plain.record(s, a, s2)
        self.kernel.record(s, a, s2)
        if self._at and t >= self._at[0]:
            self._at.pop(0)
            self.snapshots.append(self.snapshot(t))

    def snapshot(self, t: int) -> dict[str, Any]:
        out: dict[str, Any] = {"step": t}
        for label, cell in self.bombs:
            for name, store in (("plain", self.plain), ("kernel", self.kernel)):
                row = store.row(cell, "down")
                total = sum(row.values())
                out[f"{label} {name} p_stay"] = row.get(cell, 0.0) / total if total else None
                out[f"{label} {name} samples"] = total
        return out
