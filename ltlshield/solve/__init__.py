"""Safety solvers on the product: almost-sure region, finite-horizon and unbounded values."""
