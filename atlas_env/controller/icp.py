"""Instantaneous capture point (ICP): the walking plan, the feedback with CMP projection, the momentum rate.

Pure numpy (no MuJoCo). All points are horizontal (x, y) in the world frame, in metres.

What the controller does with the ICP, every QP tick
----------------------------------------------------
* ICP ``xi = c + c_dot / omega0`` with ``omega0 = sqrt(g / z0)``; dynamics
  ``xi_dot = omega0 (xi - r_cmp)``: the ICP diverges away from the CMP. For a constant CMP over a
  segment, ``xi(t) = r_cmp + exp(omega0 t) (xi(0) - r_cmp)``.
* Plan (:func:`plan_icp`, re-planned every tick from the walking state): the CMP sits at the stance
  foot's sole centre for each step; each double support is treated as an instant CMP shift at its
  middle, so a segment lasts transfer + swing. Backward recursion from the final ICP (the middle of the
  final feet, or the last previewed stance foot):
  ``xi_ini,i = r_cmp,i + exp(-omega0 T_i) (xi_end,i - r_cmp,i)``, ``xi_end,i = xi_ini,i+1``. In
  single support the desired ICP is the recursion's state now; in a transfer it follows a cubic
  Hermite from its state at the transfer's start to the recursion's state at the transfer's end, so
  ``xi_d`` is continuous through every phase. Re-planning from "now" absorbs plan replacement, early
  or late touchdown and timing changes.
* Feedback (:class:`IcpFeedback`), the STABLE form (a sign flip of the proportional term, as on some
  slides, gives ``e_dot = +Kp e``):
  ``r_cmp_des = xi - xi_dot_d / omega0 + (Kp / omega0) (xi - xi_d) + (Ki / omega0) int(xi - xi_d)``,
  projected into the support polygon shrunk by a margin. Substituting into the ICP dynamics gives
  ``e_dot = -Kp e - Ki int(e)`` for ``e = xi - xi_d``.
* Momentum rate (:func:`linear_momentum_rate`):
  ``l_dot_des = m [omega0^2 (c - r_cmp)_x, omega0^2 (c - r_cmp)_y, z_ddot_des]``, the momentum QP's
  linear-momentum task.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from .config_io import ConfigIO
from .support_polygon import SupportPolygon
from .validation import non_negative_float, positive_float

__all__ = [
    "IcpFeedbackGains",
    "IcpFeedbackResult",
    "IcpFeedback",
    "linear_momentum_rate",
    "SwingPhase",
    "TransferPhase",
    "plan_icp",
    "IcpPreview",
    "preview_icp",
    "icp_from_preview",
    "cubic_hermite",
]


def linear_momentum_rate(mass: float, omega0: float, com_xy: list[float], cmp_xy: list[float],
                         com_z_acc_des: float) -> tuple[float, float, float]:
    """Desired rate of linear momentum (N), ``m [omega0^2 (c - r_cmp)_xy, z_ddot_des]``, in plain floats
    (preconditions, not checked: finite inputs, ``mass`` and ``omega0`` > 0).

    This is the TOTAL rate ``l_dot = m c_ddot``; gravity is not in it. The QP's Newton-Euler
    equation ``A v_dot + A_dot v = W_g + Q rho`` adds gravity separately, so the contact forces
    it finds supply ``m (c_ddot - g)``: do not add ``m g`` here as well.
    """
    stiffness = omega0**2
    return (mass * (stiffness * (com_xy[0] - cmp_xy[0])), mass * (stiffness * (com_xy[1] - cmp_xy[1])),
            mass * com_z_acc_des)


# ----------------------------------------------------------------------------------------------
# the plan
# ----------------------------------------------------------------------------------------------


class SwingPhase(NamedTuple):
    """Single support with ``remaining_s`` (>= 0) of the swing left."""

    remaining_s: float


class TransferPhase(NamedTuple):
    """Double support, ``elapsed_s`` into it; the desired ICP and its rate when it began."""

    elapsed_s: float
    start_icp_xy: np.ndarray
    start_rate_xy: np.ndarray


class IcpPreview(NamedTuple):
    """The part of :func:`plan_icp` that does not change with time within a step (what walking keeps until its
    steps, timing or phase change): the first segment's CMP and the recursion's state at that segment's end."""

    first_cmp_xy: tuple[float, float] | None  # None: the final transfer (no CMP points)
    first_segment_end_xy: tuple[float, float]  # the ICP at the end of the first segment (the final ICP if alone)


