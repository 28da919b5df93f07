"""Behaviour is pinned: the controller's torques on two recorded runs match the recordings.

A change that means to keep behaviour must keep these within 1e-9 of the run's largest torque. Regenerate
them (``python tests/reference_runs.py``) only for an intended change of behaviour, and say so in the commit.

The recordings are the compiled core's. The Python reference core computes the same tick to about 1e-13
(tests/test_core.py) and so the same stand to 1e-9; the walk amplifies rounding at contact events (a
touchdown detected one tick apart), and the Python core's proxsuite module (AVX-512) rounds differently with
its buffers' alignment from one process to the next, so its walk is compared tick by tick, not closed loop.

The recordings hold for the exact MuJoCo, Pinocchio and proxsuite releases that ``pyproject.toml`` pins: another
MuJoCo release computes the same contact forces differently in the last bits, and the walk grows that.
"""

from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

from reference_runs import SCENARIOS, path, record

RELATIVE_TOLERANCE = 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("scenario, core", [("walk", "compiled"), ("stand", "compiled"), ("stand", "python")])
def test_torques_match_the_recording(scenario, core):
    expected = np.load(path(scenario))["torques"]
    actual = record(scenario, core)
    assert actual.shape == expected.shape, "the run took a different number of ticks"
    scale = np.abs(expected).max()
    worst = np.abs(actual - expected).max() / scale
    assert worst <= RELATIVE_TOLERANCE, (f"{scenario}: torques differ by {worst:.2e} of the largest torque "
                                         f"(MuJoCo {version('mujoco')})")


def _exact_pins() -> dict[str, str]:
    """The ``name==version`` run-time dependencies of ``pyproject.toml`` (the repository's, not an install's)."""
    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    pins = (dependency.split("==") for dependency in project["dependencies"] if "==" in dependency)
    return {name.strip(): release.strip() for name, release in pins}


def test_the_pinned_releases_the_recordings_hold_for_are_installed():
    pins = _exact_pins()
    assert {"mujoco", "pin", "proxsuite"} <= pins.keys(), f"pyproject.toml pins {pins}"
    installed = {name: version(name) for name in pins}
    assert installed == pins, f"installed {installed}, pyproject.toml pins {pins}: install the pins"
