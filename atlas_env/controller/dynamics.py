"""Whole-body kinematic and dynamic terms from Pinocchio, and inverse dynamics from the QP solution.

Stateless functions over a static :class:`~atlas_env.robot.RobotModel` and a scratch ``pin.Data``, as in
Pinocchio. Spatial quantities are world-aligned (``LOCAL_WORLD_ALIGNED``) and ordered [linear; angular].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..robot import GRAVITY, SIDES, RobotModel

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class FrameState(NamedTuple):
    """One frame's kinematics (a NamedTuple: built for several frames every QP tick, ~5x cheaper than a
    frozen dataclass)."""

    position: np.ndarray  # (3,) world
    rotation: np.ndarray  # (3, 3) world from frame
    velocity: np.ndarray  # (6,) [linear; angular], world-aligned
    jacobian: np.ndarray  # (6, nv) world-aligned
    drift: np.ndarray  # (6,) Jdot v, world-aligned ("classical" acceleration at vdot = 0)


@dataclass(frozen=True)
class WholeBodyTerms:
    q: np.ndarray
    v: np.ndarray
    com: np.ndarray  # (3,)
    com_velocity: np.ndarray  # (3,)
    centroidal_map: np.ndarray  # (6, nv) A: h = A v, [linear; angular] about the CoM
    centroidal_drift: np.ndarray  # (6,) Adot v
    momentum: np.ndarray  # (6,) h
    frames: dict[str, FrameState]
    contact_points: dict[str, np.ndarray]  # side -> (4, 3) world positions of the sole corners
    points: dict[str, np.ndarray]  # world positions of frames asked for by position only
    mass: float

    def contact_point_jacobians(self, side: str) -> np.ndarray:
        """(4, 3, nv) linear Jacobians of a foot's contact points."""
        foot = self.frames[f"{side}_foot"]
        r = self.contact_points[side] - foot.position  # (4, 3)
        j_lin, j_ang = foot.jacobian[:3], foot.jacobian[3:]
        # v_point = v_foot + omega x r = J_lin v - [r]x J_ang v
        cross = np.zeros((len(r), 3, 3))
        cross[:, 0, 1], cross[:, 0, 2] = -r[:, 2], r[:, 1]
        cross[:, 1, 0], cross[:, 1, 2] = r[:, 2], -r[:, 0]
        cross[:, 2, 0], cross[:, 2, 1] = -r[:, 1], r[:, 0]
        return j_lin[None] - cross @ j_ang

    def foot_wrench(self, side: str, forces: np.ndarray) -> np.ndarray:
        """(6,) [force; torque about the foot origin] of point forces (4, 3) at a foot's contact points.

        ``J_foot^T wrench`` equals ``sum_p J_p^T f_p`` over the points: the same joint torques as the
        point Jacobians give, from one (6, nv) Jacobian instead of four (3, nv) ones.
        """
        origin = self.frames[f"{side}_foot"].position.tolist()
        fx = fy = fz = tx = ty = tz = 0.0
        # plain floats: four 3-vectors, where numpy's per-call cost would dominate
        for (px, py, pz), (gx, gy, gz) in zip(self.contact_points[side].tolist(), forces.tolist()):
            rx, ry, rz = px - origin[0], py - origin[1], pz - origin[2]
            fx, fy, fz = fx + gx, fy + gy, fz + gz
            tx, ty, tz = tx + (ry * gz - rz * gy), ty + (rz * gx - rx * gz), tz + (rx * gy - ry * gx)
        return np.array([fx, fy, fz, tx, ty, tz])


def compute_terms(robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray,
                  frame_names: tuple[str, ...], point_names: tuple[str, ...] = ()) -> WholeBodyTerms:
    """All the controller needs for one QP tick: one kinematics pass, Jacobians, centroidal terms."""
    model = robot.model
    frame_ids = robot.frame_ids
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, data)
    pin.updateFramePlacements(model, data)
    oMf = data.oMf  # (one attribute look-up: each costs a Python wrapper)
    frames = {}
    for name in frame_names:
        fid = frame_ids[name]
        placement = oMf[fid]
        frames[name] = FrameState(
            placement.translation.copy(),
            placement.rotation.copy(),
            pin.getFrameVelocity(model, data, fid, LWA).vector.copy(),
            pin.getFrameJacobian(model, data, fid, LWA),
            pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector.copy(),
        )
    points = {name: oMf[frame_ids[name]].translation.copy() for name in point_names}
    pin.dccrba(model, data, q, v)  # after the frames: Ag, dAg, hg and com[0]
    com = data.com[0].copy()
    centroidal_map = data.Ag.copy()
    momentum = data.hg.vector.copy()
    contact_points = {}
    for side in SIDES:
        foot = frames[f"{side}_foot"]
        contact_points[side] = robot.contact_points_foot[side] @ foot.rotation.T + foot.position
    mass = robot.total_mass
    return WholeBodyTerms(
        q=q, v=v, com=com, com_velocity=momentum[:3] / mass, centroidal_map=centroidal_map,
        centroidal_drift=data.dAg @ v, momentum=momentum, frames=frames,
        contact_points=contact_points, points=points, mass=mass,
    )


def gravity_wrench(mass: float) -> np.ndarray:
    """[linear; angular] wrench of gravity about the CoM."""
    return np.array([0.0, 0.0, -mass * GRAVITY, 0.0, 0.0, 0.0])


def inverse_dynamics(robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray, vdot: np.ndarray,
                     contact_jacobians: np.ndarray, contact_forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``tau = RNEA(q, v, vdot) - sum_c J_c^T f_c`` plus the joints' viscous damping.

    Returns (joint torques (30,), floating-base residual (6,)). The residual must be ~0 when the QP's
    accelerations and contact forces are consistent with the full dynamics.
    contact_jacobians (C, k, nv) and contact_forces (C, k), world-aligned: point Jacobians (k = 3) with
    point forces, or frame Jacobians (k = 6) with [force; torque] wrenches about the frames' origins.
    """
    tau = pin.rnea(robot.model, data, q, v, vdot).copy()
    if len(contact_forces):
        nv = robot.model.nv
        tau -= contact_forces.reshape(-1) @ contact_jacobians.reshape(-1, nv)  # one matmul: J^T f
    tau[6:] += robot.model.damping[6:] * v[6:]  # RNEA leaves out the joints' viscous damping
    return tau[6:], tau[:6]
