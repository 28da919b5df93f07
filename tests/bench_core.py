"""Micro-benchmark (not a test): median time per QP tick of the compiled core's solve against the Python
path it replaces (wrench matrix, joint-limit bounds, MomentumQP.solve, point forces, inverse dynamics),
on the recorded inputs, warm loop. Run: ``python tests/bench_core.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import core_inputs  # noqa: E402
from test_core import PythonReference, make_core  # noqa: E402

from atlas_env.robot import load_robot_model  # noqa: E402


def median_tick_s(solve, ticks, passes: int) -> float:
    times = []
    for _ in range(passes):
        for t in ticks:
            t0 = time.perf_counter()
            solve(t)
            times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(passes: int = 5) -> None:
    robot = load_robot_model()
    for scenario, ticks in core_inputs.load().items():
        reference, core = PythonReference(robot), make_core()
        python_s = median_tick_s(reference.solve, ticks, passes)
        compiled_s = median_tick_s(lambda t: core.solve(**t), ticks, passes)
        parts = [core.solve(**t) for t in ticks]
        stage = {k: 1e6 * float(np.median([getattr(p, k) for p in parts]))
                 for k in ("assembly_s", "solve_s", "inverse_dynamics_s")}
        print(f"{scenario}: compiled {1e6 * compiled_s:.0f} us, python {1e6 * python_s:.0f} us "
              f"({python_s / compiled_s:.1f}x); compiled stages (us): "
              + ", ".join(f"{k[:-2]} {v:.1f}" for k, v in stage.items()))


if __name__ == "__main__":
    main()
