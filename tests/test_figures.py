"""The figures of gearjax._plot, by content (labels with units, the lines drawn and where),
not by pixels: a run's DTE spectrum and zoomed histories, a sweep's Γ in %, a grid's lines and
maps, and legends that sit outside the data. Stand-in results with known content keep it fast;
the command line's --plot is checked with the solvers replaced by those stand-ins."""

import numpy as np
import pytest

import gearjax as gj
from gearjax._cli import main
from gearjax._plot import (
    MESH_COLOURS,
    grid_figure,
    response_curve_figure,
    response_figure,
    sweep_figure,
)

RPM = 600.0
TEETH = (12, 17)  # co-prime: the two gears' shaft rates differ, the hunting period is 17 revolutions
F1 = RPM / 60.0                # driving gear's shaft rate [Hz], the input shaft
FM = TEETH[0] * F1             # mesh frequency Z1·f1 = 120 Hz (docs/theory.md §13)
F2 = FM / TEETH[1]             # driven gear's shaft rate [Hz]
A1, A2, A3 = 5e-6, 2.5e-7, 1e-12   # DTE at 1×, 2×, 3× fm [m]: 3× is below the significance floor
S1, S2 = 4e-7, 3e-7                # sidebands fm + f1 and fm − f2 [m]


def synthetic_response(teeth=TEETH) -> gj.Response:
    """One hunting period at 32 samples per mesh period of a DTE with known harmonics and
    sidebands, a mesh force and gear-centre motion that follow it."""
    periods = teeth[0] * teeth[1] // np.gcd(*teeth)  # mesh periods in a hunting period
    n = 32 * periods
    t = 0.25 + np.arange(n) / (32 * FM)  # the window starts after a transient, not at 0
    cos = lambda a, f: a * np.cos(2 * np.pi * f * t)  # noqa: E731
    dte = -2e-5 + cos(A1, FM) + cos(A2, 2 * FM) + cos(A3, 3 * FM) + cos(S1, FM + F1) + cos(S2, FM - F2)
    gear = np.stack([cos(1e-7, FM), cos(-1e-7, FM)], axis=1)
    return gj.Response(rpm=RPM, time=t, dte=dte, dte_transverse=dte, mesh_force=2000 - 1e8 * dte,
                       mesh_stiffness=1e8 + 0 * t, loa=gear, oloa=0.01 * gear, steps=0, modes=4,
                       method="time", mesh_frequency_hz=(FM,), pair_names=("pair",))


@pytest.fixture(scope="module")
def response():
    return synthetic_response()


@pytest.fixture(scope="module")
def run_figure(response):
    return response_figure(response, title="stand-in", teeth=TEETH)


def axes_titled(fig, start: str):
    return [ax for ax in fig.axes if ax.get_title().startswith(start)]


