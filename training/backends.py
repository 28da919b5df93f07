"""Where evaluation episodes run: a local process pool (the default) or Ray tasks (the ``cluster`` extra).

A backend maps a picklable function over picklable jobs and returns the results in the jobs' order. Each
job must be a pure function of its arguments (an episode builds its env inside the worker from its seed
and kwargs), so a job lost with its worker is simply run again: a dead worker is retried, never counted
as a result.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context

BACKEND_NAMES = ("local", "ray")
MAX_RETRIES = 3  # runs of a job whose worker died, beyond the first


def machine_cores() -> int:
    """The cores this process may use (the CPU affinity mask, which containers and taskset narrow)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


class Progress:
    """``label: done / total, elapsed`` as plain lines on stdout when stdout is not a terminal (a cluster
    job's log), rewritten in place on a terminal."""

    def __init__(self, label: str, total: int, stream=None):
        self.label, self.total = label, total
        self.stream = stream if stream is not None else sys.stdout
        self.start = time.perf_counter()
        self.tty = self.stream.isatty()

    def __call__(self, done: int) -> None:
        line = f"{self.label}: {done}/{self.total} episodes, {time.perf_counter() - self.start:.1f} s elapsed"
        if self.tty:
            print(f"\r{line}", end="\n" if done == self.total else "", file=self.stream, flush=True)
        else:
            print(line, file=self.stream, flush=True)


@dataclass(frozen=True)
class LocalBackend:
    """A process pool of ``workers`` processes (spawned, so that a worker never inherits a parent's
    solver or thread state); ``workers=1`` runs the jobs in this process."""

    workers: int

    def __post_init__(self):
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise ValueError(f"workers must be an integer >= 1, got {self.workers!r}")

    def map(self, fn: Callable, jobs: Sequence, progress: Callable[[int], None] | None = None) -> list:
        if self.workers == 1:
            results = []
            for job in jobs:
                results.append(fn(job))
                if progress is not None:
                    progress(len(results))
            return results
        results: dict[int, object] = {}
        runs = dict.fromkeys(range(len(jobs)), 0)
        while len(results) < len(jobs):
            pending = [i for i in range(len(jobs)) if i not in results]
            try:
                with ProcessPoolExecutor(max_workers=min(self.workers, len(pending)),
                                         mp_context=get_context("spawn")) as pool:
                    futures = {pool.submit(fn, jobs[i]): i for i in pending}
                    for i in pending:
                        runs[i] += 1
                    while futures:
                        done, _ = wait(futures, return_when=FIRST_COMPLETED)
                        for future in done:
                            results[futures.pop(future)] = future.result()
                            if progress is not None:
                                progress(len(results))
            except BrokenProcessPool as err:
                # A worker died (killed, out of memory): the pool is lost; run what is unfinished on a new one.
                lost = [i for i in range(len(jobs)) if i not in results]
                over = [i for i in lost if runs[i] > MAX_RETRIES]
                if over:
                    raise RuntimeError(f"jobs {over} lost their worker {MAX_RETRIES + 1} times") from err
        return [results[i] for i in range(len(jobs))]


@dataclass(frozen=True)
class RayBackend:
    """Jobs as Ray tasks of one CPU each. ``address=None`` starts a local Ray with ``num_cpus`` CPUs
    (default: this machine's cores), even if a cluster runs on this node, and shuts it down after; ``"auto"`` or a head's ``host:port`` joins a
    running cluster. A Ray already initialized in this process (a test, a Tune trial) is used as it is."""

    address: str | None = None
    num_cpus: int | None = None

    def __post_init__(self):
        if self.address is not None and self.num_cpus is not None:
            raise ValueError("workers (num_cpus) are for a local Ray; a cluster's CPUs are its nodes' (ray start --num-cpus)")
        if self.num_cpus is not None and not (isinstance(self.num_cpus, int) and self.num_cpus >= 1):
            raise ValueError(f"num_cpus must be an integer >= 1, got {self.num_cpus!r}")

    def map(self, fn: Callable, jobs: Sequence, progress: Callable[[int], None] | None = None) -> list:
        ray = import_ray()
        started = not ray.is_initialized()
        if started:
            if self.address is None:
                ray.init(address="local", num_cpus=self.num_cpus or machine_cores(), include_dashboard=False,
                         log_to_driver=False)
            else:
                ray.init(address=self.address, log_to_driver=False)
        try:
            # max_retries re-runs a task whose worker process died (a system failure); an exception raised
            # by the episode itself is not retried (retry_exceptions=False): it is a bug, and it is raised.
            task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(fn)
            refs = [task.remote(job) for job in jobs]
            index = {ref: i for i, ref in enumerate(refs)}
            results: dict[int, object] = {}
            waiting = list(refs)
            while waiting:
                done, waiting = ray.wait(waiting, num_returns=1)
                for ref in done:
                    results[index[ref]] = ray.get(ref)
                    if progress is not None:
                        progress(len(results))
            return [results[i] for i in range(len(jobs))]
        finally:
            if started:
                ray.shutdown()


