"""The predictive servos of spec/a1.spec (pb_eol_sac_predictive, pb_eol_eih_predictive) in closed loop
against the MuJoCo world; every error is measured from MuJoCo's ground truth (ball and gripper),
never from the controller's own estimates. The 20 s runs that check the targets of the issue are
@slow; the default suite runs a few simulated seconds of each."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from easpec.harness.experiment import RunOptions, run_experiment
from easpec.harness.faults import FaultPlan
from easpec.harness.loader import load_agent_module

#: (RMS, max) error after 2 s of 20 s, default sinusoid (A = 0.1 m, f = 0.1 Hz), metres
TARGETS = {"pb_eol_eih_predictive": (1.0e-3, 2.0e-3), "pb_eol_sac_predictive": (1.5e-3, 3.0e-3)}
BEHAVIOURS = sorted(TARGETS)
DECOY = "decoy:8-12:0.045"  # larger than the ball (0.03 m), riding 9 cm beside it from 8 s to 12 s


@pytest.fixture(scope="module")
def a1():
    return load_agent_module(ROOT / "spec" / "a1.spec")  # alone, with the scripted conveyor (--frequency)


def run(a1, behaviour: str, duration: float, faults=(), **options):
    plan = FaultPlan(list(faults))
    return run_experiment(a1, RunOptions(behaviour, duration_s=duration, **options),
                          faults=plan).metrics


def _radius_estimate(a1, behaviour, duration):
    result = run_experiment(a1, RunOptions(behaviour, duration_s=duration, record=("c_1.r_O",)))
    return result.metrics, result.trace["record/c_1.r_O"]


def test_eih_predictive_tracks_within_a_millimetre_after_two_seconds(a1):
    metrics, radius = _radius_estimate(a1, "pb_eol_eih_predictive", 3.0)
    assert metrics["target_lost_frames"] == 0
    assert metrics["rms_error_m"] < 1.0e-3 and metrics["max_error_m"] < 2.0e-3, metrics
    # the ball's radius, estimated by c_1 from the conveyor's plane (the world's ball: 0.03 m)
    assert abs(float(np.ravel(radius)[-1]) - 0.03) < 0.0015


def test_sac_predictive_tracks_after_two_seconds(a1):
    metrics = run(a1, "pb_eol_sac_predictive", 3.0)
    assert metrics["target_lost_frames"] == 0
    assert metrics["rms_error_m"] < 1.5e-3 and metrics["max_error_m"] < 3.0e-3, metrics


@pytest.mark.slow
@pytest.mark.parametrize("behaviour", BEHAVIOURS)
def test_predictive_targets_over_20_s(a1, behaviour):
    metrics = run(a1, behaviour, 20.0)
    rms, top = TARGETS[behaviour]
    assert metrics["target_lost_frames"] == 0
    assert metrics["rms_error_m"] <= rms and metrics["max_error_m"] <= top, metrics


@pytest.mark.slow
@pytest.mark.parametrize("behaviour", BEHAVIOURS)
@pytest.mark.parametrize("case", ["0.2 Hz", "noise"])
def test_predictive_within_twice_the_targets_when_faster_or_noisy(a1, behaviour, case):
    if case == "0.2 Hz":
        metrics = run(a1, behaviour, 20.0, frequency_hz=0.2)
    else:
        metrics = run(a1, behaviour, 20.0, faults=["noise:20"])
    rms, top = TARGETS[behaviour]
    assert metrics["target_lost_frames"] == 0
    assert metrics["rms_error_m"] <= 2 * rms and metrics["max_error_m"] <= 2 * top, metrics


@pytest.mark.slow
@pytest.mark.parametrize("behaviour", BEHAVIOURS)
def test_a_larger_decoy_does_not_capture_the_predictive_servos(a1, behaviour):
    metrics = run(a1, behaviour, 20.0, faults=[DECOY])
    assert metrics["faults"]["injected"][DECOY] >= 1
    rms, top = TARGETS[behaviour]
    assert metrics["rms_error_m"] <= rms and metrics["max_error_m"] <= top, metrics


@pytest.mark.slow
def test_the_same_decoy_captures_the_proportional_sac_servo(a1):
    """The decoy is a real test of the selection: the largest-blob rule of pb_eol_sac follows it."""
    metrics = run(a1, "pb_eol_sac", 12.0, faults=[DECOY])
    assert metrics["max_error_m"] > 0.05