def legends_outside(fig) -> int:
    """How many legends ``fig`` has, each asserted to lie wholly outside its axes' data area."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = [(ax, ax.get_legend()) for ax in fig.axes if ax.get_legend() is not None]
    for ax, legend in legends:
        box, area = legend.get_window_extent(renderer), ax.get_window_extent(renderer)
        assert not box.overlaps(area), f"the legend of {ax.get_title()!r} covers its data"
    return len(legends)


def test_spectrum_marks_the_mesh_harmonics_at_k_fm(run_figure):
    """The mesh harmonics are dashed lines at k·Z1·rpm/60, numbered, drawn to two and a half
    harmonics past the last significant one (2×: 3× is 2e-7 of 1×), not to the Nyquist 16·fm."""
    (ax,) = axes_titled(run_figure, "DTE spectrum")
    assert ax.get_xlabel() == "frequency [Hz]" and ax.get_ylabel() == "DTE amplitude [µm]"
    assert ax.get_yscale() == "log"
    assert ax.get_xlim() == pytest.approx((0.0, 4.5 * FM))
    marks = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert all(line.get_color() == MESH_COLOURS[0] for line in marks)
    np.testing.assert_allclose(sorted(line.get_xdata()[0] for line in marks), FM * np.arange(1, 5))
    assert [t.get_text().strip() for t in ax.texts] == ["1×", "2×", "3×", "4×"]
    assert f"{FM:.5g} Hz" in ax.get_title()
    # the spectrum itself: the synthetic amplitudes [µm] at fm and 2fm
    (dte,) = [line for line in ax.get_lines() if line.get_label() == "DTE"]
    f, amp = np.asarray(dte.get_xdata()), np.asarray(dte.get_ydata())
    for k, a in ((1, A1), (2, A2)):
        assert amp[np.argmin(np.abs(f - k * FM))] == pytest.approx(1e6 * a, rel=1e-9)


def test_spectrum_marks_each_gears_sidebands(run_figure):
    """Each gear's sidebands k·fm ± j·f_g (j = 1, 2) of every marked harmonic, f_g = rpm/60 and
    its ratio, each marker at the spectrum's amplitude there: S1 at fm + f1, S2 at fm − f2."""
    (ax,) = axes_titled(run_figure, "DTE spectrum")
    bands = {line.get_label().split(", ")[1]: line for line in ax.get_lines()
             if line.get_label().startswith("sidebands")}
    names = (f"driving gear ($f_1$ = {F1:.4g} Hz)", f"driven gear ($f_2$ = {F2:.4g} Hz)")
    assert set(bands) == set(names)
    for name, rate in zip(names, (F1, F2)):
        expected = sorted(k * FM + j * rate for k in range(1, 5) for j in (-2, -1, 1, 2))
        np.testing.assert_allclose(sorted(bands[name].get_xdata()), expected, err_msg=name)
    driving, driven = (bands[name] for name in names)
    at = lambda line, freq: np.asarray(line.get_ydata())[np.argmin(np.abs(line.get_xdata() - freq))]  # noqa: E731
    assert at(driving, FM + F1) == pytest.approx(1e6 * S1, rel=1e-9)
    assert at(driven, FM - F2) == pytest.approx(1e6 * S2, rel=1e-9)


def test_spectrum_without_teeth_has_no_sidebands(response):
    (ax,) = axes_titled(response_figure(response), "DTE spectrum")
    assert not [line for line in ax.get_lines() if line.get_label().startswith("sidebands")]


def test_histories_whole_window_beside_four_mesh_periods(run_figure, response):
    """DTE [µm], mesh force [N] and gear centres [µm] over the whole window [ms] and, beside
    each, its first four mesh periods 4/fm, the same samples."""
    t_ms = 1e3 * response.time
    for what, unit, scale, values in (("dynamic transmission error", "[µm]", 1e6, response.dte),
                                      ("dynamic mesh force", "[N]", 1.0, response.mesh_force)):
        (whole,) = axes_titled(run_figure, what)
        assert whole.get_xlabel() == "time [ms]" and whole.get_ylabel().endswith(unit)
        assert whole.get_xlim() == pytest.approx((t_ms[0], t_ms[-1]))
        np.testing.assert_allclose(whole.get_lines()[0].get_ydata(), scale * values)
    zooms = axes_titled(run_figure, "first 4 mesh periods")
    assert len(zooms) == 3
    for zoom in zooms:
        low, high = zoom.get_xlim()
        assert low == pytest.approx(t_ms[0]) and (high - low) * 1e-3 * FM == pytest.approx(4.0)
        assert zoom.get_xlabel() == "time [ms]"
        assert np.max(zoom.get_lines()[0].get_xdata()) <= high * (1 + 1e-12)
    assert [ax.get_ylabel() for ax in zooms] == ["DTE $V_0^T u$ [µm]", "mesh force [N]",
                                                 "gear centre about mean [µm]"]
    assert run_figure.get_suptitle() == f"stand-in at {RPM:g} rpm"


def test_run_figure_legends_outside(run_figure):
    assert legends_outside(run_figure) == 2  # the gear centres' and the spectrum's


