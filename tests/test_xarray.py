"""Results in the engineer's own tools: every result converts to an xarray Dataset with named
dimensions, coordinates and units, and the dataset writes to netCDF (gearjax._files.dataset);
a parameter grid saves to zarr as to .npz."""

import sys

import numpy as np
import pytest

import gearjax as gj
from gearjax._fit import FitResult, Measurement
from gearjax._frf import FrequencyResponse, UnbalanceResponse
from gearjax._grid import GridResult, _check_destinations
from gearjax._optimise import OptimisationResult
from gearjax._response_curve import ResponseCurve
from gearjax._sensitivity import Sensitivity
from gearjax._simulate import Response
from gearjax._stability import StabilityResult
from gearjax._sweep import SweepResult
from gearjax._validation import ModelError

xr = pytest.importorskip("xarray")

EF, K0 = "pair.profile_error_um", "pair.k0_n_per_m"


def _round_trip(ds, path):
    """``ds`` written to netCDF and read back (into memory: the file is closed)."""
    ds.to_netcdf(path)
    with xr.open_dataset(path) as back:
        return back.load()


def _sweep():
    rpm = np.array([900.0, 1100.0])
    stats = {"dte_rms_m": np.array([1e-6, 2e-6]), "dynamic_factor": np.array([1.1, 1.3]),
             "mesh_force_rms_n": np.array([5.0, 6.0]), "loa_rms_m": np.array([[1e-7, 2e-7], [3e-7, 4e-7]]),
             "pair_dte_rms_m": np.array([[1e-6, 3e-6], [2e-6, 4e-6]]),
             "pair_loa_rms_m": np.arange(8.0).reshape(2, 2, 2), "status": np.zeros(2, int)}
    return SweepResult(rpm=rpm, coupling="both", stats=stats,
                       simplified={"dte_rms_m": np.array([1.5e-6, 2.5e-6])},
                       gamma_loa=np.full((2, 2), 0.01), gamma_oloa=np.full((2, 2), 0.02),
                       method="harmonic", pair_names=("stage1", "stage2"),
                       mesh_frequency_hz=np.array([[300.0, 150.0], [366.0, 183.0]]))


def test_a_sweep_is_a_dataset_over_rpm_gear_and_pair(tmp_path):
    result = _sweep()
    ds = result.to_xarray()
    assert ds["dte_rms_m"].dims == ("rpm",) and ds["dte_rms_m"].attrs["units"] == "m"
    assert ds["loa_rms_m"].dims == ("rpm", "gear") and list(ds["gear"].values) == ["driving", "driven"]
    assert ds["pair_dte_rms_m"].dims == ("rpm", "pair") and list(ds["pair"].values) == ["stage1", "stage2"]
    assert ds["pair_loa_rms_m"].dims == ("rpm", "pair", "gear")
    assert ds["mesh_force_rms_n"].attrs["units"] == "N" and ds["dynamic_factor"].attrs["units"] == "1"
    assert ds["mesh_frequency_hz"].attrs["units"] == "Hz" and ds["rpm"].attrs["units"] == "rpm"
    np.testing.assert_array_equal(ds["simplified_dte_rms_m"], [1.5e-6, 2.5e-6])
    np.testing.assert_array_equal(ds["gamma_oloa"], result.gamma_oloa)
    np.testing.assert_array_equal(ds["pair_dte_rms_m"].sel(pair="stage2"), [3e-6, 4e-6])
    assert ds.attrs == {"coupling": "both", "method": "harmonic"}
    path = tmp_path / "sweep.nc"
    ds.to_netcdf(path)
    with xr.open_dataset(path) as back:
        np.testing.assert_array_equal(back["pair_loa_rms_m"], result.stats["pair_loa_rms_m"])
        assert back["dte_rms_m"].attrs["units"] == "m"


