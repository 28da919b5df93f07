"""Input checks shared by the controller's modules (clear ValueErrors, cheap enough for every tick), and the
read-only copies its frozen dataclasses keep."""

from __future__ import annotations

import math

import numpy as np


def finite_float(value: object, name: str) -> float:
    """``value`` as a finite float (booleans are refused: ``True`` is not a length)."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out


def finite_array(value: object, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not math.isfinite(arr.sum()):  # NaN or inf anywhere makes the sum so; cheaper than isfinite().all()
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def frozen_copy(arr: object) -> np.ndarray:
    """A read-only float copy, so a frozen dataclass cannot be mutated through its arrays."""
    out = np.array(arr, dtype=float, copy=True)
    out.setflags(write=False)
    return out
