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
        super().__init__(f"{self.source}: {field} = {shown}: expected {expected}")


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    text = " ".join(text.split())  # one line, whatever the value held
    return text if len(text) <= limit else text[: limit - 3] + "..."
