"""Safety solvers on the product: almost-sure region, finite-horizon and unbounded values."""

from ltlshield.solve.qualitative import almost_sure_actions, almost_sure_region, positive_region
from ltlshield.solve.values import SafetyValues, safety_values, transfer_values

__all__ = [
    "SafetyValues",
    "almost_sure_actions",
    "almost_sure_region",
    "positive_region",
    "safety_values",
    "transfer_values",
]
