"""Files and streams of the command line (README "Command line"): output destinations checked
before any computation, atomic writes and rescue files when a write fails anyway, stdout that
cannot be written, input files in other encodings, implausible or constant data, overrides in
their own units and in any order, --modes beyond the model, JSON without NaN, --version.

Every error is one line ``gearjax: error: ...`` naming the argument, file or field; most cases
fail before a model is compiled, so the file runs in seconds."""

import errno
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import gearjax._cli as cli
import gearjax._files as files
from gearjax import ModelError, read_measurement
from gearjax._cases import case_text, load_model
from gearjax._cli import main
from gearjax._model import STIFFNESS_MODELS
from gearjax._overrides import apply_overrides

README = Path(__file__).resolve().parents[1] / "docs" / "model-files.md"
HISTORY = "".join(f"{0.001 * i:.3f},{1e-6 * np.sin(i):.6e}\n" for i in range(8))
REST = "".join(HISTORY.splitlines(keepends=True)[1:])  # the rows after t = 0
PARAMS = "pair.profile_error_um,pair.profile_error_phase_deg"


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err: str, *needles: str) -> None:
    """stderr is one line ``gearjax: error: ...`` that contains every needle."""
    assert err.startswith("gearjax: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)


@pytest.fixture
def no_model(monkeypatch):
    """Fail the test if a model is loaded: the error must come before."""
    def refuse(*_):
        raise AssertionError("a model was loaded before the arguments were checked")

    monkeypatch.setattr("gearjax._cases.load_model", refuse)


@pytest.fixture
def rescue_dir(tmp_path, monkeypatch):
    """The temporary folder that rescue files go to."""
    folder = tmp_path / "rescue"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


# --------------------------------------------------------------------------- output destinations


def destinations(tmp_path, suffix):
    (tmp_path / "a_file").write_text("x")
    (tmp_path / f"folder{suffix}").mkdir()
    return {
        "a directory": (tmp_path / f"folder{suffix}", "is a directory, not a file"),
        "a missing folder": (tmp_path / "missing" / f"out{suffix}", "the folder"),
        "a file as the folder": (tmp_path / "a_file" / f"out{suffix}", "is not a folder"),
    }


@pytest.mark.parametrize("case", ["a directory", "a missing folder", "a file as the folder"])
@pytest.mark.parametrize("flag, command, suffix", [
    ("--output", ["simulate", "kahraman1992", "--rpm", "100"], ".csv"),
    ("--plot", ["campbell", "kahraman1992", "--rpm", "0:10:2"], ".png"),
    ("--plot", ["fit", "yu2017", "--data", "data.csv", "--params", PARAMS], ".png"),
])
def test_bad_destinations_exit_2_before_loading(capsys, tmp_path, no_model, case, flag, command, suffix):
    path, needle = destinations(tmp_path, suffix)[case]
    code, out, err = run(capsys, *command, flag, str(path))
    assert code == 2 and out == ""
    one_error_line(err, f"argument {flag}", str(path), needle)


def test_unwritable_folder_exit_2(capsys, tmp_path, no_model):
    """Tried for real: root writes in a chmod-read-only folder, so a folder that refuses even
    root (/sys) is used there."""
    if os.geteuid() != 0:
        folder = tmp_path / "read-only"
        folder.mkdir()
        folder.chmod(0o500)
    else:
        folder = Path("/sys")
        if not folder.is_dir() or os.access(folder, os.W_OK) and _writable(folder):
            pytest.skip("no folder that refuses root here")
    code, _, err = run(capsys, "simulate", "kahraman1992", "--rpm", "100", "--output", str(folder / "x.csv"))
    assert code == 2
    one_error_line(err, "argument --output", str(folder), "cannot write in the folder")


def _writable(folder: Path) -> bool:
    try:
        files.check_writable(folder / "gearjax-probe")
    except ModelError:
        return False
    return True


@pytest.mark.parametrize("code_name", ["ENOSPC", "EROFS"])
def test_full_or_read_only_disk_exit_2(capsys, tmp_path, no_model, monkeypatch, code_name):
    """The probe file is written and synced: a full disk or a read-only mount refuses it."""
    def fail(_):
        raise OSError(getattr(errno, code_name), os.strerror(getattr(errno, code_name)))

    monkeypatch.setattr(files.os, "fsync", fail)
    target = tmp_path / "x.png"
    code, _, err = run(capsys, "campbell", "kahraman1992", "--rpm", "0:10:2", "--plot", str(target))
    assert code == 2
    one_error_line(err, "argument --plot", os.strerror(getattr(errno, code_name)))
    assert list(tmp_path.iterdir()) == []  # the probe is gone


def test_probe_leaves_an_existing_file_alone(tmp_path):
    path = tmp_path / "old.csv"
    path.write_text("precious")
    files.check_writable(path)
    assert path.read_text() == "precious" and list(tmp_path.iterdir()) == [path]


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path):
    path = tmp_path / "result.csv"
    path.write_text("old")

    def half(f):
        f.write(b"new, but")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError):
        files.write_atomic(path, half)
    assert path.read_text() == "old" and list(tmp_path.iterdir()) == [path]
    files.write_atomic(path, lambda f: f.write(b"new"))
    assert path.read_text() == "new" and list(tmp_path.iterdir()) == [path]