def test_a_run_is_a_dataset_over_time_named_as_its_csv(tmp_path):
    n = 8
    t = np.linspace(0.0, 7e-3, n)
    dte = 1e-6 * np.sin(2 * np.pi * t / 7e-3)
    force = 100.0 + 10.0 * np.cos(2 * np.pi * t / 7e-3)
    centres = np.stack([dte, 2 * dte], axis=1)
    response = Response(rpm=600.0, time=t, dte=dte, dte_transverse=dte, mesh_force=force,
                        mesh_stiffness=np.full(n, 2e8), loa=centres, oloa=0.5 * centres, steps=0,
                        modes=6, pair_names=("mesh",), pair_dte=dte[:, None], pair_mesh_force=force[:, None],
                        pair_mesh_stiffness=np.full((n, 1), 2e8), pair_loa=centres[:, None],
                        pair_oloa=0.5 * centres[:, None], mesh_frequency_hz=(300.0,))
    ds = response.to_xarray()
    columns = response.csv_columns()
    np.testing.assert_array_equal(ds["time_s"], columns["time_s"])
    np.testing.assert_array_equal(ds["loa_m"].sel(gear="driven"), columns["loa_driven_m"])
    assert ds["mesh_stiffness_n_per_m"].attrs["units"] == "N/m" and ds["time_s"].attrs["units"] == "s"
    assert ds["pair_oloa_m"].dims == ("time_s", "pair", "gear")
    # the summary's numbers as attributes: the peak force over the mean one is Kv
    assert ds.attrs["mesh_force_max_n"] == pytest.approx(110.0)
    assert ds.attrs["dynamic_factor"] == pytest.approx(110.0 / np.mean(force))
    ds.to_netcdf(tmp_path / "run.nc")


def test_an_frf_is_a_dataset_over_frequency_with_amplitude_and_phase(tmp_path):
    hz = np.array([0.0, 500.0, 1000.0])
    h = np.array([1.0, 0.5 - 2.0j, -0.1 + 0.2j])
    response = FrequencyResponse(rpm=420.0, pair="mesh", frequency_hz=hz, dte_per_error=h,
                                 mesh_force_per_error_n_per_m=2e8 * (1 - h), dte_per_force_m_per_n=h / 2e8,
                                 mean_mesh_stiffness_n_per_m=2e8, natural_frequencies_hz=np.array([640.0]),
                                 retained_modes=12, cutoff_hz=2000.0)
    ds = response.to_xarray()
    columns = response.csv_columns()
    assert set(ds.data_vars) == set(columns) - {"frequency_hz"} | {"natural_frequencies_hz"}
    for key, values in columns.items():
        np.testing.assert_array_equal(ds[key], values, err_msg=key)
    assert ds["dte_per_error_amplitude_m_per_m"].dims == ("frequency_hz",)
    assert ds["frequency_hz"].attrs["units"] == "Hz" and ds["dte_per_error_phase_deg"].attrs["units"] == "deg"
    assert ds["dte_per_error_amplitude_m_per_m"].attrs["units"] == "1"
    assert ds["mesh_force_per_error_amplitude_n_per_m"].attrs["units"] == "N/m"
    assert ds["dte_per_force_amplitude_m_per_n"].attrs["units"] == "m/N"
    assert ds["natural_frequencies_hz"].dims == ("natural",) and ds.attrs["peak_hz"] == 500.0
    np.testing.assert_array_equal(ds["dte_per_error_real_m_per_m"] + 1j * ds["dte_per_error_imag_m_per_m"], h)
    back = _round_trip(ds, tmp_path / "frf.nc")
    np.testing.assert_array_equal(back["dte_per_force_phase_deg"], columns["dte_per_force_phase_deg"])
    assert back.attrs["pair"] == "mesh" and back["natural_frequencies_hz"].attrs["units"] == "Hz"


def test_an_unbalance_response_is_a_dataset_over_rpm_and_gear(tmp_path):
    rpm = np.array([0.0, 1000.0, 2000.0])
    amplitude = np.array([[0.0, 0.0], [1e-7, 2e-7], [3e-7, 5e-7]])
    response = UnbalanceResponse(rpm=rpm, gears=("pinion", "wheel"), pairs=("mesh", "mesh"),
                                 eccentricity_m=np.array([1e-6, 1e-6]), assumed=True,
                                 frequency_hz=np.stack([rpm / 60, rpm / 120], axis=1),
                                 force_n=np.array([[0.0, 0.0], [1.0, 0.5], [4.0, 2.0]]),
                                 loa_amplitude_m=amplitude, oloa_amplitude_m=amplitude / 2,
                                 dte_amplitude_m=amplitude / 3)
    ds = response.to_xarray()
    assert ds["loa_amplitude_m"].dims == ("rpm", "gear") and list(ds["gear"].values) == ["pinion", "wheel"]
    assert ds["force_n"].attrs["units"] == "N" and ds["frequency_hz"].attrs["units"] == "Hz"
    assert ds["eccentricity_m"].dims == ("gear",) and ds["eccentricity_m"].attrs["units"] == "m"
    assert "pair" in ds.coords and list(ds["pair"].values) == ["mesh", "mesh"]
    assert ds.attrs["assumed_eccentricity"] == 1 and ds.attrs["note"] == response.note
    for key, values in response.csv_columns().items():
        gear, _, stat = key.partition("_")
        np.testing.assert_array_equal(ds[stat].sel(gear=gear) if stat else ds["rpm"], values, err_msg=key)
    back = _round_trip(ds, tmp_path / "unbalance.nc")
    np.testing.assert_array_equal(back["dte_amplitude_m"], amplitude / 3)


