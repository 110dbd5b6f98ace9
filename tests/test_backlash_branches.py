"""The harmonic engine's branches of a mesh with backlash against the time engine's sweeps
(docs/theory.md §15.3, §15.5), on the mesh oscillator's hysteresis loop (``test_backlash``:
e = 0.1 x_s, b = 3 x_s, folds near 0.928 and 0.9655 of ``RPM_N``).

Inside the loop three steady states coexist; the response curve solves every one of them at
exactly the test's speeds (``response_curve(..., at=...)``), so that each time-engine result is
compared with the harmonic engine's at its own speed, not with an interpolation. An up-sweep
stays on the lower branch and a down-sweep on the upper one; neither ever lands on the unstable
middle branch.

Settings: 32 harmonics and a smoothing of 0.1 µm, the same law in both engines. Measured at
``RPM_N`` (apart 19 % of the period), the harmonic DTE RMS against the time engine's: with the
default 0.01 µm 6.5e-4 (16 harmonics), 7.5e-4 (32) and 1.2e-4 (64) off — the kinks of the
contact need many harmonics, and the DTE's tail energy (1e-12) does not show it — with 0.1 µm
1.9e-4, 1.1e-5 and 1.6e-7; the time engine's RMS moves by 1e-8 between rtol 1e-5 and 1e-7.
Here (32 harmonics, 0.1 µm): 1.5e-4 on the upper branch inside the loop (apart 29 % of the
period), 6e-5 above the loop, 1e-8 on the lower branch, which keeps contact; the results lie
7.7 % (down-sweep) and 33 % (up-sweep) from the unstable branch's RMS.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from test_backlash import RPM_N, loop_system

import gearjax as gj
from gearjax._response_curve import UnresolvedContactWarning

SMOOTHING = 1e-7  # [m]
HARMONICS = 32
STEP = 0.05
"""The curve's first arclength step: 57 points, without the small spurious folds on the
unstable sheet that 0.02 finds (68 points)."""

SPEEDS = np.array([0.92, 0.95, 0.98]) * RPM_N
"""Below the loop, inside it (two stable branches and the unstable one) and above it [rpm]."""

AGREE = 1e-3
"""The DTE RMS of the time engine against the harmonic engine's on the same branch, relative."""

APART = 0.05
"""The least relative distance of a time-engine result from the unstable branch's DTE RMS."""


@pytest.fixture(scope="module")
def system():
    return loop_system(smoothing=SMOOTHING)


@pytest.fixture(scope="module")
def curve(system):
    """The response curve over the three speeds, every sheet solved at the middle one (the
    first and the last are the curve's own end points); no warning that the contact's kinks
    are unresolved (``test_these_settings_resolve_the_kinks``)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnresolvedContactWarning)
        return gj.response_curve(system, SPEEDS[0], SPEEDS[-1], harmonics=HARMONICS, at=SPEEDS[1:-1],
                                 step=STEP)


def test_these_settings_resolve_the_kinks(curve):
    """The approach steps by at most 0.72 µm between two time samples near a kink (7.2 times
    the smoothing; ``_backlash.RESOLUTION`` is 10), on the upper branch inside the loop."""
    assert curve.resolved and curve.contact_smoothing_m == SMOOTHING
    assert 5 * SMOOTHING < curve.approach_step_m < 8 * SMOOTHING
    assert curve.to_json()["resolved"] is True and curve.resolution_warning() is None


@pytest.fixture(scope="module")
def sweeps(system):
    """The time engine's up- and down-sweeps over the three speeds: DTE RMS [m] per speed."""
    return {direction: np.asarray(gj.sweep(system, SPEEDS, method="time", direction=direction)
                                  .stats["dte_rms_m"]) for direction in ("up", "down")}


def test_the_curve_has_three_steady_states_inside_the_loop_and_one_outside(curve):
    folds = np.sort(curve.folds_rpm)
    assert folds[0] < SPEEDS[1] < folds[-1]
    assert SPEEDS[0] < folds[0] and folds[-1] < SPEEDS[-1]
    for rpm in SPEEDS[[0, -1]]:
        points = curve.at(rpm)
        assert len(points) == 1 and points[0]["stable"], (rpm, points)
    inside = sorted(curve.at(SPEEDS[1]), key=lambda p: p["dte_rms_m"])
    assert [p["stable"] for p in inside] == [True, False, True], inside
    # the lower branch keeps contact, the upper one separates
    assert inside[0]["separation_fraction"] == 0 and inside[2]["separation_fraction"] > 0.2


@pytest.mark.parametrize("direction", ["up", "down"])
def test_time_engine_sweeps_lie_on_the_stable_branches(curve, sweeps, direction):
    """Each time-engine result on the stable harmonic branch nearest it to ``AGREE``, and at
    least ``APART`` from the unstable one; inside the loop the up-sweep on the lower branch,
    the down-sweep on the upper one."""
    for k, (rpm, rms) in enumerate(zip(SPEEDS, sweeps[direction])):
        points = curve.at(rpm)
        stable = [p["dte_rms_m"] for p in points if p["stable"]]
        nearest = min(stable, key=lambda v: abs(v - rms))
        assert rms == pytest.approx(nearest, rel=AGREE), (direction, rpm / RPM_N, rms, stable)
        for unstable in (p["dte_rms_m"] for p in points if not p["stable"]):
            assert abs(rms - unstable) > APART * unstable, (direction, rpm / RPM_N, rms, unstable)
        if k == 1:
            assert nearest == (min(stable) if direction == "up" else max(stable)), (direction, stable)


def test_at_speeds_outside_the_range_are_refused(system):
    with pytest.raises(gj.ModelError, match="at = "):
        gj.response_curve(system, SPEEDS[0], SPEEDS[-1], at=[1.5 * RPM_N])
