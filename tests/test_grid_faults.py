"""Faults of a resumable grid sweep (gearjax._grid): a run killed while it writes, a full disk,
corrupted, swapped or foreign chunk files, a changed model or gearjax version, and output
places that cannot take the files. Each either resumes to the uninterrupted result bit for bit
(reusing only the chunks that verify) or stops with one clear message before any computing."""

import errno
import importlib.metadata
import json
import os
import shutil

import numpy as np
import pytest

import gearjax as gj
from gearjax import _grid
from gearjax._cli import main
from gearjax._simulate import Settings
from gearjax._validation import ModelError

EF = "pair.profile_error_um"
RPM = [420.0, 900.0]
# 2 designs × 2 speeds in 4 chunks, with loose settings: each run is a fraction of a second.
OPTIONS = {"chunk": 1, "cutoff_hz": 1500, "rtol": 1e-3, "samples_per_mesh": 8}
BASE = gj.load_model("yu2017")
CHANGED = gj.apply_overrides(BASE, {"system.torque_nm": 200.0})  # the same plan: no new compile


def sweep(path, system=BASE):
    return _grid.grid_sweep(system, {EF: [5.0, 10.0]}, RPM, output=path, **OPTIONS)


def folder(path):
    return path.with_name(path.name + ".chunks")


def break_write(monkeypatch, name, fault):
    """Make the write of the file called ``name`` fail: "kill" stops the run as SIGKILL would,
    leaving a partial temporary file that nothing cleans up; "full" fails as a full disk does."""
    real = _grid._write_atomic

    def write_atomic(target, write):
        if target.name != name:
            return real(target, write)
        if fault == "kill":
            target.with_name(name + ".tmp").write_bytes(b"PK\x03\x04 partial")
            raise KeyboardInterrupt

        def full_disk(f):
            f.write(b"PK\x03\x04 partial")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        real(target, full_disk)

    monkeypatch.setattr(_grid, "_write_atomic", write_atomic)


def count_runs(monkeypatch) -> list:
    """The chunks computed from now on (their first run), as a list that grows."""
    real, computed = _grid._run_chunks, []

    def run_chunks(group, parts, *args):
        computed.extend(tuple(part[0]) for part in parts)
        return real(group, parts, *args)

    monkeypatch.setattr(_grid, "_run_chunks", run_chunks)
    return computed


def assert_same(result, reference):
    """Bitwise equal: every statistic (NaN positions included), the status and the axes."""
    assert result.names == reference.names and result.stats.keys() == reference.stats.keys()
    for key in reference.stats:
        np.testing.assert_array_equal(result.stats[key], reference.stats[key], err_msg=key)
    np.testing.assert_array_equal(result.status, reference.status)
    np.testing.assert_array_equal(result.rpm, reference.rpm)
    for a, b in zip(result.axes, reference.axes):
        np.testing.assert_array_equal(a, b)


def finished_chunks(tmp_path_factory, system):
    """A chunk folder holding every chunk of ``system``'s grid: the run was killed while it
    wrote the result file."""
    path = tmp_path_factory.mktemp("chunks") / "grid.npz"
    with pytest.MonkeyPatch.context() as m:
        break_write(m, path.name, "kill")
        with pytest.raises(KeyboardInterrupt):
            sweep(path, system)
    assert not path.exists() and len(list(folder(path).glob("chunk_*.npz"))) == 4
    return folder(path)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("reference") / "grid.npz"
    result = sweep(path)
    assert_same(gj.load_grid(path), result)
    return result


@pytest.fixture(scope="module")
def chunks(tmp_path_factory):
    return finished_chunks(tmp_path_factory, BASE)


@pytest.fixture(scope="module")
def changed_chunks(tmp_path_factory):
    return finished_chunks(tmp_path_factory, CHANGED)


@pytest.fixture
def resumable(chunks, tmp_path):
    """A copy of ``chunks`` as the chunk folder of ``tmp_path / "grid.npz"``."""
    path = tmp_path / "grid.npz"
    shutil.copytree(chunks, folder(path))
    return path