@pytest.fixture(scope="module")
def yu2017():
    return gj.load_model("yu2017")


def test_modes_are_a_dataset_over_mode_node_and_direction(yu2017, tmp_path):
    from gearjax._modal import modal

    result = modal(yu2017, n_modes=4)
    ds = result.to_xarray()
    n = len(result.frequencies_hz)
    np.testing.assert_array_equal(ds["mode"], np.arange(1, n + 1))
    np.testing.assert_array_equal(ds["frequencies_hz"], result.frequencies_hz)
    assert list(ds["labels"].values) == list(result.labels) and list(ds["whirl"].values) == list(result.whirl)
    assert ds["frequencies_hz"].attrs["units"] == "Hz" and ds["mode_shape_real"].attrs["units"] == "1"
    assert ds["mode_shape_real"].dims == ("mode", "node", "direction")
    complex_shapes = (ds["mode_shape_real"] + 1j * ds["mode_shape_imag"]).values
    np.testing.assert_array_equal(complex_shapes.reshape(n, -1).T, result.mode_shapes)
    assert ds["rigid_body_shape"].sizes["rigid"] == result.rigid_body_modes
    for shaft in result.shapes:
        on = ds["node_shaft"].values == shaft.name
        for k in ("x", "y", "theta_z"):
            np.testing.assert_array_equal(ds[f"shape_{k}"].values[:, on], getattr(shaft, k))
        np.testing.assert_allclose(ds["position_m"].values[on], shaft.position_mm / 1e3, rtol=1e-15)
    assert ds["position_m"].attrs["units"] == "m" and "position_m" in ds.coords
    assert list(ds["shaft"].values) == [s.name for s in result.shapes]
    j, motion = 1, "torsional"
    np.testing.assert_array_equal(ds["energy"].sel(shaft=result.shapes[j].name, motion=motion),
                                  [share[(j, motion)] for share in result.energy])
    assert "damping_ratios" not in ds and ds.attrs["rigid_body_modes"] == result.rigid_body_modes
    damped = modal(yu2017, n_modes=3, damping=True)
    dd = damped.to_xarray()
    np.testing.assert_array_equal(dd["damping_ratios"], damped.damping_ratios)
    np.testing.assert_array_equal(dd["log_decrements"], damped.log_decrements)
    np.testing.assert_array_equal(dd["unstable"], damped.unstable.astype(int))
    np.testing.assert_array_equal(dd["eigenvalue_real"] + 1j * dd["eigenvalue_imag"], damped.eigenvalues)
    assert dd["eigenvalue_real"].attrs["units"] == "1/s" and dd.attrs["damping"] == "model"
    back = _round_trip(dd, tmp_path / "modal.nc")
    assert list(back["labels"].values) == list(damped.labels) and back["unstable"].dtype.kind == "i"


