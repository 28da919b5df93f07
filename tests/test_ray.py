"""Evaluation on Ray and training sweeps with Ray Tune (the 'cluster' extra: pip install -e '.[cluster]')."""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest
import yaml

ray = pytest.importorskip("ray", reason="the Ray tests need the 'cluster' extra (pip install -e '.[cluster]')")

from training.backends import LocalBackend, RayBackend  # noqa: E402
from training.evaluate import evaluate  # noqa: E402

# Each episode is a pure function of its seed and kwargs, and with the compiled core it is bit-identical in
# any process: the backends must agree exactly, not to a tolerance.


@pytest.fixture(scope="module")
def local_ray():
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def _episodes_match(a: dict, b: dict) -> None:
    assert [e["seed"] for e in a["episodes_detail"]] == [e["seed"] for e in b["episodes_detail"]]
    for x, y in zip(a["episodes_detail"], b["episodes_detail"]):
        assert x == y


@pytest.mark.slow
def test_ray_backend_equals_the_process_pool_on_the_same_seeds(local_ray):
    kwargs = {"episode_s": 2.0}  # the training effects (randomized): the seed decides each episode
    on_ray = evaluate(None, kwargs, 4, 1000, backend=RayBackend())["baseline"]
    in_pool = evaluate(None, kwargs, 4, 1000, backend=LocalBackend(2))["baseline"]
    _episodes_match(on_ray, in_pool)
    assert on_ray["success_rate"] == in_pool["success_rate"]
    # The episodes differ from each other: a backend that ran one seed four times would not pass.
    assert len({round(e["episode_return"], 6) for e in on_ray["episodes_detail"]}) == 4


def _die_once(job):
    """The first run of each job kills its worker process (as a lost node or the OOM killer would)."""
    marker, value = job
    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return value * 10


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["ray", "local"])
def test_a_worker_that_dies_is_retried_not_counted(backend, tmp_path, request):
    jobs = [(str(tmp_path / f"ran_{k}"), k) for k in range(3)]
    if backend == "ray":
        request.getfixturevalue("local_ray")
        from ray import cloudpickle

        cloudpickle.register_pickle_by_value(sys.modules[__name__])  # a test module is not importable by workers
        runner = RayBackend()
    else:
        runner = LocalBackend(2)
    assert runner.map(_die_once, jobs) == [0, 10, 20]


def test_backend_arguments_are_checked():
    from training.backends import make_backend

    with pytest.raises(ValueError, match="workers"):
        LocalBackend(0)
    with pytest.raises(ValueError, match="cluster"):
        RayBackend(address="auto", num_cpus=2)
    with pytest.raises(ValueError, match="--address is for --backend ray"):
        make_backend("local", address="auto")
    with pytest.raises(ValueError, match="unknown backend"):
        make_backend("dask")


def _tiny_sweep(tmp_path) -> str:
    """Two trials (seeds 0 and 1) of a 128-step training on 0.4 s episodes, each evaluated on 2 episodes."""
    base = yaml.safe_load(open("training/configs/ppo_residual.yaml"))
    base.update(total_timesteps=128, n_envs=1, checkpoint_every_steps=64)
    base["env"]["episode_s"] = 0.4
    base["ppo"].update(n_steps=64, batch_size=64, n_epochs=1)
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    sweep = {"name": "tiny", "base": "base.yaml", "grid": {"seed": [0, 1]},
             "evaluation": {"episodes": 2, "seed": 5000}}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(sweep))
    return str(path)


@pytest.mark.slow
def test_a_sweep_runs_its_trials_and_a_second_invocation_resumes(tmp_path):
    from stable_baselines3 import PPO

    from training.sweep import run_sweep

    config, root = _tiny_sweep(tmp_path), tmp_path / "sweeps"
    first = run_sweep(config, root=root, num_cpus=2, verbose=0)
    assert first.folder == root / "tiny" and first.already_finished == 0
    assert [r["status"] for r in first.rows] == ["finished", "finished"]
    models = {}
    for row in first.rows:
        run = root / "tiny" / "trials" / row["name"]
        assert PPO.load(run / "model.zip").num_timesteps == 128
        assert any((run / "tb").iterdir()) and (run / "evaluation.json").is_file()
        evaluation = json.loads((run / "evaluation.json").read_text())
        assert evaluation["episodes"] == 2 and row["evaluation"]["success_rate"] == evaluation["success_rate"]
        assert [e["seed"] for e in evaluation["episodes_detail"]] == [5000, 5001]
        models[row["name"]] = (run / "model.zip").stat().st_mtime_ns
    assert set(models) == {"seed=0", "seed=1"}
    assert (root / "tiny" / "success_rates.png").is_file() and "seed=1" in (root / "tiny" / "results.md").read_text()

    second = run_sweep(config, root=root, num_cpus=2, verbose=0)
    assert second.already_finished == 2  # restored from Tune's experiment state, not started over
    assert [r["evaluation"] for r in second.rows] == [r["evaluation"] for r in first.rows]
    for name, mtime in models.items():  # no trial trained again
        assert (root / "tiny" / "trials" / name / "model.zip").stat().st_mtime_ns == mtime


