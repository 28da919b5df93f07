"""Velocity commands for the walking env: what the controller supports, and per-episode ranges.

:data:`COMMAND_LIMITS` is the one source for the commands the controller walks. Each bound sits just
inside what the footstep planner reaches without clamping a step at the nominal 0.85 s step (0.5 m
forward, 0.25 m backward, 0.35 m of extra width, 0.4 rad of yaw per lead step), and each was walked
for 12 steps with the effects off without a fall, alone and at the corners of the box, except that
forward and sideways speed do not combine at their extremes (0.55 m/s forward with 0.2 m/s sideways
fell after 4 steps), hence the combined bound ``|forward| / forward_max + |lateral| / lateral_max <=
combined_max`` on forward (positive) speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

COMMAND_NAMES = ("forward_mps", "lateral_mps", "yaw_rate_radps")


@dataclass(frozen=True)
class CommandLimits:
    """The commands the controller supports (see the module docstring for how they were measured)."""

    forward_mps: tuple[float, float] = (-0.25, 0.55)
    lateral_mps: tuple[float, float] = (-0.2, 0.2)
    yaw_rate_radps: tuple[float, float] = (-0.23, 0.23)
    # On forward walking only: sum of the forward and lateral fractions of their limits.
    combined_max: float = 1.5

    def check(self, command: "VelocityCommand") -> None:
        for name in COMMAND_NAMES:
            low, high = getattr(self, name)
            value = getattr(command, name)
            if not (low <= value <= high):
                raise ValueError(f"command {name}={value} is outside the controller's range [{low}, {high}]")
        if command.forward_mps > 0.0:
            combined = command.forward_mps / self.forward_mps[1] + abs(command.lateral_mps) / self.lateral_mps[1]
            if combined > self.combined_max + 1e-12:
                raise ValueError(
                    f"command forward_mps={command.forward_mps} with lateral_mps={command.lateral_mps} is outside the "
                    f"controller's range: forward/{self.forward_mps[1]} + |lateral|/{self.lateral_mps[1]} = "
                    f"{combined:.3f} > {self.combined_max}")


COMMAND_LIMITS = CommandLimits()


@dataclass(frozen=True)
class VelocityCommand:
    """A body-frame velocity command: forward and lateral speed (m/s), yaw rate (rad/s)."""

    forward_mps: float = 0.0
    lateral_mps: float = 0.0
    yaw_rate_radps: float = 0.0

    def __post_init__(self) -> None:
        for name in COMMAND_NAMES:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(value):
                raise ValueError(f"command {name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        COMMAND_LIMITS.check(self)

    @classmethod
    def from_value(cls, value) -> "VelocityCommand":
        """A VelocityCommand, a dict with keys among :data:`COMMAND_NAMES`, or a sequence of three numbers."""
        if isinstance(value, VelocityCommand):
            return value
        if isinstance(value, dict):
            unknown = set(value) - set(COMMAND_NAMES)
            if unknown:
                raise ValueError(f"unknown command keys {sorted(unknown)}; valid: {', '.join(COMMAND_NAMES)}")
            return cls(**value)
        if isinstance(value, (list, tuple, np.ndarray)) and len(value) == 3:
            return cls(*(float(v) for v in value))
        raise TypeError(f"a command must be a VelocityCommand, a dict of {', '.join(COMMAND_NAMES)} or three "
                        f"numbers, got {value!r}")

    @property
    def planar_speed_mps(self) -> float:
        return math.hypot(self.forward_mps, self.lateral_mps)

    def to_dict(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in COMMAND_NAMES}


def _range(value, name: str) -> tuple[float, float]:
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        low = high = float(value)
    elif isinstance(value, (list, tuple)) and len(value) == 2:
        low, high = (float(v) for v in value)
    else:
        raise ValueError(f"command range {name} must be a number or (low, high), got {value!r}")
    if not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise ValueError(f"command range {name} must be finite with low <= high, got {value!r}")
    limit = getattr(COMMAND_LIMITS, name)
    if not (limit[0] <= low and high <= limit[1]):
        raise ValueError(f"command range {name}={value!r} is outside the controller's range {list(limit)}")
    return low, high


@dataclass(frozen=True)
class CommandRanges:
    """Per-episode command ranges (a fixed command is a range of width 0). Commands are drawn uniformly
    from the part of the box the controller supports (:attr:`CommandLimits.combined_max`), by rejection;
    a box with no supported command at all is refused."""

    forward_mps: tuple[float, float] = (0.2, 0.5)
    lateral_mps: tuple[float, float] = (0.0, 0.0)
    yaw_rate_radps: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _range(getattr(self, f.name), f.name))
        easiest = {n: min(getattr(self, n), key=abs) if getattr(self, n)[0] * getattr(self, n)[1] > 0 else 0.0
                   for n in COMMAND_NAMES}
        VelocityCommand(**easiest)  # raises if no command in the box is supported

    @classmethod
    def from_value(cls, value) -> "CommandRanges":
        """CommandRanges, a VelocityCommand (fixed), or a dict of ranges/numbers keyed by :data:`COMMAND_NAMES`."""
        if isinstance(value, CommandRanges):
            return value
        if isinstance(value, VelocityCommand):
            return cls(**{n: (v, v) for n, v in value.to_dict().items()})
        if isinstance(value, dict):
            unknown = set(value) - set(COMMAND_NAMES)
            if unknown:
                raise ValueError(f"unknown command keys {sorted(unknown)}; valid: {', '.join(COMMAND_NAMES)}")
            return cls(**{n: value.get(n, 0.0) for n in COMMAND_NAMES})
        raise TypeError(f"command ranges must be CommandRanges, a VelocityCommand or a dict, got {value!r}")

    def sample(self, rng: np.random.Generator) -> VelocityCommand:
        while True:
            values = {n: float(rng.uniform(*getattr(self, n))) for n in COMMAND_NAMES}
            try:
                return VelocityCommand(**values)
            except ValueError:
                continue  # outside the supported set (only the combined bound can do this)

    def to_dict(self) -> dict[str, list[float]]:
        return {n: list(getattr(self, n)) for n in COMMAND_NAMES}