def test_a_campbell_diagram_is_a_dataset_over_rpm_branch_and_critical(yu2017, tmp_path):
    from gearjax._modal import campbell

    result = campbell(yu2017, [0.0, 3000.0, 6000.0], n_modes=4)
    ds = result.to_xarray()
    assert ds["frequencies_hz"].dims == ("rpm", "mode") and ds["branches_hz"].dims == ("rpm", "branch")
    np.testing.assert_array_equal(ds["frequencies_hz"], result.frequencies_hz)
    np.testing.assert_array_equal(ds["branches_hz"], result.branches_hz)
    np.testing.assert_array_equal(ds["branch_mac"], result.branch_mac)
    assert list(ds["branch_labels"].values) == list(result.branch_labels)
    assert list(ds["branch_whirl"].values) == list(result.branch_whirl)
    assert ds["branch_slopes_hz_per_rpm"].attrs["units"] == "Hz/rpm" and ds["rpm"].attrs["units"] == "rpm"
    assert list(ds["excitation"].values) == [x.name for x in result.excitations]
    np.testing.assert_array_equal(ds["excitation_hz_per_rpm"], [x.hz_per_rpm for x in result.excitations])
    assert ds["excitation_hz_per_rpm"].attrs["units"] == "Hz/rpm"
    critical = result.critical_speeds()
    assert ds.sizes["critical"] == len(critical) > 0
    for key in ("excitation", "branch", "label", "whirl", "rpm", "frequency_hz"):
        assert ds[f"critical_{key}"].values.tolist() == [getattr(c, key) for c in critical], key
    assert ds["critical_rpm"].attrs["units"] == "rpm" and ds["critical_frequency_hz"].attrs["units"] == "Hz"
    assert ds.attrs["mesh_frequency_per_rpm"] == result.mesh_frequency_per_rpm
    back = _round_trip(ds, tmp_path / "campbell.nc")
    np.testing.assert_array_equal(back["critical_rpm"], [c.rpm for c in critical])


def test_stability_is_a_dataset_over_the_parameter_and_rpm(tmp_path):
    mu = np.array([[0.99, 1.2, np.nan], [0.5, 0.9, 1.0]])
    result = StabilityResult(rpm=np.array([400.0, 800.0, 1200.0]), floquet_max=mu, harmonics=(9, 11),
                             modes=(6, 7), param=EF, values=np.array([5.0, 10.0]))
    ds = result.to_xarray()
    assert ds["floquet_max"].dims == (EF, "rpm") and ds[EF].attrs["units"] == "um"
    np.testing.assert_array_equal(ds["floquet_max"], mu)
    np.testing.assert_array_equal(ds["stable"], [[1, 0, 0], [1, 1, 1]])
    assert ds["stable"].dtype == np.int8 and ds.attrs["param"] == EF and ds.attrs["harmonics"] == [9, 11]
    back = _round_trip(ds, tmp_path / "stability.nc")
    np.testing.assert_array_equal(back["stable"], result.stable.astype(int))
    single = StabilityResult(rpm=np.array([400.0]), floquet_max=np.array([0.9]), harmonics=(9,),
                             modes=(6,)).to_xarray()
    assert single["floquet_max"].dims == ("rpm",) and "param" not in single.attrs


def test_a_response_curve_is_a_dataset_over_its_points(tmp_path):
    rpm = np.array([400.0, 500.0, 480.0, 600.0])  # turning back at a fold
    curve = ResponseCurve(rpm=rpm, dte_rms_m=np.array([1e-6, 3e-6, 2e-6, 1e-6]),
                          dte_pp_m=np.ones(4) * 4e-6, mesh_force_rms_n=np.ones(4),
                          mesh_force_min_n=-np.ones(4), separation_fraction=np.array([0.0, 0.2, 0.1, 0.0]),
                          back_contact_fraction=np.zeros(4), floquet_max=np.array([0.9, 1.01, 0.95, 0.9]),
                          stable=np.array([True, False, True, True]), folds_rpm=np.array([500.0]),
                          harmonics=12, contact_smoothing_m=1e-7, approach_step_m=5e-8, resolved=True)
    ds = curve.to_xarray()
    assert ds["rpm"].dims == ("point",) and ds["rpm"].attrs["units"] == "rpm"
    np.testing.assert_array_equal(ds["rpm"], rpm)
    np.testing.assert_array_equal(ds["stable"], [1, 0, 1, 1])
    assert ds["folds_rpm"].dims == ("fold",) and ds["folds_rpm"].attrs["units"] == "rpm"
    assert ds["mesh_force_min_n"].attrs["units"] == "N" and ds["separation_fraction"].attrs["units"] == "1"
    assert ds.attrs["resolved"] == 1 and ds.attrs["contact_smoothing_m"] == 1e-7
    assert ds.attrs["harmonics"] == 12
    json = curve.to_json()
    for key in ("dte_rms_m", "dte_pp_m", "floquet_max", "separation_fraction"):
        np.testing.assert_array_equal(ds[key], json[key], err_msg=key)
    _round_trip(ds, tmp_path / "curve.nc")


