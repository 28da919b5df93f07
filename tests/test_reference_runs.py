"""Behaviour is pinned: the controller's torques on two recorded runs match the recordings.

The recordings were made before the refactor of the controller's data flow; a change that means to keep
behaviour must keep these within 1e-9 of the run's largest torque. Regenerate them (``python
tests/reference_runs.py``) only for an intended change of behaviour, and say so in the commit.
"""

import numpy as np
import pytest

from reference_runs import SCENARIOS, path, record

RELATIVE_TOLERANCE = 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_torques_match_the_recording(scenario):
    expected = np.load(path(scenario))["torques"]
    actual = record(scenario)
    assert actual.shape == expected.shape, "the run took a different number of ticks"
    scale = np.abs(expected).max()
    worst = np.abs(actual - expected).max() / scale
    assert worst <= RELATIVE_TOLERANCE, f"{scenario}: torques differ by {worst:.2e} of the largest torque"