def test_results_are_rescued_when_the_folder_goes_away(capsys, tmp_path, rescue_dir, monkeypatch):
    """campbell (modal, no integration) with --plot into a folder that is removed while the
    model loads: the diagram goes to a rescue file, the JSON is still printed, status 4."""
    folder = tmp_path / "out"
    folder.mkdir()
    load = cli._load

    def load_then_remove(args):
        shutil.rmtree(folder)
        return load(args)

    monkeypatch.setattr(cli, "_load", load_then_remove)
    target = folder / "campbell.png"
    code, out, err = run(capsys, "campbell", "kahraman1992", "--rpm", "0:10:2", "--modes", "3",
                         "--plot", str(target), "--json")
    assert code == 4
    one_error_line(err, "--plot", str(target), "could not be written", "saved to")
    data = json.loads(out)
    assert len(data["frequencies_hz"]) == 2 and "plot" not in data
    (rescued,) = rescue_dir.iterdir()
    assert str(rescued) in err and rescued.name.startswith("gearjax-unwritten-campbell-")
    assert rescued.suffix == ".png" and rescued.read_bytes().startswith(b"\x89PNG")


def fake_response(n=16):
    """A stand-in for ``simulate``'s Response: the CLI's writing, not the integration, is tested."""
    t = np.arange(n) * 1e-4
    pair = np.column_stack([np.sin(t), np.cos(t)])
    summary = {"rpm": 100.0, "dte_rms_m": float("nan"), "dte_pp_m": 1e-6, "loa_rms_m": [0.0, float("inf")],
               "oloa_rms_m": [0.0, 0.0], "mesh_force_rms_n": 1.0, "mesh_force_mean_n": 2.0,
               "mesh_force_min_n": 1.0, "mesh_force_max_n": 3.0, "dynamic_factor": 1.5,
               "tension_fraction": 0.0, "contact_loss": False}
    solver = {"method": "time", "harmonics": None, "residual": None, "floquet_max": None,
              "tail_energy": None}
    return SimpleNamespace(time=t, dte=np.sin(t), dte_transverse=np.sin(t), mesh_force=np.cos(t),
                           mesh_stiffness=np.ones(n), loa=pair, oloa=pair, modes=4, steps=10,
                           summary=lambda: summary, solver=lambda: solver, **solver)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_output_to_a_full_device_is_rescued(capsys, rescue_dir, monkeypatch):
    """--output /dev/full: writing raises ENOSPC; the CSV goes to a rescue file (status 4), the
    device stays a device, and the JSON (with null for NaN and inf) is still printed."""
    monkeypatch.setattr("gearjax._simulate.simulate", lambda *a, **k: fake_response())
    # a torque: the model at rest would add its note to stderr (the fake response ignores it)
    code, out, err = run(capsys, "simulate", "kahraman1992", "--rpm", "100", "--torque", "100",
                         "--output", "/dev/full", "--json")
    assert code == 4
    one_error_line(err, "--output '/dev/full' could not be written", "No space left on device",
                   "saved to")
    assert Path("/dev/full").is_char_device()
    data = json.loads(out, parse_constant=lambda token: pytest.fail(f"bare {token} in JSON"))
    assert data["dte_rms_m"] is None and data["loa_rms_m"] == [0.0, None]
    (rescued,) = rescue_dir.iterdir()
    assert str(rescued) in err
    table = np.loadtxt(rescued, delimiter=",", skiprows=1)
    assert rescued.read_text().startswith("time_s,dte_m,") and table.shape == (16, 9)
    np.testing.assert_allclose(table[:, 1], np.sin(np.arange(16) * 1e-4), rtol=1e-9)