def test_train_run_draws_every_pair_by_name(response):
    """A train's run: every pair's DTE and mesh force, named in legends outside the data; the
    gear centres and the spectrum are the first pair's, said in their titles."""
    from dataclasses import replace

    train = replace(response, pair_names=("stage1", "stage2"),
                    pair_dte=np.stack([response.dte, 0.5 * response.dte], 1),
                    pair_mesh_force=np.stack([response.mesh_force, 2 * response.mesh_force], 1))
    fig = response_figure(train, teeth=TEETH)
    (zoom, force_zoom, _) = axes_titled(fig, "first 4 mesh periods")
    for ax, pair_values in ((zoom, 1e6 * train.pair_dte), (force_zoom, train.pair_mesh_force)):
        assert [line.get_label() for line in ax.get_lines()] == ["stage1", "stage2"]
        second = ax.get_lines()[1].get_ydata()  # the zoom's samples: the window's first
        np.testing.assert_allclose(second, pair_values[:len(second), 1])
    assert axes_titled(fig, "DTE spectrum (stage1)") and axes_titled(fig, "gear-centre motion (stage1)")
    assert legends_outside(fig) == 4


def sweep_result(gamma: bool = True) -> gj.SweepResult:
    rpm = np.linspace(300.0, 600.0, 4)
    gear = np.stack([1e-7 * rpm / 300, 2e-7 * rpm / 300], axis=1)
    stats = {"dte_rms_m": 1e-6 * rpm / 300, "dte_pp_m": 3e-6 * rpm / 300, "loa_rms_m": gear,
             "oloa_rms_m": 0.1 * gear}
    extra = {"gamma_loa": np.stack([1e-6 * rpm, -2e-6 * rpm], 1),
             "gamma_oloa": np.stack([2e-5 * rpm, 1e-5 * rpm], 1)} if gamma else {}
    return gj.SweepResult(rpm=rpm, coupling="both" if gamma else "full", stats=stats,
                          meta={"modes": 4}, **extra)


def test_sweep_figure_gamma_in_percent():
    """Γ of both gears, LOA and OLOA, drawn as 100 × the sweep's Γ, its axis in %."""
    result = sweep_result()
    fig = sweep_figure(result, title="stand-in")
    (ax,) = axes_titled(fig, "effect of the coupling terms")
    assert ax.get_ylabel() == "Γ = (R′ − R)/R′ [%]"
    drawn = {line.get_label(): line.get_ydata() for line in ax.get_lines()}
    for g, gear in enumerate(("driving", "driven")):
        np.testing.assert_allclose(drawn[f"Γ LOA, {gear} gear"], 100 * result.gamma_loa[:, g])
        np.testing.assert_allclose(drawn[f"Γ OLOA, {gear} gear"], 100 * result.gamma_oloa[:, g])
    (dte,) = axes_titled(fig, "dynamic transmission error")
    assert dte.get_ylabel() == "DTE [µm]"
    np.testing.assert_allclose(dte.get_lines()[0].get_ydata(), 1e6 * result.stats["dte_rms_m"])
    assert fig.axes[2].get_xlabel() == "input speed [rpm]"
    assert legends_outside(fig) == 3
    assert len(sweep_figure(sweep_result(gamma=False)).axes) == 2


def test_sweep_table_gamma_in_percent():
    """The text table's Γ columns of the driving gear: 100 × the sweep's Γ, headed [%]."""
    result = sweep_result()
    lines = result.table("stand-in").splitlines()
    assert "Γ LOA 1 [%]" in lines[1] and "Γ OLOA 1 [%]" in lines[1]
    rows = np.array([[float(v) for v in line.split()[-2:]] for line in lines[2:]])
    np.testing.assert_allclose(rows, 100 * np.stack([result.gamma_loa[:, 0], result.gamma_oloa[:, 0]], 1),
                               rtol=5e-3)


def test_response_curve_legends_outside():
    rpm = np.linspace(100.0, 200.0, 11)
    zeros = np.zeros_like(rpm)
    stable = rpm < 150
    curve = gj.ResponseCurve(rpm=rpm, dte_rms_m=1e-6 * (1 + rpm / 100), dte_pp_m=3e-6 + zeros,
                             mesh_force_rms_n=10 + zeros, mesh_force_min_n=100 + zeros,
                             separation_fraction=0.1 + zeros, back_contact_fraction=0.05 + zeros,
                             floquet_max=np.where(stable, 0.5, 1.5), stable=stable,
                             folds_rpm=np.array([150.0]), harmonics=8)
    assert legends_outside(response_curve_figure(curve)) == 2


