"""What every ':' verb's parser uses (:mod:`gcs.cmdline`, :mod:`gcs.cmdline_nav`): the error a
parser raises and the checks of argument counts and numbers."""

from __future__ import annotations

import math


class _Bad(Exception):
    """A parser's complaint: becomes the line's :class:`gcs.cmdline.ParseError`."""


def _number(usage: str, what: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise _Bad(f"{usage}: {what} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise _Bad(f"{usage}: {what} is not a number, got {text!r}")
    return value


def _args(usage: str, args: list[str], low: int, high: int) -> list[str]:
    if len(args) < low:
        raise _Bad(f"expected: {usage}")
    if len(args) > high:
        raise _Bad(f"{usage}: unexpected {' '.join(args[high:])!r}")
    return args
