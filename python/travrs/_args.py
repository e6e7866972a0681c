"""Checks of the Python-level parameters of travrs's classes.

Each returns the value as the class stores it, or raises an error that names
the argument and says what was expected: ``TypeError`` for a value of the
wrong kind (a string for a number, a float for an integer, ``1.5`` for a
count), ``ValueError`` for one out of range. Nothing is coerced silently:
``int(1.9)`` would be 1, ``bool("no")`` would be True.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Iterable, Optional, Tuple

import numpy as np


def integer(name: str, v: Any, lo: Optional[int] = None, hi: Optional[int] = None) -> int:
    """``v`` as an ``int``: a Python or NumPy integer (not a bool), in
    ``[lo, hi]`` where given."""
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise TypeError(f"{name}: expected an integer, got {v!r}")
    i = int(v)
    if (lo is not None and i < lo) or (hi is not None and i > hi):
        if hi is None:
            want = f"an integer >= {lo}"
        elif lo is None:
            want = f"an integer <= {hi}"
        else:
            want = f"an integer in [{lo}, {hi}]"
        raise ValueError(f"{name}: expected {want}, got {v!r}")
    return i


def real(name: str, v: Any, lo: Optional[float] = None, lo_open: bool = False,
         hi: Optional[float] = None, hi_open: bool = False) -> float:
    """``v`` as a finite ``float``: any real number (not a bool or a string),
    above ``lo`` (or equal, unless ``lo_open``) and below ``hi`` (or equal,
    unless ``hi_open``) where given."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise TypeError(f"{name}: expected a number, got {v!r}")
    f = float(v)
    bad = not math.isfinite(f)
    bad = bad or (lo is not None and (f < lo or (lo_open and f == lo)))
    bad = bad or (hi is not None and (f > hi or (hi_open and f == hi)))
    if bad:
        parts = []
        if lo is not None:
            parts.append(f"{'>' if lo_open else '>='} {lo:g}")
        if hi is not None:
            parts.append(f"{'<' if hi_open else '<='} {hi:g}")
        raise ValueError(f"{name}: expected a finite number{' ' + ' and '.join(parts) if parts else ''}, got {v!r}")
    return f


def positive(name: str, v: Any, allow_zero: bool = False) -> float:
    """``v`` as a finite float > 0 (>= 0 with ``allow_zero``)."""
    return real(name, v, lo=0.0, lo_open=not allow_zero)


def flag(name: str, v: Any) -> bool:
    """``v`` as a ``bool``: True, False or a NumPy bool."""
    if not isinstance(v, (bool, np.bool_)):
        raise TypeError(f"{name}: expected True or False, got {v!r}")
    return bool(v)


def choice(name: str, v: Any, options: Iterable[Any]) -> Any:
    """``v`` when it is one of ``options``."""
    options = tuple(options)
    if not isinstance(v, (str, type(None))) or v not in options:
        raise ValueError(f"{name}: expected one of {', '.join(repr(o) for o in options)}, got {v!r}")
    return v


def int_tuple(name: str, v: Any, length: int) -> Tuple[int, ...]:
    """``v`` as a tuple of ``length`` integers (any sequence of integers)."""
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != length:
        raise TypeError(f"{name}: expected {length} integers, got {v!r}")
    return tuple(integer(f"{name}[{i}]", x) for i, x in enumerate(v))


def names(name: str, v: Any) -> Tuple[str, ...]:
    """``v`` as a tuple of strings: a list or tuple of names (a lone string
    would otherwise be read as its characters)."""
    if isinstance(v, str) or not hasattr(v, "__iter__"):
        raise TypeError(f"{name}: expected a list of names, got {v!r}")
    out = tuple(v)
    for x in out:
        if not isinstance(x, str):
            raise TypeError(f"{name}: expected a list of names, got {v!r}")
    return out


def camera(name: str, v: Any) -> Any:
    """``v`` if it is a :class:`travrs.Camera`, else ``TypeError`` naming
    ``name`` (a wrong object would otherwise fail later on an attribute)."""
    from . import _core

    if not isinstance(v, _core.Camera):
        raise TypeError(f"{name}: expected a travrs.Camera, got {type(v).__name__}")
    return v
