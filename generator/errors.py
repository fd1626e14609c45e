"""The one error type that user input raises.

Every message is a single line naming the file, the field, the bad value and
what was expected, so that the CLI can print it verbatim and exit with status 2.
"""
from __future__ import annotations

from typing import Any


class InputError(ValueError):
    """Bad user input (robot file, trajectory, gains, command-line value)."""

    def __init__(self, source: str, field: str, value: Any, expected: str) -> None:
        self.source = str(source)
        self.field = field
        self.value = value
        self.expected = expected
        shown = _short(value)
        super().__init__(f"{_line(self.source, 1000)}: {_line(field, 400)} = {shown}: expected {_line(expected, 100_000)}")


def _line(text: Any, limit: int) -> str:
    """`text` on one line (a file name or TOML key may hold a newline), at most `limit` characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _short(value: Any, limit: int = 80) -> str:
    try:
        text = repr(value)
    except RecursionError:  # a list nested a thousand deep: repr recurses once per level
        text = f"(a {type(value).__name__} nested too deeply to show)"
    except ValueError:  # an int beyond Python's 4300-digit string limit
        text = f"(an integer of about {int(value.bit_length() * 0.30103)} digits)" if isinstance(value, int) else "(unprintable)"
    if isinstance(value, int) and not isinstance(value, bool) and len(text) > limit:
        text = f"(an integer of {len(text.lstrip('-'))} digits)"
    return _line(text, limit)
