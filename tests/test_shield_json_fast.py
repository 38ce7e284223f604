"""shield.json written by orjson (runtime._orjson_dumps): same document, NaN still refused."""

from __future__ import annotations

import json
import math

import pytest

from ltlshield.shield.runtime import _orjson_dumps

pytest.importorskip("orjson")


def test_same_document_as_json_dumps() -> None:
    doc = {
        "mode": {"kind": "max-risk", "delta": 0.1, "lambda": None},
        "states": ["0,0", "é", "null"],
        "table": {"0": {"0,0": {"allowed": ["up"], "values": {"up": 1e-05, "down": 0.25}}}},
    }
    text = _orjson_dumps(doc)
    assert text is not None and "\n" not in text
    assert json.loads(text) == json.loads(json.dumps(doc, ensure_ascii=False))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_refused_as_json_dumps_refuses_them(bad: float) -> None:
    doc = {"mode": {"delta": None}, "table": {"0": {"s": {"values": {"up": bad}}}}}
    with pytest.raises(ValueError, match="not JSON compliant"):
        _orjson_dumps(doc)
    with pytest.raises(ValueError, match="not JSON compliant"):
        json.dumps(doc, allow_nan=False)
