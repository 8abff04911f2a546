"""The exception hierarchy of dodeca-sitl: one root, a few children, messages that name the value."""

from __future__ import annotations


class SitlError(Exception):
    """Root of every error that dodeca-sitl raises on purpose."""


class ParamError(SitlError):
    """A parameter file or value is wrong: the message names the file, key, value and expectation."""

    def __init__(self, file: str, key: str, value: object, expected: str) -> None:
        self.file = file
        self.key = key
        self.value = value
        self.expected = expected
        shown = repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        super().__init__(f"{file}: {key} = {shown}: expected {expected}")


class InputError(SitlError):
    """An input handed to the plant or vehicle is malformed (wrong length, not finite, ...)."""
