"""The Atlas model, loaded once from one MJCF file into Pinocchio (for the controller) and MuJoCo (for
the simulation), with one joint order, name maps, frames, contact points and the state conversions.

Conventions (the only place they are converted):

* MuJoCo ``qpos`` = [p_world(3), quat (w, x, y, z), joints(30)]; ``qvel`` = [v_world(3), omega_body(3),
  joints(30)]: the free joint's linear velocity is in the world frame, its angular velocity in the body
  frame.
* Pinocchio ``q`` = [p_world(3), quat (x, y, z, w), joints(30)]; ``v`` = [v_body(3), omega_body(3),
  joints(30)]: both base velocities are in the body (pelvis) frame.

This module imports MuJoCo only inside :func:`load_mujoco`, so the controller can use it without
pulling the simulator in.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

# The robot's names, re-exported: users of the model read them from here.
from .constants import (ANKLE_FT_SITES, CHEST_FRAME, CONTACT_POINT_NAMES, FOOT_FRAMES, HAND_FRAMES,  # noqa: F401
                        HEAD_FRAME, JOINT_NAMES, NUM_JOINTS, PELVIS_FRAME, SIDES, SOLE_FRAMES)

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

ASSETS_DIR = Path(__file__).resolve().parent / "assets"
ATLAS_MJCF = ASSETS_DIR / "atlas.xml"
SCENE_MJCF = ASSETS_DIR / "scene.xml"

NQ = 7 + NUM_JOINTS
NV = 6 + NUM_JOINTS

# Atlas v5 joint velocity limits (rad/s); MJCF has no field for them.
_VELOCITY_LIMIT_BY_PREFIX = {
    "back_bkz": 12.0, "back_bky": 9.0, "back_bkx": 12.0, "neck_ay": 6.28,
    "arm_shz": 12.0, "arm_shx": 12.0, "arm_ely": 12.0, "arm_elx": 12.0,
    "arm_uwy": 10.0, "arm_mwx": 10.0, "arm_lwy": 10.0, "leg_": 12.0,
}

# Nominal standing posture (rad): knees bent so the CoM sits ~1.14 m over the middle of the feet.
NOMINAL_JOINTS: dict[str, float] = {
    "l_leg_hpy": -0.442, "r_leg_hpy": -0.442,
    "l_leg_kny": 0.90, "r_leg_kny": 0.90,
    "l_leg_aky": -0.458, "r_leg_aky": -0.458,
    "l_arm_shx": -1.3, "r_arm_shx": 1.3,
    "l_arm_ely": 1.0, "r_arm_ely": 1.0,
    "l_arm_elx": 0.5, "r_arm_elx": -0.5,
}


def _velocity_limit(name: str) -> float:
    for prefix, limit in _VELOCITY_LIMIT_BY_PREFIX.items():
        if prefix in name:
            return limit
    raise KeyError(name)


@dataclass(frozen=True)
class RobotModel:
    """Static description of Atlas for the controller: a Pinocchio model plus the robot's metadata.

    Per-tick scratch (``pin.Data``) lives with whoever runs the algorithms, as in Pinocchio.
    """

    model: pin.Model
    mjcf_path: Path
    joint_names: tuple[str, ...]
    effort_limit: np.ndarray  # (30,) N m
    velocity_limit: np.ndarray  # (30,) rad/s
    position_lower: np.ndarray  # (30,) rad
    position_upper: np.ndarray  # (30,) rad
    frame_ids: dict[str, int]
    contact_points_foot: dict[str, np.ndarray]  # side -> (4, 3) in the foot body frame
    sole_in_foot: dict[str, np.ndarray]  # side -> (3,) sole centre in the foot frame
    total_mass: float
    q_nominal: np.ndarray = field(repr=False)  # (37,) Pinocchio configuration, soles on z = 0

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    def joint_index(self, name: str) -> int:
        """Index of an actuated joint in the 30-vector (add 6 for v, 7 for q)."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"unknown joint {name!r}; joints are {', '.join(self.joint_names)}") from None

    def joint_indices(self, names) -> np.ndarray:
        return np.array([self.joint_index(n) for n in names], dtype=int)

    def frame_id(self, name: str) -> int:
        try:
            return self.frame_ids[name]
        except KeyError:
            raise KeyError(f"unknown frame {name!r}") from None


def _actuator_effort_limits(mjcf_path: Path) -> dict[str, float]:
    """Read each motor's force range from the MJCF (the same file MuJoCo enforces)."""
    root = ET.parse(mjcf_path).getroot()
    limits = {}
    for motor in root.find("actuator").iter("motor"):
        lo, hi = (float(x) for x in motor.get("forcerange").split())
        limits[motor.get("joint")] = min(-lo, hi)
    return limits


