"""The env's 1 kHz sensor path: ``AtlasWalk-v1`` steps per second and the per-call cost of its pieces.

    nice -n 5 python benchmarks/env_sensor_path.py

Nominal randomization, seed 1, zero action. The loop runs the same 200 steps three times (the rollout is
deterministic, so each run does the same work): the best-case figure sums each 10-step chunk's fastest
time over the runs, which a busy machine disturbs least; the median is the median run's. The per-call
figures (fastest of 7 repeats of 20000 calls, microseconds) are taken on the state after 5 steps.
"""

from __future__ import annotations

import time
import timeit

import gymnasium as gym
import numpy as np

import atlas_env  # noqa: F401  (registers the envs)

STEPS, CHUNK, RUNS = 200, 10, 3


def loop_steps_per_s(env: gym.Env) -> tuple[float, float]:
    """(best-case, median) env steps per second over ``RUNS`` identical rollouts."""
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    chunks = []
    for _ in range(RUNS):
        env.reset(seed=1)
        row = []
        for _ in range(STEPS // CHUNK):
            start = time.perf_counter()
            for _ in range(CHUNK):
                env.step(action)
            row.append(time.perf_counter() - start)
        chunks.append(row)
    times = np.array(chunks)
    return STEPS / times.min(axis=0).sum(), STEPS / float(np.median(times.sum(axis=1)))


def per_call_us(env: gym.Env) -> dict[str, float]:
    env.reset(seed=1)
    for _ in range(5):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    sim = env.unwrapped.sim
    ideal = sim.ideal_readings()
    readings = sim.sensor_effects.apply(ideal, sim.dt)
    torque = np.zeros(ideal.joint_torque.shape)
    calls = {
        "ideal_readings": sim.ideal_readings,
        "SensorEffects.apply": lambda: sim.sensor_effects.apply(ideal, sim.dt),
        "SensorReadings.validate": readings.validate,
        "ActuatorModel": lambda: sim.actuator(torque, sim.dt),
        "fall check (contacts)": sim.robot_touches_floor_with_other_than_feet,
        "sole_normal_forces": sim.sole_normal_forces,
    }
    return {name: min(timeit.repeat(call, number=20000, repeat=7)) / 20000 * 1e6 for name, call in calls.items()}


def main() -> None:
    env = gym.make("AtlasWalk-v1", randomization="nominal")
    best, median = loop_steps_per_s(env)
    print(f"AtlasWalk-v1 env steps/s: best-case {best:.1f}, median run {median:.1f}")
    for name, us in per_call_us(env).items():
        print(f"  {name:26s} {us:7.2f} us")


if __name__ == "__main__":
    main()
