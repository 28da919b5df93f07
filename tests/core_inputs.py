"""Recorded inputs of the QP tick (the compiled core's seam) from a real standing and walking run.

Each record holds what ``WholeBodyCore.solve`` takes, captured inside the Python controller's QP tick:
the state, the stacked motion tasks, the centroidal terms, the contact points and feet. The equivalence
tests replay them in order through the Python reference and the compiled core. Regenerate only when the
seam changes: ``python tests/core_inputs.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

PATH = Path(__file__).resolve().parent / "data" / "core_qp_inputs.npz"
# (scenario, first QP tick kept, number of consecutive QP ticks kept)
WINDOWS = {"stand": (0, 60), "walk": (150, 120)}
FIELDS = ("q", "v", "centroidal_map", "centroidal_drift", "contact_points", "com", "in_contact",
          "foot_jacobians", "foot_positions", "task_jacobian", "task_target", "task_weight")


def record(scenario: str) -> dict[str, np.ndarray]:
    """The QP inputs of one run's window, stacked (tasks concatenated over ticks with ``task_rows``)."""
    from atlas_env.controller.controller import ControllerConfig
    from atlas_env.controller.whole_body import WholeBodyQP
    from atlas_env.envs.standing import run_standing
    from atlas_env.envs.walk import run_walking

    first, count = WINDOWS[scenario]
    records: list[dict[str, np.ndarray]] = []
    original_solve = WholeBodyQP.solve

    def solve(qp, q, v, task_jacobian, task_target, task_weight, centroidal_map, centroidal_drift, contact_points,
              com, in_contact, foot_jacobians, foot_positions):
        records.append(dict(q=q.copy(), v=v.copy(), task_jacobian=task_jacobian.copy(),
                            task_target=task_target.copy(), task_weight=task_weight.copy(),
                            centroidal_map=centroidal_map.copy(), centroidal_drift=centroidal_drift.copy(),
                            contact_points=contact_points.copy(), com=com.copy(), in_contact=np.array(in_contact),
                            foot_jacobians=np.stack(foot_jacobians), foot_positions=np.stack(foot_positions)))
        return original_solve(qp, q, v, task_jacobian, task_target, task_weight, centroidal_map, centroidal_drift,
                              contact_points, com, in_contact, foot_jacobians, foot_positions)

    WholeBodyQP.solve = solve
    config = ControllerConfig(core="python")  # the reference core: its inputs are the ones recorded
    try:
        if scenario == "stand":
            run_standing(seconds=(first + count) / 250.0 + 0.01, effects="default", seed=1, config=config)
        else:
            run_walking(speed_mps=0.4, steps=4, effects="none", seed=0, config=config)
    finally:
        WholeBodyQP.solve = original_solve
    kept = records[first:first + count]
    if len(kept) != count:
        raise RuntimeError(f"{scenario}: {len(records)} QP ticks, fewer than the window needs")
    out = {f: np.stack([r[f] for r in kept]) for f in FIELDS if not f.startswith("task_")}
    for f in ("task_jacobian", "task_target", "task_weight"):
        out[f] = np.concatenate([r[f] for r in kept])
    out["task_rows"] = np.array([len(r["task_target"]) for r in kept])
    return out


def load() -> dict[str, list[dict[str, np.ndarray]]]:
    """scenario -> the list of its ticks' solve arguments, in order."""
    data = np.load(PATH)
    runs = {}
    for scenario in WINDOWS:
        rows = data[f"{scenario}/task_rows"]
        ends = np.cumsum(rows)
        ticks = []
        for i, (start, end) in enumerate(zip(ends - rows, ends)):
            tick = {f: data[f"{scenario}/{f}"][i] for f in FIELDS if not f.startswith("task_")}
            tick["in_contact"] = tuple(bool(x) for x in tick["in_contact"])
            for f in ("task_jacobian", "task_target", "task_weight"):
                tick[f] = data[f"{scenario}/{f}"][start:end]
            ticks.append(tick)
        runs[scenario] = ticks
    return runs


if __name__ == "__main__":
    PATH.parent.mkdir(exist_ok=True)
    arrays = {f"{s}/{k}": v for s in WINDOWS for k, v in record(s).items()}
    np.savez_compressed(PATH, **arrays)
    print(f"{PATH.name}: {PATH.stat().st_size / 1e6:.2f} MB, "
          + ", ".join(f"{s}: {len(arrays[f'{s}/task_rows'])} ticks" for s in WINDOWS))
