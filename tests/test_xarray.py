"""Results in the engineer's own tools: every result converts to an xarray Dataset with named
dimensions, coordinates and units, and the dataset writes to netCDF (gearjax._files.dataset)."""

import numpy as np
import pytest

from gearjax._simulate import Response
from gearjax._sweep import SweepResult

xr = pytest.importorskip("xarray")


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
