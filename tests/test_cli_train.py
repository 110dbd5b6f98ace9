"""The command line on a gear train (docs/theory.md §14): every pair's statistics in
``simulate`` and ``sweep``, every stage's mesh orders and every shaft's 1× line in
``campbell``, and ``fit --pair``. One model file of the two-stage reducer serves every test;
the time engine solves it (the train repeats after four input turns)."""


import numpy as np
import pytest
from systems import two_stage
from test_cli import run, run_json

import gearjax as gj
from gearjax._sweep import SweepResult, column_names

TEETH = (20, 40, 20, 40)  # two_stage()'s: g1, g2 (stage 1), g3, g4 (stage 2)
PAIRS = ("stage1", "stage2")
SHAFTS = ("input", "intermediate", "output")
K0 = "pair.stage2.stiffness_per_length_n_per_m2"  # a parameter to fit


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """The two-stage reducer as a model file, written once for the module."""
    path = tmp_path_factory.mktemp("train") / "two_stage.toml"
    path.write_text(gj.model_to_toml(two_stage(teeth=TEETH)))
    return str(path)




def shaft_hz_per_rpm():
    """Each shaft's speed [Hz per input rpm] in closed form: the ratios Z1/Z2, Z3/Z4."""
    z1, z2, z3, z4 = TEETH
    return {"input": 1 / 60, "intermediate": z1 / z2 / 60, "output": z1 / z2 * z3 / z4 / 60}


def mesh_hz_per_rpm():
    """Each stage's mesh frequency [Hz per input rpm]: Z_driving × its shaft's speed."""
    shaft = shaft_hz_per_rpm()
    return {"stage1": TEETH[0] * shaft["input"], "stage2": TEETH[2] * shaft["intermediate"]}


FIRST_PAIR_KEYS = ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_mean_n", "mesh_force_max_n",
                   "dynamic_factor")


def test_simulate_reports_every_pair(capsys, model, tmp_path):
    data = run_json(capsys, "simulate", model, "--method", "time")
    assert set(data["pairs"]) == set(PAIRS)
    first = data["pairs"]["stage1"]
    for key in FIRST_PAIR_KEYS:  # today's keys are the first pair's
        assert data[key] == pytest.approx(first[key], rel=1e-12), key
    for name, per_rpm in mesh_hz_per_rpm().items():
        assert data["pairs"][name]["mesh_frequency_hz"] == pytest.approx(per_rpm * data["rpm"], rel=1e-12)
    # the intermediate shaft carries twice the input torque: stage 2's mean force is larger
    assert data["pairs"]["stage2"]["mesh_force_mean_n"] > first["mesh_force_mean_n"] > 0
    # the text table and the CSV (the same compiled solve)
    csv = tmp_path / "run.csv"
    code, out, err = run(capsys, "simulate", model, "--method", "time", "--output", str(csv))
    assert code == 0, err
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith("  stage")}
    assert set(rows) == set(PAIRS)
    assert float(rows["stage2"][1]) == pytest.approx(1e6 * data["pairs"]["stage2"]["dte_rms_m"], abs=1e-4)
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:9] == ["time_s", "dte_m", "dte_transverse_m", "mesh_force_n", "mesh_stiffness_n_per_m",
                          "loa_driving_m", "loa_driven_m", "oloa_driving_m", "oloa_driven_m"]
    assert header[9:] == ["dte_stage1_m", "mesh_force_stage1_n", "dte_stage2_m", "mesh_force_stage2_n"]
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table[:, 1], table[:, 9])  # the first pair's DTE twice
    dynamic = table[:, 11] - table[:, 11].mean()
    assert np.sqrt(np.mean(dynamic**2)) == pytest.approx(data["pairs"]["stage2"]["dte_rms_m"], rel=1e-6)


def test_sweep_lists_every_pair_per_speed(capsys, model, tmp_path):
    rpm = [900.0, 1100.0]
    csv = tmp_path / "sweep.csv"
    data = run_json(capsys, "sweep", model, "--method", "time", "--rpm", "900:1100:2", "--output", str(csv))
    assert not [key for key in data if key.startswith("pair_")]  # regrouped under "pairs"
    assert set(data["pairs"]) == set(PAIRS)
    for name, per_rpm in mesh_hz_per_rpm().items():
        entry = data["pairs"][name]
        assert set(entry) == {*FIRST_PAIR_KEYS, "mesh_frequency_hz"}
        assert all(len(values) == 2 for values in entry.values())
        assert entry["mesh_frequency_hz"] == pytest.approx([per_rpm * r for r in rpm], rel=1e-12)
    for key in ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n"):
        assert data[key] == pytest.approx(data["pairs"]["stage1"][key], rel=1e-12), key
    header = csv.read_text().splitlines()[0].split(",")
    assert {"dte_rms_stage2_m", "mesh_force_mean_stage2_n", "mesh_frequency_stage2_hz"} <= set(header)
    column = np.loadtxt(csv, delimiter=",", skiprows=1)[:, header.index("dte_rms_stage2_m")]
    np.testing.assert_allclose(column, data["pairs"]["stage2"]["dte_rms_m"], rtol=1e-9)


