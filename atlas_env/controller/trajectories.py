"""Minimum-jerk, orientation and swing-foot trajectories (pure numpy, no MuJoCo).

Conventions
-----------
* Rotation matrices map body to world (``p_world = R p_body``).
* Angular velocities and accelerations returned here are in the WORLD frame:
  ``omega = vee(Rdot R^T)``.
* Every trajectory is a function of time since its start, ``t`` in seconds. Times before 0 are
  clipped to 0; what happens after the end is documented per trajectory.

The swing foot (``plan_swing`` / ``replan_swing``) is the one the walking controller tracks as a
spatial task: position and orientation references with their first and second derivatives, so the
task's PD can use them as feed-forward (``a_d = a_ref + Kp e + Kd edot``).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from .validation import (checked_duration, finite_array, finite_float, finite_vector3, frozen_copy,
                         rotation_matrix)

__all__ = [
    "hat",
    "vee",
    "so3_exp",
    "so3_log",
    "rotation_error",
    "cross3",
    "minimum_jerk",
    "minimum_jerk_profile",
    "minimum_jerk_rotation",
    "MinimumJerk",
    "MinimumJerkRotation",
    "quintic_coefficients",
    "evaluate_quintic",
    "SwingState",
    "SwingTrajectory",
    "plan_swing",
    "replan_swing",
]

# Below this angle (rad) the closed forms of the SO(3) maps lose digits to cancellation, so their
# Taylor series are used instead (the truncation error there is < 1e-12).
_SMALL_ANGLE_RAD = 0.1
# Within this distance of pi, the axis of log(R) is taken from the symmetric part of R, because
# the antisymmetric part (2 sin(theta) u) vanishes there.
_NEAR_PI_RAD = 1e-3
_EYE3 = np.eye(3)
_EYE3.setflags(write=False)  # a constant, shared read-only


# ----------------------------------------------------------------------------------------------
# SO(3)
# ----------------------------------------------------------------------------------------------


def hat(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix ``[w]`` with ``[w] v = w x v``."""
    w = np.asarray(w, dtype=float)
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee(m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat` (uses the antisymmetric part, so it tolerates small asymmetry)."""
    m = np.asarray(m, dtype=float)
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def _sinc_terms(angle: float) -> tuple[float, float, float]:
    """sin(a)/a, (1-cos a)/a^2, (a-sin a)/a^3, with series for small a."""
    if angle < _SMALL_ANGLE_RAD:
        a2 = angle * angle
        s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0 - a2**3 / 5040.0
        c = 0.5 - a2 / 24.0 + a2 * a2 / 720.0 - a2**3 / 40320.0
        d = 1.0 / 6.0 - a2 / 120.0 + a2 * a2 / 5040.0 - a2**3 / 362880.0
        return s, c, d
    sin_a, cos_a = math.sin(angle), math.cos(angle)
    return sin_a / angle, (1.0 - cos_a) / angle**2, (angle - sin_a) / angle**3


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrix ``exp([w])`` of a rotation vector ``w`` (axis * angle, rad). Precondition (not
    checked: the trajectories evaluate it every tick on vectors they checked once): a finite (3,) float
    array."""
    sinc, cosc, _ = _sinc_terms(math.sqrt(float(w @ w)))
    wx = hat(w)
    return _EYE3 + sinc * wx + cosc * (wx @ wx)


def so3_log(rot: np.ndarray) -> np.ndarray:
    """Rotation vector ``w`` (norm in [0, pi]) with ``exp([w]) = rot``.

    Robust near 0 (series) and near pi (axis from the symmetric part of ``rot``; at exactly pi
    both signs of the axis are valid and the one aligned with the residual antisymmetric part,
    or else the positive one, is returned).
    """
    rot = finite_array(rot, "rotation matrix")
    if rot.shape != (3, 3):
        raise ValueError(f"rotation matrix must have shape (3, 3), got {rot.shape}")
    axis_sin2 = 2.0 * vee(rot)  # = 2 sin(theta) u
    cos_theta = 0.5 * (np.trace(rot) - 1.0)
    # atan2 keeps full precision at both ends, where arccos alone would not.
    theta = math.atan2(0.5 * math.sqrt(float(axis_sin2 @ axis_sin2)), cos_theta)
    if theta < _SMALL_ANGLE_RAD:
        sinc, _, _ = _sinc_terms(theta)
        return 0.5 * axis_sin2 / sinc
    if theta > np.pi - _NEAR_PI_RAD:
        # (R + R^T)/2 = cos(theta) I + (1 - cos(theta)) u u^T
        uu = (0.5 * (rot + rot.T) - cos_theta * np.eye(3)) / (1.0 - cos_theta)
        k = int(np.argmax(np.diag(uu)))
        axis = uu[:, k] / np.sqrt(max(uu[k, k], 1e-300))
        axis /= np.linalg.norm(axis)
        if float(axis @ axis_sin2) < 0.0:
            axis = -axis
        return theta * axis
    return theta / (2.0 * math.sin(theta)) * axis_sin2


def rot_z(yaw_rad: float) -> np.ndarray:
    """Rotation about the world z axis (a heading)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_of(rot: np.ndarray | list[list[float]]) -> float:
    """Heading of a rotation (a matrix, or its rows as lists, as the 1 kHz estimator has it): the angle of
    its x axis projected on the ground."""
    return math.atan2(rot[1][0], rot[0][0])


def rotation_error(rot_ref: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """World-frame rotation vector ``log(R_ref R^T)`` (3,).

    ``R_ref = exp([e]) R``: rotating ``rot`` by ``e`` about world axes gives ``rot_ref``, so an
    angular-velocity command ``omega_world = Kp * e`` (or an acceleration PD on it) drives ``rot``
    toward ``rot_ref``. This runs several times per controller tick on rotations that come from the
    kinematics, so it checks finiteness only and takes Pinocchio's ``log3`` (robust near pi).
    """
    delta = np.asarray(rot_ref, dtype=float) @ np.asarray(rot, dtype=float).T
    if delta.shape != (3, 3) or not math.isfinite(delta.sum()):
        raise ValueError("rotation_error needs two finite 3x3 rotation matrices")
    return pin.log3(delta)


def _right_jacobian_terms(theta: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray):
    """Body angular velocity and acceleration of ``exp([theta(t)])``.

    ``omega_body = Jr(theta) theta_dot`` and ``omegadot_body = Jr theta_ddot + Jr_dot theta_dot``
    with the right Jacobian ``Jr = I - A [theta] + B [theta]^2``, ``A = (1-cos a)/a^2``,
    ``B = (a - sin a)/a^3``, ``a = |theta|``.
    """
    a = math.sqrt(float(theta @ theta))
    _, coef_a, coef_b = _sinc_terms(a)
    # dA/da / a and dB/da / a, so that Adot = (dA/da / a) (theta . theta_dot) has no 0/0.
    if a < _SMALL_ANGLE_RAD:
        a2 = a * a
        da_over_a = -1.0 / 12.0 + a2 / 180.0 - a2 * a2 / 6720.0
        db_over_a = -1.0 / 60.0 + a2 / 1260.0 - a2 * a2 / 60480.0
    else:
        sin_a, cos_a = math.sin(a), math.cos(a)
        da_over_a = (a * sin_a - 2.0 * (1.0 - cos_a)) / a**4
        db_over_a = (a * (1.0 - cos_a) - 3.0 * (a - sin_a)) / a**5
    # plain floats for the 3-vectors: seven cross products per call, every QP tick of a swing
    t, td, tdd = theta.tolist(), theta_dot.tolist(), theta_ddot.tolist()
    cross_t_td = _cross_floats(t, td)
    t_x_cross = _cross_floats(t, cross_t_td)
    t_x_tdd = _cross_floats(t, tdd)
    t_x_t_x_tdd = _cross_floats(t, t_x_tdd)
    td_x_cross = _cross_floats(td, cross_t_td)
    radial_rate = t[0] * td[0] + t[1] * td[1] + t[2] * td[2]
    coef_a_dot = da_over_a * radial_rate
    coef_b_dot = db_over_a * radial_rate
    omega_body = [td[i] - coef_a * cross_t_td[i] + coef_b * t_x_cross[i] for i in range(3)]
    jr_theta_ddot = [tdd[i] - coef_a * t_x_tdd[i] + coef_b * t_x_t_x_tdd[i] for i in range(3)]
    jr_dot_theta_dot = [-coef_a_dot * cross_t_td[i] + coef_b_dot * t_x_cross[i] + coef_b * td_x_cross[i]
                        for i in range(3)]
    return np.array(omega_body), np.array([a + b for a, b in zip(jr_theta_ddot, jr_dot_theta_dot)])


def _cross_floats(a: list[float], b: list[float]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product in plain floats (np.cross costs far more per call; this runs every tick)."""
    return np.array(_cross_floats(a.tolist(), b.tolist()))


# ----------------------------------------------------------------------------------------------
# minimum jerk and quintics
# ----------------------------------------------------------------------------------------------


def minimum_jerk_profile(duration: float, t: float) -> tuple[float, float, float]:
    """Scalar rest-to-rest minimum-jerk profile ``s(t)`` from 0 to 1 and its two time derivatives.

    ``s = 10 x^3 - 15 x^4 + 6 x^5`` with ``x = t / duration`` clipped to [0, 1]; a zero duration
    gives ``(1, 0, 0)`` (the goal, at rest). Preconditions (not checked: callers check a duration once,
    then evaluate every tick): a finite ``duration`` >= 0 and a finite ``t``.
    """
    if duration == 0.0:
        return 1.0, 0.0, 0.0
    x = min(max(t / duration, 0.0), 1.0)
    s = x**3 * (10.0 + x * (-15.0 + 6.0 * x))
    s_dot = 30.0 * x**2 * (1.0 - x) ** 2 / duration
    s_ddot = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / duration**2
    return float(s), float(s_dot), float(s_ddot)


class MinimumJerk:
    """The curve of :func:`minimum_jerk` with its inputs checked once, for evaluation every tick."""

    def __init__(self, start: np.ndarray | float, goal: np.ndarray | float, duration_s: float):
        p0 = finite_array(start, "start")
        p1 = finite_array(goal, "goal")
        if p0.shape != p1.shape:
            raise ValueError(f"start and goal must have the same shape, got {p0.shape} and {p1.shape}")
        self.start, self.delta = p0, p1 - p0
        self.duration_s = checked_duration(duration_s, "duration_s", allow_zero=True)

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, s_dot, s_ddot = minimum_jerk_profile(self.duration_s, finite_float(t, "t"))
        delta = self.delta
        # np.asarray: 0-d inputs would otherwise come back as numpy scalars, not arrays
        return np.asarray(self.start + s * delta), np.asarray(s_dot * delta), np.asarray(s_ddot * delta)


def minimum_jerk(
    start: np.ndarray | float, goal: np.ndarray | float, duration_s: float, t: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration of the quintic rest-to-rest minimum-jerk curve.

    ``start`` and ``goal`` are arrays of the same (any) shape or floats; the results are arrays of
    that shape. ``t`` is clipped to ``[0, duration_s]``; ``duration_s == 0`` gives the goal at rest.
    """
    return MinimumJerk(start, goal, duration_s).evaluate(t)


class MinimumJerkRotation:
    """The rotation of :func:`minimum_jerk_rotation`, checked and its ``log(R0^T R_goal)`` computed once."""

    def __init__(self, rot_start: np.ndarray, rot_goal: np.ndarray, duration_s: float):
        r0 = rotation_matrix(rot_start, "rot_start")
        r1 = rotation_matrix(rot_goal, "rot_goal")
        self.duration_s = checked_duration(duration_s, "duration_s", allow_zero=True)
        self.start = r0
        self._w_body = so3_log(r0.T @ r1)
        self._w_world = r0 @ self._w_body

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, s_dot, s_ddot = minimum_jerk_profile(self.duration_s, finite_float(t, "t"))
        w_world = self._w_world
        return self.start @ so3_exp(s * self._w_body), s_dot * w_world, s_ddot * w_world


def minimum_jerk_rotation(
    rot_start: np.ndarray, rot_goal: np.ndarray, duration_s: float, t: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk interpolation on SO(3): ``R(t) = R0 exp(s(t) [u] theta)``.

    ``u theta = log(R0^T R_goal)`` (the shortest rotation), ``s`` the scalar minimum-jerk profile.
    Returns ``(R(t), omega_world, omegadot_world)``; since ``exp(s [w])`` commutes with ``[w]``,
    ``omega_world = R0 u theta s_dot`` and ``omegadot_world = R0 u theta s_ddot`` exactly.
    """
    return MinimumJerkRotation(rot_start, rot_goal, duration_s).evaluate(t)


def quintic_coefficients(
    p0: np.ndarray, v0: np.ndarray, a0: np.ndarray,
    p1: np.ndarray, v1: np.ndarray, a1: np.ndarray,
    duration_s: float,
) -> np.ndarray:
    """Coefficients ``c`` (6, ...) of the quintic ``p(x) = sum_k c_k x^k`` in normalized time
    ``x = t / duration`` meeting position, velocity and acceleration at both ends.

    Normalized time keeps the coefficients well scaled for any duration; velocities and
    accelerations are converted with ``duration`` and ``duration**2``.
    """
    duration = checked_duration(duration_s, "duration_s", allow_zero=False)
    arrays = [finite_array(v, n) for v, n in zip(
        (p0, v0, a0, p1, v1, a1), ("p0", "v0", "a0", "p1", "v1", "a1"))]
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    p0, v0, a0, p1, v1, a1 = (a if a.shape == shape else np.broadcast_to(a, shape) for a in arrays)
    v0n, v1n = v0 * duration, v1 * duration
    a0n, a1n = a0 * duration**2, a1 * duration**2
    dp = p1 - p0
    c3 = 10.0 * dp - 6.0 * v0n - 4.0 * v1n - 1.5 * a0n + 0.5 * a1n
    c4 = -15.0 * dp + 8.0 * v0n + 7.0 * v1n + 1.5 * a0n - a1n
    c5 = 6.0 * dp - 3.0 * (v0n + v1n) - 0.5 * a0n + 0.5 * a1n
    return np.stack([p0, v0n, 0.5 * a0n, c3, c4, c5])


def evaluate_quintic(
    coeffs: np.ndarray, duration_s: float, t: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration of a :func:`quintic_coefficients` polynomial at ``t``
    (clipped to ``[0, duration_s]``)."""
    x = min(max(t / duration_s, 0.0), 1.0)
    x2, x3 = x * x, x * x * x
    inv_t = 1.0 / duration_s
    # rows: d^0/dt^0, d/dt, d^2/dt^2 of [1, x, x^2, x^3, x^4, x^5] (one small matmul)
    basis = np.array([
        [1.0, x, x2, x3, x3 * x, x3 * x2],
        [0.0, inv_t, 2.0 * x * inv_t, 3.0 * x2 * inv_t, 4.0 * x3 * inv_t, 5.0 * x3 * x * inv_t],
        [0.0, 0.0, 2.0 * inv_t**2, 6.0 * x * inv_t**2, 12.0 * x2 * inv_t**2, 20.0 * x3 * inv_t**2],
    ])
    out = basis @ coeffs.reshape(6, -1)
    shape = coeffs.shape[1:]
    return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)


# ----------------------------------------------------------------------------------------------
# swing foot
# ----------------------------------------------------------------------------------------------


class SwingState(NamedTuple):
    """World-frame reference of the swing foot (a tuple: unpack as ``pos, vel, acc, rot, omega,
    omegadot = traj.evaluate(t)``)."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    rot: np.ndarray
    omega: np.ndarray
    omegadot: np.ndarray


@dataclass(frozen=True)
class SwingTrajectory:
    """Swing-foot reference, built by :func:`plan_swing` or :func:`replan_swing`.

    Horizontal (x, y): one quintic over the whole swing, from the start state to the goal at rest
    (from rest it is the minimum-jerk curve). Vertical (z): piecewise quintic, C2 at the knots:

    * rise ``[0, t_apex]``: from the start height and vertical velocity/acceleration to
      ``apex_z_m`` at rest (zero velocity and acceleration); ``t_apex = duration / 2`` for
      :func:`plan_swing`; absent when a replanned swing is already descending;
    * descent ``[t_apex, duration]``: from the apex (or the current state) to the goal height with
      vertical velocity ``touchdown_velocity_mps`` and zero acceleration.

    Orientation: ``R(t) = R_base exp([theta(t)])`` with ``theta`` a vector quintic from 0 to
    ``log(R_base^T R_goal)``; from rest this is exactly :func:`minimum_jerk_rotation`.

    After ``duration_s``: x, y and orientation hold the goal at rest, while z keeps descending at
    the touchdown velocity, ``z = goal_z + v_td (t - duration)``, ``vz = v_td``, ``az = 0``. On a
    late touchdown the controller keeps pushing the foot down into the ground rather than
    hovering. Before ``t = 0`` the start state is held (time is clipped to 0).
    """

    duration_s: float
    start_pos: np.ndarray
    goal_pos: np.ndarray
    start_rot: np.ndarray
    goal_rot: np.ndarray
    apex_z_m: float
    touchdown_velocity_mps: float
    xy_coeffs: np.ndarray = field(repr=False)
    z_knots_s: np.ndarray = field(repr=False)
    z_coeffs: np.ndarray = field(repr=False)
    rot_base: np.ndarray = field(repr=False)
    rot_coeffs: np.ndarray = field(repr=False)
    # Derived once for evaluate (every QP tick of a swing): the knots as floats, and the horizontal and
    # rotation quintics (same duration) side by side, so one basis and one product evaluate both.
    _z_knots: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _xy_rot_coeffs: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_z_knots", tuple(self.z_knots_s.tolist()))
        object.__setattr__(self, "_xy_rot_coeffs", frozen_copy(np.concatenate([self.xy_coeffs, self.rot_coeffs], axis=1)))

    @property
    def xy_rot_coeffs_stacked(self) -> np.ndarray:
        """(6, 5) the horizontal and rotation quintics side by side (what :meth:`evaluate` evaluates)."""
        return self._xy_rot_coeffs

    def evaluate(self, t: float) -> SwingState:
        """Reference at time ``t`` since the start of this (re)plan; see the class docstring."""
        t = finite_float(t, "t")
        duration = self.duration_s
        tc = min(max(t, 0.0), duration)

        p, v, a = evaluate_quintic(self._xy_rot_coeffs, duration, tc)
        xy, vxy, axy = p[:2], v[:2], a[:2]
        theta, theta_dot, theta_ddot = p[2:], v[2:], a[2:]

        if t > duration:
            overshoot = t - duration
            z = self.goal_pos[2] + self.touchdown_velocity_mps * overshoot
            vz, az = self.touchdown_velocity_mps, 0.0
        else:
            knots = self._z_knots
            piece = bisect.bisect_right(knots, tc) - 1  # np.searchsorted(side="right")
            piece = min(max(piece, 0), len(self.z_coeffs) - 1)
            t0 = knots[piece]
            z, vz, az = evaluate_quintic(self.z_coeffs[piece], knots[piece + 1] - t0, tc - t0)

        rot = self.rot_base @ so3_exp(theta)
        omega_body, omegadot_body = _right_jacobian_terms(theta, theta_dot, theta_ddot)
        return SwingState(
            pos=np.array([xy[0], xy[1], float(z)]),
            vel=np.array([vxy[0], vxy[1], float(vz)]),
            acc=np.array([axy[0], axy[1], float(az)]),
            rot=rot,
            omega=rot @ omega_body,
            # d/dt (R omega_b) = R [omega_b] omega_b + R omegadot_b = R omegadot_b
            omegadot=rot @ omegadot_body,
        )


def _vertical_pieces(
    z0: float, vz0: float, az0: float, goal_z: float, apex_z: float,
    rise_s: float, total_s: float, touchdown_velocity_mps: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Knot times and per-piece quintic coefficients of the vertical profile."""
    descent = (apex_z, 0.0, 0.0) if rise_s > 0.0 else (z0, vz0, az0)
    coeffs = []
    knots = [0.0]
    if rise_s > 0.0:
        coeffs.append(quintic_coefficients(z0, vz0, az0, apex_z, 0.0, 0.0, rise_s))
        knots.append(rise_s)
    coeffs.append(quintic_coefficients(
        *descent, goal_z, touchdown_velocity_mps, 0.0, total_s - rise_s))
    knots.append(total_s)
    return np.asarray(knots), np.asarray(coeffs)


def _check_swing_shape(swing_height_m: float, touchdown_velocity_mps: float) -> tuple[float, float]:
    height = finite_float(swing_height_m, "swing_height_m")
    if height < 0.0:
        raise ValueError(f"swing_height_m must be >= 0, got {swing_height_m!r}")
    v_td = finite_float(touchdown_velocity_mps, "touchdown_velocity_mps")
    if v_td > 0.0:
        raise ValueError(
            f"touchdown_velocity_mps must be <= 0 (negative = downward), got {touchdown_velocity_mps!r}")
    return height, v_td


def plan_swing(
    start_pos: np.ndarray,
    start_rot: np.ndarray,
    goal_pos: np.ndarray,
    goal_rot: np.ndarray,
    duration_s: float,
    swing_height_m: float = 0.10,
    touchdown_velocity_mps: float = -0.3,
) -> SwingTrajectory:
    """Swing from rest at ``start`` to ``goal`` in ``duration_s`` (> 0).

    Apex ``max(start_z, goal_z) + swing_height_m`` at mid swing; touchdown with vertical velocity
    ``touchdown_velocity_mps`` (<= 0) and zero horizontal velocity. Defaults are the reference
    controller's numbers (0.10 m, -0.3 m/s). The descent is monotone (no bump above the apex) as long
    as ``touchdown_velocity_mps >= -5 (apex - goal_z) / duration`` (-0.83 m/s at the defaults
    with a 0.6 s swing).
    """
    p0 = finite_vector3(start_pos, "start_pos")
    p1 = finite_vector3(goal_pos, "goal_pos")
    r0 = rotation_matrix(start_rot, "start_rot")
    r1 = rotation_matrix(goal_rot, "goal_rot")
    duration = checked_duration(duration_s, "duration_s", allow_zero=False)
    height, v_td = _check_swing_shape(swing_height_m, touchdown_velocity_mps)
    apex_z = max(p0[2], p1[2]) + height
    zeros = np.zeros(2)
    knots, z_coeffs = _vertical_pieces(
        p0[2], 0.0, 0.0, p1[2], apex_z, 0.5 * duration, duration, v_td)
    theta_goal = so3_log(r0.T @ r1)
    return SwingTrajectory(
        duration_s=duration,
        start_pos=frozen_copy(p0), goal_pos=frozen_copy(p1),
        start_rot=frozen_copy(r0), goal_rot=frozen_copy(r1),
        apex_z_m=float(apex_z), touchdown_velocity_mps=v_td,
        xy_coeffs=frozen_copy(quintic_coefficients(p0[:2], zeros, zeros, p1[:2], zeros, zeros, duration)),
        z_knots_s=frozen_copy(knots), z_coeffs=frozen_copy(z_coeffs),
        rot_base=frozen_copy(r0),
        rot_coeffs=frozen_copy(quintic_coefficients(
            np.zeros(3), np.zeros(3), np.zeros(3), theta_goal, np.zeros(3), np.zeros(3), duration)),
    )


def replan_swing(
    current_pos: np.ndarray,
    current_vel: np.ndarray,
    current_rot: np.ndarray,
    goal_pos: np.ndarray,
    goal_rot: np.ndarray,
    remaining_s: float,
    *,
    current_acc: np.ndarray | None = None,
    current_omega: np.ndarray | None = None,
    current_omegadot: np.ndarray | None = None,
    swing_height_m: float = 0.10,
    touchdown_velocity_mps: float = -0.3,
    apex_z_m: float | None = None,
    min_rise_s: float = 0.05,
) -> SwingTrajectory:
    """A swing that starts from a moving foot (mid-swing) and lands at ``goal`` in ``remaining_s``.

    All boundary conditions at ``t = 0`` are the current state (position, velocity, acceleration,
    orientation, world angular velocity and acceleration; missing rates default to zero), so the
    reference stays continuous when the walking controller shortens the swing or moves the
    footstep after a push. Time ``t`` of the result counts from now.

    Vertical: the apex is ``apex_z_m`` (default ``goal_z + swing_height_m``; pass the original
    swing's ``apex_z_m`` to keep it). While the foot is
    still below the apex and not yet descending (``vz >= -0.01`` m/s), it first rises to the
    apex, over the share of ``remaining_s`` proportional to the height still to gain
    ``(apex - z) / ((apex - z) + (apex - goal_z))`` (half the time from the lift-off height, so a
    replan at lift-off reproduces :func:`plan_swing`); if that rise would take less than
    ``min_rise_s`` it goes straight into the descent. The descent ends at ``goal_z`` with
    ``touchdown_velocity_mps`` and zero acceleration.
    """
    p = finite_vector3(current_pos, "current_pos")
    v = finite_vector3(current_vel, "current_vel")
    a = np.zeros(3) if current_acc is None else finite_vector3(current_acc, "current_acc")
    rot = rotation_matrix(current_rot, "current_rot")
    omega = np.zeros(3) if current_omega is None else finite_vector3(current_omega, "current_omega")
    omegadot = (np.zeros(3) if current_omegadot is None
                else finite_vector3(current_omegadot, "current_omegadot"))
    p1 = finite_vector3(goal_pos, "goal_pos")
    r1 = rotation_matrix(goal_rot, "goal_rot")
    remaining = checked_duration(remaining_s, "remaining_s", allow_zero=False)
    height, v_td = _check_swing_shape(swing_height_m, touchdown_velocity_mps)
    min_rise = checked_duration(min_rise_s, "min_rise_s", allow_zero=True)
    apex_z = p1[2] + height if apex_z_m is None else finite_float(apex_z_m, "apex_z_m")
    if apex_z < p1[2]:
        raise ValueError(f"apex_z_m ({apex_z}) must not be below the goal height ({p1[2]})")

    # Rise only if the foot has not started its descent: re-rising late in a swing would
    # delay touchdown.
    rise_s = 0.0
    if p[2] < apex_z - 1e-4 and v[2] >= -0.01:
        to_gain = apex_z - p[2]
        rise_s = remaining * to_gain / (to_gain + (apex_z - p1[2]))
        # (a floor of 1 us keeps a degenerate piece from producing huge coefficients)
        if min(rise_s, remaining - rise_s) < max(min_rise, 1e-6):
            rise_s = 0.0
    knots, z_coeffs = _vertical_pieces(p[2], v[2], a[2], p1[2], apex_z, rise_s, remaining, v_td)

    zeros2, zeros3 = np.zeros(2), np.zeros(3)
    # At theta = 0 the right Jacobian is I and its rate term vanishes, so the body-frame
    # angular velocity and acceleration are exactly theta_dot(0) and theta_ddot(0).
    theta_goal = so3_log(rot.T @ r1)
    rot_coeffs = quintic_coefficients(
        zeros3, rot.T @ omega, rot.T @ omegadot, theta_goal, zeros3, zeros3, remaining)
    return SwingTrajectory(
        duration_s=remaining,
        start_pos=frozen_copy(p), goal_pos=frozen_copy(p1),
        start_rot=frozen_copy(rot), goal_rot=frozen_copy(r1),
        apex_z_m=float(apex_z), touchdown_velocity_mps=v_td,
        xy_coeffs=frozen_copy(quintic_coefficients(p[:2], v[:2], a[:2], p1[:2], zeros2, zeros2, remaining)),
        z_knots_s=frozen_copy(knots), z_coeffs=frozen_copy(z_coeffs),
        rot_base=frozen_copy(rot), rot_coeffs=frozen_copy(rot_coeffs),
    )