def import_ray():
    try:
        import ray
    except ImportError as err:
        raise ImportError(f"Ray is not installed ({err}): it comes with the 'cluster' extra, "
                          "pip install -e '.[cluster]'") from err
    return ray


def make_backend(name: str, workers: int | None = None, address: str | None = None):
    """The backend a command line names: ``local`` (``workers`` processes, default the machine's cores) or
    ``ray`` (``address`` as in :class:`RayBackend`; ``workers`` sets a local Ray's CPUs)."""
    if name == "local":
        if address is not None:
            raise ValueError("--address is for --backend ray")
        return LocalBackend(workers if workers is not None else machine_cores())
    if name == "ray":
        return RayBackend(address=address, num_cpus=workers)
    raise ValueError(f"unknown backend {name!r}; choose from {', '.join(BACKEND_NAMES)}")


@dataclass(frozen=True)
class RaySpeedup:
    episodes: int
    episode_s: float
    seconds: dict  # Ray CPUs -> wall seconds for the episodes (after each worker's start-up)
    cpu_seconds: dict  # Ray CPUs -> CPU seconds the episodes' processes got, summed

    @property
    def speedup(self) -> float:
        """Wall time on the fewest CPUs over wall time on the most."""
        return self.seconds[min(self.seconds)] / self.seconds[max(self.seconds)]

    def lines(self) -> list[str]:
        one = self.seconds[min(self.seconds)]
        # CPU seconds over wall seconds: the cores the episodes actually had, which other jobs on a shared
        # machine take from.
        return [f"{self.episodes} episodes of {self.episode_s:g} s on a local Ray with {n} CPU{'s' * (n > 1)}: "
                f"{t:6.1f} s wall, {self.cpu_seconds[n]:6.1f} s CPU ({self.cpu_seconds[n] / t:.2f} cores busy), "
                f"speed-up {one / t:.2f}x" for n, t in sorted(self.seconds.items())]


def timed_episode(job):
    """An episode and the CPU seconds its process spent on it."""
    from .evaluate import run_episode

    start = time.process_time()
    result = run_episode(job)
    return result, time.process_time() - start


def ray_speedup_benchmark(episodes: int = 40, episode_s: float = 3.0, cpus: tuple[int, ...] = (1, 2),
                          seed: int = 1000, env_kwargs: dict | None = None) -> RaySpeedup:
    """Wall time of the same seeded controller-only episodes (training effects) on a local Ray with each
    number of CPUs. Each Ray worker's start-up (imports, model loading) is paid before the clock starts by
    one short episode per CPU, as a long evaluation amortizes it."""
    from .evaluate import DEFAULT_ENV_ID, EpisodeJob, run_episode

    ray = import_ray()
    if ray.is_initialized():
        raise RuntimeError("the Ray benchmark starts its own local Ray; this process already has one")
    kwargs = {**(env_kwargs or {}), "episode_s": episode_s}
    jobs = [EpisodeJob(DEFAULT_ENV_ID, kwargs, seed + k) for k in range(episodes)]
    seconds, cpu_seconds, outcomes = {}, {}, {}
    for n in cpus:
        ray.init(address="local", num_cpus=n, include_dashboard=False, log_to_driver=False)
        try:
            warm = ray.remote(num_cpus=1)(run_episode)
            ray.get([warm.remote(EpisodeJob(DEFAULT_ENV_ID, {"episode_s": 0.2}, seed)) for _ in range(n)])
            start = time.perf_counter()
            timed = RayBackend().map(timed_episode, jobs)
            seconds[n] = time.perf_counter() - start
            cpu_seconds[n] = sum(t for _, t in timed)
            outcomes[n] = [(r.fell, r.steps_taken) for r, _ in timed]
        finally:
            ray.shutdown()
    if len({tuple(o) for o in outcomes.values()}) != 1:
        raise RuntimeError(f"episode outcomes differ between CPU counts: {outcomes}")
    return RaySpeedup(episodes, episode_s, seconds, cpu_seconds)
