"""Run metrics: drift as the change of the error vector, tracking and true ICP errors kept apart."""

import numpy as np
import pytest

from atlas_env.envs.metrics import drift_per_step, icp_errors, localization_error


def test_drift_per_step_of_a_known_drift():
    # the estimate starts 3 cm off to +x and drifts 1 cm per step towards -x over 10 steps: |e| first
    # shrinks then grows, so a difference of norms reports 0 (clipped), the vector change reports 1 cm
    steps = 10
    e = np.zeros((101, 3))
    e[:, 0] = 0.03 - np.linspace(0.0, 0.01 * steps, 101)
    e[:, 2] = np.linspace(0.0, -0.002 * steps, 101)
    h, v = drift_per_step(e, 0, steps)
    assert h == pytest.approx(0.01) and v == pytest.approx(0.002)
    assert max(abs(e[-1, 0]) - abs(e[0, 0]), 0.0) / steps == pytest.approx(0.004)  # the old figure under-reports
    # measured from a later start index: only what happened after it
    assert drift_per_step(e, 50, steps)[0] == pytest.approx(0.005)
    with pytest.raises(ValueError, match="steps"):
        drift_per_step(e, 0, 0)
    with pytest.raises(ValueError, match="start_index"):
        drift_per_step(e, 101, 1)


def test_tracking_and_true_icp_errors_separate_drift_from_tracking():
    n = 50
    drift = np.column_stack([np.linspace(0.0, 0.5, n), np.zeros(n)])  # the estimator's frame slides 0.5 m
    icp_des = np.column_stack([np.linspace(0.0, 2.0, n), np.zeros(n)])
    icp_est = icp_des + [0.0, 0.01]  # the controller tracks its plan to 1 cm in its own frame
    icp_true = icp_est - drift  # the truth is where the estimate is, minus the estimator's error
    tracking, true_err = icp_errors(icp_est, icp_des, icp_true, drift)
    np.testing.assert_allclose(tracking, 0.01)
    np.testing.assert_allclose(true_err, 0.01)
    naive = np.linalg.norm(icp_true - icp_des, axis=1)  # the old mixed figure: mostly the drift
    assert naive[-1] > 0.49
    e = localization_error(np.c_[icp_est, np.ones(n)], np.c_[icp_true, np.ones(n)])
    np.testing.assert_allclose(e[:, :2], drift)
