"""The command line of the nonlinear mesh: ``gearjax response-curve`` (JSON, text table, CSV and
figure of a response curve round its folds) and ``gearjax sweep --direction``, on the torsional
mesh oscillator with backlash of tests/systems.py written to a model file.

The case: torque 10 N m, a transmission error of 0.3 x_s and a backlash of 3 x_s (x_s the static
approach), the contact smoothed over 0.9 µm (by --set), 32 harmonics, 230 to 310 rpm. Its
linear mesh resonance is at 341.2 rpm; the harmonic-balance curve bends over into a softening
loop, the up-sweep's jump at its fold near 299 rpm (0.877 of the resonance), and past 236 rpm
the teeth reach the back flanks on a sheet of their own, with two more folds (near 273 and
252 rpm). One real response curve is computed (module fixture, about a minute on two CPU
cores); the text table, the wiring of the options and the figure reuse it.
"""

import contextlib
import dataclasses
import io
import json
import math

import numpy as np
import pytest
from systems import line_inertia, mesh_oscillator

import gearjax as gj
import gearjax._response_curve as response_curve_module
from gearjax._cli import TABLE_ROWS, main
from gearjax._plot import response_curve_figure

RB = 0.045 * math.cos(math.radians(20.0))  # base radius of the oscillator's 30-tooth, 3 mm gears
KG = 2e7
X_S = 10.0 / RB / KG  # the static approach under 10 N m [m]
RPM = (230.0, 310.0)
HARMONICS = 32
SMOOTHING = ("--set", "pair.contact_smoothing_um=0.9")
CSV_HEADER = ("rpm,dte_rms_m,dte_pp_m,mesh_force_rms_n,mesh_force_min_n,separation_fraction,"
              "back_contact_fraction,floquet_max,stable")
ARRAYS = ("rpm", "dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_min_n",
          "separation_fraction", "back_contact_fraction", "floquet_max", "stable")


def resonance_rpm() -> float:
    """The linear mesh resonance [rpm of the input shaft]: ωn = √(kg/m_e), m_e = 1/(Σ Rb²/I)
    of the two shaft lines, at the mesh frequency 30·rpm/60."""
    mass = 1.0 / np.sum(RB**2 / line_inertia())
    return math.sqrt(KG / mass) / (2 * math.pi) * 2.0


