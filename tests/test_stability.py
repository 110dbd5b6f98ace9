"""The harmonic-balance method through the command line (simulate, sweep, --method,
--harmonics) and the parametric-stability map (gearjax.stability, `gearjax stability`).

Each harmonic shape compiles in about ten seconds: the runs are module-scoped and shared.
"""

import contextlib
import io
import json

import numpy as np
import pytest

import gearjax as gj
from gearjax._cli import main
from gearjax._harmonic import UNSTABLE

RPM = "1000"


def cli(*argv):
    """(status, stdout, stderr) of one in-process command."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def cli_json(*argv):
    code, out, err = cli(*argv, "--json")
    assert code == 0, err
    assert out.count("\n") == 1
    return json.loads(out)


@pytest.fixture(scope="module")
def simulated():
    return {method: cli_json("simulate", "yu2017", "--rpm", RPM, "--method", method)
            for method in ("harmonic", "time")}


@pytest.fixture(scope="module")
def stability_json():
    return cli_json("stability", "yu2017", "--rpm", "300:3000:4")


def test_simulate_harmonic_matches_time(simulated):
    harmonic, time = simulated["harmonic"], simulated["time"]
    assert harmonic["method"] == "harmonic" and time["method"] == "time"
    assert harmonic["residual"] <= 1e-10 and harmonic["harmonics"] >= 1
    assert 0 < harmonic["floquet_max"] < 1
    assert time["residual"] is None and time["floquet_max"] is None
    assert set(time) <= set(harmonic)  # every key of the time engine's output stays
    assert harmonic["dte_rms_m"] == pytest.approx(time["dte_rms_m"], rel=1e-4)


def test_sweep_harmonic_carries_per_speed_measures():
    data = cli_json("sweep", "yu2017", "--rpm", "500:1500:3", "--method", "harmonic")
    assert data["method"] == "harmonic" and len(data["rpm"]) == 3
    for key in ("floquet_max", "residual", "harmonics", "dte_rms_m"):
        assert len(data[key]) == 3, key
    assert all(0 < m < 1 for m in data["floquet_max"])
    assert max(data["residual"]) <= 1e-10


def test_stability_cli(stability_json):
    data = stability_json
    assert data["rpm"] == [300.0, 1200.0, 2100.0, 3000.0]
    assert len(data["floquet_max"]) == 4 and all(0 < m < 1 for m in data["floquet_max"])
    assert data["stable"] == [True] * 4
    # stable is the comparison with the limit, point by point
    assert data["stable"] == [m <= data["limit"] for m in data["floquet_max"]]
    assert data["limit"] == pytest.approx(1 + UNSTABLE)


def test_stable_follows_floquet_max(tmp_path):
    mu = np.array([0.5, 1.0, 1 + UNSTABLE / 2, 1 + 2 * UNSTABLE, 1.3, np.nan])
    result = gj.StabilityResult(rpm=np.arange(1.0, 7.0) * 100, floquet_max=mu, harmonics=(8,),
                                modes=(10,))
    assert result.stable.tolist() == [True, True, True, False, False, False]
    assert result.to_json()["stable"] == result.stable.tolist()
    assert result.table("m").count("UNSTABLE") == 3 and "unstable at 3 of 6" in result.table("m")
    result.figure().savefig(tmp_path / "one.png")
    grid = gj.StabilityResult(rpm=np.array([100.0, 200.0, 300.0]), floquet_max=np.array(
        [[0.9, 1.1, 0.95], [0.8, 1.2, 1.05]]), harmonics=(8,), modes=(10,), param="damping.ratio",
        values=np.array([0.01, 0.02]))
    data = grid.to_json()
    assert data["stable"] == [[True, False, True], [True, False, False]]
    assert data["param"] == "damping.ratio" and data["param_values"] == [0.01, 0.02]
    grid.figure().savefig(tmp_path / "map.png")
    assert (tmp_path / "map.png").stat().st_size > 10_000


@pytest.mark.parametrize("argv, needles", [
    (["simulate", "yu2017", "--method", "bogus"], ["--method", "invalid choice", "'bogus'",
                                                   "harmonic", "time"]),
    (["sweep", "yu2017", "--rpm", "100:200:2", "--harmonics", "0"],
     ["--harmonics", "0 is out of range", "valid range: integer 1 to 400"]),
    (["simulate", "yu2017", "--harmonics", "two"], ["--harmonics", "'two'", "not an integer"]),
    (["stability", "yu2017", "--rpm", "0:100:3"], ["START = 0 rpm", "> 0 rpm"]),
    (["stability", "yu2017", "--rpm", "300:3000:4", "--harmonics", "401"], ["1 to 400"]),
])
def test_bad_arguments_are_one_line(argv, needles):
    code, out, err = cli(*argv)
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)


@pytest.mark.parametrize("rpm, param", [("10:5:2", None), ("300:3000:0", None),
                                        ("300:3000:2", "pair.helix_angel_deg=20:30:2"),
                                        ("300:3000:2", "pair.teeth=40:50:4"),
                                        ("300:3000:2", "gear.driving.eccentricity_um=5:10:0")])
def test_stability_errors_are_those_of_sweep(rpm, param, tmp_path):
    extra = ["--param", param] if param else []
    sweep = cli("sweep", "yu2017", "--rpm", rpm, *extra, "--output", str(tmp_path / "o.npz"))
    stability = cli("stability", "yu2017", "--rpm", rpm, *extra)
    assert stability[0] == sweep[0] == 2 and stability[1] == ""
    assert stability[2].replace("stability", "sweep") == sweep[2]