def load_robot_model(mjcf_path: Path | str = ATLAS_MJCF) -> RobotModel:
    """Build the controller's model of Atlas from the MJCF."""
    mjcf_path = Path(mjcf_path)
    model = pin.buildModelFromMJCF(str(mjcf_path))
    names = tuple(model.names[2:])  # universe, floating_base, then the 30 hinges
    if names != JOINT_NAMES:
        raise RuntimeError(f"unexpected joint order in {mjcf_path.name}: {names}")
    efforts = _actuator_effort_limits(mjcf_path)
    effort_limit = np.array([efforts[n] for n in JOINT_NAMES])
    model.effortLimit[6:] = effort_limit
    velocity_limit = np.array([_velocity_limit(n) for n in JOINT_NAMES])
    model.velocityLimit[6:] = velocity_limit
    frame_ids = {f.name: i for i, f in enumerate(model.frames)}
    data = model.createData()

    contact_points, sole = {}, {}
    q0 = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q0)
    for side in SIDES:
        foot = data.oMf[frame_ids[FOOT_FRAMES[side]]]
        contact_points[side] = np.array([
            foot.actInv(data.oMf[frame_ids[f"{side}_contact_{n}"]].translation) for n in CONTACT_POINT_NAMES
        ])
        sole[side] = foot.actInv(data.oMf[frame_ids[SOLE_FRAMES[side]]].translation)

    q_nominal = pin.neutral(model)
    for name, value in NOMINAL_JOINTS.items():
        q_nominal[7 + JOINT_NAMES.index(name)] = value
    pin.framesForwardKinematics(model, data, q_nominal)
    q_nominal[2] -= data.oMf[frame_ids[SOLE_FRAMES["l"]]].translation[2]

    for arr in (effort_limit, velocity_limit):
        arr.setflags(write=False)
    return RobotModel(
        model=model,
        mjcf_path=mjcf_path,
        joint_names=JOINT_NAMES,
        effort_limit=effort_limit,
        velocity_limit=velocity_limit,
        position_lower=model.lowerPositionLimit[7:].copy(),
        position_upper=model.upperPositionLimit[7:].copy(),
        frame_ids=frame_ids,
        contact_points_foot=contact_points,
        sole_in_foot=sole,
        total_mass=float(sum(inertia.mass for inertia in model.inertias)),
        q_nominal=q_nominal,
    )


def load_mujoco(scene_path: Path | str = SCENE_MJCF) -> "mujoco.MjModel":
    """The simulation model: Atlas (the same ``atlas.xml``) in a scene with a floor and a light."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(scene_path))
    names = tuple(model.joint(i).name for i in range(1, model.njnt))
    if names != JOINT_NAMES:
        raise RuntimeError(f"unexpected joint order in {Path(scene_path).name}: {names}")
    return model


# ---------------------------------------------------------------------------------------------------
# Quaternions and free-flyer conversions (MuJoCo <-> Pinocchio)
# ---------------------------------------------------------------------------------------------------

def quat_wxyz_to_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    return np.array([quat_wxyz[1], quat_wxyz[2], quat_wxyz[3], quat_wxyz[0]])


def quat_xyzw_to_wxyz(quat_xyzw: np.ndarray) -> np.ndarray:
    return np.array([quat_xyzw[3], quat_xyzw[0], quat_xyzw[1], quat_xyzw[2]])


def rotation_from_quat_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = quat_wxyz / np.linalg.norm(quat_wxyz)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def mj_qpos_to_pin_q(qpos: np.ndarray) -> np.ndarray:
    q = np.empty(NQ)
    q[0:3] = qpos[0:3]
    q[3:7] = quat_wxyz_to_xyzw(qpos[3:7])
    q[7:] = qpos[7:]
    return q


def pin_q_to_mj_qpos(q: np.ndarray) -> np.ndarray:
    qpos = np.empty(NQ)
    qpos[0:3] = q[0:3]
    qpos[3:7] = quat_xyzw_to_wxyz(q[3:7])
    qpos[7:] = q[7:]
    return qpos


def mj_qvel_to_pin_v(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """MuJoCo's world-frame base linear velocity becomes Pinocchio's body-frame one."""
    rot = rotation_from_quat_wxyz(qpos[3:7])
    v = np.array(qvel, dtype=float, copy=True)
    v[0:3] = rot.T @ qvel[0:3]
    return v


def pin_v_to_mj_qvel(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    rot = rotation_from_quat_wxyz(quat_xyzw_to_wxyz(q[3:7]))
    qvel = np.array(v, dtype=float, copy=True)
    qvel[0:3] = rot @ v[0:3]
    return qvel


def velocity_transform(qpos: np.ndarray) -> np.ndarray:
    """T with qvel = T v: ``diag(R, I3, I30)``. Then ``M_pin = T^T M_mj T``."""
    t = np.eye(NV)
    t[0:3, 0:3] = rotation_from_quat_wxyz(qpos[3:7])
    return t