def test_a_changed_sweep_of_the_same_name_is_refused(tmp_path):
    from training.sweep import SweepSpec, run_sweep

    config = _tiny_sweep(tmp_path)
    spec = SweepSpec.load(config)
    folder = tmp_path / "sweeps" / "tiny"
    folder.mkdir(parents=True)
    (folder / "sweep.yaml").write_text(yaml.safe_dump({**spec.as_dict(), "trials": [{"seed": 7}]}))
    with pytest.raises(ValueError, match="different sweep"):
        run_sweep(config, root=tmp_path / "sweeps", num_cpus=2)


def test_sweep_specs_are_checked(tmp_path):
    from training.sweep import SweepSpec

    config = _tiny_sweep(tmp_path)
    data = yaml.safe_load(open(config))
    for change, message in (({"grid": {"ppo.nope.x": [1]}}, "not a section"),
                            ({"grid": {"sed": [1]}}, "not a training config key"),
                            ({"trials": [{"seed": 0}]}, "exactly one"),
                            ({"evaluation": {"episodes": 2, "seed": 0}}, "held-out"),
                            ({"grid": {"seed": []}}, "non-empty")):
        bad = tmp_path / "bad.yaml"
        bad.write_text(yaml.safe_dump({**data, **change}))
        with pytest.raises(ValueError, match=message):
            SweepSpec.load(bad)
    twice = {k: v for k, v in data.items() if k != "grid"} | {"trials": [{"seed": 1}, {"seed": 1}]}
    bad.write_text(yaml.safe_dump(twice))
    with pytest.raises(ValueError, match="same trial twice"):
        SweepSpec.load(bad)
    assert [dict(t) for t in SweepSpec.load(config).trials] == [{"seed": 0}, {"seed": 1}]


def test_confidence_intervals():
    from training.statistics import mean_interval, student_t_quantile, wilson_interval

    assert student_t_quantile(0.975, 1) == pytest.approx(12.7062, abs=1e-4)
    assert student_t_quantile(0.975, 10) == pytest.approx(2.2281, abs=1e-4)
    low, high = wilson_interval(10, 10)
    assert high == pytest.approx(1.0) and low == pytest.approx(0.7225, abs=1e-4)  # not the collapsed [1, 1]
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    values = list(np.random.default_rng(0).normal(3.0, 1.0, 20))
    low, high = mean_interval(values)
    assert low < np.mean(values) < high and (high - low) / 2 == pytest.approx(
        2.0930 * np.std(values, ddof=1) / np.sqrt(20), rel=1e-4)
    assert mean_interval([1.0]) is None


@pytest.mark.slow
def test_a_trial_cut_short_continues_from_its_last_checkpoint(tmp_path):
    from stable_baselines3 import PPO

    from training.sweep import SweepSpec, train_or_continue

    spec = SweepSpec.load(_tiny_sweep(tmp_path))
    config = spec.training_config({"seed": 0, "total_timesteps": 64, "checkpoint_every_steps": 32,
                                   "ppo.n_steps": 32, "ppo.batch_size": 32})
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    train_or_continue(run / "config.yaml", run, 64)
    (run / "model.zip").unlink()  # as if interrupted after the 32-step checkpoint
    for late in run.glob("checkpoints/*_64_steps*"):
        late.unlink()
    kept = (run / "checkpoints" / "model_32_steps.zip").stat().st_mtime_ns
    train_or_continue(run / "config.yaml", run, 64)
    assert PPO.load(run / "model.zip").num_timesteps == 64  # 32 from the checkpoint, 32 more: not 64 more
    steps = [s for s, _ in json.loads((run / "training_curve.json").read_text())["rollout/ep_rew_mean"]]
    assert steps == [32, 64]
    assert (run / "checkpoints" / "model_32_steps.zip").stat().st_mtime_ns == kept  # not trained from scratch
    mtime = (run / "model.zip").stat().st_mtime_ns
    train_or_continue(run / "config.yaml", run, 64)  # finished: left as it is
    assert (run / "model.zip").stat().st_mtime_ns == mtime
