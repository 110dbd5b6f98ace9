"""Tests for the gearjax command line (gearjax._cli), in-process and via ``python -m gearjax``."""

import json
import subprocess
import sys

import numpy as np
import pytest

from gearjax._cases import case_text, list_cases
from gearjax._cli import main

KAHRAMAN_FIRST_HZ = 559.57  # Table 2 of Yu et al. (2017), "Present"


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, "--json")
    assert code == 0, err
    assert out.count("\n") == 1  # exactly one JSON object, nothing else on stdout
    return json.loads(out)


def test_case_list_and_show(capsys):
    code, out, _ = run(capsys, "case", "list")
    assert code == 0 and all(name in out for name in list_cases())
    assert set(run_json(capsys, "case", "list")["cases"]) == set(list_cases())
    code, out, _ = run(capsys, "case", "show", "yu2017")
    assert code == 0 and out == case_text("yu2017")


def test_modal_kahraman_json(capsys):
    data = run_json(capsys, "modal", "kahraman1992")
    assert set(data) >= {"frequencies_hz", "labels", "whirl", "rigid_body_modes", "rpm"}
    freqs = np.array(data["frequencies_hz"])
    assert len(freqs) >= 13 and len(data["labels"]) == len(freqs) == len(data["whirl"])
    assert np.all(np.diff(freqs) >= 0) and freqs[0] > 0
    assert freqs[0] == pytest.approx(KAHRAMAN_FIRST_HZ, rel=0.05)
    assert data["rigid_body_modes"] == 3  # two free axial, one free torsional (kzz = kθz = 0)
    assert data["rpm"] == 0.0
    assert data["labels"][0] == "coupled lateral-torsional"


def test_modal_table_and_overrides(capsys):
    code, out, _ = run(capsys, "modal", "kahraman1992", "--modes", "5")
    assert code == 0 and "frequency [Hz]" in out and "coupled lateral-torsional" in out
    assert len([line for line in out.splitlines() if line.strip()[:1].isdigit()]) == 5
    # Mode 5, the 2nd coupled mode (2516 Hz), is the one the mesh stiffness moves.
    stiff = run_json(capsys, "modal", "kahraman1992", "--modes", "5",
                     "--set", "pair.mesh_stiffness_n_per_m=2e8")
    soft = run_json(capsys, "modal", "kahraman1992", "--modes", "5")
    assert stiff["frequencies_hz"][4] > soft["frequencies_hz"][4] * 1.1


def test_campbell_json_and_plot(capsys, tmp_path):
    plot = tmp_path / "campbell.png"
    data = run_json(capsys, "campbell", "kahraman1992", "--rpm", "0:20000:5", "--modes", "13",
                    "--no-mesh", "--plot", str(plot))
    assert data["rpm"] == [0.0, 5000.0, 10000.0, 15000.0, 20000.0]
    freqs = np.array(data["frequencies_hz"])
    assert freqs.shape == (5, 13)
    assert np.array(data["frequencies_hz_no_mesh"]).shape == (5, 13)
    assert data["mesh_frequency_per_rpm"] == pytest.approx(28 / 60)
    assert freqs[0, 0] == pytest.approx(KAHRAMAN_FIRST_HZ, rel=0.05)
    assert plot.stat().st_size > 10_000 and plot.read_bytes()[:4] == b"\x89PNG"


def test_campbell_table(capsys):
    code, out, _ = run(capsys, "campbell", "kahraman1992", "--rpm", "0:1000:2", "--modes", "4")
    assert code == 0 and "speed [rpm]" in out and "mesh frequency" in out


@pytest.mark.parametrize("case, eps", [("kubo-icr1.4", 1.4), ("kubo-icr1.6", 1.6)])
def test_geometry_json(capsys, case, eps):
    data = run_json(capsys, "geometry", case)
    assert data["contact_ratio_transverse"] == pytest.approx(eps, abs=0.05)
    assert data["contact_ratio_overlap"] == pytest.approx(1.004, abs=1e-3)
    assert data["base_radii_mm"] == pytest.approx([75 * np.cos(np.radians(20))] * 2, rel=1e-12)
    assert data["transverse_pressure_angle_deg"] == pytest.approx(20.0, rel=1e-12)
    assert data["face_width_mm"] == pytest.approx(20.0, rel=1e-12)
    assert data["base_helix_angle_deg"] == pytest.approx(
        np.degrees(np.arctan(np.tan(np.radians(25.323)) * np.cos(np.radians(20)))), rel=1e-12)
    assert data["line_of_action_mm"] == pytest.approx(2 * 75 * np.sin(np.radians(20)), rel=1e-12)
    expected_kg = 1.2e10 * 0.020 * data["contact_ratio_transverse"] / np.cos(
        np.radians(data["base_helix_angle_deg"]))
    assert data["mean_mesh_stiffness_n_per_m"] == pytest.approx(expected_kg, rel=1e-12)


