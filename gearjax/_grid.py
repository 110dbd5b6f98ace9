"""Parameter grids: the steady-state statistics of ``_sweep`` over a cartesian grid of named
parameters × input speeds, in one jitted, vmapped computation per group of designs, in chunks
that can be written to disk as they finish and resumed after an interruption.

Layout of a grid (``GridResult``, and the ``.npz`` file of ``GridResult.save``):

- ``names``: the K parameter names (the dotted ``--set`` names), in grid-axis order;
- ``axis_0`` … ``axis_{K-1}``: each parameter's values, in the unit of its name;
- ``rpm``: the input-shaft speeds [rpm]; ``coupling``: "full", "simplified" or "both";
- each statistic, shaped (n_axis_0, …, n_axis_{K-1}, n_rpm), and (…, n_rpm, 2) with a last
  [driving, driven] gear axis for ``loa_rms_m``/``oloa_rms_m``: ``dte_rms_m`` [m],
  ``dte_pp_m`` [m], ``mesh_force_rms_n`` [N], ``dynamic_factor`` (docs/theory.md §10.3),
  ``mesh_force_min_n`` [N] and ``tension_fraction`` (the share of the period with the mesh
  force below 0: contact loss where > 0), ``loa_rms_m`` [m], ``oloa_rms_m`` [m] (docs/theory.md
  §10; RMS about the mean); for ``coupling="both"`` these are the full model's, the
  simplified model's are ``simplified_<statistic>`` and ``gamma_loa``/``gamma_oloa`` (Eq. 31) are added;
- ``status`` (…, n_rpm): the worst result code of each point's run(s), 0 = success
  (statistics of failed points are NaN): a diffrax code for the time engine, 97 (unstable:
  a Floquet multiplier |μ| > 1) or 98 (not converged) for harmonic balance
  (``_simulate.failure_reason`` words them);
- ``method``: "time" or "harmonic" (``Settings.method``; a file without it is "time"); for
  "harmonic" also, shaped (…, n_rpm), the retained ``harmonics``, the Newton ``residual`` and
  ``floquet_max`` (|μ|max of the periodic solution) of each point (``simplified_`` ones too for
  ``coupling="both"``). They are the solver's own measures, kept at failed points too: they
  say why a point failed;
- ``format``: "gearjax-grid-1".
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib.metadata
import io
import itertools
import json
import re
import sys
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import _distributed as distributed
from . import _linalg as linalg
from . import _traced as traced
from ._files import dataset, savez, write_atomic, write_zarr, xarray, zarr
from ._modelfile import model_to_toml
from ._overrides import apply_overrides, parameter
from ._progress import Progress
from ._simulate import (
    Plan,
    Settings,
    batch_size,
    check_dynamics_memory,
    failure_reason,
    harmonic_groups,
    run_bytes,
)
from ._steady import steady_state
from ._study import check_speeds
from ._sweep import balanced, plan_common
from ._units import m_to_um, rpm_to_rad_per_s, unit
from ._validation import IntegrationError, ModelError

FORMAT = "gearjax-grid-1"
STATISTICS = ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "dynamic_factor", "loa_rms_m", "oloa_rms_m")
# The linear mesh's own limit: where the minimum is negative the teeth would separate.
CONTACT = ("mesh_force_min_n", "tension_fraction")
# The harmonic engine's measures of each point (not NaN-masked where the point failed).
SOLVER = ("harmonics", "floquet_max", "residual")
MAX_RUNS = 10_000_000


def _couplings(coupling: str) -> tuple[str, ...]:
    return ("full", "simplified") if coupling == "both" else (coupling,)


def _batch(system, names, values, speeds, settings, run, couplings):
    """Statistics of each (design ``values``, speed [rad/s]) pair; ``names`` are traced here."""

    def one(v, speed):
        design = apply_overrides(system, dict(zip(names, v)))
        out = {}
        solver = SOLVER if settings.method == "harmonic" else ()
        for coupling in couplings:
            stats = steady_state(design, dataclasses.replace(settings, coupling=coupling), run, speed)
            out.update({f"{coupling}/{k}": stats[k] for k in (*STATISTICS, *CONTACT, *solver, "status")})
        return out

    return jax.vmap(one)(values, speeds)


# kept with its trace (``_traced``) on one device: a second run of a grid loads its programs
@functools.partial(traced.jit, static_argnums=(1, 4, 5, 6, 7))
def _batch_sharded(system, names, values, speeds, settings, run, couplings, device_ids):
    """``_batch`` with one chunk on each of the devices ``device_ids`` (``_distributed.sharded``;
    ids, not devices, so that the static arguments pickle into the traced program's key)."""
    devices = [next(d for d in jax.devices() if d.id == i) for i in device_ids]
    return distributed.sharded(lambda design, v, w: _batch(design, names, v, w, settings, run, couplings),
                               devices)(system, values, speeds)


def _run_step(args, devices):
    """A step's chunks, one on each device. CPU devices run their LAPACK calls one matrix at a
    time (``_linalg``: a vmapped batch of them can deadlock the thread pool that CPU devices
    share), on one device as on many, so that the grid is the same bit for bit on any count."""
    ids = tuple(d.id for d in devices)
    if devices[0].platform != "cpu":
        return _batch_sharded(*args, ids)
    with linalg.one_at_a_time():
        return _batch_sharded(*args, ids)


@dataclass(frozen=True)
class Axis:
    """One grid axis: a parameter name and its values (in the unit of the name)."""

    name: str
    values: np.ndarray
    discrete: bool


def axes(system, params) -> list[Axis]:
    """Validated grid axes from ``{name: values}`` (or (name, values) pairs).

    Unknown names raise ``ModelError`` listing the valid ones; teeth must be whole numbers;
    the speed is swept by ``rpm``, not as a parameter.
    """
    items = list(params.items() if isinstance(params, dict) else params)
    if not items:
        raise ModelError("no parameters given; gearjax parameters MODEL lists the names")
    out, seen = [], set()
    for name, values in items:
        param = parameter(system, name)
        if param.targets[0][0] == ("speed",):
            raise ModelError(f"{name} is swept by rpm (--rpm START:STOP:COUNT), not as a parameter")
        if name in seen:
            raise ModelError(f"parameter {name!r} given twice")
        seen.add(name)
        values = np.atleast_1d(np.asarray(values, dtype=float))
        if values.ndim != 1 or len(values) == 0 or not np.all(np.isfinite(values)):
            raise ModelError(f"{name} = {values.tolist()}; valid: one or more finite numbers")
        if param.integer and np.all(np.abs(values - np.round(values)) < 1e-9):
            values = np.round(values)  # linspace steps of whole numbers, up to rounding
        if param.integer and np.any(values != np.round(values)):
            raise ModelError(f"{name} = {values.tolist()}: teeth must be whole numbers; choose "
                             "START:STOP:COUNT so that every value is an integer")
        out.append(Axis(name, values, param.integer))
    return out


def _group_plan(system, cont, settings, speeds) -> Plan:
    """A plan covering a group: ``plan_common`` of its corner designs (every continuous axis
    at its first or last value), which also checks the values concretely (the model's
    constructors) before anything is compiled."""
    corners = itertools.product(*[sorted({a.values[0], a.values[-1]}) for a in cont])
    names = [a.name for a in cont]
    return plan_common([apply_overrides(system, dict(zip(names, c))) for c in corners], settings, speeds)


@dataclass(frozen=True)
class _Group:
    """Runs that share the discrete values (teeth) and, for harmonic balance, the harmonic
    count of their speeds (``_simulate.harmonic_groups``): one plan and one compilation."""

    system: object
    run: Plan
    pairs: np.ndarray  # (n, 2): flat design index, speed index


def _groups(system, grid, speeds, settings) -> list[_Group]:
    shape = tuple(len(a.values) for a in grid)
    cont = [a for a in grid if not a.discrete]
    disc = [i for i, a in enumerate(grid) if a.discrete]
    members: dict[tuple, list[int]] = {}
    for d, index in enumerate(np.ndindex(*shape)):
        members.setdefault(tuple(index[i] for i in disc), []).append(d)
    groups = []
    for key, designs in members.items():
        fixed = apply_overrides(system, {grid[i].name: grid[i].values[k] for i, k in zip(disc, key)})
        run = _group_plan(fixed, cont, settings, speeds)
        for picked, part in harmonic_groups(fixed, settings, speeds, run):  # and harmonic counts
            pairs = np.array([(d, s) for d in designs for s in picked], dtype=np.int64)
            groups.append(_Group(fixed, part, pairs))
    return groups


def _design_values(grid, cont_index, flat_designs) -> np.ndarray:
    """(n, continuous axes) parameter values of flat design indices."""
    index = np.unravel_index(flat_designs, tuple(len(a.values) for a in grid))
    columns = [grid[i].values[index[i]] for i in cont_index]
    return np.stack(columns, axis=-1) if columns else np.zeros((len(flat_designs), 0))


def _say(message):
    sys.stderr.write(f"gearjax: {message}\n")
    sys.stderr.flush()


# ----------------------------------------------------------------------- chunk files

MANIFEST = "manifest.json"


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _identity(system, grid, rpm, coupling, settings: Settings, chunk: int) -> dict:
    """Everything that determines a grid's chunks, as JSON values: the model file of ``system``
    (``model_to_toml``, after overrides), the axes, speeds, coupling, settings, chunk size and
    the versions of the code that computes them (another version may round differently)."""
    return {"format": FORMAT, "model": model_to_toml(system),
            "axes": [[a.name, a.values.tolist()] for a in grid], "rpm": np.asarray(rpm).tolist(),
            "coupling": coupling, "settings": repr(settings), "chunk": chunk,
            "versions": {p: _version(p) for p in ("gearjax", "jax", "jaxlib", "diffrax")}}


def _digest(identity: dict) -> str:
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()


def fingerprint(system, grid, rpm, coupling, settings: Settings, chunk: int) -> str:
    """SHA-256 of ``_identity``: everything that determines a grid's chunks."""
    return _digest(_identity(system, grid, rpm, coupling, settings, chunk))


def _write_atomic(path: Path, write):
    """``_files.write_atomic`` through ``NAME.tmp``: a killed run leaves no partial file under
    ``path`` but a temporary file that ``_OURS`` names, and a failed write (a full disk)
    removes its temporary file."""
    write_atomic(path, write, fixed_temporary=True)


_OURS = re.compile(rf"({re.escape(MANIFEST)}|chunk_\d{{6,}}\.(npz|sha256))(\.tmp)?")


def _ours(name: str) -> bool:
    """A file name the chunk folder's owner writes (and may remove), temporary ones included."""
    return _OURS.fullmatch(name) is not None


def _read_manifest(folder: Path) -> dict | None:
    """The chunk folder's manifest (None without one). One that is not gearjax's raises: the
    folder's chunks are then of unknown origin, to be neither reused nor removed."""
    path = folder / MANIFEST
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as err:
        raise ModelError(f"{path}: cannot read it ({err.strerror or err}); fix its permissions or "
                         f"remove the folder {folder}") from None
    try:
        manifest = json.loads(text)
    except ValueError:
        manifest = None
    if not (isinstance(manifest, dict) and manifest.get("format") == FORMAT
            and isinstance(manifest.get("hash"), str)):
        raise ModelError(f"{path} is not a gearjax chunk manifest: remove the folder {folder} (or "
                         "choose another output file) to start the grid afresh")
    return manifest


def _check_writable(folder: Path):
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".gearjax-", suffix=".tmp"):
            pass
    except OSError as err:
        raise ModelError(f"{folder}: cannot write files there ({err.strerror or err}); fix its "
                         "permissions or choose another output file") from None


