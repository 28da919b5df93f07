"""What the Atlas residual environments share: the episode (randomization draw, simulation, controller),
the policy-rate loop, truncation, bad-input checks, the observation layout as data, the privileged
observation, the per-step measurements that go into ``info`` (with the residual's knobs as the controller
used them and the conditions the step met), and rendering.

A task (:mod:`~atlas_env.envs.atlas_walk`, :mod:`~atlas_env.envs.atlas_stand`) supplies the action's
mapping onto the controller's knobs, its observation, its reward terms and its success test.
"""

from __future__ import annotations

import functools
import math
import os
import sys
from dataclasses import dataclass, fields

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from ..constants import GRAVITY_MPS2, PHYSICS_RATE_HZ
from ..controller.walking import WalkingState
from ..robot import load_robot_model
from .commands import CommandRanges
from .randomization import EpisodeDraw, RandomizationConfig, draw_episode, randomization_config
from .simulation import Truth
from .standing import ControllerConfigSource, make_run, yaw_of_quat_wxyz, yaw_of_quat_xyzw
from .standing import controller_config as load_controller_config  # the kwarg's name is the user's

# Observations are raw values divided by their entry's scale, clipped to +-OBSERVATION_BOUND: the scales
# put normal walking and standing within about +-1, so the bound only binds in a fall.
OBSERVATION_BOUND = 5.0


@dataclass(frozen=True)
class ObservationEntry:
    name: str
    size: int
    scale: float  # the observation is raw / scale
    description: str


def layout_slices(layout: tuple[ObservationEntry, ...]) -> dict[str, slice]:
    out, start = {}, 0
    for entry in layout:
        out[entry.name] = slice(start, start + entry.size)
        start += entry.size
    return out


def layout_table(layout: tuple[ObservationEntry, ...]) -> str:
    """The index table of a layout (for docstrings and the README)."""
    rows, start = ["    index  name                               scale   what"], 0
    for e in layout:
        index = f"{start}" if e.size == 1 else f"{start}-{start + e.size - 1}"
        rows.append(f"    {index:<6} {e.name:<34} {e.scale:<7g} {e.description}")
        start += e.size
    return "\n".join(rows)


@dataclass(frozen=True)
class InfoEntry:
    """One documented entry of an ``info`` dict (the name carries the unit)."""

    name: str
    description: str


def info_table(entries: tuple[InfoEntry, ...]) -> str:
    """The table of an ``info`` dict's entries (for docstrings)."""
    return "\n".join(f"        {e.name:<30} {e.description}" for e in entries)


# info["conditions"]: what a step met, to plot the residual's knobs against (ground truth, never observed).
CONDITION_ENTRIES = (
    InfoEntry("walking_state", "the controller's state: 'standing', 'transfer' or 'swing'"),
    InfoEntry("support", "the controller's support: 'double', 'left' or 'right' (single support on it)"),
    InfoEntry("gait_phase", "time in the walking state / its planned duration, in [0, 2] (0 standing)"),
    InfoEntry("ground_height_under_feet_m", "true terrain height under the left and right sole (0 flat)"),
    InfoEntry("push_force_n", "push on the pelvis in force during the step, world (N; zeros: none)"),
    InfoEntry("time_since_push_s", "since the start of the latest push begun by the step's end (None: none yet)"),
    InfoEntry("friction", "the episode's sole-floor friction coefficient"),
)


@functools.cache  # (a layout is constant data)
def layout_scales(layout: tuple[ObservationEntry, ...]) -> np.ndarray:
    """Each number's scale, in the layout's order (read-only)."""
    scales = np.concatenate([np.full(e.size, e.scale, dtype=float) for e in layout])
    scales.setflags(write=False)
    return scales


def scaled(layout: tuple[ObservationEntry, ...], parts: dict[str, np.ndarray]) -> np.ndarray:
    raw = np.concatenate([np.asarray(parts[e.name], dtype=float).reshape(e.size) for e in layout])
    return (raw / layout_scales(layout)).clip(-OBSERVATION_BOUND, OBSERVATION_BOUND).astype(np.float32)