def test_written_outputs_are_reported(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr("gearjax._simulate.simulate", lambda *a, **k: fake_response())
    target = tmp_path / "run.csv"
    code, out, err = run(capsys, "simulate", "kahraman1992", "--rpm", "100", "--torque", "100",
                         "--output", str(target))
    assert code == 0 and err == "" and out.endswith(f"wrote {target}\n")
    assert target.read_text().startswith("time_s,dte_m,") and list(tmp_path.iterdir()) == [target]


# --------------------------------------------------------------------------- stdout


class FullStdout:
    def write(self, text):
        raise OSError(errno.ENOSPC, "No space left on device")

    def flush(self):
        pass

    def fileno(self):  # as pytest's capture: no file descriptor
        raise io.UnsupportedOperation("fileno")


def test_full_stdout_in_process(capsys, monkeypatch):
    monkeypatch.setattr(sys, "stdout", FullStdout())
    assert main(["case", "list", "--json"]) == 4
    one_error_line(capsys.readouterr().err, "cannot write the results to stdout", "No space left")


def test_broken_pipe_is_quiet(capsys, monkeypatch):
    class Gone(FullStdout):
        def write(self, text):
            raise BrokenPipeError(errno.EPIPE, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", Gone())
    assert main(["case", "list"]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_json_to_a_full_stdout(tmp_path):
    """`gearjax modal kahraman1992 --json > /dev/full`: one error line, no "Exception ignored"
    at the interpreter's exit, status 4."""
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "gearjax", "modal", "kahraman1992", "--json"],
                              stdout=full, stderr=subprocess.PIPE, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 4, done.stderr
    assert "Exception ignored" not in done.stderr
    one_error_line(done.stderr[done.stderr.index("gearjax: error:"):], "cannot write the results to stdout")


# --------------------------------------------------------------------------- input files


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_csv_with_byte_order_mark(tmp_path, newline):
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbf" + ("# rig\ntime_s,dte_m\n" + HISTORY).replace("\n", newline).encode())
    data = read_measurement(path)
    assert data.kind == "dte" and len(data.points) == 8 and data.column == "dte_m"
    np.testing.assert_allclose(data.points, 0.001 * np.arange(8))


@pytest.mark.parametrize("content, needle", [
    ("# r\xe9sum\xe9 of the rig\ntime_s,dte_m\n".encode("latin-1") + HISTORY.encode(),
     "line 1: byte 0xe9 is not UTF-8 text"),
    (b"time_s,dte_m\n0,1e-6\n\xff\xfe\x00garbage\n", "line 3: byte 0xff is not UTF-8 text"),
])
def test_non_utf8_csv_exit_2(capsys, tmp_path, no_model, content, needle):
    path = tmp_path / "data.csv"
    path.write_bytes(content)
    code, out, err = run(capsys, "fit", "yu2017", "--data", str(path), "--params", PARAMS)
    assert code == 2 and out == ""
    one_error_line(err, str(path), needle)


def test_random_bytes_csv(tmp_path):
    path = tmp_path / "noise.csv"
    path.write_bytes(bytes(np.random.default_rng(3).integers(128, 256, 400, dtype=np.uint8)))
    with pytest.raises(ModelError, match="noise.csv: line 1: byte 0x.. is not UTF-8 text"):
        read_measurement(path)


def test_data_path_is_a_directory(capsys, tmp_path, no_model):
    code, _, err = run(capsys, "fit", "yu2017", "--data", str(tmp_path), "--params", PARAMS)
    assert code == 2
    one_error_line(err, str(tmp_path), "is a directory, not a data file")


def test_model_path_is_a_directory(capsys, tmp_path):
    code, _, err = run(capsys, "modal", str(tmp_path))
    assert code == 2
    one_error_line(err, str(tmp_path), "is a directory, not a model file")


def test_model_file_encodings(capsys, tmp_path):
    text = case_text("kahraman1992")
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    assert float(load_model(bom).pairs[0].teeth[0]) == 28
    latin = tmp_path / "latin.toml"
    latin.write_bytes(("# caf\xe9\n" + text).encode("latin-1"))
    code, _, err = run(capsys, "geometry", str(latin))
    assert code == 2
    one_error_line(err, str(latin), "line 1: byte 0xe9 is not UTF-8 text")


# --------------------------------------------------------------------------- data sanity


@pytest.mark.parametrize("text, needle", [
    ("time_s,dte_m\n0,1e300\n" + REST, "line 2: column 2 (dte_m) = 1e+300 is out of range; "
                                              "valid range: [-0.01, 0.01] m"),
    ("time_s,dte_um\n0,20000\n" + REST, "column 2 (dte_um) = 20000.0 is out of range; "
                                               "valid range: [-10000, 10000] um"),
    ("time_s,dte_m\n-0.5,0\n" + REST, "line 2: column 1 (time_s) = -0.5 is out of range; "
                                             "valid range: [0, 1e+06] s"),
    ("rpm,dte_rms_m\n100,1e-6\n200,-1e-6\n300,1e-6\n400,1e-6\n", "line 3: column 2 (dte_rms_m) = -1e-06"),
    ("rpm,dte_pp_um\n0,1\n200,1\n300,1\n400,1\n", "line 2: column 1 (rpm) = 0.0 is out of range; "
                                                 "valid range: (0, 1e+06] rpm"),
])
def test_implausible_data_exit_2(capsys, tmp_path, no_model, text, needle):
    path = tmp_path / "data.csv"
    path.write_text(text)
    code, out, err = run(capsys, "fit", "yu2017", "--data", str(path), "--params", PARAMS)
    assert code == 2 and out == ""
    one_error_line(err, str(path), needle)


@pytest.mark.parametrize("text, needle", [
    ("time_s,dte_um\n" + "".join(f"{0.001 * i},3.5\n" for i in range(8)),
     "column dte_um: the measured DTE is constant (3.5e-06 m at all 8 points): nothing to fit"),
    ("rpm,dte_rms_m\n" + "".join(f"{100 * (i + 1)},0\n" for i in range(6)),
     "column dte_rms_m: the measured DTE is 0 at every speed: nothing to fit"),
])
def test_constant_data_is_refused(capsys, tmp_path, text, needle):
    """The loss is normalised by the data's variance (mean square per speed): constant data
    would be a "perfect" fit at the start values after 0 iterations."""
    path = tmp_path / "flat.csv"
    path.write_text(text)
    code, out, err = run(capsys, "fit", "yu2017", "--data", str(path), "--params", "pair.profile_error_um")
    assert code == 2 and out == ""
    one_error_line(err, str(path), needle)


# --------------------------------------------------------------------------- overrides


@pytest.mark.parametrize("assignment, needle", [
    ("system.speed_rpm=-5", "system.speed_rpm = -5.0 is out of range; valid range: >= 0 rpm"),
    ("pair.helix_angle_deg=70", "pair.helix_angle_deg = 70.0 is out of range; valid range: (-60, 60) deg"),
    ("pair.module_mm=-2", "pair.module_mm = -2.0 is out of range; valid range: > 0 mm"),
    ("gear.driving.eccentricity_um=-1", "gear.driving.eccentricity_um = -1.0 is out of range; "
                                        "valid range: >= 0 µm"),
    ("pair.misalignment_driving_x_mrad=200", "valid range: [-100, 100] mrad"),
    ("shaft.0.youngs_modulus_gpa=-1", "valid range: > 0 GPa"),
])
def test_override_errors_in_the_unit_of_the_name(capsys, assignment, needle):
    code, _, err = run(capsys, "geometry", "kahraman1992", "--set", assignment)
    assert code == 2
    one_error_line(err, needle)
    assert "rad/s" not in err and " Pa" not in err


@pytest.mark.parametrize("overrides", [
    {"pair.addendum": 0.3, "pair.addendum_modification": 0.5},  # the first alone is invalid
    {"pair.addendum_modification": -0.9, "pair.addendum": 1.6},  # so is this first one
])
def test_override_order_does_not_matter(overrides):
    system = load_model("kahraman1992")
    first = dict([next(iter(overrides.items()))])
    with pytest.raises(ModelError, match="contact ratio"):
        apply_overrides(system, first)
    for order in (overrides, dict(reversed(overrides.items()))):
        new = apply_overrides(system, order)
        assert float(new.pairs[0].addendum) == overrides["pair.addendum"]


def test_override_order_through_the_cli(capsys):
    code, out, err = run(capsys, "geometry", "kahraman1992", "--set", "pair.addendum=0.3",
                         "--set", "pair.addendum_modification=0.5", "--json")
    assert code == 0, err
    assert json.loads(out)["contact_ratio_transverse"] > 1


def test_invalid_final_model_names_its_override():
    system = load_model("kahraman1992")
    for overrides in ({"pair.teeth": 60, "pair.addendum_modification": -0.9},
                      {"pair.addendum_modification": -0.9, "pair.teeth": 60}):
        with pytest.raises(ModelError) as err:
            apply_overrides(system, overrides)
        message = str(err.value)
        assert message.startswith("pair.addendum_modification = -0.9: ") and "teeth" not in message
    with pytest.raises(ModelError, match=r"^system.speed_rpm = -5 is out of range; valid range: >= 0 rpm"):
        apply_overrides(system, {"system.speed_rpm": -5, "pair.mesh_stiffness_n_per_m": 2e8})
    with pytest.raises(ModelError, match=r"^pair.teeth = 3"):  # two names, one leaf
        apply_overrides(system, {"pair.teeth": 3, "pair.teeth_driving": 3})


# --------------------------------------------------------------------------- modes, JSON, version


@pytest.mark.parametrize("command", [["modal", "kahraman1992"],
                                     ["campbell", "kahraman1992", "--rpm", "0:10:2"]])
def test_too_many_modes(capsys, command):
    code, out, err = run(capsys, *command, "--modes", "10000")
    assert code == 2 and out == ""
    one_error_line(err, "--modes 10000 is out of range: kahraman1992 has", "flexible modes",
                   "valid range: 1 to")
    available = int(err.split(" has ")[1].split()[0])
    code, out, _ = run(capsys, *command, "--modes", str(available), "--json")
    assert code == 0 and np.shape(json.loads(out)["frequencies_hz"])[-1] == available


def test_json_has_no_nan(capsys):
    cli._emit({"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -float("inf"), "e": (2, "x")}})
    out = capsys.readouterr().out
    assert json.loads(out, parse_constant=lambda token: pytest.fail(token)) == {
        "a": None, "b": [1.0, None], "c": {"d": None, "e": [2, "x"]}}


def test_version_and_help(capsys):
    code, out, err = run(capsys, "--version")
    assert code == 0 and out == f"gearjax {metadata.version('gearjax')}\n" == "gearjax 0.1.0\n"
    code, out, _ = run(capsys, "modal", "--help")
    assert code == 0 and "--modes" in out


def test_usage_errors_are_one_line(capsys, no_model):
    code, out, err = run(capsys, "simulate", "kahraman1992", "--rpm", "fast")
    assert code == 2 and out == ""
    one_error_line(err, "argument --rpm", "'fast'", "gearjax simulate --help")


def test_readme_documents_every_stiffness_model():
    section = README.read_text().split("## Model files")[1].split("\n## ")[0]
    row = next(line for line in section.splitlines() if line.startswith("| `stiffness_model` |"))
    assert all(f'"{model}"' in row for model in STIFFNESS_MODELS)
