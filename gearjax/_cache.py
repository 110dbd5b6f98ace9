"""A persistent JAX compilation cache, on by default.

Why: a gearjax solve is one large JAX program, and compiling it takes seconds to minutes
(docs/benchmarks.md) while running it often takes less. JAX can keep compiled programs on disk,
keyed by the program, the jax/jaxlib version, the compile options and the device, so that the
next process that compiles the same program loads it instead; `enable()` turns that on for every
gearjax process (CLI or Python) unless the user chose otherwise.

Where: `GEARJAX_CACHE` set to a path moves the cache there; set to `off`, `0`, `no`, `false`,
`none` (any case) or to the empty string, it turns the cache off. Unset, the cache is the user's
cache folder: `$XDG_CACHE_HOME/gearjax/jax` (an absolute XDG_CACHE_HOME only, as the XDG spec
says) or `~/.cache/gearjax/jax`; `~/Library/Caches/gearjax/jax` on macOS;
`%LOCALAPPDATA%\\gearjax\\cache\\jax` on Windows. A user who configured JAX's own cache (the
option `jax_compilation_cache_dir` before importing gearjax, or JAX_COMPILATION_CACHE_DIR), or
turned it off (`jax_enable_compilation_cache`), keeps theirs: gearjax then sets nothing, not even
the thresholds below. A folder that cannot be created or written costs one line on stderr and
no cache, never a failed import.

The options (jax 0.10): `jax_compilation_cache_dir` the folder;
`jax_persistent_cache_min_compile_time_secs` 0 (JAX's default 1 s): every program is kept,
the small ones too, since a command compiles dozens of them at 10-30 ms each on a CPU and
loading one costs a fraction of that (`gearjax modal` ran its second time in half the wall
time with them kept, docs/benchmarks.md); `jax_persistent_cache_min_entry_size_bytes` -1, no
size floor and no backend override of it. A threshold the user set through its JAX environment variable
(JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS, ...) is left as set. The CPU backend needs nothing
more: JAX serialises CPU executables and lists "cpu" among the cache's platforms;
`jax_persistent_cache_enable_xla_caches` concerns the GPU autotuning cache only. Programs with
host callbacks (`jax.debug.print`, `jax.pure_callback`) are never written, by JAX's rule.

Concurrent runs (pytest-xdist workers, several CLI runs) can share the folder. JAX 0.10 with
no size limit (`jax_compilation_cache_max_size` -1: a limit would need the `filelock` package,
which gearjax does not require) stores an entry as one file, `<key>-cache`, the key a hash of
everything the compiled program depends on; it writes the file (open, truncate, one write) only
if it does not exist yet, and never rewrites or deletes one. Two processes that compile the same
program at the same moment may both write it: the file ends as one writer's complete entry,
followed at worst by the tail of a longer one, which zlib's decompression ignores. A reader that
meets a file still empty or half written fails its decompression (zlib checks the length and an
Adler-32 sum; zstd, used on Python 3.14 or with `zstandard` installed, its frame and refuses a
tail too), and JAX turns every cache read or write error into a warning and an ordinary compile
(`jax_raise_persistent_cache_errors` is False). Sharing can therefore cost a compile and a
warning, never a wrong program; deleting the folder clears a damaged entry. JAX runs what it
loads from the folder, so the folder must not be writable by other users.

Size: the folder only grows (an edit of gearjax or a new jax compiles and traces afresh, a
harmonic-balance grid leaves ~100 MB). `usage()` counts what it holds and `clear()` removes
it, all of it or what was last used more than some days ago (`gearjax cache`); each removes
only the entries gearjax and JAX write (`*-cache`, `*-atime`, `traced/*.exported`,
`traced/*.plain`), never another file of a folder that `GEARJAX_CACHE` names. Clearing while
another run uses the folder costs that run a compile, never a wrong program (a missing entry
is an ordinary miss, and a file is removed whole).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import jax

ENV = "GEARJAX_CACHE"
FOLDER: Path | None = None
"""The cache folder ``enable`` set, None when gearjax set none (``_traced`` keeps its programs there)."""
OFF = frozenset({"", "0", "off", "no", "false", "none"})

# Applied with the folder, each unless its JAX environment variable (the upper-cased name) is set.
THRESHOLDS = {
    "jax_persistent_cache_min_compile_time_secs": 0.0,
    "jax_persistent_cache_min_entry_size_bytes": -1,
}


def default_dir(environ: Mapping[str, str], platform: str) -> Path:
    """The user's cache folder for gearjax's compiled programs, by the platform's convention."""
    if platform == "win32":
        base = environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
        return Path(base) / "gearjax" / "cache" / "jax"
    if platform == "darwin":
        return Path.home() / "Library" / "Caches" / "gearjax" / "jax"
    xdg = environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "gearjax" / "jax"