def test_a_fit_is_a_dataset_of_measured_fitted_and_parameters(tmp_path):
    t = np.linspace(0.0, 1e-3, 5)
    data = Measurement("dte", t, 1e-6 * np.sin(t * 6e3), source="measured.csv")
    starts = [{"start": {EF: 5.0, K0: 2e8}, "estimate": {EF: 7.0, K0: 2.1e8}, "loss": 0.1,
               "iterations": 4, "evaluations": 9},
              {"start": {EF: 9.0, K0: 1e8}, "estimate": {EF: 7.1, K0: 2.0e8}, "loss": 0.2,
               "iterations": 6, "evaluations": 11}]
    covariance = np.array([[0.01, 1e3], [1e3, 1e12]])
    fit = FitResult(names=(EF, K0), estimates=np.array([7.0, 2.1e8]),
                    uncertainty=np.sqrt(np.diag(covariance)), covariance=covariance, loss=0.1,
                    starts=starts, measurement=data, fitted=0.9 * data.values, rpm=np.array([420.0]))
    ds = fit.to_xarray()
    assert ds["measured_dte_m"].dims == ("time_s",) and ds["time_s"].attrs["units"] == "s"
    assert ds["measured_dte_m"].attrs["units"] == "m" and ds["fitted_dte_m"].attrs["units"] == "m"
    np.testing.assert_array_equal(ds["fitted_dte_m"], fit.fitted)
    assert list(ds["parameter"].values) == [EF, K0] and list(ds["unit"].values) == ["um", "N/m"]
    np.testing.assert_array_equal(ds["estimates"].sel(parameter=K0), 2.1e8)
    assert "units" not in ds["estimates"].attrs  # µm and N/m: the unit coordinate says which
    assert ds["covariance"].dims == ("parameter", "parameter_2")
    np.testing.assert_array_equal(ds["covariance"], covariance)
    np.testing.assert_array_equal(ds["start_values"].sel(parameter=EF), [5.0, 9.0])
    np.testing.assert_array_equal(ds["start_iterations"], [4, 6])
    assert ds.attrs["rpm"] == 420.0 and ds.attrs["kind"] == "dte" and ds.attrs["source"] == "measured.csv"
    one = FitResult(names=(EF,), estimates=np.array([7.0]), uncertainty=np.array([0.1]),
                    covariance=np.array([[0.01]]), loss=0.1, starts=[], measurement=Measurement(
                        "dte_rms", np.array([400.0, 800.0]), np.array([1e-6, 2e-6])),
                    fitted=np.array([1.1e-6, 1.9e-6]), rpm=np.array([400.0, 800.0])).to_xarray()
    assert one["measured_dte_rms_m"].dims == ("rpm",) and one["estimates"].attrs["units"] == "um"
    assert one["covariance"].attrs["units"] == "(um)^2" and one.sizes["start"] == 0
    _round_trip(ds, tmp_path / "fit.nc")


def test_an_optimisation_is_a_dataset_over_steps_and_parameters(tmp_path):
    history = [{"step": k, "objective": 1e-6 / (k + 1), "parameters": {EF: 10.0 - k}} for k in range(3)]
    check = {"initial": 1e-6, "final": 4e-7, "improved": True, "initial_per_speed": [1e-6, 1e-6],
             "final_per_speed": [3e-7, 5e-7]}
    result = OptimisationResult(response="dte_rms", reduce="mean", rpm=np.array([400.0, 800.0]), names=(EF,),
                                initial=1e-6, final=1e-6 / 3, initial_parameters={EF: 10.0},
                                parameters={EF: 8.0}, history=history, best_step=2, check=check)
    ds = result.to_xarray()
    assert ds["objective"].dims == ("step",) and ds["objective"].attrs["units"] == "m"
    np.testing.assert_array_equal(ds["objective"], [h["objective"] for h in history])
    assert ds["parameter_value"].dims == ("step", "parameter")
    assert ds["parameter_value"].attrs["units"] == "um"
    np.testing.assert_array_equal(ds["parameter_value"].sel(parameter=EF), [10.0, 9.0, 8.0])
    assert float(ds["parameters"].sel(parameter=EF)) == 8.0 and float(ds["initial_parameters"][0]) == 10.0
    np.testing.assert_array_equal(ds["final_per_speed"].sel(rpm=800.0), 5e-7)
    assert ds["final_per_speed"].attrs["units"] == "m" and ds.attrs["check_improved"] == 1
    assert ds.attrs["best_step"] == 2 and ds.attrs["response"] == "dte_rms"
    _round_trip(ds, tmp_path / "optimise.nc")


