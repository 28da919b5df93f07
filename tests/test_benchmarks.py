"""Smoke tests of the benchmarks (the figures themselves come from `atlas-env bench`, not from tests)."""

from __future__ import annotations

import json

from atlas_env import benchmark as b
from atlas_env.cli import main


def test_tick_benchmark_json(tmp_path):
    out = tmp_path / "tick.json"
    assert main(["bench", "--seconds", "0.3", "--qp-rate-hz", "1000", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["tick_total_median_ms"] == data["compiled_1000"]["tick_total_median_ms"] > 0
    assert data["python_tick_total_median_ms"] == data["python_1000"]["tick_total_median_ms"] > 0
    rounds = data["compiled_over_python_rounds"]
    assert len(rounds) == 5 and all(r > 0 for r in rounds) and data["compiled_over_python"] == sorted(rounds)[2]
    for core in ("compiled", "python"):
        total = data[f"{core}_1000"]["tick_total_median_ms"]
        for stage in b.STAGES:
            # Each stage is timed inside the tick's total, tick by tick, so its median cannot exceed the total's.
            assert 0 <= data[f"{core}_1000"][f"tick_{stage}_median_ms"] <= total


def test_realtime_benchmark_runs():
    report = b.realtime_benchmark(250.0, steps=1)
    assert not report.fell
    assert report.realtime_factor > 0 and report.bare_mujoco_realtime_factor > report.realtime_factor
    assert "real time" in report.line()
    parts = (report.mujoco_us, report.readings_us, report.controller_every_tick_us, report.qp_tick_python_us,
             report.qp_solver_us)
    assert all(p > 0 for p in parts)
    loop = b.loop_realtime_factor(250.0, steps=1)
    assert not loop.fell and 0 < loop.realtime_factor < loop.mujoco_only_realtime_factor and 0 < loop.ratio < 1
    assert 0.8 < loop.loop_qp_tick_share < 1  # the loop ran the QP ticks but the events
    from_python = b.loop_realtime_factor(250.0, steps=1, qp_ticks_in_loop=False)
    assert from_python.loop_qp_tick_share == 0 and from_python.walking_core_share == loop.walking_core_share


def test_env_throughput_benchmark_runs():
    report = b.env_throughput_benchmark(env_steps=3)
    assert report.env_steps == 3 and report.policy_dt_s == 0.04
    assert report.env_steps_per_s > 0
    assert 0 < report.mujoco_share < 1  # the physics loop's own mj_step time, within the env's wall time
    assert "env steps/s" in report.line() and "mj_step" in report.line()


def test_largest_push_bisection():
    assert b.largest_push(lambda f: f <= 300.0, high_n=1000.0, tolerance_n=10.0) == pytest_approx(300.0, 10.0)
    assert b.largest_push(lambda f: False) != b.largest_push(lambda f: False)  # nan: never survives


def pytest_approx(value, tol):
    import pytest

    return pytest.approx(value, abs=tol)