def run(*argv):
    """``main(argv)`` in-process: (status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def curve_of(data: dict) -> gj.ResponseCurve:
    """The ``ResponseCurve`` back from its JSON."""
    return gj.ResponseCurve(**{k: np.asarray(data[k]) for k in ARRAYS},
                            folds_rpm=np.asarray(data["folds_rpm"], float), harmonics=data["harmonics"])


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """The oscillator with backlash as a model file (the default smoothing: --set changes it)."""
    path = tmp_path_factory.mktemp("model") / "oscillator.toml"
    path.write_text(gj.model_to_toml(mesh_oscillator(torque=10.0, error=0.3 * X_S, backlash=3 * X_S)),
                    encoding="utf-8")
    return str(path)


@pytest.fixture(scope="module")
def traced(model, tmp_path_factory):
    """One ``response-curve`` run with --json, --plot and --output: its status, JSON, stderr
    and the two files."""
    folder = tmp_path_factory.mktemp("curve")
    plot, csv = folder / "curve.png", folder / "curve.csv"
    code, out, err = run("response-curve", model, "--rpm", f"{RPM[0]:g}:{RPM[1]:g}", "--harmonics",
                         str(HARMONICS), *SMOOTHING, "--json", "--plot", str(plot), "--output", str(csv))
    assert code == 0, err
    assert out.count("\n") == 1  # exactly one JSON object
    return {"data": json.loads(out), "err": err, "plot": plot, "csv": csv}


def stability_changes(data) -> np.ndarray:
    stable = np.asarray(data["stable"])
    return np.flatnonzero(stable[1:] != stable[:-1])


# ------------------------------------------------------------------------ response-curve


def test_json_has_every_point_and_the_run(traced, model):
    data = traced["data"]
    assert set(data) >= {*ARRAYS, "folds_rpm", "branches", "harmonics", "method", "model", "coupling",
                         "plot"}
    assert data["model"] == model and data["coupling"] == "full" and data["method"] == "harmonic"
    assert data["harmonics"] == HARMONICS and data["plot"] == str(traced["plot"])
    n = len(data["rpm"])
    assert n > 20 and all(len(data[k]) == n for k in ARRAYS)
    assert all(isinstance(s, bool) for s in data["stable"])
    # traced from START, clipped onto STOP
    assert data["rpm"][0] == RPM[0] and data["rpm"][-1] == RPM[1]
    assert min(data["rpm"]) >= RPM[0] - 1e-9 and max(data["rpm"]) <= RPM[1] + 1e-9
    mu = np.asarray(data["floquet_max"])
    np.testing.assert_array_equal(data["stable"], mu <= 1 + 1e-6)
    assert np.all(np.isfinite(mu)) and np.all(np.asarray(data["dte_rms_m"]) > 0)
    assert traced["err"] == ""


def test_the_curve_turns_back_at_its_folds(traced):
    """The folds lie within the range and on the curve; each change of stability is at a fold
    and each fold at a change of stability (a real multiplier crosses 1 there); the
    up-sweep's jump near 0.877 of the linear resonance and the loop's other end below."""
    data = traced["data"]
    rpm, folds = np.asarray(data["rpm"]), np.asarray(data["folds_rpm"])
    near = 0.01 * (RPM[1] - RPM[0])
    assert len(folds) >= 2
    assert np.all((folds > RPM[0]) & (folds < RPM[1]))
    assert np.all((folds >= rpm.min()) & (folds <= rpm.max()))
    assert np.any(np.diff(rpm) < 0)  # the curve goes back in speed between folds
    changes = stability_changes(data)
    assert len(changes) >= 2
    for i in changes:
        assert np.min(np.abs(folds - rpm[i])) < near, (rpm[i], folds)
    for fold in folds:
        assert np.min(np.abs(rpm[changes] - fold)) < near, (fold, rpm[changes])
    ratios = folds / resonance_rpm()
    assert np.any(np.abs(ratios - 0.877) < 0.02), ratios
    assert np.min(ratios) < 0.75, ratios
    # the lower sheet is linear (no separation) at the start, the middle one separates
    assert data["separation_fraction"][0] == 0.0 and data["stable"][0]
    assert max(data["separation_fraction"]) > 0.3


def test_branches_cut_the_curve_where_stability_changes(traced):
    data = traced["data"]
    branches = data["branches"]
    assert len(branches) == len(stability_changes(data)) + 1
    assert [b["stable"] for b in branches] == [bool(data["stable"][0]) ^ (k % 2 == 1)
                                               for k in range(len(branches))]
    joined = branches[0]["rpm"] + [r for b in branches[1:] for r in b["rpm"][1:]]
    assert joined == data["rpm"]


def test_csv_has_a_row_per_point_with_units(traced):
    lines = traced["csv"].read_text(encoding="utf-8").splitlines()
    assert lines[0] == CSV_HEADER
    table = np.loadtxt(traced["csv"], delimiter=",", skiprows=1)
    data = traced["data"]
    assert table.shape == (len(data["rpm"]), len(ARRAYS))
    np.testing.assert_allclose(table[:, 0], data["rpm"], rtol=1e-9)
    np.testing.assert_allclose(table[:, 1], data["dte_rms_m"], rtol=1e-9)
    np.testing.assert_array_equal(table[:, -1], np.asarray(data["stable"], float))


def test_plot_is_a_png(traced):
    assert traced["plot"].read_bytes()[:4] == b"\x89PNG" and traced["plot"].stat().st_size > 20_000


def test_figure_draws_branches_folds_and_separation(traced):
    """The figure of ``--plot``: DTE RMS [µm] over speed, stable solid blue and unstable dashed
    red, one dotted line per fold, a legend naming the three; below it the separation [%]."""
    data = traced["data"]
    curve = curve_of(data)
    fig = curve.figure(title="oscillator")
    top, bottom = fig.axes[:2]
    assert top.get_ylabel() == "DTE RMS [µm]"
    assert bottom.get_xlabel() == "input-shaft speed [rpm]" and bottom.get_ylabel() == "separation [%]"
    assert fig.get_suptitle() == "oscillator"
    curves = [line for line in top.get_lines() if len(line.get_xdata()) > 2]
    styles = {(line.get_linestyle(), line.get_color()) for line in curves}
    assert styles == {("-", "tab:blue"), ("--", "tab:red")}
    # the branches share their end points: together they are the curve, point by point
    drawn = np.concatenate([curves[0].get_ydata()] + [c.get_ydata()[1:] for c in curves[1:]])
    np.testing.assert_allclose(drawn, 1e6 * np.asarray(data["dte_rms_m"]))
    folds = [line for line in top.get_lines() if line.get_linestyle() == ":"]
    assert sorted(line.get_xdata()[0] for line in folds) == pytest.approx(sorted(data["folds_rpm"]))
    labels = [text.get_text() for text in top.get_legend().get_texts()]
    assert labels == ["stable", "unstable (|μ|max > 1)", "fold (jump)"]
    # the teeth reach the back flanks on this curve: its fraction is drawn and named too
    assert "back-flank contact" in [t.get_text() for t in bottom.get_legend().get_texts()]


def test_figure_of_a_curve_without_folds():
    """A linear mesh's curve: one stable line, no fold lines, no back-contact line."""
    rpm = np.linspace(100.0, 200.0, 11)
    zeros = np.zeros_like(rpm)
    curve = gj.ResponseCurve(rpm=rpm, dte_rms_m=1e-6 * (1 + rpm / 100), dte_pp_m=3e-6 + zeros,
                             mesh_force_rms_n=10 + zeros, mesh_force_min_n=100 + zeros,
                             separation_fraction=zeros, back_contact_fraction=zeros,
                             floquet_max=0.5 + zeros, stable=np.ones_like(rpm, bool),
                             folds_rpm=np.zeros(0), harmonics=8)
    fig = response_curve_figure(curve)
    top, bottom = fig.axes[:2]
    assert [t.get_text() for t in top.get_legend().get_texts()] == ["stable"]
    assert len(top.get_lines()) == 1 and bottom.get_legend() is None
    assert "8 mesh harmonics" in top.get_title()


