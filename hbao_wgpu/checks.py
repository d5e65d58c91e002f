"""One small validator for what users pass in: NumPy scalars count as numbers
everywhere alike, a wrong type raises TypeError, a bad value ValueError, and every
message names the input (`what`) and what is allowed."""

from __future__ import annotations

import math
import numbers

import numpy as np


def integer(what: str, v, lo: int | None = None, hi: int | None = None) -> int:
    """`v` as an int in [lo, hi]; Python and NumPy integers are accepted, bools are not."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
        raise TypeError(f"{what} must be an integer{_range(lo, hi)}, got {v!r} ({type(v).__name__})")
    v = int(v)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ValueError(f"{what} must be an integer{_range(lo, hi)}, got {v}")
    return v


def number(what: str, v, lo: float | None = None, hi: float | None = None, unit: str = "") -> float:
    """`v` as a finite float in [lo, hi]; Python and NumPy reals are accepted, bools are not."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise TypeError(f"{what} must be a number{_range(lo, hi, unit)}, got {v!r} ({type(v).__name__})")
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"{what} must be a finite number{_range(lo, hi, unit)}, got {v}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ValueError(f"{what} must be{_range(lo, hi, unit)}, got {v!r}")
    return v


def boolean(what: str, v) -> bool:
    """`v` as a bool (Python or NumPy bool; not 0/1 or a string)."""
    if not isinstance(v, (bool, np.bool_)):
        raise TypeError(f"{what} must be True or False, got {v!r} ({type(v).__name__})")
    return bool(v)


def choice(what: str, v, allowed) -> str:
    """`v` as one of the strings in `allowed`."""
    if not isinstance(v, str):
        raise TypeError(f"{what} must be one of {list(allowed)}, got {v!r} ({type(v).__name__})")
    if v not in allowed:
        raise ValueError(f"{what} must be one of {list(allowed)}, got {v!r}")
    return v


def count_or_choice(what: str, v, lo: int, hi: int, words) -> int | str:
    """`v` as an int in [lo, hi] or one of the strings `words` (e.g. Settings.layers: 1, 2 or 'auto')."""
    allowed = f"an integer in [{lo}, {hi}] or one of {list(words)}"
    if isinstance(v, str):
        if v not in words:
            raise ValueError(f"{what} must be {allowed}, got {v!r}")
        return v
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
        raise TypeError(f"{what} must be {allowed}, got {v!r} ({type(v).__name__})")
    if not lo <= int(v) <= hi:
        raise ValueError(f"{what} must be {allowed}, got {int(v)}")
    return int(v)


def _range(lo, hi, unit: str = "") -> str:
    u = f" {unit}" if unit else ""
    f = lambda v: f"{v:g}" if isinstance(v, float) else str(v)
    if lo is not None and hi is not None:
        return f" in [{f(lo)}, {f(hi)}]{u}"
    if lo is not None:
        return f" >= {f(lo)}{u}"
    if hi is not None:
        return f" <= {f(hi)}{u}"
    return u