PRIVILEGED_LAYOUT = (
    ObservationEntry("true_com_velocity_mps", 3, 1.0, "true CoM velocity, true heading frame"),
    ObservationEntry("true_roll_pitch_rad", 2, 0.5, "true pelvis roll and pitch"),
    ObservationEntry("true_angular_velocity_radps", 3, 2.0, "true pelvis angular velocity, pelvis frame"),
    ObservationEntry("pelvis_estimation_error_m", 3, 0.1, "estimated minus true pelvis position, world"),
    ObservationEntry("friction", 1, 1.0, "sole-floor friction coefficient"),
    ObservationEntry("chest_mass_fraction", 1, 0.1, "chest mass error against the controller's model"),
    ObservationEntry("push_force_kn", 3, 1.0, "push on the pelvis now, world (kN)"),
    ObservationEntry("ground_height_under_feet_m", 2, 0.05, "terrain height under the left and right sole"),
)


def scales_from(cls, value, name: str):
    """A scales dataclass from an instance or a dict (unknown keys are errors)."""
    if isinstance(value, dict):
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(value) - valid)
        if unknown:
            raise ValueError(f"unknown {name} keys {unknown}; valid: {', '.join(sorted(valid))}")
        value = cls(**value)
    elif not isinstance(value, cls):
        raise TypeError(f"{name} must be a {cls.__name__} or a dict, got {type(value).__name__}")
    for f in fields(value):
        number = getattr(value, f.name)
        if isinstance(number, bool) or not isinstance(number, (int, float)) or not math.isfinite(number):
            raise ValueError(f"{name}.{f.name} must be a finite number, got {number!r}")
    return value


def scales_to_dict(scales) -> dict[str, float]:
    return {f.name: getattr(scales, f.name) for f in fields(scales)}


