"""Controller tick timing: median and p95 of each stage over a standing run (one process, one core)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STAGES = ("estimator", "kinematics", "tasks", "qp_assembly", "qp_solve", "inverse_dynamics", "total")


@dataclass(frozen=True)
class TickReport:
    qp_rate_hz: float
    samples: int
    median_ms: dict[str, float]
    p95_ms: dict[str, float]
    mj_step_median_ms: float  # bare MuJoCo step of the same model, measured in the same run

    def table(self) -> str:
        lines = [f"controller tick, QP at {self.qp_rate_hz:g} Hz, {self.samples} QP ticks",
                 f"  {'stage':<18}{'median ms':>11}{'p95 ms':>10}"]
        for s in STAGES:
            lines.append(f"  {s:<18}{self.median_ms[s]:>11.4f}{self.p95_ms[s]:>10.4f}")
        lines.append(f"  {'mj_step (bare)':<18}{self.mj_step_median_ms:>11.4f}")
        lines.append(f"  tick / mj_step = {self.median_ms['total'] / self.mj_step_median_ms:.2f}")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        out = {"qp_rate_hz": self.qp_rate_hz, "samples": self.samples, "mj_step_median_ms": self.mj_step_median_ms}
        for s in STAGES:
            out[f"tick_{s}_median_ms"] = self.median_ms[s]
            out[f"tick_{s}_p95_ms"] = self.p95_ms[s]
        return out


def controller_tick_benchmark(seconds: float = 3.0, qp_rate_hz: float = 1000.0) -> TickReport:
    import time

    import mujoco

    from .controller.controller import AtlasController, ControllerConfig
    from .envs.simulation import AtlasSimulation
    from .robot import load_robot_model

    robot = load_robot_model()
    sim = AtlasSimulation()
    controller = AtlasController(robot, ControllerConfig(qp_rate_hz=qp_rate_hz, physics_dt_s=sim.dt))
    sim.reset(robot.q_nominal)
    controller.reset(sim.readings(), base_xy=robot.q_nominal[:2])
    samples = {s: [] for s in STAGES}
    step_times = []
    n = int(round(seconds / sim.dt))
    for k in range(n):
        command = controller.tick(sim.readings())
        if k % controller._period == 0 and k > 100:  # skip the warm-up
            for s in STAGES:
                samples[s].append(controller.diagnostics.timings_s[s])
        t0 = time.perf_counter()
        sim.step(command.torque)
        step_times.append(time.perf_counter() - t0)
    # The bare step baseline: the same model and state, no controller in between.
    bare = []
    for _ in range(500):
        t0 = time.perf_counter()
        mujoco.mj_step(sim.model, sim.data)
        bare.append(time.perf_counter() - t0)
    median = {s: 1e3 * float(np.median(samples[s])) for s in STAGES}
    p95 = {s: 1e3 * float(np.percentile(samples[s], 95)) for s in STAGES}
    return TickReport(qp_rate_hz, len(samples["total"]), median, p95, 1e3 * float(np.median(bare)))
