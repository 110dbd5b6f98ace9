"""Design sensitivities (reverse-mode autodiff through the integration) against central
finite differences of ``gj.simulate``, an independent path through the same engine."""

import json

import numpy as np
import pytest

import gearjax as gj
from gearjax._cli import main

RTOL = 1e-8  # the FD steps move the response by ~1e-4 relative: resolve it well below
OPTIONS = dict(cutoff_hz=1500.0, rtol=RTOL, atol=RTOL * 1e-6, method="time")
BAND = (420.0, 840.0)
PARAMS = {  # name: central-difference step [unit of the name]
    "pair.profile_error_um": 0.01,
    "pair.profile_error_phase_deg": 0.5,
    "gear.driving.eccentricity_um": 0.05,
    "pair.helix_angle_deg": 0.02,
    "pair.stiffness_per_length_n_per_m2": 1e7,
}


def test_cli_gradient_of_the_band_maximum_matches_finite_differences(capsys):
    """``--reduce max`` over two speeds: the value and gradient are those of the maximising
    speed (non-smooth only where that speed switches), checked against central differences
    of single ``gj.simulate`` runs there."""
    args = ["sensitivity", "yu2017", "--rpm", f"{BAND[0]}:{BAND[1]}:2", "--reduce", "max",
            "--params", ",".join(PARAMS), "--set", "pair.profile_error_phase_deg=40",
            "--cutoff-hz", "1500", "--rtol", str(RTOL), "--method", "time", "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rpm"] == list(BAND) and out["reduce"] == "max"
    system = gj.apply_overrides(gj.load_model("yu2017"), {"pair.profile_error_phase_deg": 40.0})
    per_speed = [gj.simulate(system, rpm=r, **OPTIONS).summary()["dte_rms_m"] for r in BAND]
    rpm = BAND[int(np.argmax(per_speed))]
    assert out["value"] == pytest.approx(max(per_speed), rel=1e-9)
    for name, h in PARAMS.items():
        x = gj.parameter(system, name).get(system)
        up, down = (gj.simulate(gj.override(system, name, x + s), rpm=rpm, **OPTIONS).summary()["dte_rms_m"]
                    for s in (h, -h))
        to_si = gj.parameter(system, name).targets[0][2]
        fd = (up - down) / (2 * h * to_si)
        assert out["gradient"][name] == pytest.approx(fd, rel=1e-4), name
        assert out["gradient_per_unit"][name] == pytest.approx(out["gradient"][name] * to_si, rel=1e-12)
    # signs a designer can check: more runout or more profile error, more DTE
    assert out["gradient"]["gear.driving.eccentricity_um"] > 0
    assert out["gradient"]["pair.profile_error_um"] > 0


def test_bad_input_is_rejected_before_compiling(capsys):
    system = gj.load_model("yu2017")
    for bad, message in ([["pair.teeth"], "whole number of teeth"], [["pair.nope"], "unknown parameter"],
                         [[], "no parameters"],
                         [["pair.helix_angle_deg", "pair.helix_angle_deg"], "given twice"]):
        with pytest.raises(gj.ModelError, match=message):
            gj.sensitivity(system, bad, [420.0])
    with pytest.raises(gj.ModelError, match="response"):
        gj.sensitivity(system, ["pair.helix_angle_deg"], [420.0], response="noise")
    assert main(["sensitivity", "yu2017", "--rpm", "0", "--params", "pair.helix_angle_deg"]) == 2
    assert "valid range: > 0 rpm" in capsys.readouterr().err
    assert main(["sensitivity", "yu2017", "--rpm", "420", "--params", "a,,b"]) == 2
    assert "comma-separated" in capsys.readouterr().err