NAMES = ("damping.ratio", "pair.backlash_um")


def grid_result(*values, rpm=np.linspace(300.0, 600.0, 5)) -> gj.GridResult:
    """A stand-in grid over ``values`` (one array per parameter of ``NAMES``) × ``rpm`` whose
    statistics are distinct per point."""
    shape = tuple(len(v) for v in values) + (len(rpm),)
    base = np.arange(1.0, np.prod(shape) + 1).reshape(shape)
    stats = {"dte_rms_m": 1e-7 * base, "loa_rms_m": np.stack([1e-8 * base, 2e-8 * base], -1),
             "gamma_oloa": np.stack([1e-3 * base, -1e-3 * base], -1)}
    return gj.GridResult(names=NAMES[:len(values)], axes=tuple(np.asarray(v, float) for v in values),
                         rpm=rpm, coupling="both", stats=stats, status=np.zeros(shape, int),
                         meta={"process": 0, "groups": 1, "modes": [4]})


def test_grid_lines_one_per_parameter_value():
    """One parameter × speeds: one line per value over the speed [rpm], 1e6 × the DTE RMS [µm],
    a colour bar naming the values."""
    result = grid_result([0.01, 0.02, 0.03])
    fig = grid_figure(result, title="stand-in")
    ax, bar = fig.axes
    lines = ax.get_lines()
    assert len(lines) == 3
    for line, row in zip(lines, result.stats["dte_rms_m"]):
        np.testing.assert_allclose(line.get_xdata(), result.rpm)
        np.testing.assert_allclose(line.get_ydata(), 1e6 * row)
    assert len({line.get_color() for line in lines}) == 3
    assert ax.get_xlabel() == "input speed [rpm]" and ax.get_ylabel() == "DTE RMS [µm]"
    assert bar.get_ylabel() == "damping.ratio [–]"
    np.testing.assert_allclose(bar.get_yticks(), [0.01, 0.02, 0.03])


def test_grid_gamma_in_percent_of_the_chosen_gear():
    result = grid_result([0.01, 0.02])
    ax = grid_figure(result, key="gamma_oloa", gear=1).axes[0]
    assert ax.get_ylabel() == "Γ OLOA, driven gear [%]"
    np.testing.assert_allclose(ax.get_lines()[1].get_ydata(), 100 * result.stats["gamma_oloa"][1, :, 1])


def test_grid_map_of_two_parameters():
    """Two parameters at one speed: a map (QuadMesh) shaped (first axis, second axis), 1e6 ×
    the DTE RMS, its colour bar in µm; the fixed speed in the title."""
    result = grid_result([0.01, 0.02, 0.03], [0.0, 10.0, 20.0, 30.0], rpm=np.array([420.0]))
    fig = grid_figure(result)
    ax, bar = fig.axes
    (mesh,) = ax.collections
    assert type(mesh).__name__ == "QuadMesh"
    assert mesh.get_array().shape == (3, 4)
    np.testing.assert_allclose(mesh.get_array(), 1e6 * result.stats["dte_rms_m"][..., 0])
    assert ax.get_xlabel() == "pair.backlash_um [µm]" and ax.get_ylabel() == "damping.ratio [–]"
    assert bar.get_ylabel() == "DTE RMS [µm]" and "420 rpm" in ax.get_title()


def test_grid_map_of_a_parameter_over_speed_on_request():
    result = grid_result([0.01, 0.02])
    ax = grid_figure(result, kind="map").axes[0]
    assert ax.collections[0].get_array().shape == (2, 5) and ax.get_xlabel() == "input speed [rpm]"


@pytest.mark.parametrize("options, words", [
    ({"key": "nonsense_m"}, ["'nonsense_m'", "dte_rms_m", "gamma_oloa"]),
    ({"key": "loa_rms_m", "gear": 2}, ["gear = 2", "0 (driving) or 1 (driven)"]),
    ({"kind": "surface"}, ["'surface'", "'lines' or 'map'"]),
])
def test_grid_figure_bad_options(options, words):
    with pytest.raises(gj.ModelError) as err:
        grid_figure(grid_result([0.01, 0.02]), **options)
    assert all(word in str(err.value) for word in words)


