"""``AtlasWalk-v0``: Atlas walking under the model-based controller, with an optional learned residual.

The controller (momentum QP + capture-point walking, state estimator, hybrid servo) is the base action:
with a zero action the environment runs the controller-only baseline. The action is a residual on the
controller's knobs (:class:`~atlas_env.controller.walking.WalkingKnobs`), applied at ``policy_rate_hz``:

    index  knob                              mapping (a in [-1, 1])
    0      ICP gain along the motion         kp_parallel = nominal * (1 + residual.kp_fraction * a)
    1      ICP gain across the motion        kp_perpendicular = nominal * (1 + residual.kp_fraction * a)
    2      ICP integral gain                 ki = nominal * (1 + residual.ki_fraction * a)
    3      swing duration (next steps)       nominal + residual.swing_duration_s * a
    4      transfer duration                 nominal + residual.transfer_duration_s * a
    5      rest of the current swing         planned remaining * (1 + residual.swing_remaining_fraction * a),
                                             once per swing, the first time |a| > retime_deadband
                                             (re-timing every 40 ms under exploration noise made the
                                             swing foot jerk and the robot fall)

Observation (from the controller's estimated state only, in the heading frame of the feet): ICP error
(2), CoM velocity (3), pelvis roll and pitch (2), pelvis angular velocity (3), walking state one-hot (3),
phase in the current state (1), swing foot offset to its target (3), next footstep relative to the
pelvis (3), commanded speed (1), the last action (6): 27 numbers.

Reward: named terms times configured scales (:class:`RewardScales`), each reported in
``info["reward_terms"]``; ground truth (true CoM, true ICP) is used for the reward and for ``info`` only,
never for the observation or the controller.

Randomization (``randomize=True``, the training condition): foot-floor friction U(0.4, 1.0), joint
stiction x U(0.5, 2.0) per joint, IMU noise and drift, encoder effects, a 100 Hz actuator lag, a
chest mass error, and random pushes, all drawn from the ``reset(seed=...)`` generator.

Keyword arguments:

* ``speed_mps`` (float or (low, high), default (0.2, 0.5)): the commanded forward speed, fixed or drawn
  per episode.
* ``randomize`` (bool, default True): the randomized real-robot effects above; False: ``effects``.
* ``effects`` (str, default "none"): the fixed effects when not randomizing (see ``parse_effects``).
* ``residual`` (bool, default True): False ignores the action (the controller-only baseline).
* ``episode_s`` (float, default 10): episode length (the env truncates itself there; the registered
  ``max_episode_steps`` = 250 matches the defaults).
* ``policy_rate_hz`` (float, default 25) and ``qp_rate_hz`` (float, default None: the controller config's,
  250 Hz unless ``controller_config`` says otherwise).
* ``reward`` (:class:`RewardScales`), ``residual_scales`` (:class:`ResidualScales`).
* ``render_mode`` (None or "rgb_array").
* ``controller_config`` (``ControllerConfig``, dict or YAML path, default None: the defaults): the base
  controller, e.g. a tuned one shipped beside a policy. Sensor processing and estimator are still matched
  to the effects and the physics step to the simulation's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from ..constants import FOOT_FRAMES, PELVIS_FRAME, PHYSICS_RATE_HZ
from ..controller.walking import WalkingKnobs, WalkingState
from ..robot import load_robot_model
from .effects import (ActuatorEffect, EffectsConfig, EncoderEffect, FootSlipEffect, ImuEffect, JointFrictionEffect,
                      ModelErrorEffect, PushEffect, parse_effects)
from .standing import ControllerConfigSource, make_run, yaw_of_quat_xyzw
from .standing import controller_config as controller_config_from  # the kwarg's name is the user's
from .walk import plan_from_command

OBSERVATION_SIZE = 27
ACTION_SIZE = 6


@dataclass(frozen=True)
class RewardScales:
    alive: float = 1.0
    velocity_tracking: float = -2.0  # per m/s of |true pelvis forward speed - command|
    icp_error: float = -20.0  # per m of |estimated ICP - desired ICP| (the controller's frame)
    action_rate: float = -0.05  # per unit^2 of action change
    fall: float = -50.0  # once, at the fall


@dataclass(frozen=True)
class ResidualScales:
    kp_fraction: float = 0.5
    ki_fraction: float = 1.0
    swing_duration_s: float = 0.15
    transfer_duration_s: float = 0.1
    swing_remaining_fraction: float = 0.3
    retime_deadband: float = 0.3


def training_effects() -> EffectsConfig:
    """The randomized real-robot conditions the residual trains under."""
    return EffectsConfig(imu=ImuEffect(), encoders=EncoderEffect(),
                         stiction=JointFrictionEffect(frictionloss_scale_range=(0.5, 2.0)),
                         actuator=ActuatorEffect(), slip=FootSlipEffect(friction_range=(0.4, 1.0)),
                         model_error=ModelErrorEffect(), pushes=PushEffect())


class AtlasWalkEnv(gym.Env, EzPickle):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, speed_mps: float | tuple[float, float] = (0.2, 0.5), randomize: bool = True,
                 effects: str = "none", residual: bool = True, episode_s: float = 10.0,
                 policy_rate_hz: float = 25.0, qp_rate_hz: float | None = None, reward: RewardScales = RewardScales(),
                 residual_scales: ResidualScales = ResidualScales(), render_mode: str | None = None,
                 controller_config: ControllerConfigSource = None):
        EzPickle.__init__(self, speed_mps, randomize, effects, residual, episode_s, policy_rate_hz, qp_rate_hz,
                          reward, residual_scales, render_mode, controller_config)
        low, high = (speed_mps, speed_mps) if np.isscalar(speed_mps) else tuple(speed_mps)
        if not (np.isfinite([low, high]).all() and -0.3 <= low <= high <= 0.6):
            raise ValueError(f"speed_mps must be in [-0.3, 0.6] m/s (or a range within it), got {speed_mps}")
        if not (np.isfinite(episode_s) and episode_s > 0):
            raise ValueError(f"episode_s must be positive, got {episode_s}")
        ticks = PHYSICS_RATE_HZ / policy_rate_hz
        if not (np.isfinite(ticks) and ticks >= 1 and abs(ticks - round(ticks)) < 1e-9):
            raise ValueError(f"policy_rate_hz must divide the 1 kHz physics rate, got {policy_rate_hz}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.speed_range = (float(low), float(high))
        self.effects = training_effects() if randomize else parse_effects(effects)
        self.residual, self.episode_s = residual, float(episode_s)
        self.policy_ticks = int(round(ticks))
        self.reward_scales, self.residual_scales = reward, residual_scales
        self.render_mode = render_mode
        # The base controller (a dict or a YAML path: a tuned controller shipped beside a policy); read once.
        self.controller_config = controller_config_from(controller_config)
        self.qp_rate_hz = self.controller_config.qp_rate_hz if qp_rate_hz is None else float(qp_rate_hz)
        self.robot = load_robot_model()
        # float32: what SB3 consumes.
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (OBSERVATION_SIZE,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_SIZE,), dtype=np.float64)
        self._nominal = WalkingKnobs()
        self._renderer = None
        self.sim = self.controller = None

    # ---- gymnasium API ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        episode_seed = int(rng.integers(2**31 - 1))
        self.speed_mps = float(rng.uniform(*self.speed_range))
        _, self.sim, self.controller = make_run(self.effects, episode_seed, self.qp_rate_hz, self.robot,
                                                self.controller_config, episode_length_s=self.episode_s)
        feet = self.controller.walking.feet_from_terms(self.controller.terms)
        steps = int(math.ceil(self.episode_s / (self._nominal.swing_duration_s + self._nominal.transfer_duration_s))) + 4
        self.controller.walk(plan_from_command(self.speed_mps, 0.0, 0.0, steps, feet["l"].position, feet["r"].position))
        self._last_action = np.zeros(ACTION_SIZE)
        self._fell = False
        self._retimed_swing = None
        return self._observation(), self._info({})

    def step(self, action):
        if self.controller is None:
            raise RuntimeError("AtlasWalkEnv.step before reset")
        action = np.asarray(action, dtype=float)
        if action.shape != (ACTION_SIZE,) or not np.isfinite(action).all():
            raise ValueError(f"action must be {ACTION_SIZE} finite numbers in [-1, 1], got {action!r}")
        action = np.clip(action, -1.0, 1.0)
        if self.residual:
            self.controller.set_knobs(self._knobs(action))
        icp_errors, speeds = [], []
        sim, ctrl = self.sim, self.controller
        for _ in range(self.policy_ticks):
            sim.step(ctrl.tick(sim.readings()).torque)
            if ctrl.qp_ticked:
                com, com_velocity = sim.com_state()
                # the controller's own tracking error (estimated ICP vs its plan, one frame): what the
                # residual can act on; the truth against a plan in the drifting estimator frame is mostly
                # localization drift, which no policy on these observations can see
                d = ctrl.diagnostics
                icp_errors.append(math.hypot(d.icp[0] - d.icp_des[0], d.icp[1] - d.icp_des[1]))
                speeds.append(self._forward_speed(com_velocity))
                if sim.has_fallen(com[2]):
                    self._fell = True
                    break
        s = self.reward_scales
        used = action if self.residual else np.zeros(ACTION_SIZE)
        terms = {
            "alive": s.alive,
            "velocity_tracking": s.velocity_tracking * abs(float(np.mean(speeds)) - self.speed_mps) if speeds else 0.0,
            "icp_error": s.icp_error * float(np.mean(icp_errors)) if icp_errors else 0.0,
            "action_rate": s.action_rate * float(np.sum((used - self._last_action) ** 2)),
            "fall": s.fall if self._fell else 0.0,
        }
        self._last_action = used
        truncated = not self._fell and sim.time >= self.episode_s - 1e-9
        return self._observation(), float(sum(terms.values())), self._fell, truncated, self._info(terms)

    def render(self):
        if self.render_mode != "rgb_array" or self.sim is None:
            return None
        import mujoco

        if self._renderer is None:
            from .video import tracking_camera

            self._renderer = mujoco.Renderer(self.sim.model, height=480, width=640)
            self._camera = tracking_camera(self.sim.model)
        self._renderer.update_scene(self.sim.data, camera=self._camera)
        return self._renderer.render().copy()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ---- pieces ---------------------------------------------------------------------------------------
    def _knobs(self, a: np.ndarray) -> WalkingKnobs:
        n, r = self._nominal, self.residual_scales
        g = n.icp_gains
        gains = replace(g, kp_parallel=g.kp_parallel * (1 + r.kp_fraction * a[0]),
                        kp_perpendicular=g.kp_perpendicular * (1 + r.kp_fraction * a[1]),
                        ki=max(g.ki * (1 + r.ki_fraction * a[2]), 0.0))
        remaining = None
        swing = self.controller.walking.swing
        if swing is not None and abs(a[5]) > r.retime_deadband and swing is not self._retimed_swing:
            left = max(swing.planned_end_time - self.sim.time, 0.0)
            remaining = left * (1 + r.swing_remaining_fraction * a[5])
            self._retimed_swing = swing
        return WalkingKnobs(icp_gains=gains, swing_duration_s=n.swing_duration_s + r.swing_duration_s * a[3],
                            transfer_duration_s=n.transfer_duration_s + r.transfer_duration_s * a[4],
                            swing_remaining_s=remaining)

    def _heading(self) -> np.ndarray:
        w = self.controller.walking
        rot = w.heading_rotation() if w.walking else self.controller.balance.pelvis_rotation_ref
        return rot[:2, :2]

    def _forward_speed(self, com_velocity: np.ndarray) -> float:
        return float(self._heading()[:, 0] @ com_velocity[:2])

    def _observation(self) -> np.ndarray:
        ctrl, w = self.controller, self.controller.walking
        terms, d = ctrl.terms, ctrl.diagnostics
        heading = self._heading()
        to_heading = heading.T
        pelvis = terms.frames[PELVIS_FRAME]
        roll = math.atan2(pelvis.rotation[2, 1], pelvis.rotation[2, 2])
        pitch = -math.asin(max(-1.0, min(1.0, pelvis.rotation[2, 0])))
        state = np.zeros(3)
        state[[WalkingState.STANDING, WalkingState.TRANSFER, WalkingState.SWING].index(w.state)] = 1.0
        if w.state is WalkingState.SWING:
            duration = max(w.swing.planned_end_time - w.state_start_time, 1e-3)
        else:
            duration = w.knobs.transfer_duration_s
        phase = min((ctrl.time_s - w.state_start_time) / duration, 2.0) if w.walking else 0.0
        swing_offset = np.zeros(3)
        if w.swing is not None:
            foot = terms.frames[FOOT_FRAMES[w.swing.side]]
            sole = foot.position + foot.rotation @ self.robot.sole_in_foot[w.swing.side]
            swing_offset = np.asarray(w.swing.step.position) - sole
            swing_offset[:2] = to_heading @ swing_offset[:2]
        nxt = w.plan.peek()
        next_rel = np.zeros(3)
        if nxt is not None:
            next_rel = np.asarray(nxt.position) - pelvis.position
            next_rel[:2] = to_heading @ next_rel[:2]
        obs = np.concatenate([
            to_heading @ (d.icp - d.icp_des), np.r_[to_heading @ terms.com_velocity[:2], terms.com_velocity[2]],
            [roll, pitch], ctrl.state.v[3:6], state, [phase], swing_offset, next_rel, [self.speed_mps],
            self._last_action])
        return obs.astype(np.float32)

    def _info(self, terms: dict) -> dict:
        truth = self.sim.truth()
        return {"reward_terms": terms, "fell": self._fell, "speed_command_mps": self.speed_mps,
                "steps_taken": self.controller.walking.steps_taken,
                "qp_failures": self.controller.diagnostics.qp_failures,
                "true_pelvis_xy": truth.q[:2].copy(), "true_yaw_rad": yaw_of_quat_xyzw(truth.q[3:7]),
                "estimated_pelvis_xy": self.controller.state.q[:2].copy(),
                "effects": self.effects.enabled}
