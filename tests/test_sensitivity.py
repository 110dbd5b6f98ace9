"""Design sensitivities (reverse-mode autodiff through the integration) against central
finite differences of ``gj.simulate``, an independent path through the same engine."""

import json

import numpy as np
import pytest

import gearjax as gj
from gearjax._cli import main

RTOL = 1e-8  # the FD steps move the response by ~1e-4 relative: resolve it well below
OPTIONS = dict(cutoff_hz=1500.0, rtol=RTOL, atol=RTOL * 1e-6)
PARAMS = {  # name: central-difference step [unit of the name]
    "pair.profile_error_um": 0.01,
    "pair.profile_error_phase_deg": 0.5,
    "gear.driving.eccentricity_um": 0.05,
    "pair.helix_angle_deg": 0.02,
    "pair.stiffness_per_length_n_per_m2": 1e7,
}


def test_cli_gradient_matches_finite_differences(capsys):
    args = ["sensitivity", "yu2017", "--rpm", "420", "--params", ",".join(PARAMS), "--set",
            "pair.profile_error_phase_deg=40", "--cutoff-hz", "1500", "--rtol", str(RTOL), "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    system = gj.apply_overrides(gj.load_model("yu2017"), {"pair.profile_error_phase_deg": 40.0})
    base = gj.simulate(system, **OPTIONS).summary()["dte_rms_m"]
    assert out["value"] == pytest.approx(base, rel=1e-10)
    for name, h in PARAMS.items():
        x = gj.parameter(system, name).get(system)
        up, down = (gj.simulate(gj.override(system, name, x + s), **OPTIONS).summary()["dte_rms_m"]
                    for s in (h, -h))
        to_si = gj.parameter(system, name).targets[0][2]
        fd = (up - down) / (2 * h * to_si)
        assert out["gradient"][name] == pytest.approx(fd, rel=1e-4), name
        assert out["gradient_per_unit"][name] == pytest.approx(out["gradient"][name] * to_si, rel=1e-12)
    # signs a designer can check: more runout or more profile error, more DTE
    assert out["gradient"]["gear.driving.eccentricity_um"] > 0
    assert out["gradient"]["pair.profile_error_um"] > 0


def test_max_over_a_band_takes_the_maximising_speed_and_bad_input(capsys):
    system = gj.load_model("yu2017")
    names = ["gear.driving.eccentricity_um"]
    band = [420.0, 840.0]
    per_speed = gj.sweep(system, band, cutoff_hz=1500.0).stats["dte_rms_m"]
    peak = gj.sensitivity(system, names, band, reduce="max", cutoff_hz=1500.0)
    at_top = gj.sensitivity(system, names, [band[int(np.argmax(per_speed))]], cutoff_hz=1500.0)
    # max over speeds: the value and gradient of the maximising speed (non-smooth where it
    # switches); separately compiled solves agree to ~1e-7 at rtol 1e-5
    assert peak.value == pytest.approx(float(np.max(per_speed)), rel=1e-6)
    assert peak.value == pytest.approx(at_top.value, rel=1e-6)
    assert peak.gradient[names[0]] == pytest.approx(at_top.gradient[names[0]], rel=1e-6)
    for bad, message in ([["pair.teeth"], "whole number of teeth"], [["pair.nope"], "unknown parameter"],
                         [[], "no parameters"]):
        with pytest.raises(gj.ModelError, match=message):
            gj.sensitivity(system, bad, [420.0])
    assert main(["sensitivity", "yu2017", "--rpm", "0", "--params", names[0]]) == 2
    assert "valid range: > 0 rpm" in capsys.readouterr().err
