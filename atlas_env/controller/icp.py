"""Instantaneous capture point (ICP): planner, feedback with CMP projection, momentum rate.

Pure numpy (no MuJoCo). All points are horizontal (x, y) in the world frame, in metres.

Equations (DESIGN.md, "Equations (read the signs)")
---------------------------------------------------
* ICP ``xi = c + c_dot / omega0`` with ``omega0 = sqrt(g / z0)``; dynamics
  ``xi_dot = omega0 (xi - r_cmp)``: the ICP diverges away from the CMP.
* Planner (the seed's simple case): the CMP is constant at the support foot of each segment and
  jumps instantly between segments. Backward recursion from the final standing ICP:
  ``xi_ini,i = r_cmp,i + exp(-omega0 T_i) (xi_end,i - r_cmp,i)``, ``xi_end,i = xi_ini,i+1``,
  ``xi_end,N-1 = final_icp``; inside segment i, ``xi_d(tau) = r_cmp,i + exp(omega0 tau)
  (xi_ini,i - r_cmp,i)`` and ``xi_dot_d = omega0 (xi_d - r_cmp,i)``.
* Feedback, the STABLE form (the seed's slide has the sign of the proportional term flipped, which
  gives ``e_dot = +Kp e``):
  ``r_cmp_des = xi - xi_dot_d / omega0 + (Kp / omega0) (xi - xi_d) + (Ki / omega0) int(xi - xi_d)``.
  Substituting into the ICP dynamics gives ``e_dot = -Kp e - Ki int(e)`` for ``e = xi - xi_d``.
* Momentum rate: ``l_dot_des = m [omega0^2 (c - r_cmp)_x, omega0^2 (c - r_cmp)_y, z_ddot_des]``.

How the walking controller uses the planner
-------------------------------------------
Each segment of :func:`plan_icp` is the time the CMP sits on one support foot. With the instant
shift in double support, a segment lasts a whole step (transfer + swing) and the CMP jumps to the
new foot at touchdown: ``cmp_points_xy = [stance foot of swing 1, stance foot of swing 2, ...]``
(the sole centres, or slightly toward the toes) and ``final_icp_xy`` the midpoint of the final
feet. Replan at every touchdown (and after a push or a footstep change) from the current
footstep queue with a preview of 2-4 steps, and feed ``desired(t)`` to :class:`IcpFeedback`.
:func:`plan_icp_with_double_support` keeps the same exponential single-support segments but
replaces each instant shift by a cubic that moves the ICP (and with it the CMP) continuously
across a double support of finite length: use it when transfers have real durations (DESIGN's
0.25 s), including the first weight shift from standing and the last one back to standing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import combinations
from typing import NamedTuple

import numpy as np

from ..constants import GRAVITY_MPS2
from .validation import finite_float, frozen_copy
from .config_io import ConfigIO

__all__ = [
    "omega0_from_height",
    "icp_from_com",
    "convex_hull_2d",
    "polygon_inradius",
    "shrink_polygon",
    "project_into_polygon",
    "SupportPolygon",
    "IcpFeedbackGains",
    "IcpFeedbackResult",
    "IcpFeedback",
    "linear_momentum_rate_from_cmp",
    "IcpPlan",
    "plan_icp",
    "IcpPlanWithDoubleSupport",
    "plan_icp_with_double_support",
]

# Geometric tolerance (m): points this close to an edge count as on it.
_GEOM_TOL_M = 1e-12


# ----------------------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------------------


def _positive(value: float, name: str) -> float:
    out = finite_float(value, name)
    if out <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return out


def _non_negative(value: float, name: str) -> float:
    out = finite_float(value, name)
    if out < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return out


def _xy(value: object, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,):
        raise ValueError(f"{name} must have shape (2,), got {arr.shape}")
    if not (math.isfinite(arr[0]) and math.isfinite(arr[1])):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _points(value: object, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise ValueError(f"{name} must have shape (N, 2) with N >= 1, got {arr.shape}")
    if not math.isfinite(arr.sum()):  # NaN or inf anywhere makes the sum so; cheaper than isfinite().all()
        raise ValueError(f"{name} must be finite")
    return arr


def _durations(value: object, name: str, count: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0 and count == 1:
        arr = arr.reshape(1)
    if arr.shape != (count,):
        raise ValueError(f"{name} must have shape ({count},), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ValueError(f"{name} must be finite and >= 0 seconds, got {arr}")
    return arr


# ----------------------------------------------------------------------------------------------
# basics
# ----------------------------------------------------------------------------------------------


def omega0_from_height(com_height_m: float, gravity: float = GRAVITY_MPS2) -> float:
    """LIPM natural frequency ``sqrt(g / z0)`` (rad/s) for a CoM height above the ground (m)."""
    return float(np.sqrt(_positive(gravity, "gravity") / _positive(com_height_m, "com_height_m")))


def icp_from_com(com_xy: np.ndarray, com_vel_xy: np.ndarray, omega0: float) -> np.ndarray:
    """ICP ``xi = c + c_dot / omega0``; ``com_xy`` and ``com_vel_xy`` of the same shape (..., 2)."""
    omega0 = _positive(omega0, "omega0")
    com = np.asarray(com_xy, dtype=float)
    vel = np.asarray(com_vel_xy, dtype=float)
    if com.shape != vel.shape or com.shape[-1:] != (2,):
        raise ValueError(f"com_xy and com_vel_xy must have the same shape (..., 2), "
                         f"got {com.shape} and {vel.shape}")
    if not (math.isfinite(com.sum()) and math.isfinite(vel.sum())):
        raise ValueError("com_xy and com_vel_xy must be finite")
    return _icp(com, vel, omega0)


def _icp(com_xy: np.ndarray, com_vel_xy: np.ndarray, omega0: float) -> np.ndarray:
    """:func:`icp_from_com` of checked finite float arrays and ``omega0 > 0`` (the controller's path)."""
    return com_xy + com_vel_xy / omega0


def linear_momentum_rate_from_cmp(
    mass_kg: float,
    omega0: float,
    com_xy: np.ndarray,
    cmp_xy: np.ndarray,
    com_z_acc_des: float,
) -> np.ndarray:
    """Desired rate of linear momentum (N), ``m [omega0^2 (c - r_cmp)_xy, z_ddot_des]``.

    This is the TOTAL rate ``l_dot = m c_ddot``; gravity is not in it. The QP's Newton-Euler
    equation ``A v_dot + A_dot v = W_g + Q rho`` adds gravity separately, so the contact forces
    it finds supply ``m (c_ddot - g)``: do not add ``m g`` here as well.
    """
    mass = _positive(mass_kg, "mass_kg")
    omega0 = _positive(omega0, "omega0")
    com = _xy(com_xy, "com_xy")
    cmp = _xy(cmp_xy, "cmp_xy")
    z_acc = finite_float(com_z_acc_des, "com_z_acc_des")
    return np.array(_momentum_rate(mass, omega0, com.tolist(), cmp.tolist(), z_acc))


def _momentum_rate(mass: float, omega0: float, com_xy: list[float], cmp_xy: list[float],
                   com_z_acc_des: float) -> tuple[float, float, float]:
    """:func:`linear_momentum_rate_from_cmp` of checked inputs, in plain floats (the controller's path)."""
    stiffness = omega0**2
    return (mass * (stiffness * (com_xy[0] - cmp_xy[0])), mass * (stiffness * (com_xy[1] - cmp_xy[1])),
            mass * com_z_acc_des)


# ----------------------------------------------------------------------------------------------
# polygons
# ----------------------------------------------------------------------------------------------


def convex_hull_2d(points_xy: np.ndarray) -> np.ndarray:
    """Convex hull, counter-clockwise, by Andrew's monotone chain.

    Duplicates and collinear points on the edges are dropped, so the result has no repeated
    vertex: 1 vertex if all points coincide, 2 (the extremes) if they are collinear, else >= 3.
    The first vertex is the lexicographically smallest (min x, then min y).
    """
    pts = _points(points_xy, "points_xy")
    return np.array(_hull(pts.tolist()))


def _hull(points_xy: list[list[float]]) -> list[tuple[float, float]]:
    """:func:`convex_hull_2d` of checked finite points, as a list of (x, y) tuples.

    Plain Python floats throughout: this runs every tick on a handful of points, where numpy's
    per-call cost dominates. Sorting tuples orders by x, then y; the set drops exact duplicates.
    """
    listed = sorted(set(map(tuple, points_xy)))
    if len(listed) <= 2:
        return listed
    # Scale-aware tolerance, so nearly collinear points from float noise are dropped as well.
    tol = 1e-12 * max(1.0, max(max(abs(x), abs(y)) for x, y in listed)) ** 2

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        chain: list[tuple[float, float]] = []
        for p in seq:
            px, py = p
            while len(chain) >= 2:
                (ox, oy), (ax, ay) = chain[-2], chain[-1]
                if (ax - ox) * (py - oy) - (ay - oy) * (px - ox) > tol:  # (a - o) x (p - o): a left turn
                    break
                chain.pop()
            chain.append(p)
        return chain

    lower = half(listed)
    upper = half(listed[::-1])
    return lower[:-1] + upper[:-1]


class SupportPolygon(NamedTuple):
    """A checked convex polygon (CCW) with its half-planes, as :func:`_polygon` returns them: build it once
    per tick (or per contact change) and hand it to :meth:`IcpFeedback.compute_in` without re-checking."""

    hull: np.ndarray
    normals: np.ndarray | None  # inward unit normals (None for fewer than 3 vertices)
    offsets: np.ndarray | None

    @classmethod
    def from_hull(cls, hull_ccw: np.ndarray) -> SupportPolygon:
        return cls(*_polygon(hull_ccw))

    @classmethod
    def from_points(cls, points_xy: np.ndarray) -> SupportPolygon:
        """The convex hull of contact points (:func:`convex_hull_2d`)."""
        return cls._from_checked_points(_points(points_xy, "points_xy"))

    @classmethod
    def _from_checked_points(cls, points_xy: np.ndarray) -> SupportPolygon:
        """:meth:`from_points` of finite float points (N, 2), N >= 1 (the controller's every tick): the
        hull stays in Python floats from the chain to the half-planes, with no check of its own input."""
        vertices = _hull(points_xy.tolist())
        return cls(*_half_planes(np.array(vertices), vertices))


def _polygon(hull_ccw: object) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Validate a counter-clockwise convex polygon (as from :func:`convex_hull_2d`) and return it
    with its half-planes: inward unit normals ``n_i`` and offsets ``b_i``, inside iff
    ``n_i . p >= b_i`` for all edges (None for fewer than 3 vertices). One pass in plain floats,
    because this runs every controller tick on a few vertices."""
    hull = _points(hull_ccw, "hull_ccw")
    return _half_planes(hull, hull.tolist())


def _half_planes(hull: np.ndarray, vertices: list) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """:func:`_polygon` of a finite hull (N, 2), given also as its list of vertices."""
    n = len(vertices)
    if n < 2:
        return hull, None, None
    edges = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(vertices, vertices[1:] + vertices[:1])]
    lengths = [math.sqrt(ex * ex + ey * ey) for ex, ey in edges]
    if min(lengths) <= _GEOM_TOL_M:
        raise ValueError("hull_ccw has repeated consecutive vertices (use convex_hull_2d)")
    if n < 3:
        return hull, None, None
    turns = [e[0] * f[1] - e[1] * f[0] for e, f in zip(edges, edges[1:] + edges[:1])]
    if min(turns) < -1e-9 * max(lengths) ** 2:
        raise ValueError("hull_ccw must be convex and counter-clockwise (use convex_hull_2d)")
    if sum(turns) <= 0.0:
        raise ValueError("hull_ccw has no area or is clockwise (use convex_hull_2d)")
    # the left of a CCW edge is inside
    normals = [(-ey / length, ex / length) for (ex, ey), length in zip(edges, lengths)]
    offsets = [nx * x + ny * y for (nx, ny), (x, y) in zip(normals, vertices)]
    return hull, np.array(normals), np.array(offsets)


def polygon_inradius(hull_ccw: np.ndarray) -> tuple[float, np.ndarray]:
    """Radius and centre of the largest inscribed circle (Chebyshev centre) of a convex polygon.

    It bounds the useful margin of :func:`shrink_polygon`. The LP ``max r s.t. n_i . p - r >= b_i``
    is solved by enumerating its vertices (triples of active edges): exact, vectorized, and cheap
    for foot polygons (a handful of edges). Fewer than 3 vertices: radius 0, centre the mean.
    """
    hull, normals, offsets = _polygon(hull_ccw)
    if normals is None:
        return 0.0, hull.mean(axis=0)
    triples = np.array(list(combinations(range(len(hull)), 3)))
    lhs = np.concatenate([normals[triples], -np.ones((len(triples), 3, 1))], axis=2)
    rhs = offsets[triples]
    solvable = np.abs(np.linalg.det(lhs)) > 1e-12
    sol = np.linalg.solve(lhs[solvable], rhs[solvable][..., None])[..., 0]  # (K, 3): x, y, r
    slack = sol[:, :2] @ normals.T - sol[:, 2:3] - offsets  # >= 0 where feasible
    feasible = np.all(slack >= -1e-9, axis=1)
    best = sol[feasible][np.argmax(sol[feasible, 2])]
    return float(best[2]), best[:2].copy()


def _clip_half_plane(poly: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of a convex polygon with ``normal . p >= offset``."""
    dist = poly @ normal - offset
    inside = dist >= -_GEOM_TOL_M
    if inside.all():
        return poly
    if not inside.any():
        return poly[:0]
    out = []
    for k in range(len(poly)):
        j = (k + 1) % len(poly)
        if inside[k]:
            out.append(poly[k])
        if inside[k] != inside[j]:
            out.append(poly[k] + (poly[j] - poly[k]) * dist[k] / (dist[k] - dist[j]))
    return np.array(out)


def _shrink_by_offsetting(hull: np.ndarray, normals: np.ndarray, margin: float) -> np.ndarray | None:
    """Move each vertex inward along its bisector, ``v + m (n_prev + n) / (1 + n_prev . n)``.

    For a convex polygon this is exact until the margin makes an edge collapse (the only event
    of its straight skeleton); that shows as an edge that reversed, and then None is returned.
    """
    previous = np.concatenate((normals[-1:], normals[:-1]))
    denom = 1.0 + np.einsum("ij,ij->i", previous, normals)
    if denom.min() <= 1e-9:
        return None
    shrunk = hull + margin * (previous + normals) / denom[:, None]
    old_edges = np.concatenate((hull[1:], hull[:1])) - hull
    new_edges = np.concatenate((shrunk[1:], shrunk[:1])) - shrunk
    if np.einsum("ij,ij->i", old_edges, new_edges).min() <= 1e-14:
        return None
    return shrunk


def _shrink_by_clipping(hull: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                        margin: float) -> np.ndarray:
    """Intersect the offset half-planes (general, slower); the margin is clipped to the inradius."""
    radius, centre = polygon_inradius(hull)
    margin = min(margin, radius * (1.0 - 1e-9))
    poly = hull
    for normal, offset in zip(normals, offsets + margin):
        poly = _clip_half_plane(poly, normal, offset)
        if len(poly) == 0:
            return centre[None, :]
    # Clipping leaves near-duplicate vertices where edges vanished; drop them.
    keep = np.linalg.norm(poly - np.roll(poly, 1, axis=0), axis=1) > 1e-7
    return poly[keep] if keep.any() else poly[:1]


def shrink_polygon(hull_ccw: np.ndarray, margin_m: float) -> np.ndarray:
    """The convex polygon shrunk by ``margin_m`` (every edge moved inward), CCW.

    The margin is clipped to the inradius, so the result is never empty: when the margin is too
    large it degenerates to (about) the Chebyshev centre or a segment. Hulls of 1 or 2 vertices
    have no interior and are returned unchanged.
    """
    hull, normals, offsets = _polygon(hull_ccw)
    margin = _non_negative(margin_m, "margin_m")
    if normals is None or margin == 0.0:
        return hull
    shrunk = _shrink_by_offsetting(hull, normals, margin)
    if shrunk is None:
        shrunk = _shrink_by_clipping(hull, normals, offsets, margin)
    return shrunk


def _closest_on_boundary(point: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Closest point on the boundary of a polygon (or a segment or a point), vectorized over edges."""
    if len(poly) == 1:
        return poly[0].copy()
    starts = poly if len(poly) > 2 else poly[:1]
    ends = np.concatenate((poly[1:], poly[:1])) if len(poly) > 2 else poly[1:2]
    edges = ends - starts
    lengths2 = edges[:, 0] ** 2 + edges[:, 1] ** 2
    rel = point - starts
    along = np.clip((rel[:, 0] * edges[:, 0] + rel[:, 1] * edges[:, 1]) / lengths2, 0.0, 1.0)
    candidates = starts + along[:, None] * edges
    gaps = candidates - point
    return candidates[np.argmin(gaps[:, 0] ** 2 + gaps[:, 1] ** 2)]


def project_into_polygon(
    point_xy: np.ndarray, hull_ccw: np.ndarray, margin_m: float = 0.0
) -> tuple[np.ndarray, bool]:
    """``(point, False)`` if the point is inside the polygon shrunk by ``margin_m``, else
    ``(closest point of the shrunk polygon's boundary, True)``.

    The margin is clipped to the polygon's inradius (so the shrunk polygon is never empty).
    A hull of 1 or 2 vertices (a point contact, a line contact) has no interior: the point is
    projected onto it unless it already lies on it, and the margin is ignored.
    """
    point = _xy(point_xy, "point_xy")
    polygon = SupportPolygon.from_hull(hull_ccw)
    return _project(point, polygon, _non_negative(margin_m, "margin_m"))


def _project(point: np.ndarray, polygon: SupportPolygon, margin: float) -> tuple[np.ndarray, bool]:
    """:func:`project_into_polygon` of a checked point (2,), polygon and margin (>= 0)."""
    hull, normals, offsets = polygon
    if normals is None:
        closest = _closest_on_boundary(point, hull)
        if np.linalg.norm(closest - point) <= _GEOM_TOL_M:
            return point.copy(), False
        return closest, True
    # Fast path (the usual case while walking): inside, no polygon clipping needed.
    if (normals @ point - offsets).min() >= margin - _GEOM_TOL_M:
        return point.copy(), False
    if margin == 0.0:
        return _closest_on_boundary(point, hull), True
    shrunk = _shrink_by_offsetting(hull, normals, margin)
    if shrunk is None:
        shrunk = _shrink_by_clipping(hull, normals, offsets, margin)
        if len(shrunk) >= 3:
            _, n_s, b_s = _polygon(shrunk)
            if (n_s @ point - b_s).min() >= -_GEOM_TOL_M:
                # Only reachable when the margin was clipped to the inradius.
                return point.copy(), False
    return _closest_on_boundary(point, shrunk), True


# ----------------------------------------------------------------------------------------------
# feedback
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IcpFeedbackGains(ConfigIO):
    """ICP feedback gains, in SI time units (the residual policy's knobs).

    DESIGN.md quotes the reference's dimensionless gains ``K = Kp / omega0`` (parallel 2.5,
    perpendicular 1.5-2.0) at ``omega0 = 3.0``; the defaults here are ``Kp = K * omega0``:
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
        _positive(self.kp_parallel, "kp_parallel")
        _positive(self.kp_perpendicular, "kp_perpendicular")
        _non_negative(self.ki, "ki")
        _non_negative(self.integral_cap_m, "integral_cap_m")
        _non_negative(self.integral_leak_rate_per_s, "integral_leak_rate_per_s")
        _positive(self.direction_rate_threshold_mps, "direction_rate_threshold_mps")

    @classmethod
    def from_dimensionless(
        cls, k_parallel: float, k_perpendicular: float, omega0: float, **kwargs: float
    ) -> IcpFeedbackGains:
        """Gains from the reference's dimensionless ``K = Kp / omega0``."""
        omega0 = _positive(omega0, "omega0")
        return cls(kp_parallel=k_parallel * omega0, kp_perpendicular=k_perpendicular * omega0,
                   **kwargs)

    def gain_matrix(self, icp_rate_des_xy: np.ndarray) -> np.ndarray:
        """2x2 symmetric positive-definite proportional gain (1/s) for a desired ICP rate."""
        rate = np.asarray(icp_rate_des_xy, dtype=float)
        return self._gain_matrix(float(rate[0]), float(rate[1]))

    def _gain_matrix(self, rx: float, ry: float) -> np.ndarray:
        """:meth:`gain_matrix` of the rate's two components."""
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
        icp_xy: np.ndarray,
        icp_des_xy: np.ndarray,
        icp_rate_des_xy: np.ndarray,
        omega0: float,
        support_hull_ccw: np.ndarray,
        dt_s: float,
        gains: IcpFeedbackGains,
        support_margin_m: float = 0.0,
    ) -> IcpFeedbackResult:
        """Desired CMP for one controller tick of length ``dt_s``; see the class docstring."""
        icp = _xy(icp_xy, "icp_xy")
        icp_des = _xy(icp_des_xy, "icp_des_xy")
        rate_des = _xy(icp_rate_des_xy, "icp_rate_des_xy")
        omega0 = _positive(omega0, "omega0")
        dt = _positive(dt_s, "dt_s")
        if not isinstance(gains, IcpFeedbackGains):
            raise ValueError(f"gains must be IcpFeedbackGains, got {type(gains).__name__}")
        polygon = SupportPolygon.from_hull(support_hull_ccw)
        margin = _non_negative(support_margin_m, "support_margin_m")
        return self.compute_in(polygon, icp, icp_des, rate_des, omega0, dt, gains, margin)

    def compute_in(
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
        """:meth:`compute` without its checks, for the controller's every tick: the points must be
        finite float arrays (2,), ``omega0`` and ``dt_s`` > 0 and the margin >= 0."""
        icp, icp_des, rate_des, omega0, dt = icp_xy, icp_des_xy, icp_rate_des_xy, omega0, dt_s
        error = icp - icp_des
        integral = self._integral_m  # replaced below, never written to: no copy
        rx, ry = rate_des.tolist()
        cmp_raw = icp - rate_des / omega0 + gains._gain_matrix(rx, ry) @ error / omega0 + integral
        cmp_des, projected = _project(cmp_raw, polygon, support_margin_m)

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


# ----------------------------------------------------------------------------------------------
# planners
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IcpPlan:
    """Desired ICP for a constant CMP per segment (built by :func:`plan_icp`).

    Time ``t_s`` counts from the start of segment 0. Before 0 the start is held (t clipped);
    after the last segment the plan holds ``final_icp_xy`` with zero rate (standing).
    """

    cmp_points_xy: np.ndarray
    step_durations_s: np.ndarray
    omega0: float
    final_icp_xy: np.ndarray
    icp_initial: np.ndarray
    icp_end: np.ndarray
    segment_start_times_s: np.ndarray = field(repr=False)

    @property
    def num_segments(self) -> int:
        return len(self.step_durations_s)

    @property
    def total_duration_s(self) -> float:
        return float(self.segment_start_times_s[-1] + self.step_durations_s[-1])

    def finished(self, t_s: float) -> bool:
        return finite_float(t_s, "t_s") >= self.total_duration_s

    def segment_at(self, t_s: float) -> tuple[int, float]:
        """``(index, time_in_segment)``; always a valid index: after the end it is the last
        segment with a time beyond its duration (check :meth:`finished`)."""
        t = max(finite_float(t_s, "t_s"), 0.0)
        # side="right" skips zero-length segments that start at the same time
        index = int(np.searchsorted(self.segment_start_times_s, t, side="right") - 1)
        index = min(max(index, 0), self.num_segments - 1)
        return index, t - float(self.segment_start_times_s[index])

    def desired(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired ICP and its rate at ``t_s``."""
        if self.finished(t_s):
            return self.final_icp_xy.copy(), np.zeros(2)
        index, tau = self.segment_at(t_s)
        cmp = self.cmp_points_xy[index]
        icp = cmp + np.exp(self.omega0 * tau) * (self.icp_initial[index] - cmp)
        return icp, self.omega0 * (icp - cmp)

    def cmp_at(self, t_s: float) -> np.ndarray:
        """Feed-forward CMP ``xi_d - xi_dot_d / omega0`` (the segment's CMP, or the final ICP
        after the end)."""
        if self.finished(t_s):
            return self.final_icp_xy.copy()
        return self.cmp_points_xy[self.segment_at(t_s)[0]].copy()

    def sample(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``desired`` at many times (for plots): arrays (K, 2)."""
        pairs = [self.desired(float(t)) for t in np.asarray(times_s, dtype=float).reshape(-1)]
        return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def plan_icp(
    cmp_points_xy: np.ndarray,
    step_durations_s: np.ndarray,
    omega0: float,
    final_icp_xy: np.ndarray,
) -> IcpPlan:
    """Backward recursion of the seed's simple ICP planner (module docstring).

    ``cmp_points_xy`` (N, 2): the CMP of each segment; ``step_durations_s`` (N,): their durations
    (>= 0 s); ``final_icp_xy``: where the ICP must be at the end of the last segment.
    """
    cmps = _points(cmp_points_xy, "cmp_points_xy")
    durations = _durations(step_durations_s, "step_durations_s", len(cmps))
    omega0 = _positive(omega0, "omega0")
    final = _xy(final_icp_xy, "final_icp_xy")
    icp_ini = np.empty_like(cmps)
    icp_end = np.empty_like(cmps)
    xi_end = final
    for i in range(len(cmps) - 1, -1, -1):
        icp_end[i] = xi_end
        icp_ini[i] = cmps[i] + np.exp(-omega0 * durations[i]) * (xi_end - cmps[i])
        xi_end = icp_ini[i]
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    return IcpPlan(
        cmp_points_xy=frozen_copy(cmps), step_durations_s=frozen_copy(durations), omega0=omega0,
        final_icp_xy=frozen_copy(final), icp_initial=frozen_copy(icp_ini), icp_end=frozen_copy(icp_end),
        segment_start_times_s=frozen_copy(starts),
    )


def cubic_hermite(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray,
                  duration: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite position and rate at ``tau`` in ``[0, duration]`` (a zero duration: the end state)."""
    if duration <= 0.0:
        return np.asarray(p1, dtype=float), np.asarray(v1, dtype=float)
    x = min(max(tau / duration, 0.0), 1.0)
    h00, h10, h01, h11 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x, -2 * x**3 + 3 * x**2, x**3 - x**2
    d00, d10, d01, d11 = 6 * x**2 - 6 * x, 3 * x**2 - 4 * x + 1, -6 * x**2 + 6 * x, 3 * x**2 - 2 * x
    pos = h00 * p0 + h10 * duration * v0 + h01 * p1 + h11 * duration * v1
    rate = (d00 * p0 + d01 * p1) / duration + d10 * v0 + d11 * v1
    return pos, rate


@dataclass(frozen=True)
class IcpPlanWithDoubleSupport:
    """ICP plan with finite double supports (built by :func:`plan_icp_with_double_support`).

    Timeline from ``t = 0``: transfer 0, single support 0, transfer 1, ..., single support N-1,
    transfer N (the final one, back to standing). In single support the ICP follows the
    exponential of the underlying instant-shift plan ``base``; in each transfer a cubic
    Hermite joins the neighbouring states (position and rate), so the ICP is C1 and the
    implied CMP ``xi - xi_dot / omega0`` is continuous.
    """

    base: IcpPlan
    single_support_durations_s: np.ndarray
    transfer_durations_s: np.ndarray
    transfer_split: float
    initial_icp_xy: np.ndarray
    phase_start_times_s: np.ndarray = field(repr=False)  # (2N+1,): T0, S0, T1, S1, ..., TN
    base_time_offset_s: float = field(repr=False)
    transfer_boundaries: np.ndarray = field(repr=False)  # (N+1, 4, 2): p0, v0, p1, v1

    @property
    def omega0(self) -> float:
        return self.base.omega0

    @property
    def final_icp_xy(self) -> np.ndarray:
        return self.base.final_icp_xy

    @property
    def total_duration_s(self) -> float:
        return float(self.phase_start_times_s[-1] + self.transfer_durations_s[-1])

    def finished(self, t_s: float) -> bool:
        return finite_float(t_s, "t_s") >= self.total_duration_s

    def phase_at(self, t_s: float) -> tuple[str, int, float]:
        """``(kind, index, time_in_phase)`` with kind ``'transfer'`` (index 0..N, transfer i
        shifts the weight onto support ``i``; N is the final one), ``'single_support'`` (index
        0..N-1, the stance of ``base.cmp_points_xy[index]``) or ``'done'`` after the end."""
        t = max(finite_float(t_s, "t_s"), 0.0)
        if t >= self.total_duration_s:
            return "done", self.base.num_segments, t - self.total_duration_s
        k = int(np.searchsorted(self.phase_start_times_s, t, side="right") - 1)
        k = min(max(k, 0), len(self.phase_start_times_s) - 1)
        kind = "transfer" if k % 2 == 0 else "single_support"
        return kind, k // 2, t - float(self.phase_start_times_s[k])

    def desired(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired ICP and its rate at ``t_s``."""
        kind, index, tau = self.phase_at(t_s)
        if kind == "done":
            return self.final_icp_xy.copy(), np.zeros(2)
        if kind == "transfer":
            p0, v0, p1, v1 = self.transfer_boundaries[index]
            return cubic_hermite(p0, v0, p1, v1, float(self.transfer_durations_s[index]), tau)
        return self.base.desired(max(finite_float(t_s, "t_s"), 0.0) - self.base_time_offset_s)

    def cmp_at(self, t_s: float) -> np.ndarray:
        """Feed-forward CMP ``xi_d - xi_dot_d / omega0`` (moves continuously in transfers)."""
        icp, rate = self.desired(t_s)
        return icp - rate / self.omega0


def plan_icp_with_double_support(
    cmp_points_xy: np.ndarray,
    single_support_durations_s: np.ndarray,
    transfer_durations_s: np.ndarray,
    omega0: float,
    initial_icp_xy: np.ndarray,
    final_icp_xy: np.ndarray,
    transfer_split: float = 0.5,
) -> IcpPlanWithDoubleSupport:
    """ICP plan with continuous double support.

    ``cmp_points_xy`` (N, 2): the CMP (support foot) of each single support;
    ``single_support_durations_s`` (N,); ``transfer_durations_s`` (N+1,): transfer i precedes
    single support i (transfer 0 is the first weight shift from standing), transfer N ends at
    ``final_icp_xy`` at rest. ``initial_icp_xy``: the ICP at ``t = 0`` (at rest, e.g. standing).

    Construction: an instant-shift :func:`plan_icp` whose CMP switches at ``transfer_split``
    (0..1) of each transfer, i.e. segment durations ``(1 - a) ds_i + ss_i + a ds_i+1``, plus a
    virtual last segment at ``final_icp_xy``. Each transfer window replaces that plan by a cubic
    Hermite between the plan's states at the window's ends (transfer 0 starts from
    ``initial_icp_xy`` at rest, transfer N ends at ``final_icp_xy`` at rest). A zero-length
    transfer is an instant shift. ``transfer_split = 0.5`` centres the CMP switch in the
    transfer.
    """
    cmps = _points(cmp_points_xy, "cmp_points_xy")
    n = len(cmps)
    single = _durations(single_support_durations_s, "single_support_durations_s", n)
    transfer = _durations(transfer_durations_s, "transfer_durations_s", n + 1)
    omega0 = _positive(omega0, "omega0")
    initial = _xy(initial_icp_xy, "initial_icp_xy")
    final = _xy(final_icp_xy, "final_icp_xy")
    split = finite_float(transfer_split, "transfer_split")
    if not 0.0 <= split <= 1.0:
        raise ValueError(f"transfer_split must be in [0, 1], got {transfer_split!r}")

    segment_durations = (1.0 - split) * transfer[:-1] + single + split * transfer[1:]
    base = plan_icp(cmps, segment_durations, omega0, final)
    offset = split * float(transfer[0])

    phases = np.empty(2 * n + 1)
    phases[0::2] = transfer
    phases[1::2] = single
    starts = np.concatenate([[0.0], np.cumsum(phases)[:-1]])

    boundaries = np.empty((n + 1, 4, 2))
    for k in range(n + 1):
        t_start, t_end = starts[2 * k], starts[2 * k] + transfer[k]
        if k == 0:
            p0, v0 = initial, np.zeros(2)
        else:
            p0, v0 = base.desired(t_start - offset)
        p1, v1 = base.desired(t_end - offset)
        boundaries[k] = [p0, v0, p1, v1]
    return IcpPlanWithDoubleSupport(
        base=base, single_support_durations_s=frozen_copy(single),
        transfer_durations_s=frozen_copy(transfer), transfer_split=split,
        initial_icp_xy=frozen_copy(initial), phase_start_times_s=frozen_copy(starts),
        base_time_offset_s=offset, transfer_boundaries=frozen_copy(boundaries),
    )