def preview_icp(cmp_points_xy: Sequence[tuple[float, float]], final_icp_xy: tuple[float, float], omega0: float,
                swing_duration_s: float, transfer_duration_s: float) -> IcpPreview:
    """:func:`plan_icp`'s backward recursion over every segment but the first (each swing plus transfer long)."""
    if not cmp_points_xy:
        return IcpPreview(None, tuple(final_icp_xy))
    step_s = swing_duration_s + transfer_duration_s
    decay = math.exp(-omega0 * step_s)
    x, y = final_icp_xy
    for cx, cy in reversed(cmp_points_xy[1:]):
        x, y = cx + decay * (x - cx), cy + decay * (y - cy)
    return IcpPreview(tuple(cmp_points_xy[0]), (x, y))


def plan_icp(cmp_points_xy: Sequence[tuple[float, float]], final_icp_xy: tuple[float, float], omega0: float,
             swing_duration_s: float, transfer_duration_s: float,
             phase: SwingPhase | TransferPhase) -> tuple[np.ndarray, np.ndarray]:
    """Desired ICP and its rate now (module docstring).

    ``cmp_points_xy``: the stance foot (sole centre) of the current step and of each previewed step after
    it, in order; empty only in the final transfer, which comes to rest at ``final_icp_xy``.
    ``final_icp_xy``: where the ICP must be at the end of the last previewed step. In a swing the first
    segment lasts the rest of the swing plus half a transfer; in a transfer the Hermite ends at the
    recursion's state for a whole swing plus half a transfer. Preconditions (not checked: every QP tick):
    finite floats, ``omega0`` > 0, durations >= 0.
    """
    preview = preview_icp(cmp_points_xy, final_icp_xy, omega0, swing_duration_s, transfer_duration_s)
    return icp_from_preview(preview, omega0, swing_duration_s, transfer_duration_s, phase)


def icp_from_preview(preview: IcpPreview, omega0: float, swing_duration_s: float, transfer_duration_s: float,
                     phase: SwingPhase | TransferPhase) -> tuple[np.ndarray, np.ndarray]:
    """:func:`plan_icp` from its :func:`preview_icp` (the same durations and ``omega0``): the first segment's
    share of the recursion, and in a transfer the Hermite."""
    if isinstance(phase, SwingPhase):
        return _first_segment(preview, phase.remaining_s + 0.5 * transfer_duration_s, omega0)
    end_icp, end_rate = transfer_end(preview, omega0, swing_duration_s, transfer_duration_s)
    return cubic_hermite(phase.start_icp_xy, phase.start_rate_xy, end_icp, end_rate, transfer_duration_s,
                         phase.elapsed_s)