def cache_dir(environ: Mapping[str, str], platform: str) -> Path | None:
    """The folder `GEARJAX_CACHE` asks for, the default one when it is unset, None when it says
    off. Absolute, so that a later change of the working folder does not move it."""
    value = environ.get(ENV)
    if value is None:
        return default_dir(environ, platform)
    if value.strip().lower() in OFF:
        return None
    return Path(value).expanduser().absolute()


def usable(path: Path) -> bool:
    """Whether `path` exists, or can be created, and is writable; one line on stderr if not.

    Checked here because JAX would otherwise warn at every compile it cannot write."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = error.strerror or str(error)
    else:
        if os.access(path, os.W_OK | os.X_OK):
            return True
        reason = "not writable"
    sys.stderr.write(f"gearjax: no compilation cache: {path}: {reason} (set {ENV}=off to silence)\n")
    return False


def user_configured() -> bool:
    """Whether the user already chose JAX's cache (a folder, or none at all), which gearjax keeps."""
    return jax.config.jax_compilation_cache_dir is not None or not jax.config.jax_enable_compilation_cache


def enable(environ: Mapping[str, str] = os.environ) -> Path | None:
    """Turn on JAX's persistent compilation cache in gearjax's folder; the folder, or None if
    gearjax set no cache (the user's own, `GEARJAX_CACHE=off`, or an unusable folder).

    Called once, from gearjax/__init__.py, before anything is compiled."""
    if user_configured():
        return None
    path = cache_dir(environ, sys.platform)
    if path is None or not usable(path):
        return None
    global FOLDER
    jax.config.update("jax_compilation_cache_dir", str(path))
    for name, value in THRESHOLDS.items():
        if name.upper() not in environ:
            jax.config.update(name, value)
    FOLDER = path
    return path


KINDS = {"compiled": ("*-cache", "*-atime"), "traced": ("traced/*.exported", "traced/*.plain")}
"""The entries of each kind in the cache folder, as glob patterns: JAX's compiled programs and
the traced ones of ``_traced`` (its temporary files, dot-named, are its writers' own)."""


def entries(folder: Path) -> dict[str, list[Path]]:
    """The files of each of ``KINDS`` in ``folder``."""
    return {kind: sorted(p for pattern in patterns for p in folder.glob(pattern) if p.is_file())
            for kind, patterns in KINDS.items()}


def usage(folder: Path | None = None) -> dict:
    """{"folder": path or None, and per kind of ``KINDS`` {"files": count, "bytes": size}} of
    the cache folder (default: the one gearjax set, ``FOLDER``)."""
    folder = FOLDER if folder is None else folder
    found = entries(folder) if folder is not None else {kind: [] for kind in KINDS}
    return {"folder": None if folder is None else str(folder),
            **{kind: {"files": len(paths), "bytes": sum(_size(p) for p in paths)}
               for kind, paths in found.items()}}


def clear(folder: Path | None = None, older_than_days: float | None = None) -> dict:
    """Remove the cache's entries (every one, or those last used more than
    ``older_than_days`` days ago: the later of a file's access and modification times, its
    access time as the file system keeps it); {"files": count, "bytes": size} removed. A file
    that another run removed first, or that cannot be removed, is left to it."""
    folder = FOLDER if folder is None else folder
    if older_than_days is not None and not (older_than_days >= 0):
        raise ValueError(f"older_than_days = {older_than_days!r}; valid range: >= 0")
    removed = {"files": 0, "bytes": 0}
    if folder is None:
        return removed
    before = None if older_than_days is None else time.time() - 86400.0 * older_than_days
    for path in (p for paths in entries(folder).values() for p in paths):
        try:
            info = path.stat()
            if before is not None and max(info.st_atime, info.st_mtime) >= before:
                continue
            path.unlink()
        except OSError:
            continue
        removed["files"] += 1
        removed["bytes"] += info.st_size
    return removed


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:  # removed meanwhile by another run
        return 0


def why_none(environ: Mapping[str, str] = os.environ) -> str:
    """Why gearjax set no cache folder (``FOLDER`` is None), in words."""
    if jax.config.jax_compilation_cache_dir is not None:
        return (f"JAX's own cache is configured ({jax.config.jax_compilation_cache_dir}): gearjax "
                "leaves it alone")
    if not jax.config.jax_enable_compilation_cache:
        return "JAX's compilation cache is turned off (jax_enable_compilation_cache)"
    path = cache_dir(environ, sys.platform)
    if path is None:
        return f"{ENV}={environ.get(ENV)!r} turns it off"
    return f"the folder {path} cannot be written"
