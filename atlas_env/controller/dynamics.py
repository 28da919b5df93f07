"""Whole-body kinematic and dynamic terms from Pinocchio, and inverse dynamics from the QP solution.

Stateless functions over a static :class:`~atlas_env.robot.RobotModel` and a scratch ``pin.Data``, as in
Pinocchio. Spatial quantities are world-aligned (``LOCAL_WORLD_ALIGNED``) and ordered [linear; angular].
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..constants import GRAVITY_MPS2
from ..robot import FOOT_FRAMES, SIDES, RobotModel

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class FrameState(NamedTuple):
    """One frame's kinematics (a NamedTuple: built for several frames every QP tick, cheaper than a frozen
    dataclass)."""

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
    frames: Mapping[str, FrameState]
    contact_points: Mapping[str, np.ndarray]  # side -> (4, 3) world positions of the sole corners
    points: dict[str, np.ndarray]  # world positions of frames asked for by position only
    mass: float

    def contact_point_jacobians(self, side: str) -> np.ndarray:
        """(4, 3, nv) linear Jacobians of a foot's contact points."""
        foot = self.frames[FOOT_FRAMES[side]]
        r = self.contact_points[side] - foot.position  # (4, 3)
        j_lin, j_ang = foot.jacobian[:3], foot.jacobian[3:]
        # v_point = v_foot + omega x r = J_lin v - [r]x J_ang v
        cross = np.zeros((len(r), 3, 3))
        cross[:, 0, 1], cross[:, 0, 2] = -r[:, 2], r[:, 1]
        cross[:, 1, 0], cross[:, 1, 2] = r[:, 2], -r[:, 0]
        cross[:, 2, 0], cross[:, 2, 1] = -r[:, 1], r[:, 0]
        return j_lin[None] - cross @ j_ang


def wrench_about(origin: list[float], points: list[list[float]], forces: list[list[float]]) -> list[float]:
    """[force; torque about ``origin``] of point forces at ``points``."""
    ox, oy, oz = origin
    fx = fy = fz = tx = ty = tz = 0.0
    for (px, py, pz), (gx, gy, gz) in zip(points, forces):
        rx, ry, rz = px - ox, py - oy, pz - oz
        fx, fy, fz = fx + gx, fy + gy, fz + gz
        tx, ty, tz = tx + (ry * gz - rz * gy), ty + (rz * gx - rx * gz), tz + (rx * gy - ry * gx)
    return [fx, fy, fz, tx, ty, tz]


def compute_terms(robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray,
                  frame_names: tuple[str, ...], point_names: tuple[str, ...] = ()) -> WholeBodyTerms:
    """All the controller needs for one QP tick: kinematics, Jacobians, centroidal terms.

    Results are copied out of ``data`` (or new arrays from Pinocchio): the caller reuses ``data``.
    """
    model = robot.model
    frame_ids = robot.frame_ids
    # Four passes that together cost less than dccrba (which recomputes all the kinematics):
    pin.computeCentroidalMap(model, data, q)  # placements, the joint Jacobians data.J and Ag
    pin.forwardKinematics(model, data, q, v, _zeros(model.nv))  # velocities; accelerations at vdot = 0
    pin.updateFramePlacements(model, data)
    # hg, com[0], and dhg: the momentum rate at vdot = 0 is Adot v
    pin.computeCentroidalMomentumTimeVariation(model, data)
    oMf = data.oMf  # (one attribute look-up: each costs a Python wrapper)
    frames = {}
    for name in frame_names:
        fid = frame_ids[name]
        # Nothing here is a view into data, which the caller reuses: .homogeneous is a new (4, 4) array
        # (one conversion for the position and rotation), the Motions are new objects that their .vector
        # keeps alive, and the Jacobian is a new array.
        pose = oMf[fid].homogeneous
        frames[name] = FrameState(
            pose[:3, 3],
            pose[:3, :3],
            pin.getFrameVelocity(model, data, fid, LWA).vector,
            pin.getFrameJacobian(model, data, fid, LWA),
            pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector,
        )
    points = {name: oMf[frame_ids[name]].translation.copy() for name in point_names}
    return assemble_terms(robot, q, v, data.com[0].copy(), data.hg.vector.copy(), data.Ag.copy(),
                          data.dhg.vector.copy(), frames, points)


def assemble_terms(robot: RobotModel, q: np.ndarray, v: np.ndarray, com: np.ndarray, momentum: np.ndarray,
                   centroidal_map: np.ndarray, centroidal_drift: np.ndarray, frames: Mapping[str, FrameState],
                   points: dict[str, np.ndarray]) -> WholeBodyTerms:
    """:class:`WholeBodyTerms` from the Pinocchio quantities :func:`compute_terms` computed: the feet's sole
    corners in the world and the CoM velocity ``h_lin / m`` are derived here (the sole corners when first read:
    most QP ticks nobody reads them). The compiled core's terms are :class:`CoreTerms`, by the same rules."""
    mass = robot.total_mass
    return WholeBodyTerms(
        q=q, v=v, com=com, com_velocity=momentum[:3] / mass, centroidal_map=centroidal_map,
        centroidal_drift=centroidal_drift, momentum=momentum, frames=frames,
        contact_points=SoleCorners(robot.contact_points_foot, frames), points=points, mass=mass,
    )