def test_text_table_lists_thinned_points_and_the_folds(traced, model, monkeypatch):
    """The text output of the traced curve (handed back by a stand-in for the library call,
    which also records what the options passed): at most TABLE_ROWS points, the first and the
    last included, then the fold speeds."""
    data = traced["data"]
    calls = []

    def stand_in(system, start, stop, **options):
        calls.append((system, start, stop, options))
        return curve_of(data)

    monkeypatch.setattr(response_curve_module, "response_curve", stand_in)
    code, out, err = run("response-curve", model, "--rpm", "310:230", "--harmonics", "12", "--coupling",
                         "simplified", "--step", "0.01", "--max-points", "500", *SMOOTHING)
    assert code == 0, err
    (system, start, stop, options), = calls
    assert (start, stop) == (310.0, 230.0)
    assert options == {"coupling": "simplified", "step": 0.01, "max_points": 500, "harmonics": 12}
    assert float(system.pairs[0].contact_smoothing) == pytest.approx(0.9e-6)
    lines = out.splitlines()
    assert lines[0].startswith(f"model: {model}, response curve by harmonic balance, {HARMONICS} mesh "
                               "harmonics, simplified coupling")
    assert "speed [rpm]" in lines[1] and "DTE RMS [µm]" in lines[1] and "separation [%]" in lines[1]
    rows = [line.split() for line in lines[2:] if line.split()[-1] in ("stable", "UNSTABLE")]
    assert 2 <= len(rows) <= TABLE_ROWS
    assert float(rows[0][0]) == RPM[0] and float(rows[-1][0]) == RPM[1]
    assert {row[-1] for row in rows} == {"stable", "UNSTABLE"}
    assert float(rows[0][1]) == pytest.approx(1e6 * data["dte_rms_m"][0], abs=1e-4)
    assert f"of {len(data['rpm'])}, and the last" in out
    assert lines[-1] == "folds (jumps) [rpm]: " + ", ".join(f"{f:.2f}" for f in data["folds_rpm"])


@pytest.mark.parametrize("spec", ["300:300", "-300:400", "300:-400", "0:300", "300", "300:400:5",
                                  "a:300", "300:inf"])
def test_bad_rpm_exits_2_naming_it(model, spec):
    code, out, err = run("response-curve", model, f"--rpm={spec}")
    assert code == 2 and out == ""
    assert err.startswith("gearjax: error: ") and "--rpm" in err and err.count("\n") == 1


@pytest.mark.parametrize("option", [("--step", "0"), ("--step", "2"), ("--max-points", "1"),
                                    ("--harmonics", "0"), ("--coupling", "both")])
def test_bad_options_exit_2_naming_them(model, option):
    code, _, err = run("response-curve", model, "--rpm", "230:310", *option)
    assert code == 2 and option[0] in err


