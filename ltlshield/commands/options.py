"""Click parameter types shared by the subcommands."""

from __future__ import annotations

import math
from typing import Any

import click


class FiniteFloatRange(click.FloatRange):
    """A FloatRange that also refuses NaN and infinities (NaN compares false with both bounds)."""

    def _describe_range(self) -> str:
        if self.min is None and self.max is None:
            return "finite"
        return super()._describe_range()

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            bounded = self.min is not None or self.max is not None
            where = f" in {self._describe_range()}" if bounded else ""
            self.fail(f"{value!r} is not a finite number{where}", param, ctx)
        return number


PROBABILITY = FiniteFloatRange(0.0, 1.0)
OPEN_PROBABILITY = FiniteFloatRange(0.0, 1.0, min_open=True, max_open=True)