def test_a_sensitivity_is_a_dataset_over_parameters(tmp_path):
    result = Sensitivity(names=(EF, K0), values={EF: 5.0, K0: 2e8}, value=1e-6,
                         gradient={EF: 0.2, K0: -1e-15}, gradient_per_unit={EF: 2e-7, K0: -1e-15},
                         response="dte_rms", reduce="mean", rpm=np.array([420.0]))
    ds = result.to_xarray()
    assert ds["gradient"].dims == ("parameter",) and list(ds["unit"].values) == ["um", "N/m"]
    np.testing.assert_array_equal(ds["gradient_per_unit"], [2e-7, -1e-15])
    np.testing.assert_array_equal(ds["values"], [5.0, 2e8])
    assert "units" not in ds["gradient"].attrs and ds.attrs["value"] == 1e-6 and ds.attrs["unit"] == "m"
    single = Sensitivity(names=(EF,), values={EF: 5.0}, value=1e-6, gradient={EF: 0.2},
                         gradient_per_unit={EF: 2e-7}, response="dte_rms", reduce="mean",
                         rpm=np.array([420.0])).to_xarray()
    assert single["gradient"].attrs["units"] == "m/m" and single["gradient_per_unit"].attrs["units"] == "m/um"
    assert single["values"].attrs["units"] == "um"
    _round_trip(ds, tmp_path / "sensitivity.nc")


def _grid():
    """A hand-built 2 (profile error) × 2 (speeds) grid, as ``grid_sweep`` assembles one."""
    rng = np.random.default_rng(0)
    stats = {"dte_rms_m": rng.random((2, 2)) * 1e-6, "mesh_force_rms_n": rng.random((2, 2)),
             "loa_rms_m": rng.random((2, 2, 2)) * 1e-7,
             "dynamic_factor": np.array([[1.1, np.nan], [1.2, 1.3]])}
    return GridResult((EF,), (np.array([5.0, 10.0]),), np.array([420.0, 900.0]), "full", stats,
                      np.array([[0, 4], [0, 0]]))


def test_a_grid_saves_to_zarr_as_to_npz(tmp_path):
    pytest.importorskip("zarr")
    grid = _grid()
    grid.save(tmp_path / "grid.npz")
    path = tmp_path / "grid.zarr"
    _check_destinations(path, tmp_path / "grid.zarr.chunks")
    for _ in range(2):  # the second save replaces the first store
        grid.save(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.npz", "grid.zarr"]  # nothing left over
    _check_destinations(path, tmp_path / "grid.zarr.chunks")  # a store is a folder: rewriting it is fine
    npz = gj.load_grid(tmp_path / "grid.npz")
    with xr.open_zarr(path) as back:
        for key in npz.stats:
            np.testing.assert_array_equal(back[key].values, npz.stats[key], err_msg=key)
            assert back[key].values.tobytes() == npz.stats[key].tobytes(), key
        np.testing.assert_array_equal(back["status"].values, npz.status)
        np.testing.assert_array_equal(back[EF].values, npz.axes[0])
        assert back["loa_rms_m"].dims == (EF, "rpm", "gear") and back[EF].attrs["units"] == "um"
        assert back["dte_rms_m"].attrs["units"] == "m" and back.attrs["coupling"] == "full"


def test_zarr_is_optional_and_the_cli_admits_it(tmp_path, monkeypatch, capsys):
    from gearjax._cli import main

    monkeypatch.setitem(sys.modules, "zarr", None)  # as if it were not installed
    with pytest.raises(ModelError, match="pip install zarr"):
        _grid().save(tmp_path / "grid.zarr")
    assert not list(tmp_path.iterdir())
    code = main(["sweep", "yu2017", "--rpm", "420:420:1", "--param", f"{EF}=5:10:2",
                 "--output", str(tmp_path / "grid.csv")])
    assert code == 2 and "FILE.npz, FILE.nc or FILE.zarr" in capsys.readouterr().err


def test_an_existing_zarr_store_is_a_valid_destination(tmp_path):
    """A rerun writes over the store an earlier run left, which is a folder, not a file."""
    from gearjax._files import check_writable

    store = tmp_path / "grid.zarr"
    _grid().save(store)
    check_writable(store)
    with pytest.raises(ModelError, match="is a directory, not a file"):
        check_writable(tmp_path)