def test_geometry_table_and_parameters(capsys):
    code, out, _ = run(capsys, "geometry", "kahraman1992")
    assert code == 0 and "transverse contact ratio" in out and "N/m" in out
    params = run_json(capsys, "parameters", "yu2017")["parameters"]
    assert params["pair.helix_angle_deg"] == pytest.approx(25.0)
    assert params["gear.driving.eccentricity_um"] == pytest.approx(50.0)
    assert params["pair.profile_error_um"] == pytest.approx(10.0)


@pytest.mark.parametrize("argv, needles", [
    (["campbell", "kahraman1992", "--rpm", "10:5:0"], ["--rpm", "10:5:0", "0 <= START <= STOP"]),
    (["campbell", "kahraman1992", "--rpm", "0:5:0"], ["--rpm", "COUNT = 0", "[1, 10000]"]),
    (["campbell", "kahraman1992", "--rpm", "0:5"], ["--rpm", "'0:5'", "START:STOP:COUNT"]),
    (["modal", "kahraman1992", "--rpm", "-5"], ["--rpm", "-5", ">= 0 rpm"]),
    (["modal", "kahraman1992", "--rpm", "fast"], ["--rpm", "'fast'", "not a number"]),
    (["modal", "kahraman1992", "--modes", "0"], ["--modes", "0", "integer >= 1"]),
    (["modal", "kahraman1992", "--modes", "2.5"], ["--modes", "'2.5'", "integer >= 1"]),
    (["modal", "kahraman1992", "--set", "pair.helix_angle_deg"], ["--set", "NAME=VALUE"]),
    (["campbell", "kahraman1992", "--rpm", "0:1:2", "--plot", "out.jpg2"], ["--plot", "out.jpg2", ".png"]),
    (["simulate", "kahraman1992"], ["input speed = 0 rpm", "> 0 rpm", "--rpm"]),
        (["sweep", "yu2017", "--rpm", "0:100:3"], ["START = 0 rpm", "> 0 rpm"]),
        (["simulate", "yu2017", "--rpm", "100", "--coupling", "half"], ["invalid choice", "half"]),
])
def test_bad_arguments_exit_2(capsys, argv, needles):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    for needle in needles:
        assert needle in err, (needle, err)


def test_model_errors_exit_2_without_traceback(capsys, tmp_path):
    code, out, err = run(capsys, "modal", "kahraman1993")
    assert code == 2 and out == "" and "built-in cases: kahraman1992" in err
    bad = tmp_path / "bad.toml"
    bad.write_text(case_text("kahraman1992").replace("elements = 8", "elements = 0", 1))
    code, _, err = run(capsys, "geometry", str(bad))
    assert code == 2 and "shaft[0].segment[0].elements: 0 is out of range; valid range: integer >= 1" in err
    code, _, err = run(capsys, "modal", "kahraman1992", "--set", "gear.driving.eccentricity_um=-1")
    assert code == 2 and "gear.driving.eccentricity_um = -1.0" in err and "valid range: >= 0" in err
    code, _, err = run(capsys, "modal", "kahraman1992", "--set", "pair.helix=1")
    assert code == 2 and "did you mean 'pair.helix_angle_deg'" in err
    code, _, err = run(capsys, "case", "show", "nope")
    assert code == 2 and "unknown case 'nope'" in err
    assert "Traceback" not in err