def test_grid_of_three_varying_axes_is_refused():
    with pytest.raises(gj.ModelError, match="varies 3 axes"):
        grid_figure(grid_result([0.01, 0.02], [0.0, 10.0]))


@pytest.fixture
def stand_in_grid(monkeypatch):
    """``gearjax sweep --param`` with ``grid_sweep`` replaced by ``grid_result``'s stand-in."""
    calls = []

    def grid_sweep(system, params, rpm, **options):
        calls.append(params)
        return grid_result(*params.values(), rpm=rpm)

    monkeypatch.setattr("gearjax._grid.grid_sweep", grid_sweep)
    return calls


def test_cli_grid_plot(tmp_path, capsys, stand_in_grid):
    plot = tmp_path / "grid.png"
    code = main(["sweep", "yu2017", "--rpm", "300:600:5", "--param", "damping.ratio=0.01:0.03:3",
                 "--coupling", "both", "--output", str(tmp_path / "g.npz"), "--plot", str(plot),
                 "--plot-key", "gamma_oloa"])
    assert code == 0, capsys.readouterr().err
    assert plot.read_bytes()[:4] == b"\x89PNG" and len(stand_in_grid) == 1


@pytest.mark.parametrize("argv, words", [
    (["--param", "damping.ratio=0.01:0.03:3", "--plot-key", "gamma_oloa"],
     ["--plot-key 'gamma_oloa'", "--coupling full", "valid: dte_rms_m"]),
    (["--param", "damping.ratio=0.01:0.03:3", "--param", "pair.backlash_um=0:10:2"],
     ["varies 3", "damping.ratio, pair.backlash_um, --rpm"]),
    (["--plot-key", "dte_pp_m"], ["--param grid"]),
])
def test_cli_grid_plot_refused_before_computing(tmp_path, capsys, stand_in_grid, argv, words):
    code = main(["sweep", "yu2017", "--rpm", "300:600:5", "--output", str(tmp_path / "g.npz"),
                 "--plot", str(tmp_path / "g.png"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and all(word in err for word in words), err
    assert not stand_in_grid


def test_cli_plot_key_needs_plot(tmp_path, capsys, stand_in_grid):
    code = main(["sweep", "yu2017", "--rpm", "300:600:5", "--param", "damping.ratio=0.01:0.03:3",
                 "--output", str(tmp_path / "g.npz"), "--plot-key", "dte_pp_m"])
    assert code == 2 and "give --plot too" in capsys.readouterr().err and not stand_in_grid


def test_a_runs_own_teeth_place_the_sidebands(tmp_path, capsys, monkeypatch):
    """``simulate --plot`` draws the first pair's shaft-rate sidebands from the run's own
    ``teeth`` (``Response.teeth``, which ``simulate`` sets): the same markers as given by hand."""
    import dataclasses

    response = dataclasses.replace(synthetic_response(), teeth=TEETH)
    by_hand = synthetic_response()
    marks = [[line.get_xdata().tolist() for line in fig.axes[-1].lines if line.get_marker() in "v^"]
             for fig in (response_figure(response), response_figure(by_hand, teeth=TEETH))]
    assert marks[0] == marks[1] and marks[0]
    monkeypatch.setattr("gearjax._simulate.simulate", lambda system, **options: response)
    plot = tmp_path / "run.png"
    assert main(["simulate", "yu2017", "--plot", str(plot)]) == 0, capsys.readouterr().err
    assert plot.read_bytes()[:4] == b"\x89PNG"


def gallery():
    """docs/gallery.py as a module (it is a script, not part of the package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "docs" / "gallery.py"
    spec = importlib.util.spec_from_file_location("gallery", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_gallery_entries_are_valid_commands_and_the_page_is_current(tmp_path):
    """Every gallery entry is a gearjax command line the parser takes, plotting to its own
    file; docs/gallery.md is the page the entries make, each figure there."""
    from gearjax._cli import _parser

    module = gallery()
    names = [name for name, _, _ in module.ENTRIES]
    assert len(set(names)) == len(names)
    for name, _, argv in module.ENTRIES:
        flag = argv[argv.index("{png}") - 1]
        assert argv.count("{png}") == 1 and flag in ("--plot", "--shapes"), name
        args = _parser().parse_args([w.replace("{png}", str(tmp_path / f"{name}.png"))
                                     .replace("{scratch}", str(tmp_path)) for w in argv])
        assert getattr(args, flag[2:]) == tmp_path / f"{name}.png"
        assert (module.FOLDER / f"{name}.png").is_file(), f"python3 docs/gallery.py {name} draws it"
    assert module.PAGE.read_text(encoding="utf-8") == module.page(module.ENTRIES)


def test_every_figure_is_public():
    """Each figure function of gearjax._plot is reachable as gearjax.NAME (imported lazily)."""
    import inspect

    import gearjax
    from gearjax import _plot

    drawn = {name for name, f in inspect.getmembers(_plot, inspect.isfunction)
             if f.__module__ == _plot.__name__ and name.endswith("_figure") and name != "new_figure"}
    assert drawn == set(gearjax.FIGURES)
    assert all(getattr(gearjax, name) is getattr(_plot, name) for name in drawn)


def test_analysis_figures_keep_their_legends_off_the_data():
    """The FRF, unbalance, stability, fit and optimisation figures, on stand-in results."""
    from gearjax._fit import FitResult, Measurement
    from gearjax._frf import FrequencyResponse, UnbalanceResponse
    from gearjax._optimise import OptimisationResult
    from gearjax._stability import StabilityResult

    hz = np.linspace(0.0, 2000.0, 201)
    h = 1.0 / (1.0 - (hz / 640.0) ** 2 + 0.04j * hz / 640.0)
    frf = FrequencyResponse(rpm=420.0, pair="mesh", frequency_hz=hz, dte_per_error=h,
                            mesh_force_per_error_n_per_m=2e8 * (1 - h), dte_per_force_m_per_n=h / 2e8,
                            mean_mesh_stiffness_n_per_m=2e8, natural_frequencies_hz=np.array([640.0]),
                            retained_modes=12, cutoff_hz=2000.0)
    rpm = np.linspace(500.0, 5000.0, 10)
    amplitude = 1e-9 * np.stack([rpm, 2 * rpm], axis=1)
    unbalance = UnbalanceResponse(rpm=rpm, gears=("pinion", "wheel"), pairs=("mesh", "mesh"),
                                  eccentricity_m=np.array([1e-6, 1e-6]), assumed=True,
                                  frequency_hz=np.stack([rpm / 60, rpm / 120], axis=1),
                                  force_n=amplitude * 1e3, loa_amplitude_m=amplitude,
                                  oloa_amplitude_m=amplitude / 2, dte_amplitude_m=amplitude / 3)
    stability = StabilityResult(rpm=rpm, floquet_max=np.linspace(0.9, 1.1, 10), harmonics=(9,), modes=(6,))
    t = np.linspace(0.0, 1e-2, 50)
    data = Measurement("dte", t, 1e-6 * np.sin(t * 6e3), source="measured.csv")
    fit = FitResult(names=("pair.profile_error_um",), estimates=np.array([7.0]), uncertainty=np.array([0.1]),
                    covariance=np.array([[0.01]]), loss=0.1, starts=[], measurement=data,
                    fitted=0.9 * data.values, rpm=np.array([420.0]))
    width = "pair.face_width_mm"
    history = [{"step": k, "objective": 1e-6 / (k + 1), "parameters": {width: 20.0 - k}} for k in range(4)]
    optimised = OptimisationResult(response="dte_rms", reduce="mean", rpm=rpm[:2], names=(width,),
                                   initial=1e-6, final=2.5e-7, initial_parameters={width: 20.0},
                                   parameters={width: 17.0}, history=history, best_step=3)
    for result, legends in ((frf, 1), (unbalance, 2), (stability, 1), (fit, 1), (optimised, 1)):
        assert legends_outside(result.figure()) == legends, type(result).__name__