def test_campbell_lists_every_stage_and_shaft(capsys, model, tmp_path):
    plot = tmp_path / "campbell.png"
    data = run_json(capsys, "campbell", model, "--rpm", "0:3000:2", "--modes", "4", "--plot", str(plot))
    lines = {line["name"]: line for line in data["excitations"]}
    expected = {f"{name} mesh {k}x": k * hz for name, hz in mesh_hz_per_rpm().items() for k in (1, 2)}
    expected |= {f"shaft {name} 1x": hz for name, hz in shaft_hz_per_rpm().items()}
    assert list(lines) == list(expected)  # mesh orders by pair, then the shafts in order
    for name, hz in expected.items():
        assert lines[name]["hz_per_rpm"] == pytest.approx(hz, rel=1e-14), name
    assert [lines[f"shaft {s} 1x"]["source"] for s in SHAFTS] == list(SHAFTS)
    assert {line["kind"] for line in data["excitations"]} == {"mesh", "shaft"}
    # today's key: the first pair's mesh frequency
    assert data["mesh_frequency_per_rpm"] == pytest.approx(expected["stage1 mesh 1x"], rel=1e-14)
    assert plot.read_bytes()[:4] == b"\x89PNG"
    code, out, _ = run(capsys, "campbell", model, "--rpm", "0:3000:2", "--modes", "4")
    assert code == 0 and "shaft intermediate 1x" in out and "stage2 mesh 2x" in out


def test_sweep_json_regroups_pair_arrays():
    """The per-pair arrays of the statistics go under "pairs", by name, one value per speed."""
    stats = {"dte_rms_m": np.array([1.0, 2.0]), "status": np.zeros(2), "steps": np.zeros(2),
             "pair_dte_rms_m": np.array([[1.0, 3.0], [2.0, 4.0]]),
             "pair_dte_pp_m": np.array([[5.0, 6.0], [7.0, 8.0]]),
             "pair_mesh_force_rms_n": np.ones((2, 2)), "pair_mesh_force_mean_n": np.ones((2, 2))}
    result = SweepResult(rpm=np.array([10.0, 20.0]), coupling="full", stats=stats,
                         pair_names=("a", "b"), mesh_frequency_hz=np.array([[1.0, 0.5], [2.0, 1.0]]))
    data = result.to_json()
    assert set(data) == {"rpm", "method", "dte_rms_m", "pairs"}
    assert result.is_train
    assert data["pairs"]["b"] == {"dte_rms_m": [3.0, 4.0], "dte_pp_m": [6.0, 8.0],
                                  "mesh_force_rms_n": [1.0, 1.0], "mesh_force_mean_n": [1.0, 1.0],
                                  "mesh_frequency_hz": [0.5, 1.0]}
    # without pair names (a result built by hand, as before trains) nothing is added
    assert "pairs" not in SweepResult(rpm=np.array([10.0, 20.0]), coupling="full", stats=stats).to_json()


def test_sweep_table_has_a_column_per_pair():
    n = np.array([1.0, 2.0])
    stats = {"dte_rms_m": 1e-6 * n, "dte_pp_m": 3e-6 * n, "oloa_rms_m": np.zeros((2, 2)),
             "pair_dte_rms_m": 1e-6 * np.column_stack([n, 2 * n]), "pair_dte_pp_m": np.zeros((2, 2)),
             "pair_mesh_force_rms_n": np.zeros((2, 2)), "pair_mesh_force_mean_n": np.zeros((2, 2))}
    result = SweepResult(rpm=np.array([900.0, 1100.0]), coupling="full", stats=stats, meta={"modes": 13},
                         pair_names=PAIRS, mesh_frequency_hz=np.array([[300.0, 150.0], [1100 / 3, 550 / 3]]))
    lines = result.table("m").splitlines()
    assert lines[1].split("[µm]")[-3:-1] == [" DTE RMS stage1 ", " DTE RMS stage2 "]
    assert [float(v) for v in lines[3].split()[-2:]] == [2.0, 4.0]
    assert lines[-1] == "mesh frequency [Hz]: stage1 300 to 366.667, stage2 150 to 183.333"


def test_column_names_are_header_safe():
    assert column_names(["stage1", "low, speed", "low_ speed"]) == ["stage1", "low__speed1", "low__speed2"]


def _fit_data(tmp_path):
    path = tmp_path / "dte.csv"
    rows = "".join(f"{r},{1e-6 * (1 + r / 1e4)}\n" for r in (800, 900, 1000, 1100))
    path.write_text("rpm,dte_rms_m\n" + rows)
    return str(path)


def test_fit_pair_reaches_gj_fit(capsys, model, tmp_path, monkeypatch):
    """--pair NAME goes to gj.fit as pair=NAME (the fit itself stands in here), and only when
    given; an unknown name is refused before anything is compiled."""
    calls = []

    def stand_in(*args, **kwargs):
        calls.append(kwargs)
        raise gj.ModelError("stand-in")

    monkeypatch.setattr("gearjax._fit.fit", stand_in)
    argv = ("fit", model, "--data", _fit_data(tmp_path), "--params", K0, "--method", "time")
    assert run(capsys, *argv, "--pair", "stage2")[0] == 2
    assert run(capsys, *argv)[0] == 2
    assert calls[0]["pair"] == "stage2" and "pair" not in calls[1]
    code, _, err = run(capsys, *argv, "--pair", "stage3")
    assert code == 2 and len(calls) == 2
    assert "--pair 'stage3'" in err and "stage1, stage2" in err


def test_fit_refuses_an_unknown_pair_before_compiling(tmp_path):
    from gearjax._fit import read_measurement

    data = read_measurement(_fit_data(tmp_path))
    with pytest.raises(gj.ModelError, match="stage3"):
        gj.fit(two_stage(teeth=TEETH), data, [K0], pair="stage3", method="time")