@pytest.mark.parametrize("fault", ["kill", "full"])
def test_failed_chunk_write_resumes_bitwise(fault, reference, tmp_path, monkeypatch, capsys):
    path = tmp_path / "grid.npz"
    chunks = folder(path)
    break_write(monkeypatch, "chunk_000002.npz", fault)
    if fault == "kill":
        with pytest.raises(KeyboardInterrupt):
            sweep(path)
    else:
        with pytest.raises(ModelError) as err:
            sweep(path)
        message = str(err.value)
        assert message.startswith(f"{chunks / 'chunk_000002.npz'}: cannot write it (No space left")
        assert f"the finished chunks stay in {chunks}" in message and "\n" not in message
        assert isinstance(err.value.__cause__, OSError)  # computed, not written: not a bad input
    assert sorted(p.name for p in chunks.glob("chunk_*.npz")) == ["chunk_000000.npz", "chunk_000001.npz"]
    assert (chunks / "chunk_000002.npz.tmp").exists() == (fault == "kill")  # a full disk cleans up
    monkeypatch.undo()
    capsys.readouterr()
    computed = count_runs(monkeypatch)
    result = sweep(path)
    assert "reusing 2 of 4 finished chunks" in capsys.readouterr().err
    assert len(computed) == 2 and result.meta["reused_chunks"] == 2
    assert_same(result, reference)
    assert_same(gj.load_grid(path), reference)
    assert not chunks.exists()


@pytest.mark.parametrize("fault", ["kill", "full"])
def test_failed_result_write_keeps_the_chunks(fault, reference, tmp_path, monkeypatch, capsys):
    path = tmp_path / "grid.npz"
    break_write(monkeypatch, path.name, fault)
    if fault == "kill":
        with pytest.raises(KeyboardInterrupt):
            sweep(path)
    else:
        with pytest.raises(ModelError) as err:
            sweep(path)
        message = str(err.value)
        assert message.startswith(f"{path}: cannot write it (No space left on device)")
        assert f"kept in {folder(path)}" in message and "without computing" in message
        assert isinstance(err.value.__cause__, OSError) and "\n" not in message
        assert not path.with_name("grid.npz.tmp").exists()
    assert not path.exists() and len(list(folder(path).glob("chunk_*.npz"))) == 4
    monkeypatch.undo()
    capsys.readouterr()
    computed = count_runs(monkeypatch)
    result = sweep(path)
    assert "reusing 4 of 4 finished chunks" in capsys.readouterr().err and not computed
    assert_same(result, reference)
    assert_same(gj.load_grid(path), reference)
    assert not folder(path).exists() and not path.with_name("grid.npz.tmp").exists()


