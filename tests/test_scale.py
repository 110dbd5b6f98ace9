"""Grids over several devices and processes (gearjax._distributed, docs/scale.md): four CPU
devices, two processes of one distributed run, and a run killed half-way and resumed on another
process count all write the very bytes of the one-device, one-process grid file.

Each run is a `gearjax sweep --param` process of its own: the device count is fixed when a
process starts JAX, and a distributed run is several processes."""

import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import gearjax as gj

ECC, EF = "gear.driving.eccentricity_um", "pair.profile_error_um"
GRID = ["sweep", "yu2017", "--rpm", "420:900:2", "--param", f"{ECC}=0:50:2", "--param",
        f"{EF}=5:10:2", "--cutoff-hz", "1500", "--chunk", "1"]
CHUNKS = 8  # 2 × 2 designs × 2 speeds, one run a chunk


def _env(devices: int = 1, **extra) -> dict:
    env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}", **extra}
    env.pop("JAX_PLATFORMS", None)
    return env


def _gearjax(args, env, **kw):
    return subprocess.Popen([sys.executable, "-m", "gearjax", *args], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def _finish(procs, timeout=600):
    out = [p.communicate(timeout=timeout) for p in procs]
    for p, (_, stderr) in zip(procs, out):
        assert p.returncode == 0, stderr[-3000:]
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _distributed(args, processes: int):
    """One distributed run of ``processes`` local processes (the launch of docs/scale.md)."""
    address = f"127.0.0.1:{_free_port()}"
    return [_gearjax([*args, "--distributed"], _env(
        JAX_COORDINATOR_ADDRESS=address, JAX_NUM_PROCESSES=str(processes), JAX_PROCESS_ID=str(i)))
        for i in range(processes)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The grid file of one process on one device."""
    path = tmp_path_factory.mktemp("scale") / "one.npz"
    _finish([_gearjax([*GRID, "--output", str(path)], _env())])
    return path.read_bytes()


def test_four_devices_write_the_one_device_file(reference, tmp_path):
    files = {n: tmp_path / f"{n}.npz" for n in (1, 4)}
    for n, path in files.items():  # one process of four CPU devices, sharded over 1 and 4
        _finish([_gearjax([*GRID, "--output", str(path), "--devices", str(n)], _env(devices=4))])
    assert files[4].read_bytes() == files[1].read_bytes()
    grid = gj.load_grid(files[4])
    assert grid.shape == (2, 2, 2) and not np.any(grid.status)
    assert np.all(np.isfinite(grid.stats["dte_rms_m"]))
    # a process started with one CPU device splits XLA's threads otherwise (its sums round
    # otherwise in the last bits, 2.4e-13 of the smallest OLOA RMS), whatever the sharding
    one = _grid_of(reference, tmp_path)
    np.testing.assert_array_equal(grid.status, one.status)
    for key, values in grid.stats.items():
        if key == "residual":  # a norm of round-off, ~1e-14: to its own size
            np.testing.assert_allclose(values, one.stats[key], rtol=0, atol=1e-15)
        else:
            np.testing.assert_allclose(values, one.stats[key], rtol=1e-12, atol=0, err_msg=key)


def _grid_of(data: bytes, folder):
    path = folder / "reference.npz"
    path.write_bytes(data)
    return gj.load_grid(path)


def test_two_processes_write_the_one_process_file(reference, tmp_path):
    path = tmp_path / "two.npz"
    (lead, _), (other, _) = _finish(_distributed([*GRID, "--output", str(path)], 2))
    assert path.read_bytes() == reference
    assert "8 runs in" in lead and other == ""  # process 0 reports, on a clean stdout
    assert not (tmp_path / "two.npz.chunks").exists()


def test_a_killed_run_resumes_on_another_process_count(reference, tmp_path):
    path = tmp_path / "resumed.npz"
    folder = tmp_path / "resumed.npz.chunks"
    procs = _distributed([*GRID, "--output", str(path)], 2)
    deadline = time.monotonic() + 600
    while len(list(folder.glob("chunk_*.npz"))) < 2:
        assert time.monotonic() < deadline and all(p.poll() is None for p in procs), \
            "the distributed run ended before it was killed"
        time.sleep(0.05)
    for p in procs:
        p.kill()
        p.communicate()
    written = len(list(folder.glob("chunk_*.npz")))
    assert 2 <= written < CHUNKS and not path.exists()
    # without --chunk: the folder's own chunk size is kept (automatic would be 16)
    assert GRID[-2:] == ["--chunk", "1"]
    ((_, stderr),) = _finish([_gearjax([*GRID[:-2], "--output", str(path)], _env())])
    assert f"reusing {written} of {CHUNKS} finished chunks" in stderr
    assert path.read_bytes() == reference


def test_devices_and_processes_are_checked():
    from gearjax._cli import main

    assert main([*GRID, "--output", "/tmp/x.npz", "--devices", "2"]) == 2  # one device here
    assert main(["sweep", "yu2017", "--rpm", "420:900:2", "--devices", "1"]) == 2
    with pytest.raises(gj.ModelError, match="devices = 0; valid range: 1 to 1"):
        gj.grid_sweep(gj.load_model("yu2017"), {ECC: [0.0]}, [420.0], devices=0)


class _Device:
    def __init__(self, platform, limit=None):
        self.platform, self._limit = platform, limit

    def memory_stats(self):
        return {"bytes_limit": self._limit}


def test_the_automatic_chunk_fits_the_device():
    from gearjax import _distributed as d

    assert d.chunk_for(_Device("cpu"), 1e6) == d.CPU_CHUNK
    # half of an 80 GB GPU in runs of 30 MB, and the cap for tiny runs
    assert d.chunk_for(_Device("gpu", 80e9), 30e6) == int(0.5 * 80e9 // 30e6) == 1333
    assert d.chunk_for(_Device("gpu", 80e9), 1e3) == d.MAX_CHUNK
    assert d.chunk_for(_Device("gpu", 1e9), 5e9) == 1  # one run at least: the check is the compile's
    assert d.chunk_for(_Device("gpu", None), 1e6) == d.CPU_CHUNK  # memory unknown


@pytest.mark.parametrize("env, message", [
    ({"JAX_NUM_PROCESSES": "2"}, "set both JAX_NUM_PROCESSES and JAX_PROCESS_ID"),
    ({"JAX_NUM_PROCESSES": "two", "JAX_PROCESS_ID": "0"}, "JAX_NUM_PROCESSES = 'two'; valid range"),
    ({"JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "2"}, "JAX_PROCESS_ID = 2; valid range: 0 to"),
    ({"JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "1"}, "not JAX_COORDINATOR_ADDRESS"),
])
def test_the_distributed_environment_is_checked(env, message, monkeypatch):
    from gearjax import _distributed as d

    for name in ("JAX_NUM_PROCESSES", "JAX_PROCESS_ID", "JAX_COORDINATOR_ADDRESS"):
        monkeypatch.delenv(name, raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    with pytest.raises(gj.ModelError, match=message):
        d.initialize()


def test_importing_gearjax_leaves_jax_unstarted():
    """A distributed run joins before JAX starts its backend: importing gearjax must not."""
    code = ("import gearjax, gearjax._cli\nfrom jax._src import xla_bridge\n"
            "assert not xla_bridge.backends_are_initialized()")
    subprocess.run([sys.executable, "-c", code], env=_env(), check=True, capture_output=True)
