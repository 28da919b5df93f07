"""Facts of the robot and of the simulation, in one place.

Everything here is a fact (of Atlas's model file, of the world it walks in, or of how the project judges a
run), not a tuning choice: tuning lives in the config dataclasses and their defaults. Plain Python only:
the controller imports this module, and it imports neither MuJoCo nor Gymnasium (nor numpy).
"""

from __future__ import annotations

GRAVITY_MPS2 = 9.81  # the world's (the MJCF's default gravity is the same; tests/test_model.py checks it)

PHYSICS_RATE_HZ = 1000.0  # the simulation steps at 1 kHz, and the controller ticks once a step
PHYSICS_DT_S = 1.0 / PHYSICS_RATE_HZ

# A run has fallen when the true CoM drops below this height (standing, it is ~1.14 m; the pelvis
# lowers 0.11 m to walk) or a body other than the feet touches the floor.
FALL_COM_HEIGHT_M = 0.6

# ---- joints ------------------------------------------------------------------------------------------

JOINT_NAMES: tuple[str, ...] = (
    "back_bkz", "back_bky", "back_bkx", "neck_ay",
    "l_arm_shz", "l_arm_shx", "l_arm_ely", "l_arm_elx", "l_arm_uwy", "l_arm_mwx", "l_arm_lwy",
    "r_arm_shz", "r_arm_shx", "r_arm_ely", "r_arm_elx", "r_arm_uwy", "r_arm_mwx", "r_arm_lwy",
    "l_leg_hpz", "l_leg_hpx", "l_leg_hpy", "l_leg_kny", "l_leg_aky", "l_leg_akx",
    "r_leg_hpz", "r_leg_hpx", "r_leg_hpy", "r_leg_kny", "r_leg_aky", "r_leg_akx",
)
NUM_JOINTS = len(JOINT_NAMES)

# Joint groups by link mass: the heavy legs and back, the arms, the light wrists and neck. Stiffness,
# friction and servo gains are set per group.
JOINT_GROUPS = ("legs_back", "arms", "wrists_neck")


def joint_group(name: str) -> str:
    """The group (one of :data:`JOINT_GROUPS`) of the joint ``name``."""
    if name.startswith("neck") or name.endswith(("uwy", "mwx", "lwy")):
        return "wrists_neck"
    if "_arm_" in name:
        return "arms"
    return "legs_back"


# ---- frames and sensors (names shared by the MJCF, Pinocchio's frames and MuJoCo's bodies) ---------------

SIDES = ("l", "r")
FOOT_FRAMES = {"l": "l_foot", "r": "r_foot"}
SOLE_FRAMES = {"l": "l_sole", "r": "r_sole"}  # sites, and the sole geoms in MuJoCo
HAND_FRAMES = {"l": "l_palm", "r": "r_palm"}
ANKLE_FT_SITES = {"l": "l_ankle_ft", "r": "r_ankle_ft"}
CONTACT_POINT_NAMES = ("toe_out", "toe_in", "heel_in", "heel_out")
PELVIS_FRAME = "pelvis"  # the floating base; the IMU sits on it
CHEST_FRAME = "utorso"
HEAD_FRAME = "head"
FLOOR_GEOM = "floor"

IMU_ORIENTATION_SENSOR = "imu_orientation"
IMU_GYRO_SENSOR = "imu_gyro"
IMU_ACCELEROMETER_SENSOR = "imu_accelerometer"
ANKLE_FORCE_SENSORS = {"l": "l_ankle_force", "r": "r_ankle_force"}
ANKLE_TORQUE_SENSORS = {"l": "l_ankle_torque", "r": "r_ankle_torque"}