def _check_destinations(output: Path, folder: Path):
    """Before anything is computed: ``output`` can be written, ``folder`` can hold the chunks."""
    if output.is_dir() and output.suffix.lower() != ".zarr":  # a zarr store is a folder
        raise ModelError(f"{output} is a folder; give the output as a file name, FILE.npz")
    if not output.parent.is_dir():
        state = "is not a folder" if output.parent.exists() else "does not exist"
        raise ModelError(f"{output}: {output.parent} {state}; create the folder or choose another "
                         "output file")
    if folder.exists() and not folder.is_dir():
        raise ModelError(f"{folder} is a file, where the grid keeps its chunks: move it away or "
                         "choose another output file")
    _check_writable(output.parent)
    if folder.is_dir():
        _check_writable(folder)
        _read_manifest(folder)


def _differences(recorded, identity: dict) -> str:
    """What differs between a manifest's ``_identity`` and this sweep's, in words."""
    if not isinstance(recorded, dict):  # an earlier gearjax's manifest, without one
        return "gearjax version"
    words = {"axes": "parameters", "rpm": "speeds", "chunk": "chunk size"}
    what = [words.get(k, k) for k in identity if k != "versions" and recorded.get(k) != identity[k]]
    versions = recorded.get("versions") if isinstance(recorded.get("versions"), dict) else {}
    what += [f"{p} version" for p, v in identity["versions"].items() if versions.get(p) != v]
    return ", ".join(what) or "format"


