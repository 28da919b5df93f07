"""The step-adjustment trigger: fires on a disturbance, not on the tracking error effects leave."""

import math

import numpy as np
import pytest

from atlas_env.controller.step_adjustment import StepAdjustmentConfig, StepAdjustmentTrigger

OMEGA0 = 3.3  # 1/s, Atlas walking (com height ~0.9 m)
DT = 0.004  # QP period


def _swing(trigger, swing_index, errors, t0=0.0, duration_s=0.6):
    """Feed one swing's errors (one per QP tick); the ticks at which it fired."""
    fired = []
    for k, e in enumerate(errors):
        t = t0 + k * DT
        if trigger.update(swing_index, t, e, max(duration_s - k * DT, 0.0), OMEGA0):
            fired.append(k)
    return fired


def test_steady_tracking_error_within_the_ankles_authority_never_fires():
    """2.5 cm of ICP error for the whole swing (what encoders or stiction leave): the open-loop prediction
    is 7x that at the swing's start, but the CMP in the foot removes it; the unfiltered 4 cm rule fired."""
    trigger = StepAdjustmentTrigger()
    errors = [(0.025, 0.0)] * 150
    assert _swing(trigger, 0, errors) == []
    growth = math.exp(OMEGA0 * 0.6)
    assert growth * 0.025 > 0.04  # what the old trigger compared with its threshold


def test_noise_spikes_are_filtered():
    rng = np.random.default_rng(0)
    trigger = StepAdjustmentTrigger()
    errors = [tuple(0.01 * rng.normal(size=2)) for _ in range(150)]
    errors[40] = (0.08, 0.0)  # one-tick spike (a contact impact, a bad sample)
    assert _swing(trigger, 0, errors) == []


def test_a_push_fires_once_and_soon():
    """An ICP jump of 10 cm at mid-swing (a ~580 N x 0.1 s push on 175 kg) fires within a few QP ticks."""
    trigger = StepAdjustmentTrigger()
    errors = [(0.005, 0.0)] * 75 + [(0.005, 0.10)] * 75
    fired = _swing(trigger, 0, errors)
    assert len(fired) == 1 and 75 <= fired[0] <= 80


def test_hysteresis_recovery_continues_until_the_release_level():
    trigger = StepAdjustmentTrigger()
    # 5 cm of excess at the swing's start fires; the recovery goes on
    big = [(0.0, 0.12)] * 150
    assert len(_swing(trigger, 0, big)) == 1 and trigger.recovering
    # while recovering, a swing whose excess is below the threshold but above the release level
    # (3.1 cm of error: 3.7 cm of excess at the swing's start) is adjusted too: a large push takes
    # several adjusted steps to absorb
    moderate = [(0.031, 0.0)] * 150
    fresh = StepAdjustmentTrigger()
    assert _swing(fresh, 0, moderate) == []  # the same error does not start a recovery
    assert len(_swing(trigger, 1, moderate, t0=1.0)) == 1
    # once the error has decayed below the release level the recovery ends ...
    assert _swing(trigger, 2, [(0.0, 0.0)] * 150, t0=2.0) == [] and not trigger.recovering
    # ... and the moderate error no longer fires
    assert _swing(trigger, 3, moderate, t0=3.0) == []


def test_threshold_inf_never_fires_and_bad_input_is_refused():
    trigger = StepAdjustmentTrigger(StepAdjustmentConfig(threshold_m=np.inf))
    assert _swing(trigger, 0, [(0.0, 0.3)] * 150) == []
    with pytest.raises(ValueError, match="icp_error_xy"):
        StepAdjustmentTrigger().update(0, 0.0, (np.nan, 0.0), 0.3, OMEGA0)
    with pytest.raises(ValueError, match="remaining_s"):
        StepAdjustmentTrigger().update(0, 0.0, (0.0, 0.0), -0.1, OMEGA0)
    with pytest.raises(ValueError, match="omega0"):
        StepAdjustmentTrigger().update(0, 0.0, (0.0, 0.0), 0.1, 0.0)
    with pytest.raises(ValueError, match="release_fraction"):
        StepAdjustmentConfig(release_fraction=1.5)
    with pytest.raises(ValueError, match="cmp_authority_m"):
        StepAdjustmentConfig(cmp_authority_m=-0.01)
