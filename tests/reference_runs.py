"""The two recorded runs that pin the controller's behaviour across refactors.

``walk``: 20 steps at 0.4 m/s with every effect off; ``stand``: 10 s with the default effects, seed 1.
Each returns the torque commands the controller sent, every ``EVERY`` physics ticks. The recordings are
made with the compiled core (the default), which gives bit-identical runs in any process, and with the MuJoCo
release that ``pyproject.toml`` pins (another rounds contact forces differently). Regenerate them only for an
intended change of behaviour or of that pin: ``python tests/reference_runs.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"
EVERY = 5  # physics ticks between recorded commands (every tick would be 5x the file for little more)
SCENARIOS = ("walk", "stand")


def record(scenario: str, core: str = "compiled") -> np.ndarray:
    """(n, 30) torque commands of ``scenario`` with the controller ``core``, as sent to the simulation."""
    from atlas_env.controller.controller import ControllerConfig
    from atlas_env.envs.simulation import AtlasSimulation
    from atlas_env.envs.standing import run_standing
    from atlas_env.envs.walk import run_walking

    commands: list[np.ndarray] = []
    ticks = [0]
    original = AtlasSimulation.step

    def step(sim, torque):
        if ticks[0] % EVERY == 0:
            commands.append(np.array(torque, dtype=float))
        ticks[0] += 1
        original(sim, torque)

    AtlasSimulation.step = step
    try:
        if scenario == "walk":
            result = run_walking(speed_mps=0.4, steps=20, effects="none", seed=0, config=ControllerConfig(core=core))
        elif scenario == "stand":
            result = run_standing(seconds=10.0, effects="default", seed=1, config=ControllerConfig(core=core))
        else:
            raise ValueError(f"unknown scenario {scenario!r}; scenarios are {SCENARIOS}")
    finally:
        AtlasSimulation.step = original
    if result.fell:
        raise RuntimeError(f"the reference {scenario} run fell")
    return np.stack(commands)


def path(scenario: str) -> Path:
    return DATA / f"reference_{scenario}_torques.npz"


if __name__ == "__main__":
    DATA.mkdir(exist_ok=True)
    for name in SCENARIOS:
        torques = record(name)
        np.savez_compressed(path(name), torques=torques)
        print(f"{path(name).name}: {torques.shape}")