def test_a_train_is_refused():
    code, _, err = run("response-curve", "reducer2", "--rpm", "300:400")
    assert code == 2 and "single gear pair" in err


# ------------------------------------------------------------------------ sweep --direction


def test_sweep_direction_must_be_up_or_down(model):
    code, out, err = run("sweep", model, "--rpm", "250:260:2", "--direction", "sideways")
    assert code == 2 and out == ""
    assert "--direction" in err and "sideways" in err and "'up'" in err


@pytest.mark.parametrize("method", [(), ("--method", "harmonic")])
def test_sweep_direction_needs_the_time_engine(model, method):
    code, out, err = run("sweep", model, "--rpm", "250:260:2", "--direction", "up", *method)
    assert code == 2 and out == ""
    assert "direction = 'up'" in err and "--method time" in err and "response-curve" in err


def test_sweep_direction_is_not_for_a_grid(model, tmp_path):
    code, _, err = run("sweep", model, "--rpm", "250:260:2", "--direction", "down", "--method", "time",
                       "--param", "pair.backlash_um=30:40:2", "--output", str(tmp_path / "grid.npz"))
    assert code == 2 and "--direction down" in err and "--param" in err


@pytest.fixture(scope="module")
def directed(model, tmp_path_factory):
    """The time engine's up- and down-sweeps at 280 and 310 rpm with --json and --output: per
    direction its JSON and its CSV file."""
    folder = tmp_path_factory.mktemp("sweeps")
    runs = {}
    for direction in ("up", "down"):
        csv = folder / f"{direction}.csv"
        code, out, err = run("sweep", model, "--rpm", "280:310:2", "--method", "time", *SMOOTHING,
                             "--json", "--direction", direction, "--output", str(csv))
        assert code == 0, err
        runs[direction] = {"data": json.loads(out), "csv": csv}
    return runs


def test_sweep_direction_follows_a_branch(directed, traced):
    """Inside the loop (280 rpm) the down-sweep stays on the upper sheet that it started on
    above the loop (310 rpm), the up-sweep on the lower one; above the loop they agree. The
    time engine's steady states match the harmonic-balance curve's stable points to 1 %."""
    runs = {direction: entry["data"] for direction, entry in directed.items()}
    up, down = (np.asarray(runs[d]["dte_rms_m"]) for d in ("up", "down"))
    assert up[1] == pytest.approx(down[1], rel=1e-3)
    assert down[0] > 2 * up[0]
    assert runs["up"]["separation_fraction"][0] == 0.0 and runs["down"]["separation_fraction"][0] > 0.3
    # the curve's stable points at 280 rpm: the lower sheet and the upper (single-sided) one
    data = traced["data"]
    rpm, dte, stable = (np.asarray(data[k]) for k in ("rpm", "dte_rms_m", "stable"))
    at_280 = []
    for i in np.flatnonzero(stable[:-1] & stable[1:]):
        if min(rpm[i], rpm[i + 1]) <= 280.0 <= max(rpm[i], rpm[i + 1]):
            at_280.append(np.interp(280.0, sorted(rpm[i:i + 2]), dte[i:i + 2][np.argsort(rpm[i:i + 2])]))
    assert len(at_280) == 2
    assert up[0] == pytest.approx(min(at_280), rel=0.01)
    assert down[0] == pytest.approx(max(at_280), rel=0.01)
    assert up[1] == pytest.approx(data["dte_rms_m"][-1], rel=1e-3)
    # on the upper sheet the teeth part and meet once per mesh period: 30 impacts a revolution
    assert runs["down"]["impacts_per_revolution"][0] == pytest.approx(30.0)
    assert runs["up"]["impacts_per_revolution"][0] == 0.0


# ------------------------------------------------------------------------ sweep --output

SWEEP_HEADER = ("rpm,dte_rms_m,dte_pp_m,mesh_force_rms_n,mesh_force_min_n,mesh_force_max_n,dynamic_factor,"
                "tension_fraction,"
                "separation_fraction,back_contact_fraction,impacts_per_revolution,loa_rms_driving_m,"
                "loa_rms_driven_m,oloa_rms_driving_m,oloa_rms_driven_m")


