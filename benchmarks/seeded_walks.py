"""Twenty seeded walks per condition, each in a fresh process (``run_walking(speed_mps, steps=20, effects=...,
seed=...)``, what ``atlas-env walk --effects E --seed N --steps 20 --json F`` prints; the CLI refuses speeds
outside the velocity env's command range, such as 0.6 m/s), then the table row.

    nice -n 5 python benchmarks/seeded_walks.py --effects all --speed 0.4 --seeds 20 --workers 2 --out DIR

Each seed's JSON is kept in ``DIR`` (a re-run reuses it); the row gives falls, the step adjustments'
distribution, estimator drift (mean with a 95 % t-interval, and worst) and the mean ICP tracking RMS.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path

import numpy as np
from scipy import stats


def walk(effects: str, speed_mps: float, steps: int, out: Path, seed: int) -> dict:
    path = out / f"walk_{effects.replace(',', '+')}_{speed_mps:g}_{steps}_seed{seed}.json"
    if not path.exists():
        from atlas_env.envs.walk import run_walking

        metrics = run_walking(speed_mps=speed_mps, steps=steps, effects=effects, seed=seed).metrics()
        path.write_text(json.dumps(metrics, default=float))
    return json.loads(path.read_text())


def mean_interval(x: np.ndarray) -> tuple[float, float]:
    """The mean and the half-width of its 95 % t-interval."""
    half = stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)) if len(x) > 1 else float("nan")
    return float(x.mean()), float(half)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--effects", required=True)
    p.add_argument("--speed", type=float, default=0.4)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--seeds", type=int, default=20, help="seeds 0 to N-1")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(a.workers, max_tasks_per_child=1) as pool:  # a fresh process a walk
        runs = list(pool.map(partial(walk, a.effects, a.speed, a.steps, a.out), range(a.seeds)))
    fell = [s for s, r in enumerate(runs) if r["fell"]]
    adjust = np.array([r["step_adjustments"] for r in runs], dtype=float)
    h = np.array([r["estimator_drift_horizontal_m_per_step"] for r in runs]) * 100
    v = np.array([r["estimator_drift_vertical_m_per_step"] for r in runs]) * 100
    icp = np.array([r["icp_tracking_error_rms_m"] for r in runs]) * 100
    (hm, hi), (vm, vi) = mean_interval(h), mean_interval(v)
    print(f"{a.effects}, {a.speed:g} m/s, {a.steps} steps, seeds 0-{a.seeds - 1}: falls {len(fell)} / {a.seeds} "
          f"(seeds {fell}); step adjustments per walk mean {adjust.mean():.2f} (counts {adjust.astype(int).tolist()}); "
          f"drift cm/step horizontal {hm:.2f} +-{hi:.2f}, worst {h.max():.2f}; vertical {vm:.3f} +-{vi:.3f}, "
          f"worst {v.max():.3f}; ICP tracking RMS mean {icp.mean():.2f} cm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
