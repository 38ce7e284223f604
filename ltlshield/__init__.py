"""ltlshield: shields that keep reinforcement-learning agents safe by construction.

``from ltlshield import Shield`` loads only the runtime (standard library and numpy); the
synthesis side (``synthesize``, ``OnlineShield``, ``ShieldWrapper``, ...) is imported on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_LAZY = {
    "Shield": "ltlshield.shield.runtime",
    "ShieldTable": "ltlshield.shield.runtime",
    "ShieldCursor": "ltlshield.shield.runtime",
    "Rule": "ltlshield.shield.rule",
    "synthesize": "ltlshield.shield.synthesis",
    "Synthesizer": "ltlshield.shield.synthesis",
    "OnlineShield": "ltlshield.shield.online",
    "ShieldWrapper": "ltlshield.gym",
    "parse_formula": "ltlshield.logic.parser",
    "parse_spec": "ltlshield.logic.parser",
    "translate": "ltlshield.automata.translate",
    "load_counts": "ltlshield.mdp.counts",
    "estimate": "ltlshield.mdp.estimate",
    "build_product": "ltlshield.product",
}

__all__ = ["__version__", *_LAZY]

if TYPE_CHECKING:  # pragma: no cover
    from ltlshield.automata.translate import translate as translate
    from ltlshield.gym import ShieldWrapper as ShieldWrapper
    from ltlshield.logic.parser import parse_formula as parse_formula
    from ltlshield.logic.parser import parse_spec as parse_spec
    from ltlshield.mdp.counts import load_counts as load_counts
    from ltlshield.mdp.estimate import estimate as estimate
    from ltlshield.product import build_product as build_product
    from ltlshield.shield.online import OnlineShield as OnlineShield
    from ltlshield.shield.rule import Rule as Rule
    from ltlshield.shield.runtime import Shield as Shield
    from ltlshield.shield.runtime import ShieldCursor as ShieldCursor
    from ltlshield.shield.runtime import ShieldTable as ShieldTable
    from ltlshield.shield.synthesis import Synthesizer as Synthesizer
    from ltlshield.shield.synthesis import synthesize as synthesize


def __getattr__(name: str) -> Any:
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'ltlshield' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value
