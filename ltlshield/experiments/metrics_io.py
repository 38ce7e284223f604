"""metrics.json output shared by the comparisons (grid world, continuous, Gymnasium adapters)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ltlshield.atomic import write_text_atomic

__all__ = ["json_finite", "write_metrics"]


def json_finite(obj: Any) -> Any:
    """NaN (e.g. a share over zero trips) becomes null, recursively: JSON has no NaN."""
    if isinstance(obj, float):
        return None if obj != obj else obj
    if isinstance(obj, dict):
        return {k: json_finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_finite(v) for v in obj]
    return obj


def write_metrics(out: Path, doc: dict[str, Any]) -> Path:
    """``out/metrics.json`` (atomically); returns its path."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "metrics.json"
    write_text_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return path
