"""Motion tasks: linear equations ``J vdot = p`` on the generalized acceleration, each with a weight.

* joint space: ``vdot_k = vdot_des,k``;
* spatial (a frame, world-aligned [linear; angular] rows, optionally selected): ``S J vdot = S (a_des - Jdot v)``;
* centroidal momentum rate: ``A vdot = hdot_des - Adot v``.

Desired accelerations come from a PD on a reference, ``a_des = a_ref + Kp (x_ref - x) + Kd (xd_ref - xd)``,
then limited in acceleration and in jerk (:class:`AccelerationLimiter`), which keeps the QP's
solution from chattering between ticks.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from .config_io import ConfigIO


@dataclass(frozen=True)
class MotionTask:
    """Rows ``jacobian @ vdot = target`` with per-row weights (QP cost ``sum w (J vdot - p)^2``)."""

    name: str
    jacobian: np.ndarray  # (k, nv)
    target: np.ndarray  # (k,)
    weight: np.ndarray  # (k,)


def stack_tasks(tasks: list[MotionTask]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tasks' rows as one (jacobian (k, nv), target (k,), weight (k,)), in the tasks' order."""
    return (np.concatenate([t.jacobian for t in tasks]), np.concatenate([t.target for t in tasks]),
            np.concatenate([t.weight for t in tasks]))


@dataclass(frozen=True)
class PDGains(ConfigIO):
    """PD gains with an acceleration and jerk limit (inf: none)."""

    kp: float
    kd: float
    max_acceleration: float = np.inf
    max_jerk: float = np.inf


def pd_acceleration(gains: PDGains, pos_error, vel_error, acc_ref=0.0) -> np.ndarray:
    return np.asarray(acc_ref) + gains.kp * np.asarray(pos_error) + gains.kd * np.asarray(vel_error)


class AccelerationLimiter:
    """Limits a desired acceleration vector in norm and its rate of change (jerk) per tick."""

    def __init__(self, size: int, max_acceleration: float, max_jerk: float):
        self.max_acceleration = max_acceleration
        self.max_jerk = max_jerk
        self._jerk_limited = math.isfinite(max_jerk)
        self._previous = self._value(np.zeros(size))
        self._started = False

    # The value type and its norm clip; :class:`ScalarAccelerationLimiter` swaps both for floats.
    @staticmethod
    def _value(acc) -> np.ndarray:
        return np.asarray(acc, dtype=float)

    @staticmethod
    def _clip(x: np.ndarray, limit: float) -> np.ndarray:
        return _clip_norm(x, limit)

    def reset(self, value: np.ndarray | None = None) -> None:
        self._started = value is not None
        if value is not None:
            self._previous = self._value(np.array(value, dtype=float))

    def __call__(self, acc: np.ndarray, dt_s: float) -> np.ndarray:
        acc = self._clip(self._value(acc), self.max_acceleration)
        if self._started and self._jerk_limited:
            acc = self._previous + self._clip(acc - self._previous, self.max_jerk * dt_s)
        self._previous = acc
        self._started = True
        return acc


class ScalarAccelerationLimiter(AccelerationLimiter):
    """:class:`AccelerationLimiter` of one acceleration, in plain floats (e.g. the pelvis height): a
    1-element array would cost several numpy calls per tick for the same arithmetic."""

    def __init__(self, max_acceleration: float, max_jerk: float):
        super().__init__(1, max_acceleration, max_jerk)

    @staticmethod
    def _value(acc) -> float:
        return float(acc[0]) if np.ndim(acc) else float(acc)

    @staticmethod
    def _clip(x: float, limit: float) -> float:
        # the norm clip of a 1-vector: sqrt(x * x) == |x| exactly in IEEE arithmetic
        n = abs(x)
        return x if limit == np.inf or n <= limit else x * (limit / n)


def _clip_norm(x: np.ndarray, limit: float) -> np.ndarray:
    if limit == np.inf:
        return x
    n = math.sqrt(x @ x)
    return x if n <= limit else x * (limit / n)


def selection_matrix(nv: int, v_indices: np.ndarray) -> np.ndarray:
    """(k, nv) rows of the identity: ``S vdot = vdot[v_indices]``."""
    v_indices = np.asarray(v_indices, dtype=int)
    jac = np.zeros((len(v_indices), nv))
    jac[np.arange(len(v_indices)), v_indices] = 1.0
    return jac


def joint_task(name: str, nv: int, v_indices: np.ndarray, vdot_des: np.ndarray, weight) -> MotionTask:
    k = len(v_indices)
    return MotionTask(name, selection_matrix(nv, v_indices), np.asarray(vdot_des, dtype=float),
                      np.broadcast_to(weight, (k,)).astype(float))


def constant_weights(weights, size: int) -> np.ndarray:
    """A read-only weight vector, built once (a task's weights are shared by every tick's MotionTask)."""
    out = np.array(np.broadcast_to(np.asarray(weights, dtype=float), (size,)))
    out.setflags(write=False)
    return out


def spatial_task(name: str, jacobian6: np.ndarray, drift6: np.ndarray, acc_des6: np.ndarray, weight6,
                 rows: np.ndarray | slice | None = None) -> MotionTask:
    """A frame's [linear; angular] world-aligned acceleration task; ``rows`` is the selection S (a slice
    selects without copying)."""
    weight6 = np.asarray(weight6, dtype=float)
    if weight6.shape != (6,):
        weight6 = np.full(6, float(weight6))
    target = acc_des6 - drift6
    if rows is None:
        return MotionTask(name, jacobian6, target, weight6)
    return MotionTask(name, jacobian6[rows], target[rows], weight6[rows])


def momentum_rate_task(name: str, centroidal_map: np.ndarray, centroidal_drift: np.ndarray,
                       hdot_des: np.ndarray, weight6) -> MotionTask:
    """``A vdot = hdot_des - Adot v``, [linear; angular] about the CoM."""
    weight6 = np.asarray(weight6, dtype=float)
    if weight6.shape != (6,):
        weight6 = np.broadcast_to(weight6, (6,))
    return MotionTask(name, centroidal_map, np.asarray(hdot_des, dtype=float) - centroidal_drift, weight6)
