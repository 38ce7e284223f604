"""ltlshield: shields that keep reinforcement-learning agents safe by construction.

Every public name below is importable from the top level and loaded on first use, so
``from ltlshield import Shield`` loads only the runtime (standard library and numpy); the
synthesis side (``synthesize``, ``OnlineShield``, ``ShieldWrapper``, ...) and the parser
(Lark) are imported when first touched.

Examples
--------
>>> import ltlshield
>>> f = ltlshield.parse_formula("G(bomb -> X !bomb)")
>>> isinstance(f, ltlshield.Formula), str(f)
(True, 'G(bomb -> X !bomb)')
>>> ltlshield.translate(f).n_states
2
>>> issubclass(ltlshield.SpecSyntaxError, ValueError)
True
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# public name -> the module that defines it (imported on first access)
_LAZY = {
    # runtime (standard library + numpy only)
    "Shield": "ltlshield.shield.runtime",
    "ShieldTable": "ltlshield.shield.runtime",
    "ShieldCursor": "ltlshield.shield.runtime",
    "Rule": "ltlshield.shield.rule",
    # specifications and formulas
    "Formula": "ltlshield.logic.ast",
    "Spec": "ltlshield.logic.spec",
    "parse_formula": "ltlshield.logic.parser",
    "parse_spec": "ltlshield.logic.parser",
    "load_spec": "ltlshield.logic.parser",
    # automata
    "SafetyAutomaton": "ltlshield.automata.safety",
    "translate": "ltlshield.automata.translate",
    # models: counts, estimation, the product
    "StateSpace": "ltlshield.mdp.space",
    "Counts": "ltlshield.mdp.counts",
    "MDP": "ltlshield.mdp.model",
    "counts_from_transitions": "ltlshield.mdp.counts",
    "mdp_from_transitions": "ltlshield.mdp.estimate",
    "load_counts": "ltlshield.mdp.counts",
    "save_counts": "ltlshield.mdp.counts",
    "estimate": "ltlshield.mdp.estimate",
    "ProductMDP": "ltlshield.product",
    "build_product": "ltlshield.product",
    "SafetyValues": "ltlshield.solve.values",
    "safety_values": "ltlshield.solve.values",
    # shields
    "synthesize": "ltlshield.shield.synthesis",
    "Synthesizer": "ltlshield.shield.synthesis",
    "OnlineShield": "ltlshield.shield.online",
    "ShieldWrapper": "ltlshield.gym",
    # errors (all about arguments are also ValueError / TypeError)
    "UserError": "ltlshield.errors",
    "ArgumentError": "ltlshield.errors",
    "ArgumentTypeError": "ltlshield.errors",
    "SpecSyntaxError": "ltlshield.errors",
    "SpecError": "ltlshield.errors",
    "NotSafetyError": "ltlshield.errors",
    "FormatError": "ltlshield.errors",
    "ModelError": "ltlshield.errors",
    "RuntimeShieldError": "ltlshield.errors",
    "OutputError": "ltlshield.atomic",
}

__all__ = ["__version__", *_LAZY]

if TYPE_CHECKING:  # pragma: no cover
    from ltlshield.atomic import OutputError as OutputError
    from ltlshield.automata.safety import SafetyAutomaton as SafetyAutomaton
    from ltlshield.automata.translate import translate as translate
    from ltlshield.errors import ArgumentError as ArgumentError
    from ltlshield.errors import ArgumentTypeError as ArgumentTypeError
    from ltlshield.errors import FormatError as FormatError
    from ltlshield.errors import ModelError as ModelError
    from ltlshield.errors import NotSafetyError as NotSafetyError
    from ltlshield.errors import RuntimeShieldError as RuntimeShieldError
    from ltlshield.errors import SpecError as SpecError
    from ltlshield.errors import SpecSyntaxError as SpecSyntaxError
    from ltlshield.errors import UserError as UserError
    from ltlshield.gym import ShieldWrapper as ShieldWrapper
    from ltlshield.logic.ast import Formula as Formula
    from ltlshield.logic.parser import load_spec as load_spec
    from ltlshield.logic.parser import parse_formula as parse_formula
    from ltlshield.logic.parser import parse_spec as parse_spec
    from ltlshield.logic.spec import Spec as Spec
    from ltlshield.mdp.counts import Counts as Counts
    from ltlshield.mdp.counts import counts_from_transitions as counts_from_transitions
    from ltlshield.mdp.counts import load_counts as load_counts
    from ltlshield.mdp.counts import save_counts as save_counts
    from ltlshield.mdp.estimate import estimate as estimate
    from ltlshield.mdp.estimate import mdp_from_transitions as mdp_from_transitions
    from ltlshield.mdp.model import MDP as MDP
    from ltlshield.mdp.space import StateSpace as StateSpace
    from ltlshield.product import ProductMDP as ProductMDP
    from ltlshield.product import build_product as build_product
    from ltlshield.shield.online import OnlineShield as OnlineShield
    from ltlshield.shield.rule import Rule as Rule
    from ltlshield.shield.runtime import Shield as Shield
    from ltlshield.shield.runtime import ShieldCursor as ShieldCursor
    from ltlshield.shield.runtime import ShieldTable as ShieldTable
    from ltlshield.shield.synthesis import Synthesizer as Synthesizer
    from ltlshield.shield.synthesis import synthesize as synthesize
    from ltlshield.solve.values import SafetyValues as SafetyValues
    from ltlshield.solve.values import safety_values as safety_values


def __getattr__(name: str) -> Any:
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'ltlshield' has no attribute {name!r}")
    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
