"""Contact points and the friction-pyramid basis (Pollard and Reitsma 2001).

At each contact point the force is ``f = sum_j beta_j rho_j`` with ``rho_j >= 0`` and the basis vectors
``beta_j = normalize(mu cos(theta_j), mu sin(theta_j), 1)`` rotated onto the contact normal. Any such
force lies inside the friction pyramid inscribed in the Coulomb cone of coefficient ``mu``.
The unit wrench of basis vector j about the CoM ``c`` is ``q_j = [beta_j; (p - c) x beta_j]``. Wrenches and
momenta are ordered [linear; angular] throughout the controller, as Pinocchio's centroidal map ``Ag``
orders ``h = [l; k]``.
"""

from __future__ import annotations

import numpy as np

BASIS_PER_POINT = 4


def friction_pyramid_basis(mu: float, normal: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """(4, 3) unit basis vectors of the friction pyramid about ``normal``."""
    if not np.isfinite(mu) or mu <= 0.0:
        raise ValueError(f"friction coefficient must be positive, got {mu}")
    theta = 2.0 * np.pi * np.arange(BASIS_PER_POINT) / BASIS_PER_POINT
    local = np.stack([mu * np.cos(theta), mu * np.sin(theta), np.ones(BASIS_PER_POINT)], axis=1)
    local /= np.linalg.norm(local, axis=1, keepdims=True)
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    return local @ _rotation_z_to(n).T


def _rotation_z_to(n: np.ndarray) -> np.ndarray:
    """A rotation taking the z axis onto unit vector n."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(z @ n)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def contact_wrench_matrix(points: np.ndarray, com: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Q (6, P*4): unit wrenches about the CoM [linear; angular] of every basis vector at every point.

    points (P, 3) in the world, basis (4, 3) world-frame basis shared by all points (flat ground).
    Column order: point-major (point 0's four vectors, then point 1's, ...).
    """
    r = points - com  # (P, 3)
    q = np.empty((6, len(r), BASIS_PER_POINT))
    q[:3] = basis.T[:, None, :]
    # torque r x beta for each point and basis vector: every product r_a beta_b in one outer product
    # [a, point, j, b], then the cross product's pairs picked from it (the picked axes lead, giving
    # Q's [row, point, j] layout) and subtracted straight into Q: a few numpy calls for all of it
    products = np.multiply.outer(r.T, basis)
    np.subtract(products[_NEXT, :, :, _AFTER_NEXT], products[_AFTER_NEXT, :, :, _NEXT], out=q[3:])
    return q.reshape(6, -1)


# (r x beta)_k = r_{k+1} beta_{k+2} - r_{k+2} beta_{k+1}
_NEXT = np.array([1, 2, 0])
_AFTER_NEXT = np.array([2, 0, 1])


def point_forces(rho: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """(P, 3) contact forces from rho (P*4,)."""
    return rho.reshape(-1, BASIS_PER_POINT) @ basis


def center_of_pressure(points: np.ndarray, forces: np.ndarray, fallback_xy: np.ndarray) -> np.ndarray:
    """Horizontal CoP of point forces (P, 3) at points (P, 3) on flat ground; ``fallback_xy`` (copied) when
    nothing pushes (a total normal force of 1e-6 N or less)."""
    fz = forces[:, 2]
    total = np.add.reduce(fz)
    return fz @ points[:, :2] / total if total > 1e-6 else np.array(fallback_xy, dtype=float)