class _Store:
    """The chunk folder ``FILE.npz.chunks/``: ``manifest.json`` (the sweep's ``_identity`` and
    its digest) and, per finished chunk, ``chunk_NNNNNN.npz`` (its statistics, its index, the
    digest and the (design, speed) runs it holds) with ``chunk_NNNNNN.sha256`` (the SHA-256 of
    that file's bytes). A chunk is reused only if all of these match."""

    def __init__(self, folder: Path, identity: dict, total: int, lead: bool = True):
        """Open the folder for ``identity``'s sweep of ``total`` chunks: the ``lead`` process
        (the only one, or process 0 of a distributed run) makes it this sweep's folder; the
        other processes join the folder it made."""
        self.folder, self.digest = folder, _digest(identity)
        try:
            self._open(identity, total) if lead else self._join(identity)
        except OSError as err:
            raise ModelError(f"{folder}: cannot keep the chunks there ({err.strerror or err}); free "
                             "space, fix its permissions or choose another output file") from None

    def _open(self, identity, total):
        old = _read_manifest(self.folder) if self.folder.is_dir() else None
        if old is not None and old.get("identity") != identity:
            _say(f"{self.folder} holds the chunks of another sweep (different "
                 f"{_differences(old.get('identity'), identity)}): removing them and starting afresh")
            self.clear()
            old = None
        self.folder.mkdir(exist_ok=True)
        for p in self.folder.iterdir():
            if _ours(p.name) and p.name.endswith(".tmp"):  # left by a killed run
                p.unlink()
        if old is None:
            manifest = {"format": FORMAT, "hash": self.digest, "chunks": total, "identity": identity}
            _write_atomic(self.folder / MANIFEST, lambda f: f.write(json.dumps(manifest).encode()))

    def _join(self, identity):
        old = _read_manifest(self.folder) if self.folder.is_dir() else None
        if old is None or old.get("identity") != identity:
            raise ModelError(f"{self.folder} does not hold this sweep's manifest: start every "
                             "process of a distributed grid with the same arguments")

    def finished(self) -> int:
        """The number of chunk files in the folder (``load`` verifies them)."""
        return sum(1 for _ in self.folder.glob("chunk_*.npz"))

    def path(self, i: int) -> Path:
        return self.folder / f"chunk_{i:06d}.npz"

    def _sidecar(self, i: int) -> Path:
        return self.folder / f"chunk_{i:06d}.sha256"

    def load(self, i: int, runs: np.ndarray) -> dict | None:
        """Chunk ``i``'s statistics, None where it is to be computed: missing, or (with a note on
        stderr) not verified to be this sweep's chunk ``i`` of ``runs``."""
        path = self.path(i)
        if not path.exists():
            return None
        try:
            return self._verified(i, path.read_bytes(), runs)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            _say(f"{path} is not reused ({err}): computing that chunk again")
            return None

    def _verified(self, i, data, runs) -> dict:
        sidecar = self._sidecar(i)
        if not sidecar.exists():
            raise ValueError(f"no {sidecar.name} records its SHA-256")
        if hashlib.sha256(data).hexdigest() != sidecar.read_text().strip():
            raise ValueError(f"its SHA-256 differs from {sidecar.name}: truncated, corrupted or replaced")
        with np.load(io.BytesIO(data)) as npz:
            arrays = {k: npz[k] for k in npz.files}
        if str(arrays.pop("chunk/digest", "")) != self.digest:
            raise ValueError("it was computed for another sweep or gearjax version")
        if not np.array_equal(arrays.pop("chunk/index", None), i):
            raise ValueError(f"it is not chunk {i}")
        if not np.array_equal(arrays.pop("chunk/runs", None), runs):
            raise ValueError("it holds other (design, speed) runs")
        if not arrays or any(np.shape(v)[:1] != (len(runs),) for v in arrays.values()):
            raise ValueError(f"its statistics are not of {len(runs)} runs")
        return arrays

    def save(self, i: int, stats: dict, runs: np.ndarray):
        """Write chunk ``i`` (the ``runs`` it holds): its SHA-256 first, so that a chunk file on
        disk always has its record; a kill in between leaves a record without a file."""
        buffer = io.BytesIO()
        savez(buffer, {**stats, "chunk/index": np.array(i), "chunk/digest": np.array(self.digest),
                       "chunk/runs": runs})
        data = buffer.getvalue()
        digest = hashlib.sha256(data).hexdigest()
        try:
            _write_atomic(self._sidecar(i), lambda f: f.write(f"{digest}\n".encode()))
            _write_atomic(self.path(i), lambda f: f.write(data))
        except OSError as err:
            raise ModelError(f"{self.path(i)}: cannot write it ({err.strerror or err}); the finished "
                             f"chunks stay in {self.folder}: free space (or fix the folder) and run the "
                             "same sweep again to resume") from err

    def clear(self):
        """Remove the chunks and the manifest, and then the folder unless it holds other files."""
        for p in self.folder.iterdir():
            if _ours(p.name):
                p.unlink()
        with contextlib.suppress(OSError):  # not empty: the files of others stay
            self.folder.rmdir()