def _truncate(chunks, name):
    data = (chunks / name).read_bytes()
    (chunks / name).write_bytes(data[: len(data) // 2])


def _flip_byte(chunks, name):
    data = bytearray((chunks / name).read_bytes())
    data[len(data) // 2] ^= 0xFF
    (chunks / name).write_bytes(bytes(data))


def _copy(source, names):
    def damage(chunks, name):
        for suffix in names:
            shutil.copyfile(source(chunks) / f"chunk_000000{suffix}", chunks / f"chunk_000001{suffix}")
    return damage


@pytest.mark.parametrize("damage, reason", [
    (_truncate, "its SHA-256 differs from chunk_000001.sha256"),
    (lambda chunks, name: (chunks / name).write_bytes(os.urandom(3000)), "its SHA-256 differs"),
    (lambda chunks, name: (chunks / name).write_bytes(b""), "its SHA-256 differs"),
    (_flip_byte, "its SHA-256 differs"),
    (lambda chunks, name: (chunks / "chunk_000001.sha256").unlink(), "no chunk_000001.sha256 records"),
    # chunk 0's file copied over chunk 1's, without and with its SHA-256 record
    (_copy(lambda chunks: chunks, [".npz"]), "its SHA-256 differs"),
    (_copy(lambda chunks: chunks, [".npz", ".sha256"]), "it is not chunk 1"),
], ids=["truncated", "random", "empty", "flipped", "unrecorded", "swapped", "swapped-with-record"])
def test_damaged_chunk_is_computed_again(damage, reason, reference, resumable, monkeypatch, capsys):
    damage(folder(resumable), "chunk_000001.npz")
    computed = count_runs(monkeypatch)
    result = sweep(resumable)
    err = capsys.readouterr().err
    assert f"{folder(resumable) / 'chunk_000001.npz'} is not reused ({reason}" in err, err
    assert "reusing 3 of 4 finished chunks" in err
    assert len(computed) == 1 and result.meta["reused_chunks"] == 3
    assert_same(result, reference)


def test_chunk_of_another_grid_is_computed_again(reference, resumable, changed_chunks, monkeypatch,
                                                 capsys):
    for suffix in (".npz", ".sha256"):  # a chunk of the same shape, from another model
        shutil.copyfile(changed_chunks / f"chunk_000000{suffix}", folder(resumable) / f"chunk_000000{suffix}")
    computed = count_runs(monkeypatch)
    result = sweep(resumable)
    assert "chunk_000000.npz is not reused (it was computed for another sweep" in capsys.readouterr().err
    assert len(computed) == 1
    assert_same(result, reference)


def test_changed_model_starts_afresh(resumable, changed_chunks, tmp_path, monkeypatch, capsys):
    fresh = tmp_path / "fresh.npz"
    shutil.copytree(changed_chunks, folder(fresh))
    fresh = sweep(fresh, CHANGED)  # the changed model's own chunks: its uninterrupted result
    capsys.readouterr()
    computed = count_runs(monkeypatch)
    result = sweep(resumable, CHANGED)
    err = capsys.readouterr().err
    assert f"{folder(resumable)} holds the chunks of another sweep (different model): removing them" in err
    assert len(computed) == 4 and result.meta["reused_chunks"] == 0
    assert_same(result, fresh)
    assert not np.array_equal(result.stats["mesh_force_rms_n"], sweep(resumable).stats["mesh_force_rms_n"])


def test_manifest_records_the_versions(resumable):
    manifest = json.loads((folder(resumable) / "manifest.json").read_text())
    identity = manifest["identity"]
    assert identity["versions"]["gearjax"] == importlib.metadata.version("gearjax")
    assert set(identity["versions"]) == {"gearjax", "jax", "jaxlib", "diffrax"}
    assert identity["model"] == gj.model_to_toml(BASE) and identity["chunk"] == 1
    assert manifest["hash"] == _grid._digest(identity) and manifest["chunks"] == 4


def test_other_gearjax_version_is_not_reused(reference, resumable, monkeypatch, capsys):
    manifest = folder(resumable) / "manifest.json"
    content = json.loads(manifest.read_text())
    content["identity"]["versions"]["gearjax"] = "0.0.1"
    manifest.write_text(json.dumps(content))
    computed = count_runs(monkeypatch)
    assert_same(sweep(resumable), reference)
    assert "(different gearjax version): removing them and starting afresh" in capsys.readouterr().err
    assert len(computed) == 4


def test_chunks_of_another_version_without_manifest_are_not_reused(reference, resumable, monkeypatch,
                                                                   capsys):
    (folder(resumable) / "manifest.json").unlink()  # the chunks themselves carry the sweep's digest
    real = _grid._version
    monkeypatch.setattr(_grid, "_version", lambda p: "9.9" if p == "gearjax" else real(p))
    computed = count_runs(monkeypatch)
    assert_same(sweep(resumable), reference)
    err = capsys.readouterr().err
    assert err.count("is not reused (it was computed for another sweep or gearjax version)") == 4
    assert len(computed) == 4


def test_stale_temporary_files_are_ignored(reference, resumable, monkeypatch):
    (folder(resumable) / "chunk_000003.npz").rename(folder(resumable) / "chunk_000003.npz.tmp")
    (folder(resumable) / "manifest.json.tmp").write_bytes(b"[")
    computed = count_runs(monkeypatch)
    assert_same(sweep(resumable), reference)
    assert len(computed) == 1


def test_differences_are_named_and_other_files_stay(reference, resumable, capsys):
    identity = _grid._identity(BASE, _grid.axes(BASE, {EF: [5.0, 10.0]}), RPM, "full",
                               Settings(cutoff_hz=1500), 1)
    assert _grid._differences(None, identity) == "gearjax version"  # an earlier gearjax's manifest
    other = {**identity, "rpm": [1.0], "chunk": 2, "versions": {**identity["versions"], "jax": "0"}}
    assert _grid._differences(other, identity) == "speeds, chunk size, jax version"
    (folder(resumable) / "notes.txt").write_text("mine")
    (folder(resumable) / "manifest.json").write_text(json.dumps({"format": _grid.FORMAT, "hash": "0"}))
    assert_same(sweep(resumable), reference)
    assert "(different gearjax version): removing them" in capsys.readouterr().err
    assert [p.name for p in folder(resumable).iterdir()] == ["notes.txt"]


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 partial", b"\x93NUMPY"])
def test_unreadable_grid_file_is_a_model_error(content, tmp_path):
    path = tmp_path / "grid.npz"
    path.write_bytes(content)
    with pytest.raises(ModelError, match="cannot read it as a gearjax grid file"):
        gj.load_grid(path)
    np.save(tmp_path / "array.npy", np.zeros(3))
    with pytest.raises(ModelError, match="not an .npz file"):
        gj.load_grid(tmp_path / "array.npy")


def _unwritable(monkeypatch, where):
    """``where`` refuses new files (tests run as root, whom permission bits do not stop)."""
    real = _grid.tempfile.NamedTemporaryFile

    def named(*args, dir=None, **kwargs):
        if dir is not None and os.path.samefile(dir, where):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(dir))
        return real(*args, dir=dir, **kwargs)

    monkeypatch.setattr(_grid.tempfile, "NamedTemporaryFile", named)


def _manifest(content):
    def make(path, monkeypatch):
        folder(path).mkdir(parents=True)
        (folder(path) / "manifest.json").write_bytes(content)
        (folder(path) / "chunk_000000.npz").write_bytes(b"kept")
        return str(folder(path) / "manifest.json")
    return make


def _file_for_folder(path, monkeypatch):
    path.parent.mkdir()
    folder(path).write_bytes(b"kept")
    return f"{folder(path)} is a file"


def _under_file(path, monkeypatch):
    path.parent.write_bytes(b"kept")
    return f"{path}: {path.parent} is not a folder"


def _unwritable_output(path, monkeypatch):
    path.parent.mkdir()
    _unwritable(monkeypatch, path.parent)
    return f"{path.parent}: cannot write files there (Permission denied)"


def _unwritable_chunks(path, monkeypatch):
    path.parent.mkdir()
    folder(path).mkdir()
    _unwritable(monkeypatch, folder(path))
    return f"{folder(path)}: cannot write files there (Permission denied)"


@pytest.mark.parametrize("make", [
    _manifest(b"[]"), _manifest(b'"gearjax"'), _manifest(os.urandom(64)), _manifest(b'{"hash": 1}'),
    _file_for_folder, _under_file, _unwritable_output, _unwritable_chunks,
    lambda path, monkeypatch: f"{path}: {path.parent} does not exist",
    lambda path, monkeypatch: (path.mkdir(parents=True), f"{path} is a folder")[1],
], ids=["manifest-list", "manifest-string", "manifest-random", "manifest-other", "chunks-is-file",
        "output-under-file", "output-unwritable", "chunks-unwritable", "no-output-folder",
        "output-is-folder"])
def test_bad_destination_stops_before_computing(make, tmp_path, monkeypatch):
    path = tmp_path / "out" / "grid.npz"  # each case makes the folders it needs
    named = make(path, monkeypatch)

    def no_plan(*args):
        raise AssertionError("computed before checking the destination")

    monkeypatch.setattr(_grid, "_groups", no_plan)
    with pytest.raises(ModelError) as err:
        sweep(path)
    message = str(err.value)
    assert named in message and "\n" not in message, message
    assert err.value.__cause__ is None  # a bad destination, found before computing
    for kept in (folder(path), folder(path) / "chunk_000000.npz", path.parent):
        if kept.is_file():
            assert kept.read_bytes() == b"kept"  # nothing of the user's is removed


def test_cli_reports_a_bad_manifest_in_one_line(tmp_path, capsys):
    path = tmp_path / "grid.npz"
    folder(path).mkdir()
    (folder(path) / "manifest.json").write_text("[]")
    code = main(["sweep", "yu2017", "--rpm", "420:900:2", "--param", f"{EF}=5:10:2", "--output", str(path)])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == ""
    assert captured.err == (f"gearjax: error: {folder(path) / 'manifest.json'} is not a gearjax chunk "
                            f"manifest: remove the folder {folder(path)} (or choose another output file) "
                            "to start the grid afresh\n")
    assert (folder(path) / "manifest.json").read_text() == "[]"
