"""Typed attributes over the autopilot kernel's state array (sitl.autopilot.kernel's `s`).

The kernel keeps everything in one float64 array; the classes of the autopilot put names on it:
`scalar(i)` is a float attribute at s[i], `flag(i)` a bool (1.0 / 0.0), `pair(i, n)` a tuple of
n floats, `field(off)` a float at offset `off` of a view's block. `BlockView` is the base of the
views of one block (a PID's, a reference's, the truth's).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def scalar(i: int, doc: str = "") -> property:
    """A float attribute stored at s[i]."""

    def get(self: Any) -> float:
        return self._s.item(i)  # type: ignore[no-any-return]

    def put(self: Any, v: float) -> None:
        self._s[i] = v

    return property(get, put, doc=doc)


def flag(i: int) -> property:
    """A bool attribute stored at s[i] as 1.0 / 0.0."""

    def get(self: Any) -> bool:
        return self._s.item(i) != 0.0  # type: ignore[no-any-return]

    def put(self: Any, v: bool) -> None:
        self._s[i] = 1.0 if v else 0.0

    return property(get, put)


def pair(i: int, n: int = 2) -> property:
    """A tuple of n floats stored at s[i : i + n]."""

    def get(self: Any) -> tuple[float, ...]:
        return tuple(self._s[i : i + n].tolist())

    def put(self: Any, v: tuple[float, ...]) -> None:
        self._s[i : i + n] = v

    return property(get, put)


def field(off: int) -> property:
    """A float attribute at offset `off` of the view's block (s[o + off])."""

    def get(self: Any) -> float:
        return self._s.item(self._o + off)  # type: ignore[no-any-return]

    def put(self: Any, v: float) -> None:
        self._s[self._o + off] = v

    return property(get, put)


def bool_field(off: int) -> property:
    """A bool attribute at offset `off` of the view's block (1.0 / 0.0)."""

    def get(self: Any) -> bool:
        return self._s.item(self._o + off) != 0.0  # type: ignore[no-any-return]

    def put(self: Any, v: bool) -> None:
        self._s[self._o + off] = 1.0 if v else 0.0

    return property(get, put)


class BlockView:
    """Named fields of one block of `s`, `size` floats at offset `o` (a fresh array of its own
    when `s` is None: a PID or a reference on its own, for tests and tools)."""

    FIELDS: tuple[str, ...] = ()
    SIZE = 0

    def __init__(self, s: np.ndarray | None = None, o: int = 0) -> None:
        if s is None:
            s, o = np.zeros(self.SIZE), 0
        self._s = s
        self._o = o

    @property
    def block(self) -> np.ndarray:
        """The block itself (a view of `s`), as the kernel's functions take it."""
        return self._s[self._o : self._o + self.SIZE]

    def values(self) -> tuple[float, ...]:
        return tuple(getattr(self, name) for name in self.FIELDS)

    def __repr__(self) -> str:
        inner = ", ".join(f"{n}={getattr(self, n)!r}" for n in self.FIELDS)
        return f"{type(self).__name__}({inner})"
