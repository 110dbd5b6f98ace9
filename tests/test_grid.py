"""Parameter grids (gearjax._grid, `gearjax sweep --param`): a grid equals the single runs it
batches, an interrupted sweep resumes to the same file, and bad --param inputs exit 2."""

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import gearjax as gj
from gearjax import _grid
from gearjax._cli import main
from gearjax._simulate import Settings

ECC, EF = "gear.driving.eccentricity_um", "pair.profile_error_um"
ARGS = ["sweep", "yu2017", "--rpm", "420:900:2", "--param", f"{ECC}=0:50:2", "--param", f"{EF}=5:10:2",
        "--cutoff-hz", "1500", "--chunk", "1"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted grid run through the CLI (in-process): its file and its JSON."""
    path = tmp_path_factory.mktemp("grid") / "ref.npz"
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main([*ARGS, "--output", str(path), "--json"]) == 0
    assert buffer.getvalue().count("\n") == 1  # exactly one JSON object
    return gj.load_grid(path), json.loads(buffer.getvalue())


def test_grid_equals_single_sweeps(reference):
    grid, out = reference
    assert grid.names == (ECC, EF) and grid.shape == (2, 2, 2)
    np.testing.assert_array_equal(grid.axes[0], [0, 50])
    np.testing.assert_array_equal(grid.rpm, [420, 900])
    assert grid.stats["loa_rms_m"].shape == (2, 2, 2, 2) and not np.any(grid.status)
    for i, ecc in enumerate(grid.axes[0]):
        for j, ef in enumerate(grid.axes[1]):
            design = gj.apply_overrides(gj.load_model("yu2017"), {ECC: ecc, EF: ef})
            single = gj.sweep(design, grid.rpm, cutoff_hz=1500)
            for key in _grid.STATISTICS:
                # A batched design rounds differently from a single one, so the adaptive steps
                # differ: agreement to ~the integrator's rtol (1e-5) on the state, exact when
                # e = 0. The OLOA motion is ~5e-5 of the state the tolerance scales, so its
                # relative difference is larger (1.004e-4 seen with jax 0.10.2).
                np.testing.assert_allclose(grid.stats[key][i, j], single.stats[key],
                                           rtol=5e-4 if key == "oloa_rms_m" else 1e-4,
                                           err_msg=f"{key} at {ECC}={ecc}, {EF}={ef}")
    # The profile error drives the DTE at these speeds: doubling ef about doubles it.
    ratio = grid.stats["dte_rms_m"][0, 1] / grid.stats["dte_rms_m"][0, 0]
    assert np.all((ratio > 1.8) & (ratio < 2.2))
    # --json holds the same content as the file.
    assert out["names"] == [ECC, EF] and out["axes"][EF] == [5.0, 10.0]
    for key in _grid.STATISTICS:
        np.testing.assert_array_equal(np.array(out[key]), grid.stats[key])
    np.testing.assert_array_equal(np.array(out["status"]), grid.status)


def test_killed_sweep_resumes_to_the_same_file(reference, tmp_path):
    grid, _ = reference
    path = tmp_path / "out.npz"
    chunks = tmp_path / "out.npz.chunks"
    command = [sys.executable, "-m", "gearjax", *ARGS, "--output", str(path)]
    # A persistent compilation cache lets the rerun skip most of the compile.
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": str(tmp_path / "cache"),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "OPENBLAS_NUM_THREADS": "1"}
    first = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    while not list(chunks.glob("chunk_*.npz")):
        assert first.poll() is None, first.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    first.send_signal(signal.SIGKILL)
    first.wait()
    first.stderr.close()
    assert not path.exists()  # interrupted before the end
    done = len(list(chunks.glob("chunk_*.npz")))
    assert 1 <= done < 8
    second = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    assert f"reusing {done} of 8 finished chunks" in second.stderr
    assert path.exists() and not chunks.exists()
    again = gj.load_grid(path)
    assert again.names == grid.names and again.coupling == "full"
    for key in grid.stats:
        np.testing.assert_array_equal(again.stats[key], grid.stats[key], err_msg=key)
    np.testing.assert_array_equal(again.status, grid.status)


def test_other_arguments_start_afresh(tmp_path, capsys):
    system = gj.load_model("yu2017")
    grid = _grid.axes(system, {EF: [5.0, 10.0]})
    settings = Settings(cutoff_hz=1500)
    digest = _grid.fingerprint(system, grid, [420.0], "full", settings, 1)
    assert digest == _grid.fingerprint(system, grid, [420.0], "full", settings, 1)
    for other in (_grid.fingerprint(gj.apply_overrides(system, {ECC: 10.0}), grid, [420.0], "full",
                                    settings, 1),
                  _grid.fingerprint(system, grid, [420.0], "both", settings, 1),
                  _grid.fingerprint(system, grid, [420.0], "full", Settings(cutoff_hz=2000), 1),
                  _grid.fingerprint(system, grid, [420.0], "full", settings, 2)):
        assert other != digest
    folder = tmp_path / "o.npz.chunks"
    identity = _grid._identity(system, grid, [420.0], "full", settings, 1)
    store = _grid._Store(folder, identity, 2)
    store.save(0, {"full/status": np.zeros(1)}, np.zeros((1, 2), dtype=np.int64))
    assert _grid._Store(folder, identity, 2).finished() == 1
    assert _grid._Store(folder, {**identity, "chunk": 2}, 2).finished() == 0
    assert "starting afresh" in capsys.readouterr().err


@pytest.mark.parametrize("param, message", [
    ("pair.helix_angel_deg=20:30:2", "unknown parameter 'pair.helix_angel_deg' (did you mean "),
    (f"{EF}=5:10:0", "COUNT = 0 is out of range"),
    (f"{EF}=5:10:2.5", "COUNT = '2.5' is not an integer"),
    (f"{EF}=5:x:2", "'x' is not a number"),
    (f"{EF}=5:5:3", "need STOP != START"),
    ("pair.teeth=40:50:4", "teeth must be whole numbers"),
    ("system.speed_rpm=100:200:2", "swept by rpm"),
])
def test_bad_param_exits_2(param, message, tmp_path, capsys):
    path = tmp_path / "o.npz"
    code = main(["sweep", "yu2017", "--rpm", "420:420:1", "--param", param, "--output", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and message in err, err
    if "unknown" in message:
        assert "valid names:" in err and "pair.helix_angle_deg" in err
    assert not path.exists() and not (tmp_path / "o.npz.chunks").exists()


def test_grid_needs_npz_output(capsys):
    code = main(["sweep", "yu2017", "--rpm", "420:420:1", "--param", f"{EF}=5:10:2"])
    assert code == 2 and "--param needs --output FILE.npz" in capsys.readouterr().err


def test_teeth_group_designs_by_plan():
    system = gj.load_model("yu2017")
    grid = _grid.axes(system, {EF: [5.0, 10.0], "pair.teeth": np.linspace(40, 50, 2)})
    groups = _grid._groups(system, grid, np.array([420.0]) * np.pi / 30, Settings(cutoff_hz=1500))
    assert len(groups) == 2
    for k, (z, group) in enumerate(zip((40, 50), groups)):
        assert [float(t) for t in group.system.pairs[0].teeth] == [z, z]
        # Z1 = Z2: one revolution per hunting period, 32 samples per mesh period
        assert group.run.revolutions == 1 and group.run.samples == 32 * z
        # flat design index = i_EF * 2 + i_teeth: each group holds one teeth value, both EF values
        np.testing.assert_array_equal(group.pairs[:, 0], [k, 2 + k])


def _computed_chunks():
    """A 2-design × 2-speed grid over EF and its flat statistics, all ones: a stand-in for the
    chunks a grid computes, to which each test adds its status codes."""
    grid = _grid.axes(gj.load_model("yu2017"), {EF: [5.0, 10.0]})
    flat = {f"full/{k}": np.ones((2, 2, 2) if k in ("loa_rms_m", "oloa_rms_m") else (2, 2))
            for k in _grid.STATISTICS}
    return grid, np.array([420.0, 900.0]), flat


def test_failed_points_are_nan_and_named():
    grid, rpm, flat = _computed_chunks()
    flat["full/status"] = np.array([[0, 0], [0, 4]])
    stats, status = _grid._assemble(grid, rpm, "full", flat)
    assert np.isnan(stats["dte_rms_m"][1, 1]) and np.all(np.isnan(stats["loa_rms_m"][1, 1]))
    assert np.sum(np.isnan(stats["dte_rms_m"])) == 1 and status[1, 1] == 4
    message = _grid._failures(grid, rpm, status, "o.npz")
    assert f"{EF}=10, 900 rpm" in message and "1 of 4 runs" in message and "[4]" in message


def test_failed_harmonic_points_are_nan_and_keep_the_solver_measures(tmp_path):
    grid, rpm, flat = _computed_chunks()
    flat["full/floquet_max"] = np.array([[0.9, 0.95], [1.2, 0.97]])
    flat["full/residual"] = np.array([[1e-14, 1e-3], [1e-14, 1e-14]])
    flat["full/harmonics"] = np.full((2, 2), 9)
    flat["full/status"] = np.array([[0, 98], [97, 0]])
    stats, status = _grid._assemble(grid, rpm, "full", flat)
    assert np.isnan(stats["dte_rms_m"][0, 1]) and np.isnan(stats["dte_rms_m"][1, 0])
    assert np.sum(np.isnan(stats["dte_rms_m"])) == 2
    # the solver's measures say why a point failed: kept, not masked
    np.testing.assert_array_equal(stats["floquet_max"], flat["full/floquet_max"])
    assert stats["harmonics"].dtype.kind == "i" and stats["residual"][0, 1] == 1e-3
    message = _grid._failures(grid, rpm, status, "o.npz")
    assert "2 of 4 runs" in message and "Floquet multiplier" in message and "did not converge" in message
    result = _grid.GridResult((EF,), (grid[0].values,), rpm, "full", stats, status, method="harmonic")
    result.save(tmp_path / "h.npz")
    loaded = gj.load_grid(tmp_path / "h.npz")
    assert loaded.method == "harmonic" and set(loaded.stats) == set(stats)
    assert loaded.to_json()["method"] == "harmonic" and loaded.to_json()["floquet_max"][1][0] == 1.2
    np.testing.assert_array_equal(loaded.status, status)


def test_grid_as_xarray_and_netcdf(reference, tmp_path):
    xr = pytest.importorskip("xarray")
    grid, _ = reference
    ds = grid.to_xarray()
    assert ds["dte_rms_m"].dims == (ECC, EF, "rpm") and ds["dte_rms_m"].attrs["units"] == "m"
    assert ds["loa_rms_m"].dims == (ECC, EF, "rpm", "gear")
    assert ds[ECC].attrs["units"] == "um" and ds["rpm"].attrs["units"] == "rpm"
    assert ds["mesh_force_rms_n"].attrs["units"] == "N" and ds.attrs["method"] == grid.method
    assert list(ds["gear"].values) == ["driving", "driven"]
    # selection by value, as an engineer reads it: 50 µm runout, 10 µm profile error, 900 rpm
    np.testing.assert_array_equal(ds["dte_rms_m"].sel({ECC: 50.0, EF: 10.0, "rpm": 900.0}),
                                  grid.stats["dte_rms_m"][1, 1, 1])
    path = tmp_path / "grid.nc"
    grid.save(path)
    with xr.open_dataset(path) as back:
        for key in grid.stats:
            np.testing.assert_array_equal(back[key].values, grid.stats[key], err_msg=key)
        np.testing.assert_array_equal(back["status"].values, grid.status)
        assert back["oloa_rms_m"].attrs["units"] == "m" and back[EF].attrs["units"] == "um"