class CoreTerms(WholeBodyTerms):
    """:class:`WholeBodyTerms` over the compiled core's terms result (``_core.Terms``), each field made when first
    read (most QP ticks read only the CoM, if anything: the core evaluates the tasks from its own copy). Equal,
    field by field, to :func:`assemble_terms` on the same result; frozen like it."""

    def __init__(self, robot: RobotModel, q: np.ndarray, v: np.ndarray, frame_names: tuple[str, ...], result):
        d = self.__dict__  # (the frozen dataclass's __setattr__ refuses; the fields come in __getattr__)
        d["q"], d["v"], d["mass"], d["points"] = q, v, robot.total_mass, {}
        d["_source"] = (robot, frame_names, result)

    def __getattr__(self, name: str):
        make = _CORE_TERMS_FIELDS.get(name)
        if make is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        value = self.__dict__[name] = make(self, *self.__dict__["_source"])
        return value


_CORE_TERMS_FIELDS = {
    "com": lambda t, robot, names, r: r.com,
    "momentum": lambda t, robot, names, r: r.momentum,
    # h_lin / m computed in the core: assemble_terms's rule, with the same mass (CompiledWholeBodyQP checks it)
    "com_velocity": lambda t, robot, names, r: r.com_velocity,
    "centroidal_map": lambda t, robot, names, r: r.centroidal_map,
    "centroidal_drift": lambda t, robot, names, r: r.centroidal_drift,
    "frames": lambda t, robot, names, r: FrameViews(names, r),
    "contact_points": lambda t, robot, names, r: SoleCorners(robot.contact_points_foot, t.frames),
}


class SoleCorners(Mapping):
    """side -> (4, 3) world positions of the foot's sole corners, each computed when first read from the
    foot frame's pose (``corners_foot @ R.T + p``)."""

    __slots__ = ("_corners_foot", "_frames", "_world")

    def __init__(self, corners_foot: dict[str, np.ndarray], frames: Mapping[str, FrameState]):
        self._corners_foot, self._frames, self._world = corners_foot, frames, {}

    def __getitem__(self, side: str) -> np.ndarray:
        world = self._world.get(side)
        if world is None:
            if side not in FOOT_FRAMES:
                raise KeyError(side)
            frames, name = self._frames, FOOT_FRAMES[side]
            if isinstance(frames, FrameViews):  # (without making the foot's whole FrameState)
                position, rotation = frames.pose(name)
            else:
                foot = frames[name]
                position, rotation = foot.position, foot.rotation
            world = self._world[side] = self._corners_foot[side] @ rotation.T + position
        return world

    def __iter__(self):
        return iter(SIDES)

    def __len__(self) -> int:
        return len(SIDES)


class FrameViews(Mapping):
    """frame name -> :class:`FrameState` over the compiled core's stacked arrays (its terms result's
    ``frame_positions`` (F, 3), ``frame_rotations`` (F, 3, 3), ``frame_velocities`` (F, 6), ``frame_jacobians``
    (F, 6, nv), ``frame_drifts`` (F, 6)), each FrameState made when first read; :meth:`pose` reads only the
    position and rotation (what the sole corners need)."""

    __slots__ = ("_index", "_result", "_arrays", "_made")

    def __init__(self, names: tuple[str, ...], result):
        self._index = _frame_index(tuple(names))
        self._result, self._arrays = result, None
        self._made: dict[str, FrameState] = {}

    def __getitem__(self, name: str) -> FrameState:
        frame = self._made.get(name)
        if frame is None:
            i = self._index[name]
            if self._arrays is None:
                r = self._result
                self._arrays = (r.frame_positions, r.frame_rotations, r.frame_velocities, r.frame_jacobians,
                                r.frame_drifts)
            p, r, w, j, d = self._arrays
            frame = self._made[name] = FrameState(p[i], r[i], w[i], j[i], d[i])
        return frame

    def pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3)) of a frame, the same arrays its FrameState holds."""
        frame = self._made.get(name)
        if frame is not None:
            return frame.position, frame.rotation
        i = self._index[name]
        return self._result.frame_positions[i], self._result.frame_rotations[i]

    def __iter__(self):
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)


@functools.lru_cache(maxsize=64)
def _frame_index(names: tuple[str, ...]) -> dict[str, int]:
    """name -> row of the stacked arrays (shared: the same few frame tuples every QP tick; never written to)."""
    return {name: i for i, name in enumerate(names)}


@functools.cache
def _zeros(n: int) -> np.ndarray:
    """A shared read-only zero vector (Pinocchio takes it by const reference)."""
    z = np.zeros(n)
    z.setflags(write=False)
    return z


def gravity_wrench(mass: float) -> np.ndarray:
    """[linear; angular] wrench of gravity about the CoM."""
    return np.array([0.0, 0.0, -mass * GRAVITY_MPS2, 0.0, 0.0, 0.0])


def inverse_dynamics(robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray, vdot: np.ndarray,
                     contact_jacobians, contact_forces) -> tuple[np.ndarray, np.ndarray]:
    """``tau = RNEA(q, v, vdot) - sum_c J_c^T f_c`` plus the joints' viscous damping.

    Returns (joint torques (30,), floating-base residual (6,)). The residual must be ~0 when the QP's
    accelerations and contact forces are consistent with the full dynamics.
    contact_jacobians (C of (k, nv)) and contact_forces (C of (k,)), arrays or sequences, world-aligned:
    point Jacobians (k = 3) with point forces, or frame Jacobians (k = 6) with [force; torque] wrenches
    about the frames' origins.
    """
    model = robot.model
    tau = pin.rnea(model, data, q, v, vdot).copy()  # (a view of data.tau)
    for jac, force in zip(contact_jacobians, contact_forces):  # no stacking: one small matmul per contact
        tau -= np.dot(force, jac)
    tau[6:] += model.damping[6:] * v[6:]  # RNEA leaves out the joints' viscous damping
    return tau[6:], tau[:6]
