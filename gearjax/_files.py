"""Reading input files and writing output files without tracebacks, garbage or lost results.

- ``read_text``: a text input (model file, measured data) as ``str``; a missing file, a
  folder, an unreadable file or bytes that are not UTF-8 raise ``ModelError`` naming the
  file (and the line of a bad byte). A UTF-8 byte-order mark is allowed (editors on
  Windows write one); line endings may be LF or CRLF.
- ``check_writable``: whether an output path can be written, tried for real (a probe file
  in its folder) before a computation starts, so that a bad destination costs nothing.
- ``write_atomic``: write through a temporary file in the same folder and ``os.replace``,
  so that a failed or killed write leaves the old file (or none), never a partial one. The
  temporary file has a fresh hidden name, or a fixed one (``NAME.tmp``) for a caller that
  finds and removes a killed run's leftovers by name (the grid's chunk folder).
- ``write_or_rescue``: ``write_atomic``, and when that fails anyway (the disk filled up,
  the folder went away), the same content to a new file in the system's temporary folder;
  ``OutputError`` says where it went.
- ``write_csv``: columns as CSV, the header naming each with its unit; numbers written in
  full precision, text quoted where it holds a comma.
- ``savez``: ``np.savez``'s format with fixed entry dates, so that the same arrays always give
  the same bytes (a grid computed by any number of processes, or resumed, is the same file).
- ``dataset``: a result as an ``xarray.Dataset`` (xarray is an optional dependency), each
  variable and coordinate with its ``units`` attribute read from its name;
  ``parameter_units``: the units of its variables over named parameters.
- ``write_folder_atomic``, ``write_zarr``: a folder (a zarr store) written beside its
  destination and renamed over it, so that a failed write leaves the old one.
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
import secrets
import shutil
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import numpy as np

from ._units import output_unit, unit
from ._validation import ModelError

Writer = Callable[[BinaryIO], object]


def read_text(path, what: str) -> str:
    """The text of the ``what`` (e.g. "model file") at ``path``, decoded as UTF-8."""
    path = Path(path)
    if path.is_dir():
        raise ModelError(f"{path}: is a directory, not a {what}")
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ModelError(f"{path}: cannot read the {what} ({err.strerror or err})") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[:err.start].count(b"\n") + 1
        raise ModelError(f"{path}: line {line}: byte 0x{data[err.start]:02x} is not UTF-8 text; "
                         f"save the {what} as UTF-8") from None


def _target(path) -> Path:
    """The file a write to ``path`` lands in (through symbolic links such as /dev/stdout)."""
    return Path(os.path.realpath(path))


def _in_place(target: Path) -> bool:
    """An existing destination that is not a regular file (/dev/null, a pipe, a terminal) is
    written in place: it cannot be replaced, and replacing it would turn it into a file."""
    return target.exists() and not target.is_file()


def _temporary(target: Path, fixed: bool = False) -> Path:
    """The temporary file beside ``target``: ``.NAME.XXXXXXXX.tmp``, or ``NAME.tmp`` if ``fixed``."""
    if fixed:
        return target.with_name(f"{target.name}.tmp")
    return target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")


def check_writable(path) -> None:
    """Raise ``ModelError`` (naming ``path`` and why) unless ``write_atomic`` can write it.

    A folder's permissions do not tell (root writes anywhere, a read-only mount or a full
    disk refuses everyone), so a probe file is created, written, synced and removed in the
    destination's folder; an existing file is never touched.
    """
    target = _target(path)
    if target.is_dir() and target.suffix.lower() != ".zarr":  # a zarr store is a folder
        raise ModelError(f"{str(path)!r} is a directory, not a file")
    folder = target.parent
    if folder.exists() and not folder.is_dir():
        raise ModelError(f"{str(path)!r}: {str(Path(path).parent)!r} is not a folder")
    if not folder.is_dir():
        raise ModelError(f"{str(path)!r}: the folder {str(Path(path).parent)!r} does not exist")
    if _in_place(target):
        if not os.access(target, os.W_OK):
            raise ModelError(f"{str(path)!r} is not writable")
        return
    if target.exists() and not os.access(target, os.W_OK):
        raise ModelError(f"{str(path)!r} is read-only")
    probe = _temporary(target)
    try:
        with open(probe, "xb") as f:
            f.write(b"\0")
            f.flush()
            os.fsync(f.fileno())
    except OSError as err:
        raise ModelError(f"{str(path)!r}: cannot write in the folder {str(folder)!r} "
                         f"({err.strerror or err})") from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()


def write_atomic(path, write: Writer, *, fixed_temporary: bool = False) -> None:
    """Write ``path`` by ``write(binary_file)`` via a temporary file and ``os.replace``.

    Raises ``OSError``; the temporary file is removed and an existing ``path`` is left as it
    was. Destinations that are not regular files are written in place (``_in_place``).
    ``fixed_temporary``: the temporary file is ``NAME.tmp`` (``_temporary``), overwritten if a
    killed run left one; otherwise a fresh name, created exclusively.
    """
    target = _target(path)
    if _in_place(target):
        with open(target, "wb") as f:
            write(f)
        return
    tmp = _temporary(target, fixed_temporary)
    try:
        with open(tmp, "wb" if fixed_temporary else "xb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


class OutputError(Exception):
    """An output could not be written; the message says why and where its content went."""


def write_or_rescue(path, write: Writer, what: str) -> None:
    """``write_atomic(path, write)``; if it fails, ``write`` again into a new file
    ``gearjax-unwritten-<name>-XXXX<suffix>`` in the temporary folder, so that a computed
    result is not lost, and raise ``OutputError`` naming ``what`` (e.g. "--output"),
    ``path``, the reason and the rescue file."""
    try:
        write_atomic(path, write)
        return
    except OSError as err:
        reason = err.strerror or str(err)
    name = Path(path).name or "output"
    stem, suffix = os.path.splitext(name)
    try:
        fd, rescue = tempfile.mkstemp(prefix=f"gearjax-unwritten-{stem}-", suffix=suffix)
    except OSError as err:
        raise OutputError(f"{what} {str(path)!r} could not be written ({reason}), and a rescue file "
                          f"could not be made in {tempfile.gettempdir()!r} ({err.strerror or err}): "
                          "the result is lost") from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
    except OSError as err:
        with contextlib.suppress(OSError):
            os.unlink(rescue)
        raise OutputError(f"{what} {str(path)!r} could not be written ({reason}), nor the rescue "
                          f"file {rescue!r} ({err.strerror or err}): the result is lost") from None
    raise OutputError(f"{what} {str(path)!r} could not be written ({reason}); the result was saved "
                      f"to {rescue} instead")


def savez(f: BinaryIO, arrays: dict):
    """``arrays`` as an ``.npz`` (``np.load`` reads it) whose bytes depend on them alone: every
    entry dated 1980-01-01 where ``np.savez`` writes the time of writing."""
    with zipfile.ZipFile(f, "w", zipfile.ZIP_STORED, allowZip64=True) as z:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with z.open(info, "w", force_zip64=True) as out:
                np.lib.format.write_array(out, np.asanyarray(value), allow_pickle=False)


def write_csv(file: BinaryIO, columns: dict):
    """``columns`` ({header: values}) as CSV to the binary ``file``, one row per entry of the
    values: numbers as ``%.10e`` (integers as such beside text), text (mode labels) as it is,
    quoted where it needs it."""
    values = [np.asarray(v) for v in columns.values()]
    if all(v.dtype.kind in "biuf" for v in values):
        table = np.column_stack([v.astype(float) for v in values])
        np.savetxt(file, table, delimiter=",", header=",".join(columns), comments="", fmt="%.10e")
        return
    text = io.TextIOWrapper(file, encoding="utf-8", newline="")
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(columns)
    for row in zip(*values):
        writer.writerow([f"{x:.10e}" if v.dtype.kind == "f" else str(x) for x, v in zip(row, values)])
    text.detach()  # flushed; the caller closes ``file``


def xarray():
    """The xarray module, or ``ModelError`` saying how to install it (an optional dependency)."""
    try:
        import xarray
    except ImportError:
        raise ModelError("this needs xarray, an optional dependency: pip install xarray") from None
    return xarray


def dataset(variables: dict, dims, coords: dict, attrs: dict, units: dict | None = None):
    """An ``xarray.Dataset`` of ``variables`` {name: array}; ``dims(name, ndim)`` gives each
    one's dimension names, ``coords`` {dimension: values}. Every variable and numeric
    coordinate has its ``units`` attribute: ``units[name]`` where given (a parameter's own unit),
    else from its name (``output_unit``: ``dte_rms_m`` m, ``rpm`` rpm)."""
    xr = xarray()
    units = units or {}

    def attributes(name, values):
        return {} if values.dtype.kind in "OUS" else {"units": units.get(name, output_unit(name))}

    data = {k: (dims(k, np.ndim(v)), np.asarray(v), attributes(k, np.asarray(v)))
            for k, v in variables.items() if v is not None}
    axes = {k: (k, np.asarray(v), attributes(k, np.asarray(v))) for k, v in coords.items()}
    return xr.Dataset(data, axes, attrs=attrs)


def parameter_units(ds, names, variables: dict):
    """``ds`` with a ``unit`` coordinate over its ``parameter`` dimension (``names``: each
    parameter's unit, read from its name) and the ``units`` attribute of each of ``variables``
    {name: its unit given a parameter's}: set where every parameter gives the same, removed
    where they differ (a variable has one unit; ``unit`` then says each parameter's)."""
    units = [unit(n) for n in names]
    ds = ds.assign_coords(unit=("parameter", units))
    for key, of in variables.items():
        shown = {of(u) for u in units}
        if len(shown) == 1:
            ds[key].attrs["units"] = shown.pop()
        else:
            ds[key].attrs.pop("units", None)
    return ds


def _remove(path: Path):
    """Remove the file or folder ``path`` if there is one."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def write_folder_atomic(path, write: Callable[[Path], object]) -> None:
    """Write the folder ``path`` by ``write(folder)`` into ``NAME.tmp`` beside it, then rename
    it in place: the old ``path`` (folder or file) is first renamed to ``NAME.old`` and removed
    once the new one is there. A folder cannot be renamed over a folder, hence two renames: a
    kill between them leaves both under those names, and a failed write leaves the old ``path``
    as it was. The fixed names let the next run remove a killed run's leftovers. Raises
    ``OSError``."""
    target = _target(path)
    tmp, old = (target.with_name(f"{target.name}.{end}") for end in ("tmp", "old"))
    _remove(tmp)
    _remove(old)
    try:
        write(tmp)
        moved = target.exists() or target.is_symlink()
        if moved:
            os.rename(target, old)
        try:
            os.rename(tmp, target)
        except BaseException:
            if moved:
                os.rename(old, target)
            raise
    except BaseException:
        with contextlib.suppress(OSError):
            _remove(tmp)
        raise
    with contextlib.suppress(OSError):  # the new store is in place; the old one is garbage
        _remove(old)


def zarr():
    """The zarr module, or ``ModelError`` saying how to install it (an optional dependency)."""
    try:
        import zarr
    except ImportError:
        raise ModelError("this needs zarr, an optional dependency: pip install zarr") from None
    return zarr


def write_zarr(path, ds) -> None:
    """The ``xarray.Dataset`` ``ds`` as the zarr store (a folder) ``path``, atomically
    (``write_folder_atomic``). In zarr's format 2 under zarr 3 too: its text arrays have a
    specification there (in format 3 not yet), and zarr 2 reads it."""
    options = {"zarr_format": 2} if int(zarr().__version__.split(".")[0]) >= 3 else {}
    write_folder_atomic(path, lambda folder: ds.to_zarr(folder, mode="w-", **options))