def transfer_end(preview: IcpPreview, omega0: float, swing_duration_s: float,
                 transfer_duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Where a transfer's Hermite ends (:func:`icp_from_preview`): the next swing's start on the first segment,
    or, in the final transfer, at rest at the final ICP."""
    if preview.first_cmp_xy is not None:
        return _first_segment(preview, swing_duration_s + 0.5 * transfer_duration_s, omega0)
    return np.array(preview.first_segment_end_xy), np.zeros(2)


def _first_segment(preview: IcpPreview, duration_s: float, omega0: float) -> tuple[np.ndarray, np.ndarray]:
    """Desired ICP and rate at the start of the first segment, ``duration_s`` before its end (in floats)."""
    cx, cy = preview.first_cmp_xy
    x, y = preview.first_segment_end_xy
    decay = math.exp(-omega0 * duration_s)
    x, y = cx + decay * (x - cx), cy + decay * (y - cy)
    return np.array([x, y]), np.array([omega0 * (x - cx), omega0 * (y - cy)])


def cubic_hermite(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray,
                  duration: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite position and rate at ``tau`` in ``[0, duration]`` (a zero duration: the end state)."""
    if duration <= 0.0:
        return np.asarray(p1, dtype=float), np.asarray(v1, dtype=float)
    x = min(max(tau / duration, 0.0), 1.0)
    h00, h10, h01, h11 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x, -2 * x**3 + 3 * x**2, x**3 - x**2
    d00, d10, d01, d11 = 6 * x**2 - 6 * x, 3 * x**2 - 4 * x + 1, -6 * x**2 + 6 * x, 3 * x**2 - 2 * x
    # Element by element in floats (the vectors are 2-long): numpy's operations on each element, in its order.
    h10d, h11d = h10 * duration, h11 * duration
    pos, rate = [], []
    for a, b, c, d in zip(np.asarray(p0, dtype=float).tolist(), np.asarray(v0, dtype=float).tolist(),
                          np.asarray(p1, dtype=float).tolist(), np.asarray(v1, dtype=float).tolist()):
        pos.append(h00 * a + h10d * b + h01 * c + h11d * d)
        rate.append((d00 * a + d01 * c) / duration + d10 * b + d11 * d)
    return np.array(pos), np.array(rate)



# ----------------------------------------------------------------------------------------------
# feedback
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IcpFeedbackGains(ConfigIO):
    """ICP feedback gains, in SI time units (the residual policy's knobs).

    The reference controller's dimensionless gains ``K = Kp / omega0`` are parallel 2.5 and
    perpendicular 1.5-2.0 at ``omega0 = 3.0``; the defaults here are ``Kp = K * omega0``:
    ``kp_parallel = 2.5 * 3.0 = 7.5`` and ``kp_perpendicular = 1.67 * 3.0 = 5.0``. Use
    :meth:`from_dimensionless` to convert at another ``omega0``.

    * ``kp_parallel``/``kp_perpendicular`` (1/s): proportional gains along and across
      the direction of the desired ICP motion ``xi_dot_d``; the error component along each decays
      as ``exp(-kp t)``. When ``|xi_dot_d|`` falls below ``direction_rate_threshold_mps`` (e.g.
      standing) the direction is meaningless; the gain is blended linearly in ``|xi_dot_d|``
      toward the isotropic mean of the two, so it changes continuously.
    * ``ki`` (1/s^2): integral gain, ``e_dot = -Kp e - Ki int(e)``. 2.0 is modest: with
      ``Kp = 5`` to ``7.5`` the integral mode is slow (time constant ~Kp/Ki = 3 s); it removes
      steady offsets from model error (e.g. the chest mass) without fighting the proportional
      term during a step.
    * ``integral_cap_m`` (m): cap on the magnitude of the integral's CMP contribution
      ``(Ki / omega0) int(e)`` (the reference caps it at 0.02-0.05 m).
    * ``integral_leak_rate_per_s`` (1/s): while the CMP is projected (saturated), the integral
      term is not integrated but decays as ``exp(-leak t)`` (anti-windup).
    """

    kp_parallel: float = 7.5  # 1/s
    kp_perpendicular: float = 5.0  # 1/s
    ki: float = 2.0  # 1/s^2
    integral_cap_m: float = 0.05
    integral_leak_rate_per_s: float = 2.0
    direction_rate_threshold_mps: float = 0.05

    def __post_init__(self) -> None:
        positive_float(self.kp_parallel, "kp_parallel")
        positive_float(self.kp_perpendicular, "kp_perpendicular")
        non_negative_float(self.ki, "ki")
        non_negative_float(self.integral_cap_m, "integral_cap_m")
        non_negative_float(self.integral_leak_rate_per_s, "integral_leak_rate_per_s")
        positive_float(self.direction_rate_threshold_mps, "direction_rate_threshold_mps")

    @classmethod
    def from_dimensionless(
        cls, k_parallel: float, k_perpendicular: float, omega0: float, **kwargs: float
    ) -> IcpFeedbackGains:
        """Gains from the reference's dimensionless ``K = Kp / omega0``."""
        omega0 = positive_float(omega0, "omega0")
        return cls(kp_parallel=k_parallel * omega0, kp_perpendicular=k_perpendicular * omega0,
                   **kwargs)

    def gain_matrix(self, rx: float, ry: float) -> np.ndarray:
        """2x2 symmetric positive-definite proportional gain (1/s) for the desired ICP rate (rx, ry) (m/s)."""
        speed = math.hypot(rx, ry)
        mean = 0.5 * (self.kp_parallel + self.kp_perpendicular)
        if speed == 0.0:
            return np.array([[mean, 0.0], [0.0, mean]])
        dx, dy = rx / speed, ry / speed
        weight = min(speed / self.direction_rate_threshold_mps, 1.0)
        # K = kp_perp I + (kp_par - kp_perp) d d^T, blended toward mean * I at low speed
        spread = weight * (self.kp_parallel - self.kp_perpendicular)
        diag = (1.0 - weight) * mean + weight * self.kp_perpendicular
        return np.array([[diag + spread * dx * dx, spread * dx * dy],
                         [spread * dx * dy, diag + spread * dy * dy]])


@dataclass(frozen=True)
class IcpFeedbackResult:
    """One tick of :class:`IcpFeedback`.

    ``cmp_des_xy``: the CMP to realize (projected into the support polygon);
    ``cmp_unprojected_xy``: the feedback law's CMP before projection; ``projected``: whether
    they differ; ``icp_error_xy``: ``xi - xi_d``; ``integral_xy``: the integral's CMP
    contribution ``(Ki / omega0) int(e)`` (m) used in this tick's CMP.
    """

    cmp_des_xy: np.ndarray
    cmp_unprojected_xy: np.ndarray
    projected: bool
    icp_error_xy: np.ndarray
    integral_xy: np.ndarray


class IcpFeedback:
    """Stable ICP feedback with CMP projection and anti-windup (holds the integral state).

    ``r_cmp = xi - xi_dot_d / omega0 + (Kp / omega0) e + z`` with ``e = xi - xi_d`` and the
    integral state ``z = (Ki / omega0) int(e)`` kept in metres: ``z_dot = (Ki / omega0) e``.
    Storing the integral in metres (not ``int(e)``) means a gain change from the residual policy
    changes the integration rate, never makes the CMP jump, and the cap applies directly.

    Anti-windup: if this tick's CMP had to be projected, the state is not integrated but leaks
    (``z *= exp(-leak dt)``); otherwise it integrates and is capped at ``integral_cap_m``. The
    update is for the next tick (one tick of delay, negligible at 250 Hz).
    """

    def __init__(self) -> None:
        self._integral_m = np.zeros(2)

    def reset(self) -> None:
        """Forget the integral (e.g. on a new plan after a fall or a reset)."""
        self._integral_m = np.zeros(2)

    @property
    def integral_xy(self) -> np.ndarray:
        return self._integral_m.copy()

    def compute(
        self,
        polygon: SupportPolygon,
        icp_xy: np.ndarray,
        icp_des_xy: np.ndarray,
        icp_rate_des_xy: np.ndarray,
        omega0: float,
        dt_s: float,
        gains: IcpFeedbackGains,
        support_margin_m: float,
    ) -> IcpFeedbackResult:
        """Desired CMP for one controller tick of length ``dt_s``; see the class docstring.

        Preconditions (not checked: this runs every QP tick on the controller's own arrays): the points
        are finite float arrays (2,), ``omega0`` and ``dt_s`` > 0, ``support_margin_m`` >= 0."""
        icp, icp_des, rate_des, omega0, dt = icp_xy, icp_des_xy, icp_rate_des_xy, omega0, dt_s
        error = icp - icp_des
        integral = self._integral_m  # replaced below, never written to: no copy
        rx, ry = rate_des.tolist()
        cmp_raw = icp - rate_des / omega0 + gains.gain_matrix(rx, ry) @ error / omega0 + integral
        cmp_des, projected = polygon.project(cmp_raw, support_margin_m)

        if projected:
            self._integral_m = integral * np.exp(-gains.integral_leak_rate_per_s * dt)
        else:
            updated = integral + gains.ki / omega0 * error * dt
            norm = math.hypot(updated[0], updated[1])
            if norm > gains.integral_cap_m:
                updated *= gains.integral_cap_m / norm
            self._integral_m = updated
        return IcpFeedbackResult(
            cmp_des_xy=cmp_des, cmp_unprojected_xy=cmp_raw, projected=projected,
            icp_error_xy=error, integral_xy=integral,
        )
