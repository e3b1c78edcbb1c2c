"""Parsers of command-line values, shared by every entry point (``hoapstack ...`` and
``python -m hoapstack.hal.emulator``) and by the config fields the CLI offers.

Each takes the text and returns the value, or raises :class:`argparse.ArgumentTypeError`
with a message that says what was expected, which argparse prints as a one-line error.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def _number(text: str, convert: Callable[[str], float], what: str) -> float:
    try:
        return convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None


def finite_float(text: str) -> float:
    """Any finite number."""
    value = _number(text, float, "a number")
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text, float, "a number")
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def int_in_range(low: int, high: int | None = None) -> Callable[[str], int]:
    """A parser of integers in ``low..high`` (no upper bound when ``high`` is None)."""

    def parse(text: str) -> int:
        value = int(_number(text, int, "an integer"))
        if value < low or (high is not None and value > high):
            bound = f">= {low}" if high is None else f"within {low}..{high}"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {text!r}")
        return value

    parse.__name__ = f"int_in_{low}_{high}"
    return parse


positive_int = int_in_range(1)
"""An integer >= 1."""


def unit_fraction(text: str) -> float:
    """A number within [0, 1] (a share, such as the controller's ZMP feedback beta)."""
    value = _number(text, float, "a number")
    if not 0.0 <= value <= 1.0:  # also refuses nan
        raise argparse.ArgumentTypeError(f"must be a number in [0, 1], got {text!r}")
    return value