def test_python_dash_m_gearjax(tmp_path):
    done = subprocess.run([sys.executable, "-m", "gearjax", "geometry", "kubo-icr1.4", "--json"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["contact_ratio_transverse"] == pytest.approx(1.416, abs=1e-3)
    done = subprocess.run([sys.executable, "-m", "gearjax", "modal", "kahraman1992", "--modes", "0"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 2 and done.stdout == ""
    assert "argument --modes: 0 is out of range; valid range: integer >= 1" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_run_at_rest_says_why(capsys):
    """No torque and no error: the zero response is named as such, on stderr and in JSON;
    a torque (or any error) makes the response nonzero and the note goes."""
    data = run_json(capsys, "simulate", "kahraman1992", "--rpm", "3000")
    assert data["note"].startswith("no load and no excitation: the input torque is 0")
    assert data["dte_rms_m"] == 0.0
    code, _, err = run(capsys, "simulate", "kahraman1992", "--rpm", "3000", "--torque", "100")
    assert code == 0 and "no load" not in err
    from gearjax import apply_overrides, load_model
    from gearjax._excitation import rest_reason

    system = load_model("kahraman1992")
    assert rest_reason(system) is not None
    for name in ("pair.profile_error_um", "gear.driving.eccentricity_um",
                 "pair.misalignment_driving_x_mrad"):
        assert rest_reason(apply_overrides(system, {name: 1.0})) is None, name


def test_modal_and_campbell_write_csv(capsys, tmp_path):
    modal_csv, campbell_csv = tmp_path / "modes.csv", tmp_path / "campbell.csv"
    data = run_json(capsys, "modal", "kahraman1992", "--modes", "4", "--output", str(modal_csv))
    lines = modal_csv.read_text().splitlines()
    assert lines[0] == "mode,frequency_hz,label,whirl" and len(lines) == 5
    rows = list(__import__("csv").reader(lines[1:]))  # labels with commas are quoted
    assert [int(r[0]) for r in rows] == [1, 2, 3, 4] and [r[2] for r in rows] == data["labels"]
    np.testing.assert_allclose([float(r[1]) for r in rows], data["frequencies_hz"], rtol=1e-10)
    out = run_json(capsys, "campbell", "kahraman1992", "--rpm", "0:1000:3", "--modes", "3",
                   "--no-mesh", "--output", str(campbell_csv))
    table = np.loadtxt(campbell_csv, delimiter=",", skiprows=1)
    header = campbell_csv.read_text().splitlines()[0].split(",")
    assert header == ["rpm", "mode_1_hz", "mode_2_hz", "mode_3_hz", "mode_1_no_mesh_hz",
                      "mode_2_no_mesh_hz", "mode_3_no_mesh_hz"]
    np.testing.assert_allclose(table[:, 0], out["rpm"])
    np.testing.assert_allclose(table[:, 1:4], out["frequencies_hz"], rtol=1e-10)
    np.testing.assert_allclose(table[:, 4:], out["frequencies_hz_no_mesh"], rtol=1e-10)


def test_progress_shows_count_rate_and_time_left(capsys):
    from gearjax._progress import Progress

    with Progress(3, True, "runs") as bar:
        for _ in range(3):
            bar.advance()
    err = capsys.readouterr().err
    assert "3/3" in err and "runs" in err and "<" in err  # done, the unit, elapsed<left
    with Progress(3, False, "runs") as bar:
        bar.advance(3)
    assert capsys.readouterr().err == ""  # disabled: nothing (piped --json)


def test_progress_says_compiling_until_the_first_item_and_shows_values(capsys):
    from gearjax._progress import Progress, status

    with Progress(2, True, "steps") as bar:
        bar.advance(objective="0.5")
        bar.advance(objective="0.25")
    frames = capsys.readouterr().err.split("\r")
    assert "compiling" in frames[1] and "0/2" in frames[1]  # the bar's first frame
    assert "compiling" not in frames[-1] and "2/2" in frames[-1] and "objective=0.25" in frames[-1]
    with status("simulate", True):
        assert capsys.readouterr().err == "gearjax simulate: compiling and solving…"
    assert capsys.readouterr().err == "\r\033[K"  # erased when done
    with status("simulate", False):
        pass
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("text", ["-1e3", "-2.5E+2", "-.5e1", "-7."])
def test_a_negative_number_in_any_notation_is_a_value(capsys, text):
    """argparse reads ``-1e3`` as an unknown option unless told otherwise: the value's own
    check must answer, not "expected one argument"."""
    from gearjax._cli import _parser

    assert _parser().parse_args(["simulate", "yu2017", "--torque", text]).torque == float(text)
    code, _, err = run(capsys, "unbalance", "yu2017", "--rpm", "500:2000:4", "--eccentricity", text)
    assert code == 2 and f"{text} is out of range; valid range: 0 to 0.01 m" in err
    code, _, err = run(capsys, "unbalance", "yu2017", "--rpm", "500:2000:4", "--eccentricity", "-e")
    assert code == 2 and "expected one argument" in err
