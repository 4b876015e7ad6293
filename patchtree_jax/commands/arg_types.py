"""Value types of the command-line options: each parses one option's text and refuses, at parse time
(one line naming the option, before any mesh is read), a value the option cannot take."""

from __future__ import annotations

import argparse
import math
import re

_PI_FORM = re.compile(
    r"^(?:(?P<a>[0-9.]+(?:e[+-]?[0-9]+)?)\s*\*?\s*)?pi(?:\s*/\s*(?P<b>[0-9.]+(?:e[+-]?[0-9]+)?))?$"
)


def float_expr(text: str) -> float:
    """A number, or a multiple of pi written ``pi``, ``pi/5``, ``0.2*pi``, ``2pi/25`` (a leading minus
    sign negates either)."""
    cleaned = text.strip().lower().replace("π", "pi").replace(" ", "")
    try:
        return float(cleaned)
    except ValueError:
        pass
    sign, body = (-1.0, cleaned[1:]) if cleaned.startswith("-") else (1.0, cleaned.removeprefix("+"))
    match = _PI_FORM.match(body)
    if match is None:
        raise argparse.ArgumentTypeError(f"not a number: {text!r} (use e.g. 0.1, pi/5, 0.2*pi)")
    a = float(match.group("a")) if match.group("a") else 1.0
    b = float(match.group("b")) if match.group("b") else 1.0
    if b == 0.0:
        raise argparse.ArgumentTypeError(f"division by zero in {text!r}")
    return sign * a * math.pi / b


def positive_expr(text: str) -> float:
    """:func:`float_expr`, positive and finite (thresholds)."""
    value = float_expr(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return value


def negative_expr(text: str) -> float:
    """:func:`float_expr`, negative and finite (a fingertip's curvature, -1/r)."""
    value = float_expr(text)
    if not (math.isfinite(value) and value < 0.0):
        raise argparse.ArgumentTypeError(
            f"must be negative (-1/r for a fingertip of radius r metres), got {text!r}"
        )
    return value


def _parsed(text: str, convert: type, what: str):
    """``convert(text)``, or argparse's error saying the text is not ``what``."""
    try:
        return convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not {what}: {text!r}") from None


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    value = _parsed(text, float, "a number")
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def fraction(text: str) -> float:
    """A number in [0, 1)."""
    value = nonnegative_float(text)
    if value >= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1), got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _parsed(text, int, "an integer")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value}")
    return value