class AtlasResidualEnv(gym.Env, EzPickle):
    """Base of the Atlas residual envs (see the subclasses for the tasks and their documentation)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}
    task = "walk"  # the randomization levels' task
    action_names: tuple[str, ...] = ()
    layout: tuple[ObservationEntry, ...] = ()

    def __init__(self, *, randomization, residual: bool, episode_s: float, policy_rate_hz: float,
                 qp_rate_hz: float, render_mode: str | None, width: int, height: int, camera,
                 privileged_observation: bool, command: CommandRanges | None = None,
                 controller_config: ControllerConfigSource = None):
        if not (isinstance(episode_s, (int, float)) and math.isfinite(episode_s) and episode_s > 0):
            raise ValueError(f"episode_s must be a positive number of seconds, got {episode_s!r}")
        if not (isinstance(policy_rate_hz, (int, float)) and math.isfinite(policy_rate_hz) and policy_rate_hz > 0):
            raise ValueError(f"policy_rate_hz must be a positive number, got {policy_rate_hz!r}")
        ticks = PHYSICS_RATE_HZ / policy_rate_hz
        if not (ticks >= 1 and abs(ticks - round(ticks)) < 1e-9):
            raise ValueError(f"policy_rate_hz must divide the {PHYSICS_RATE_HZ:g} Hz physics rate, got {policy_rate_hz}")
        steps = episode_s * policy_rate_hz
        if abs(steps - round(steps)) > 1e-6:
            raise ValueError(f"episode_s ({episode_s}) must be a whole number of policy periods (1/{policy_rate_hz} s)")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        for name, value in (("width", width), ("height", height)):
            if not (isinstance(value, (int, np.integer)) and 16 <= value <= 4096):
                raise ValueError(f"{name} must be an integer number of pixels in [16, 4096], got {value!r}")
        if camera is not None and not isinstance(camera, (str, int)):
            raise TypeError(f"camera must be None (tracking the pelvis), a camera name or id, got {camera!r}")
        if not isinstance(residual, bool) or not isinstance(privileged_observation, bool):
            raise TypeError("residual and privileged_observation must be True or False")
        self.randomization: RandomizationConfig = randomization_config(randomization, self.task)
        self.command_ranges = command
        self.residual, self.episode_s, self.policy_rate_hz = residual, float(episode_s), float(policy_rate_hz)
        self.policy_ticks = int(round(ticks))
        self.max_episode_steps = int(round(steps))
        # The base controller (a dict or a YAML path: a tuned controller shipped beside a policy); read once.
        self.controller_config = load_controller_config(controller_config)
        self.qp_rate_hz = self.controller_config.qp_rate_hz if qp_rate_hz is None else float(qp_rate_hz)
        self.render_mode, self.width, self.height, self.camera = render_mode, int(width), int(height), camera
        self.privileged_observation = privileged_observation
        self.metadata = {**self.metadata, "render_fps": self.policy_rate_hz}
        self.robot = load_robot_model()
        self.observation_space = gym.spaces.Box(-OBSERVATION_BOUND, OBSERVATION_BOUND,
                                                (sum(e.size for e in self.layout),), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (len(self.action_names),), dtype=np.float32)
        self.observation_structure = layout_slices(self.layout)
        self.privileged_observation_structure = layout_slices(PRIVILEGED_LAYOUT)
        self._renderer = self._viewer = None
        self._render_model = None
        self.sim = self.controller = self.draw = None

    @property
    def dt(self) -> float:
        """The policy period (s)."""
        return self.policy_ticks / PHYSICS_RATE_HZ

    # ---- gymnasium API ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise TypeError(f"seed must be an integer or None, got {type(seed).__name__}")
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"reset options must be a dict or None, got {type(options).__name__}")
        options = dict(options or {})
        command = self._command_option(options)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; valid: {self._reset_option_names()}")
        super().reset(seed=seed)
        self._episode_command = command
        episode_seed = int(self.np_random.integers(2**31 - 1))
        draw_rng, sim_seed, self._task_rng = np.random.default_rng(episode_seed).spawn(3)
        self.draw: EpisodeDraw = draw_episode(self.randomization, draw_rng, self.episode_s, self.robot.total_mass,
                                              command if command is not None else self.command_ranges)
        self._effects = self.draw.effects()
        _, self.sim, self.controller = make_run(self._effects, int(sim_seed.integers(2**31 - 1)),
                                                self.qp_rate_hz, self.robot, self.controller_config,
                                                terrain=self.draw.terrain)
        self.sim.pushes = list(self.draw.pushes)
        self._weight_n = self.robot.total_mass * GRAVITY_MPS2
        self._foot_bodies = np.array([self.sim.model.body(f"{s}_foot").id for s in ("l", "r")])
        self._step_count = 0
        self._fell = False
        self._last_action = np.zeros(len(self.action_names))
        self._slip_m = 0.0
        self._icp_errors_all: list[float] = []
        self._start_task()
        self._swing_retime_s = 0.0
        info = self._common_info(float("nan"), self.sim.time, self.sim.truth())
        info["randomization"] = self.draw.to_info()
        if self.render_mode == "human":
            self.render()
        return self._observation(), info

    def step(self, action):
        if self.controller is None:
            raise RuntimeError(f"{type(self).__name__}.step before reset")
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {action!r}")
        if np.abs(a).max(initial=0.0) > 1.0 + 1e-6:
            raise ValueError(f"action must be within [-1, 1] (the action space), got {action!r}")
        used = a if self.residual else np.zeros_like(a)
        if self.residual:
            self._apply_action(a)
        sim, ctrl = self.sim, self.controller
        com0, _ = sim.com_state()
        yaw0 = yaw_of_quat_wxyz(sim.data.qpos[3:7])
        feet0, loaded0 = self._feet_xy(), self._loaded()
        step_start_s, retimings = sim.time, len(ctrl.walking.swing_retimings)
        icp_errors: list[float] = []  # each QP tick's: the controller's own tracking, its frame
        sim.run(ctrl, self.policy_ticks, stop_if_fallen=True, icp_errors_m=icp_errors)
        self._fell = sim.fell_in_run
        self._step_count += 1
        # The re-timing the controller applied in this step (after its bounds), planned remaining after - before.
        self._swing_retime_s = sum(after - before for _, before, after in ctrl.walking.swing_retimings[retimings:])
        feet1, loaded1 = self._feet_xy(), self._loaded()
        for k in range(2):
            if loaded0[k] and loaded1[k]:
                self._slip_m += float(np.linalg.norm(feet1[k] - feet0[k]))
        truth = sim.truth()  # the step's end, for the reward and info alike
        yaw1 = yaw_of_quat_xyzw(truth.q[3:7])
        elapsed = self.policy_ticks / PHYSICS_RATE_HZ
        heading = _rot2(yaw1)
        displacement_xy = truth.com[:2] - com0[:2]
        velocity_heading = heading.T @ (displacement_xy / elapsed)
        yaw_rate = _wrap(yaw1 - yaw0) / elapsed
        # (np.mean's sum and division, without its Python wrapper)
        icp_error = float(np.add.reduce(icp_errors)) / len(icp_errors) if icp_errors else 0.0
        self._icp_errors_all.extend(icp_errors)
        terms = self._reward_terms(used, velocity_heading, yaw_rate, displacement_xy, icp_error, truth)
        self._last_action = used
        self._after_step()
        terminated = self._fell
        truncated = not terminated and self._step_count >= self.max_episode_steps
        info = self._common_info(icp_error, step_start_s, truth)
        info["reward_terms"] = terms
        info["speed_mps"] = float(velocity_heading[0])
        if terminated or truncated:
            info["is_success"] = self._success()
            info["randomization"] = self.draw.to_info()
            info["icp_tracking_error_rms_m"] = float(np.sqrt(np.mean(np.square(self._icp_errors_all)))) \
                if self._icp_errors_all else 0.0
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(sum(terms.values())), terminated, truncated, info

    def render(self):
        if self.render_mode is None or self.sim is None:
            return None
        import mujoco

        if self.render_mode == "human":
            if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                # (GLFW would end the process rather than raise)
                raise RuntimeError("render_mode='human' needs a display (MuJoCo's passive viewer); headless, use "
                                   "render_mode='rgb_array'")
            if self._viewer is None or self._render_model is not self.sim.model or not self._viewer.is_running():
                self._close_viewers()
                import mujoco.viewer

                self._viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
                self._render_model = self.sim.model
            self._viewer.sync()
            return None
        if self._renderer is None or self._render_model is not self.sim.model:
            self._close_viewers()
            model = self.sim.model
            model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
            model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
            self._renderer = mujoco.Renderer(model, height=self.height, width=self.width)
            self._render_model = model
            if self.camera is None:
                from .video import tracking_camera

                self._camera = tracking_camera(model)
            else:
                try:
                    self._camera = model.camera(self.camera).id
                except (KeyError, IndexError):
                    raise ValueError(f"no camera {self.camera!r} in the scene") from None
        self._renderer.update_scene(self.sim.data, camera=self._camera)
        return self._renderer.render().copy()

    def close(self):
        self._close_viewers()

    def _close_viewers(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self._render_model = None

    # ---- shared pieces ------------------------------------------------------------------------------
    def _command_option(self, options: dict):
        return None

    def _reset_option_names(self) -> str:
        return "none"

    def _feet_xy(self) -> np.ndarray:
        return self.sim.data.xpos[self._foot_bodies, :2]  # (a copy: indexed by an array)

    def _loaded(self) -> np.ndarray:
        return self.sim.sole_normal_forces() > 0.2 * self._weight_n

    def _roll_pitch(self, rotation: np.ndarray) -> np.ndarray:
        roll = math.atan2(rotation[2, 1], rotation[2, 2])
        pitch = -math.asin(max(-1.0, min(1.0, rotation[2, 0])))
        return np.array([roll, pitch])

    def _localization_error_m(self, truth: Truth) -> float:
        return float(np.linalg.norm(self.controller.state.q[:3] - truth.q[:3]))

    def _common_info(self, icp_error: float, step_start_s: float, truth: Truth) -> dict:
        """The ``info`` every step has, ``truth`` the simulation's now."""
        w = self.controller.walking
        info = {"fell": self._fell, "icp_tracking_error_m": icp_error,
                "localization_error_m": self._localization_error_m(truth), "slip_m": self._slip_m,
                "steps_taken": int(w.steps_taken), "step_adjustments": len(w.step_adjustments),
                "capture_steps": self.controller.capture_step.steps_taken,
                "knobs": self._knobs(), "conditions": self._conditions(step_start_s)}
        info.update(self._task_info(truth))
        if self.privileged_observation:
            info["privileged_observation"] = self._privileged(truth)
        return info

    def _privileged(self, truth: Truth) -> np.ndarray:
        from ..robot import rotation_from_quat_wxyz, quat_xyzw_to_wxyz

        sim = self.sim
        rotation = rotation_from_quat_wxyz(quat_xyzw_to_wxyz(truth.q[3:7]))
        yaw = yaw_of_quat_xyzw(truth.q[3:7])
        v_heading = np.concatenate((_rot2(yaw).T @ truth.com_velocity[:2], truth.com_velocity[2:]))
        push = sim.data.xfrc_applied[sim.model.body("pelvis").id, :3] / 1000.0
        effects = self._effects
        chest = effects.model_error.chest_mass_fraction if effects.model_error is not None else 0.0
        return scaled(PRIVILEGED_LAYOUT, {
            "true_com_velocity_mps": v_heading, "true_roll_pitch_rad": self._roll_pitch(rotation),
            "true_angular_velocity_radps": truth.v[3:6],
            "pelvis_estimation_error_m": self.controller.state.q[:3] - truth.q[:3],
            "friction": self._friction(), "chest_mass_fraction": chest, "push_force_kn": push,
            "ground_height_under_feet_m": self._ground_heights_m()})

    def _friction(self) -> float:
        slip = self._effects.slip
        return slip.friction if slip is not None else 1.0  # (without the slip effect: the scene's)

    def _ground_heights_m(self) -> list[float]:
        terrain = self.draw.terrain
        if terrain is None:
            return [0.0, 0.0]
        return [terrain.height_at(*xy) for xy in self._feet_xy()]

    def _gait_phase(self) -> float:
        """Time in the walking state over its planned duration (the swing's as re-planned), in [0, 2]."""
        ctrl = self.controller
        w = ctrl.walking
        if not w.walking:
            return 0.0
        if w.state is WalkingState.SWING:
            duration = max(w.swing.planned_end_time - w.state_start_time, 1e-3)
        else:
            duration = w.knobs.transfer_duration_s
        return min((ctrl.time_s - w.state_start_time) / duration, 2.0)

    def _conditions(self, step_start_s: float) -> dict:
        """``info["conditions"]`` (:data:`CONDITION_ENTRIES`) for the step from ``step_start_s`` to now."""
        w, t = self.controller.walking, self.sim.time
        contact = w.feet_in_contact
        support = "double" if all(contact) else "left" if contact[0] else "right"
        # In force during the step: overlapping [step_start_s, t) (at reset, the instant t).
        pushing = [p for p in self.draw.pushes if (p.start_s < t and p.start_s + p.duration_s > step_start_s)
                   or (step_start_s == t and p.active(t))]
        force = np.sum([p.force_n for p in pushing], axis=0) if pushing else np.zeros(3)
        started = [p.start_s for p in self.draw.pushes if p.start_s <= t]
        return {"walking_state": w.state.value, "support": support, "gait_phase": self._gait_phase(),
                "ground_height_under_feet_m": self._ground_heights_m(), "push_force_n": force.tolist(),
                "time_since_push_s": t - max(started) if started else None, "friction": self._friction()}

    # ---- the task's part ----------------------------------------------------------------------------
    def _start_task(self) -> None:
        raise NotImplementedError

    def _apply_action(self, action: np.ndarray) -> None:
        raise NotImplementedError

    def _observation(self) -> np.ndarray:
        raise NotImplementedError

    def _reward_terms(self, used, velocity_heading, yaw_rate, displacement_xy, icp_error,
                      truth: Truth) -> dict[str, float]:
        """The step's reward terms; ``truth`` is the simulation's at the step's end."""
        raise NotImplementedError

    def _success(self) -> bool:
        raise NotImplementedError

    def _task_info(self, truth: Truth) -> dict:
        return {}

    def _knobs(self) -> dict[str, float]:
        """``info["knobs"]``: the residual's knobs as the controller used them in the step (the task's
        documented entries)."""
        raise NotImplementedError

    def _after_step(self) -> None:
        """After the step's reward (e.g. a command change, seen in the next observation)."""


def _rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi

