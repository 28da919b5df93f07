"""Input checks shared by the controller's modules (clear ValueErrors that name the input, cheap enough for
every tick), and the read-only copies its frozen dataclasses keep. Every module checks its inputs with these."""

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


def positive_float(value: object, name: str) -> float:
    out = finite_float(value, name)
    if out <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return out


def non_negative_float(value: object, name: str) -> float:
    out = finite_float(value, name)
    if out < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return out


def finite_points(value: object, name: str) -> np.ndarray:
    """``value`` as a finite float array of N >= 1 points (N, 2)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise ValueError(f"{name} must have shape (N, 2) with N >= 1, got {arr.shape}")
    if not math.isfinite(arr.sum()):  # NaN or inf anywhere makes the sum so; cheaper than isfinite().all()
        raise ValueError(f"{name} must be finite")
    return arr


def checked_duration(value: object, name: str, *, allow_zero: bool) -> float:
    """A finite duration in seconds, > 0 (or >= 0 with ``allow_zero``)."""
    out = finite_float(value, name)
    if out < 0.0 or (out == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound} seconds, got {value!r}")
    return out


def finite_vector3(value: object, name: str) -> np.ndarray:
    """A finite float array of shape (3,)."""
    arr = finite_array(value, name)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    return arr


# Rotation matrices from an estimator or Pinocchio are orthonormal to ~1e-12; anything worse than this is
# not a rotation.
ROTATION_TOL = 1e-6
_EYE3 = np.eye(3)


def rotation_matrix(value: object, name: str) -> np.ndarray:
    """A finite 3x3 rotation matrix (orthonormal to ``ROTATION_TOL``, determinant +1)."""
    rot = finite_array(value, name)
    if rot.shape != (3, 3):
        raise ValueError(f"{name} must be a 3x3 rotation matrix, got shape {rot.shape}")
    # (cheap checks: this runs on every rotation_error call)
    if np.abs(rot @ rot.T - _EYE3).max() > ROTATION_TOL or _det3(rot) <= 0.0:
        raise ValueError(f"{name} is not a rotation matrix (orthonormal, det +1)")
    return rot


def _det3(m: np.ndarray) -> float:
    return float(m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
                 - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
                 + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))
