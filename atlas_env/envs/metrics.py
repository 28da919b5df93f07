"""Run metrics that keep apart what the controller controls and what it cannot know.

The controller plans and tracks in its estimator's frame. Its estimate of where the pelvis is drifts from
the truth (slip, sensor biases): the plan then lives in a frame that has moved. Two errors follow, and no
figure here mixes them:

* **ICP tracking** (``icp_tracking_error_rms_m``): the estimated ICP against the plan, both in the
  controller's frame. This is what the controller (and a residual policy on it) can act on.
* **Localization** (``localization_error_m``, ``estimator_drift_*_m_per_step``): the estimate against the
  truth. No controller can see it from its own sensors.
* ``true_icp_error_rms_m``: the true ICP against the plan moved into the true frame by the estimator's
  position error: what a motion-capture observer would call the tracking error.

The drift per step is the norm of the change of the error vector over the walk divided by the steps,
``|e_end - e_start| / steps`` (not a difference of norms, which can cancel and was clipped at zero).
"""

from __future__ import annotations

import numpy as np


def rms(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else float("nan")


def localization_error(pelvis_est: np.ndarray, pelvis_true: np.ndarray) -> np.ndarray:
    """(n, 3) estimated minus true pelvis position, world frame."""
    est, true = np.asarray(pelvis_est, dtype=float), np.asarray(pelvis_true, dtype=float)
    if est.shape != true.shape or est.ndim != 2 or est.shape[1] != 3:
        raise ValueError(f"pelvis positions must be two (n, 3) arrays, got {est.shape} and {true.shape}")
    return est - true


def drift_per_step(error: np.ndarray, start_index: int, steps: int) -> tuple[float, float]:
    """Horizontal ``|e_xy[-1] - e_xy[start]| / steps`` and vertical ``|e_z[-1] - e_z[start]| / steps``."""
    error = np.asarray(error, dtype=float)
    if error.ndim != 2 or error.shape[1] != 3 or len(error) == 0:
        raise ValueError(f"error must be an (n, 3) array with n >= 1, got shape {error.shape}")
    if not (0 <= start_index < len(error)):
        raise ValueError(f"start_index must be in [0, {len(error)}), got {start_index}")
    if not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    change = error[-1] - error[start_index]
    return float(np.hypot(change[0], change[1]) / steps), float(abs(change[2]) / steps)


def icp_errors(icp_est: np.ndarray, icp_des: np.ndarray, icp_true: np.ndarray,
               localization_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample tracking error ``|icp_est - icp_des|`` (controller frame) and true error
    ``|icp_true - (icp_des - e_xy)|`` (the plan moved into the true frame by the localization error)."""
    icp_est, icp_des, icp_true, e_xy = (np.asarray(a, dtype=float).reshape(-1, 2)
                                        for a in (icp_est, icp_des, icp_true, localization_xy))
    if not (len(icp_est) == len(icp_des) == len(icp_true) == len(e_xy)):
        raise ValueError("icp_est, icp_des, icp_true and localization_xy must have the same length")
    return (np.linalg.norm(icp_est - icp_des, axis=1), np.linalg.norm(icp_true - (icp_des - e_xy), axis=1))
