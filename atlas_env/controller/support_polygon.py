"""Support-polygon geometry on the ground plane: convex hull, half-planes, inradius, shrink, projection.

All points are horizontal (x, y) in the world frame, in metres. The controller builds the support polygon
of the sole corners in contact every QP tick and projects the desired CMP into it shrunk by a margin.
"""

from __future__ import annotations

import math
from itertools import combinations
from typing import NamedTuple

import numpy as np

from .validation import finite_points

__all__ = ["convex_hull", "SupportPolygon", "polygon_inradius"]

# Geometric tolerance (m): points this close to an edge count as on it.
_GEOM_TOL_M = 1e-12


def convex_hull(points_xy: list[list[float]]) -> list[tuple[float, float]]:
    """Convex hull, counter-clockwise, by Andrew's monotone chain, of finite points [x, y] (at least one;
    not checked), as a list of (x, y) tuples.

    Duplicates and collinear points on the edges are dropped, so the result has no repeated
    vertex: 1 vertex if all points coincide, 2 (the extremes) if they are collinear, else >= 3.
    The first vertex is the lexicographically smallest (min x, then min y).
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
    """A convex polygon (CCW) with its half-planes: build it once per tick (or per contact change) and
    hand it to :meth:`~atlas_env.controller.icp.IcpFeedback.compute`."""

    hull: np.ndarray
    normals: np.ndarray | None  # inward unit normals (None for fewer than 3 vertices)
    offsets: np.ndarray | None

    @classmethod
    def from_hull(cls, hull_ccw: np.ndarray) -> SupportPolygon:
        return cls(*_polygon(hull_ccw))

    @classmethod
    def from_points(cls, points_xy: np.ndarray) -> SupportPolygon:
        """The convex hull (:func:`convex_hull`) of finite float points (N, 2), N >= 1 (not checked: the
        controller's contact points, every tick); the hull stays in Python floats from the chain to the
        half-planes."""
        vertices = convex_hull(points_xy.tolist())
        return cls(*_half_planes(np.array(vertices), vertices))

    def shrunk(self, margin_m: float) -> np.ndarray:
        """The polygon shrunk by ``margin_m`` (>= 0, not checked; every edge moved inward), CCW.

        The margin is clipped to the inradius, so the result is never empty: when the margin is too
        large it degenerates to (about) the Chebyshev centre or a segment. Hulls of 1 or 2 vertices
        have no interior and are returned unchanged.
        """
        hull, normals, offsets = self
        if normals is None or margin_m == 0.0:
            return hull
        shrunk = _shrink_by_offsetting(hull, normals, margin_m)
        return shrunk if shrunk is not None else _shrink_by_clipping(hull, normals, offsets, margin_m)

    def project(self, point_xy: np.ndarray, margin_m: float) -> tuple[np.ndarray, bool]:
        """``(point, False)`` if the finite float point (2,) is inside the polygon shrunk by ``margin_m``
        (>= 0), else ``(closest point of the shrunk polygon's boundary, True)`` (neither checked).

        The margin is clipped to the polygon's inradius (so the shrunk polygon is never empty).
        A hull of 1 or 2 vertices (a point contact, a line contact) has no interior: the point is
        projected onto it unless it already lies on it, and the margin is ignored.
        """
        return _project(point_xy, self, margin_m)


def _polygon(hull_ccw: object) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Validate a counter-clockwise convex polygon (as from :func:`convex_hull`) and return it
    with its half-planes: inward unit normals ``n_i`` and offsets ``b_i``, inside iff
    ``n_i . p >= b_i`` for all edges (None for fewer than 3 vertices). One pass in plain floats,
    because this runs every controller tick on a few vertices."""
    hull = finite_points(hull_ccw, "hull_ccw")
    return _half_planes(hull, hull.tolist())


def _half_planes(hull: np.ndarray, vertices: list) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """:func:`_polygon` of a finite hull (N, 2), given also as its list of vertices."""
    n = len(vertices)
    if n < 2:
        return hull, None, None
    edges = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(vertices, vertices[1:] + vertices[:1])]
    lengths = [math.sqrt(ex * ex + ey * ey) for ex, ey in edges]
    if min(lengths) <= _GEOM_TOL_M:
        raise ValueError("hull_ccw has repeated consecutive vertices (use convex_hull)")
    if n < 3:
        return hull, None, None
    turns = [e[0] * f[1] - e[1] * f[0] for e, f in zip(edges, edges[1:] + edges[:1])]
    if min(turns) < -1e-9 * max(lengths) ** 2:
        raise ValueError("hull_ccw must be convex and counter-clockwise (use convex_hull)")
    if sum(turns) <= 0.0:
        raise ValueError("hull_ccw has no area or is clockwise (use convex_hull)")
    # the left of a CCW edge is inside
    normals = [(-ey / length, ex / length) for (ex, ey), length in zip(edges, lengths)]
    offsets = [nx * x + ny * y for (nx, ny), (x, y) in zip(normals, vertices)]
    return hull, np.array(normals), np.array(offsets)


def polygon_inradius(hull_ccw: np.ndarray) -> tuple[float, np.ndarray]:
    """Radius and centre of the largest inscribed circle (Chebyshev centre) of a convex polygon.

    It bounds the useful margin of a shrink. The LP ``max r s.t. n_i . p - r >= b_i``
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


def _project(point: np.ndarray, polygon: SupportPolygon, margin: float) -> tuple[np.ndarray, bool]:
    """:meth:`SupportPolygon.project`."""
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