def test_sweep_csv_has_the_contact_columns(directed):
    """A pair with backlash: its fractions of the period apart and on the back flanks and its
    impacts per revolution, one row per speed, as in the JSON."""
    for direction, entry in directed.items():
        lines = entry["csv"].read_text(encoding="utf-8").splitlines()
        assert lines[0] == SWEEP_HEADER, direction
        table = np.loadtxt(entry["csv"], delimiter=",", skiprows=1)
        names = SWEEP_HEADER.split(",")
        for key in ("rpm", "dte_rms_m", "separation_fraction", "back_contact_fraction",
                    "impacts_per_revolution"):
            np.testing.assert_allclose(table[:, names.index(key)], entry["data"][key], rtol=1e-9,
                                       err_msg=f"{direction} {key}")
    # the down-sweep's upper sheet at 280 rpm separates, 30 impacts a revolution
    down = np.loadtxt(directed["down"]["csv"], delimiter=",", skiprows=1)
    assert down[0, names.index("separation_fraction")] > 0.3
    assert down[0, names.index("impacts_per_revolution")] == pytest.approx(30.0)


def _sweep_result(contact, names=("pair",)):
    """A two-speed ``SweepResult`` of pairs ``names`` by hand; ``contact`` per pair: True for a
    pair with backlash (its contact statistics), False for a linear one (NaN, as
    ``_simulate.contact_outputs`` gives), None for a system without backlash (no keys)."""
    from gearjax._simulate import CONTACT
    from gearjax._sweep import SweepResult

    speeds, pairs = 2, len(names)
    stats = {key: np.full(speeds, 1.0) for key in ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n",
                                                   "mesh_force_min_n", "mesh_force_max_n",
                                                   "dynamic_factor", "tension_fraction")}
    stats.update(loa_rms_m=np.ones((speeds, 2)), oloa_rms_m=np.ones((speeds, 2)))
    for key in ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_mean_n", "mesh_force_max_n",
                "dynamic_factor"):
        stats["pair_" + key] = np.ones((speeds, pairs))
    if contact is not None:
        for k, key in enumerate(CONTACT):
            per_pair = np.where(np.array(contact), 0.1 * (k + 1), np.nan) * np.ones((speeds, 1))
            stats["pair_" + key], stats[key] = per_pair, per_pair[:, 0]
    return SweepResult(rpm=np.array([100.0, 200.0]), coupling="full", stats=stats, pair_names=names,
                       mesh_frequency_hz=np.ones((speeds, pairs)))


def test_sweep_csv_of_linear_pairs_has_no_contact_columns():
    plain = list(_sweep_result(None).csv_columns())
    assert plain == SWEEP_HEADER.replace("separation_fraction,back_contact_fraction,"
                                         "impacts_per_revolution,", "").split(",")


def test_sweep_csv_of_a_train_names_each_backlash_pairs_columns():
    """A train whose second pair has backlash: its contact columns named as its other per-pair
    columns (``<quantity>_<name>_<unit>``), none for the linear first pair, no plain ones (they
    would be the first pair's)."""
    columns = _sweep_result([False, True], names=("stage 1", "stage2")).csv_columns()
    contact = [c for c in columns if "separation" in c or "contact" in c or "impacts" in c]
    assert contact == ["separation_stage2_fraction", "back_contact_stage2_fraction",
                       "impacts_stage2_per_revolution"]
    np.testing.assert_allclose(columns["impacts_stage2_per_revolution"], [0.3, 0.3], rtol=1e-15)
    assert "dte_rms_stage_1_m" in columns and "mesh_frequency_stage2_hz" in columns
    both = _sweep_result([True, True], names=("a", "b")).csv_columns()
    assert {"separation_fraction", "separation_a_fraction", "separation_b_fraction"} <= set(both)


def test_unresolved_kinks_are_one_warning_line(traced, model, monkeypatch):
    """A curve whose time grid does not resolve the contact law's kinks: the command says so in
    one line on stderr (not as a Python warning) and still gives its result."""
    unresolved = dataclasses.replace(curve_of(traced["data"]), contact_smoothing_m=1e-8,
                                     approach_step_m=1.25e-6, resolved=False)
    monkeypatch.setattr(response_curve_module, "response_curve", lambda *a, **k: unresolved)
    code, out, err = run("response-curve", model, "--rpm", "310:230", *SMOOTHING)
    assert code == 0 and out.startswith(f"model: {model}")
    assert err.count("\n") == 1 and err.startswith("gearjax: warning: pair '")
    assert "not resolved with" in err and "at least 0.13 µm" in err