# ----------------------------------------------------------------------- the result


@dataclass(frozen=True)
class GridResult:
    """Statistics over a parameter grid × speeds [SI]; the layout is that of the module
    docstring: ``stats[key]`` shaped (n_axis_0, …, n_axis_{K-1}, n_rpm[, 2 gears])."""

    names: tuple[str, ...]
    axes: tuple[np.ndarray, ...]
    rpm: np.ndarray
    coupling: str
    stats: dict
    status: np.ndarray
    meta: dict = field(default_factory=dict)
    method: str = "time"

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes) + (len(self.rpm),)

    def arrays(self) -> dict:
        """The labelled arrays of the ``.npz`` file."""
        out = {"format": np.array(FORMAT), "names": np.array(self.names, dtype=str),
               "rpm": self.rpm, "coupling": np.array(self.coupling), "status": self.status,
               "method": np.array(self.method)}
        out.update({f"axis_{i}": a for i, a in enumerate(self.axes)})
        out.update(self.stats)
        return out

    def save(self, path):
        """Write the grid (atomically): a ``.npz`` file, for a ``.nc`` name netCDF and for a
        ``.zarr`` name a zarr store, a folder (``to_xarray``; xarray needed, and zarr)."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".nc":
            data = bytes(self.to_xarray().to_netcdf())
            _write_atomic(path, lambda f: f.write(data))
        elif suffix == ".zarr":
            write_zarr(path, self.to_xarray())
        else:
            _write_atomic(path, lambda f: savez(f, self.arrays()))

    def to_xarray(self):
        """The grid as an ``xarray.Dataset`` (xarray is an optional dependency: ``pip install
        xarray``): the dimensions are the parameter names, ``rpm`` and, for the gear-centre
        statistics, ``gear`` (driving, driven); every coordinate and variable carries its
        ``units`` attribute; ``coupling``, ``method`` and ``format`` are global attributes."""
        dims = (*self.names, "rpm")
        return dataset({**self.stats, "status": self.status},
                       lambda k, ndim: dims + ("gear",) * (ndim - len(dims)),
                       {**dict(zip(self.names, self.axes)), "rpm": self.rpm, "gear": ["driving", "driven"]},
                       {"format": FORMAT, "coupling": self.coupling, "method": self.method},
                       units={n: unit(n) for n in self.names})

    def summary(self) -> list[str]:
        """Readable lines: the axes and where the DTE RMS is smallest and largest."""
        lines = [f"  {n}: {len(a)} values, {a[0]:g} … {a[-1]:g}" for n, a in zip(self.names, self.axes)]
        lines.append(f"  rpm: {len(self.rpm)} speeds, {self.rpm[0]:g} … {self.rpm[-1]:g}")
        dte = self.stats["dte_rms_m"]
        for what, pick in (("min", np.nanargmin), ("max", np.nanargmax)):
            if np.all(np.isnan(dte)):
                break
            at = np.unravel_index(pick(dte), dte.shape)
            where = ", ".join(f"{n}={a[j]:g}" for n, a, j in zip(self.names, self.axes, at))
            lines.append(f"  DTE RMS {what} {m_to_um(dte[at]):.4f} µm at {where}, {self.rpm[at[-1]]:g} rpm")
        return lines

    def table(self, model: str) -> str:
        """The text ``gearjax sweep --param`` prints about the grid: its size and ``summary``."""
        solved = ""
        if self.method == "harmonic":
            worst = np.nanmax(self.stats["floquet_max"]) if self.stats["floquet_max"].size else np.nan
            solved = (f", harmonic balance ({int(np.max(self.stats['harmonics']))} mesh harmonics, "
                      f"Floquet |μ|max {worst:.4f})")
        return "\n".join([f"model: {model}, {self.coupling} coupling, {self.status.size} runs in "
                           f"{self.meta['groups']} group(s), retained modes {self.meta['modes']}"
                           f"{solved}", *self.summary()])

    def to_json(self) -> dict:
        out = {"names": list(self.names), "axes": {n: a.tolist() for n, a in zip(self.names, self.axes)},
               "rpm": self.rpm.tolist(), "coupling": self.coupling, "method": self.method}
        out.update({k: np.asarray(v).tolist() for k, v in self.stats.items()})
        out["status"] = self.status.tolist()
        return out


def load_grid(path) -> GridResult:
    """Read a grid ``.npz`` written by ``grid_sweep``/``gearjax sweep --param`` back."""
    try:
        npz = np.load(path)
        if not isinstance(npz, np.lib.npyio.NpzFile):  # a .npy file: one array
            raise ValueError("not an .npz file")
        with npz:
            data = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise ModelError(f"{path}: cannot read it as a gearjax grid file ({err})") from None
    if "format" not in data or str(data["format"]) != FORMAT:
        raise ModelError(f"{path}: not a gearjax grid file (format {FORMAT!r})")
    names = tuple(str(n) for n in data["names"])
    skip = {"format", "names", "rpm", "coupling", "status", "method"} | {
        f"axis_{i}" for i in range(len(names))}
    return GridResult(names=names, axes=tuple(data[f"axis_{i}"] for i in range(len(names))),
                      rpm=data["rpm"], coupling=str(data["coupling"]),
                      stats={k: v for k, v in data.items() if k not in skip}, status=data["status"],
                      method=str(data["method"]) if "method" in data else "time")


def statistic_keys(coupling: str, method: str) -> tuple[str, ...]:
    """The statistics a grid of this ``coupling`` and ``method`` holds (``_assemble``'s layout,
    the module docstring's)."""
    own = STATISTICS + CONTACT + (SOLVER if method == "harmonic" else ())
    if coupling != "both":
        return own
    return own + tuple("simplified_" + key for key in own) + ("gamma_loa", "gamma_oloa")


def _assemble(grid, rpm, coupling, flat: dict) -> tuple[dict, np.ndarray]:
    """Flat (design × speed) results → labelled statistics shaped (*axes, n_rpm[, 2])."""
    shape = tuple(len(a.values) for a in grid) + (len(rpm),)
    runs = _couplings(coupling)
    status = np.max([flat[f"{c}/status"] for c in runs], axis=0)
    failed = status != 0
    stats = {}
    for c in runs:
        prefix = "simplified_" if coupling == "both" and c == "simplified" else ""
        for key, values in flat.items():
            run, k = key.split("/")
            if run == c and k in SOLVER:  # the solver's measures, failed points included
                stats[prefix + k] = np.asarray(values).reshape(shape + np.shape(values)[2:])
            elif run == c and k != "status":
                v = np.array(values, dtype=float)
                v[failed] = np.nan
                stats[prefix + k] = v.reshape(shape + v.shape[2:])
    if coupling == "both":
        for d in ("loa", "oloa"):
            full, simple = stats[f"{d}_rms_m"], stats[f"simplified_{d}_rms_m"]
            stats[f"gamma_{d}"] = (full - simple) / full
    return stats, status.reshape(shape).astype(np.int64)


def _run_chunks(group, parts, size, grid, speeds, settings, couplings, devices) -> list[dict]:
    """Statistics of the chunks ``parts`` ((design, speed) runs of ``group``, at most ``size``
    each), one on each of ``devices``: each padded to ``size`` runs so that a group has one
    compiled shape on any device count, and idle devices repeating the last chunk."""
    filled = parts + [parts[-1]] * (len(devices) - len(parts))
    padded = np.concatenate([np.concatenate([p, np.repeat(p[-1:], size - len(p), axis=0)])
                             for p in filled])
    cont_index = [i for i, a in enumerate(grid) if not a.discrete]
    names = tuple(grid[i].name for i in cont_index)
    args = (group.system, names, jnp.asarray(_design_values(grid, cont_index, padded[:, 0])),
            jnp.asarray(speeds[padded[:, 1]]), settings, group.run, couplings)
    out = jax.device_get(_run_step(args, tuple(devices)))
    return [{k: np.asarray(v)[j * size: j * size + len(p)] for k, v in out.items()}
            for j, p in enumerate(parts)]


def _steps(indices, parts, devices: int) -> list[list[int]]:
    """Chunk ``indices`` in steps of at most ``devices`` chunks of one group (one compiled
    shape)."""
    steps = []
    for i in indices:
        if steps and len(steps[-1]) < devices and parts[steps[-1][0]][0] is parts[i][0]:
            steps[-1].append(i)
        else:
            steps.append([i])
    return steps


def _recorded_chunk(folder: Path) -> int | None:
    """The chunk size of the sweep whose chunks ``folder`` holds (None: no such sweep)."""
    manifest = _read_manifest(folder) if folder.is_dir() else None
    identity = manifest.get("identity") if manifest else None
    chunk = identity.get("chunk") if isinstance(identity, dict) else None
    return chunk if isinstance(chunk, int) and chunk >= 1 else None


def _unflatten(pairs, pieces, n_rpm) -> dict:
    """Chunk results in run order → arrays indexed (flat design, speed, …)."""
    flat_index = pairs[:, 0] * n_rpm + pairs[:, 1]
    out = {}
    for key in pieces[0]:
        values = np.concatenate([p[key] for p in pieces])
        arranged = np.empty_like(values)
        arranged[flat_index] = values
        out[key] = arranged.reshape((-1, n_rpm) + values.shape[1:])
    return out


def _failures(grid, rpm, status, output) -> str:
    bad = np.argwhere(status != 0)
    shown = "; ".join(", ".join(f"{a.name}={a.values[j]:g}" for a, j in zip(grid, b[:-1]))
                      + f", {rpm[b[-1]]:g} rpm" for b in bad[:5])
    where = f"; their statistics are NaN in {output}" if output is not None else ""
    return f"at {shown} ({len(bad)} of {status.size} runs{where}): {failure_reason(status)}"


def grid_sweep(system, params, rpm, *, coupling: str = "full", chunk: int | None = None,
               output=None, devices: int | None = None, progress: bool | None = None,
               allow_failures: bool = False, **options) -> GridResult:
    """Steady-state statistics over a cartesian parameter grid × speeds, batched and chunked,
    over every local device and, in a distributed run, over every process (docs/scale.md).

    **Arguments**
    - ``system``: a ``System``; ``params``: ``{name: values}`` (the ``--set`` names, values in
      the unit of each name), an ordered cartesian grid; ``rpm``: input-shaft speeds [rpm] > 0.
    - ``coupling``: "full", "simplified" or "both" (both models and Γ, Eq. 31).
    - ``chunk``: (design, speed) runs per compiled batch on one device; the last chunk of a
      group is padded, so every chunk of a group has one compiled shape. None: the chunk of
      the grid being resumed from ``output``'s folder, else one that fits the device
      (``_distributed.chunk_for``: 16 on a CPU, from the memory of an accelerator).
    - ``output``: a ``.npz`` path (or ``.nc``: netCDF, or ``.zarr``: a zarr store, a folder;
      both through xarray): write the result there, and each finished chunk to the folder
      ``<output>.chunks/`` as it goes (atomically, ``_Store``), with a manifest holding
      ``_identity`` (model, grid, settings, versions). A run with the same arguments resumes
      from the chunks that verify as its own and computes the others; one with other arguments
      starts afresh. The folder is removed once the result is written, and kept when that
      fails (``ModelError`` naming both: a rerun writes the file without computing). Both
      places are checked before anything is computed. An ``.npz`` file's bytes depend on the
      result alone (``_files.savez``). Required in a distributed run, whose processes share
      their chunks through that folder.
    - ``devices``: how many of this process's devices to use (default: all), one chunk on each
      at a time; within a process the result is the same to the last bit on any count
      (``_run_step``).
    - ``progress``: a progress bar on stderr (default: on a terminal, with more than one chunk).
    - ``allow_failures``: return failed points as NaN (``status`` ≠ 0) instead of raising
      ``IntegrationError`` (which is raised after ``output`` is written).
    - further keywords go to ``Settings`` (``cutoff_hz``, ``periods``, ``rtol``, ``method``,
      ``harmonics``, …); with ``method="harmonic"`` the result also holds each point's
      ``harmonics``, ``residual`` and ``floquet_max`` (``SOLVER``).

    Continuous parameters are vmapped (``apply_overrides`` inside the vmapped function). Teeth
    are discrete: they change the hunting period and so the static ``Plan``; the designs that
    share their teeth values form a group with one plan and one compiled function. A group's
    plan is computed at its corner designs (each continuous axis at its ends), taking the most
    retained modes and steps of them: a mode that crosses the cut-off only inside the ranges
    is not detected. With ``method="harmonic"`` a group's speeds are split further by the
    harmonic count each needs (``_harmonic.harmonic_count``, from the group's nominal design).

    **Several processes** (``jax.distributed.initialize`` before the call, each process with
    the same arguments): process 0 opens the chunk folder and says which chunks are missing;
    each process computes every process-count-th of them (``_distributed.share``) on its
    devices; once all are written, every process assembles the result from the folder and
    returns it, and process 0 writes ``output``.
    """
    rpm = check_speeds(rpm)
    if coupling not in ("full", "simplified", "both"):
        raise ModelError(f"coupling = {coupling!r}; valid values: full, simplified, both")
    if chunk is not None and (not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1):
        raise ModelError(f"chunk = {chunk!r}; valid range: integer >= 1 (or None: automatic)")
    local = distributed.local_devices(devices)
    index, count = distributed.process()
    lead = index == 0
    if count > 1 and output is None:
        raise ModelError(f"a grid on {count} processes needs output (--output FILE.npz): the "
                         "processes share their chunks through its folder")
    grid = axes(system, params)
    total = int(np.prod([len(a.values) for a in grid])) * len(rpm)
    if total > MAX_RUNS:
        raise ModelError(f"the grid has {total} runs (designs × speeds); valid: at most {MAX_RUNS}")
    settings = Settings(**options)
    if output is not None:
        output = Path(output)
        folder = Path(str(output) + ".chunks")
        _check_destinations(output, folder)
        if output.suffix.lower() in (".nc", ".zarr"):  # before anything is computed
            xarray()
            if output.suffix.lower() == ".zarr":
                zarr()
    speeds = rpm_to_rad_per_s(rpm)
    groups = _groups(system, grid, speeds, settings)
    if chunk is None:
        chunk = (_recorded_chunk(folder) if output is not None else None) or min(
            distributed.chunk_for(local[0], run_bytes(g.system, g.run)) for g in groups)
        chunk = int(distributed.from_lead([chunk])[0])  # process 0's folder and device decide
    chunk = min(chunk, max(len(g.pairs) for g in groups))
    check_dynamics_memory(system, runs=chunk, designs=chunk)  # each run its own eigen solve
    # each group compiles its own shape: a small one is not padded up to the chunk
    sizes = [balanced(len(g.pairs), batch_size(g.system, g.run, chunk)) for g in groups]
    parts = [(group, group.pairs[start:start + size], size) for group, size in zip(groups, sizes)
             for start in range(0, len(group.pairs), size)]
    pieces, store = [None] * len(parts), None
    if output is not None:
        identity = _identity(system, grid, rpm, coupling, settings, chunk)
        if lead:
            store = _Store(folder, identity, len(parts))
            pieces = [store.load(i, part) for i, (_, part, _) in enumerate(parts)]
        distributed.barrier("grid-open")  # the manifest is written before the others read it
        if not lead:
            store = _Store(folder, identity, len(parts), lead=False)
    todo = np.flatnonzero(distributed.from_lead([p is None for p in pieces]))
    reused = len(parts) - len(todo)
    if lead and store is not None and store.finished():
        _say(f"resuming {output}: reusing {reused} of {len(parts)} finished chunks in {folder}")
    mine = distributed.share(todo, index, count)
    share = sum(len(parts[i][1]) for i in mine)
    if progress is None:
        progress = sys.stderr.isatty() and share > chunk
    couplings = _couplings(coupling)
    with Progress(share, progress, "runs") as bar:
        for step in _steps(mine, parts, len(local)):
            group, _, size = parts[step[0]]
            results = _run_chunks(group, [parts[i][1] for i in step], size, grid, speeds, settings,
                                  couplings, local)
            for i, result in zip(step, results):
                pieces[i] = result
                if store is not None:
                    store.save(i, result, parts[i][1])
                bar.advance(len(parts[i][1]))
    if count > 1:  # the other processes' chunks, from the folder
        distributed.barrier("grid-computed")
        for i, (_, part, _) in enumerate(parts):
            if pieces[i] is None:
                pieces[i] = store.load(i, part)
            if pieces[i] is None:
                raise ModelError(f"{store.path(i)} is missing although its process finished: run "
                                 "the same sweep again to compute it")
    flat = _unflatten(np.concatenate([part for _, part, _ in parts]), pieces, len(rpm))
    stats, status = _assemble(grid, rpm, coupling, flat)
    meta = {"groups": len(groups), "modes": [g.run.n_keep for g in groups],
            "max_steps": [g.run.max_steps for g in groups], "chunks": len(parts),
            "reused_chunks": reused, "chunk": chunk, "devices": len(local), "process": index,
            "processes": count}
    if settings.method == "harmonic":
        meta["harmonics"] = [g.run.grid.harmonics for g in groups]
    result = GridResult(tuple(a.name for a in grid), tuple(a.values for a in grid), rpm, coupling,
                        stats, status, meta, settings.method)
    distributed.barrier("grid-assembled")  # every process has read the chunks it needs
    if output is not None and lead:
        try:
            result.save(output)
        except OSError as err:
            # The chunks stay until the file is written: a rerun assembles it from them. The
            # OSError stays the cause: a computed result was not written (not a bad input).
            raise ModelError(f"{output}: cannot write it ({err.strerror or err}); the computed grid is "
                             f"kept in {folder}: free space (or fix the folder) and run the same sweep "
                             "again to write it without computing") from err
        try:
            store.clear()
        except OSError as err:
            _say(f"wrote {output}; could not remove {folder} ({err.strerror or err}): delete it")
    if np.any(status != 0) and not allow_failures:
        raise IntegrationError(_failures(grid, rpm, status, output))
    return result
