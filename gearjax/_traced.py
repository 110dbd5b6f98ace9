"""Traced programs kept on disk beside the compiled ones (``jax.export``), so that a second
run skips tracing and lowering too, not only XLA's compile.

Why: the compilation cache (``_cache``) keeps what XLA compiled, but JAX must still trace the
Python function and lower it to find the cache entry. For a harmonic-balance sweep that is
most of a second run: 25 of its 30 s on a 2-core CPU (docs/benchmarks.md).

``jit(fun, static_argnums)`` is ``jax.jit`` for a top-level call, with one serialised
``jax.export.Exported`` per call signature in ``<cache>/traced/<key>.exported``. ``key`` is
the SHA-256 of everything the traced program depends on, pickled: the function's name,
gearjax's source (every module: any change of the code starts afresh), the jax and jaxlib
versions, the platform, the JAX options a trace reads (float64, matmul precision, dtype
promotion), ``_linalg``'s looping, the static arguments, and the dynamic arguments' tree
structure (with every static field of a ``System``), shapes and dtypes. Two signatures that differ in
anything the trace could see differ in their bytes, so a key never names another program;
a pickle that is not repeatable (a set of strings) costs only a miss. A hit deserialises the
program, whose compile then comes from the compilation cache; a miss exports it, writes the
file atomically (a temporary file renamed over it, so concurrent runs are safe) and runs
that; a program JAX cannot export leaves an empty ``<key>.plain`` so that later runs do not
try again. The files are zlib-compressed (a harmonic-balance program is 10-20 MB of StableHLO,
half that compressed); one that cannot be read back is exported again.

Used only where gearjax's compilation cache is on (not under a user's own JAX cache, nor
``GEARJAX_CACHE=off``), on one device, for calls outside any trace; otherwise, and for a
program that JAX cannot export (a custom call without its stability guarantee), the call is
the plain ``jax.jit``. Errors the function raises while it is traced (``ModelError``) are
raised as they are.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import secrets
import zlib
from pathlib import Path

import jax
import jaxlib
import numpy as np
from jax import export

from . import _cache
from . import _linalg as linalg
from ._validation import IntegrationError, ModelError

SUFFIX = ".exported"
PLAIN = ".plain"
"""Beside a key that JAX cannot export (a program with host callbacks): the plain jit runs it."""


@functools.cache
def source_digest() -> str:
    """SHA-256 of every gearjax module's source, in name order."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def folder() -> Path | None:
    """Where traced programs are kept: ``traced/`` in gearjax's compilation cache, or None."""
    return None if _cache.FOLDER is None else _cache.FOLDER / "traced"


def options() -> tuple:
    """The JAX options a trace reads, and ``_linalg``'s looping."""
    return (jax.config.jax_enable_x64, jax.config.jax_default_matmul_precision,
            jax.config.jax_numpy_dtype_promotion, linalg.looping())


def key(fun, static: tuple, tree, shapes: list) -> str:
    """The file name stem of ``fun``'s program for one call signature (module docstring)."""
    blob = pickle.dumps((fun.__module__, fun.__qualname__, source_digest(), jax.__version__,
                         jaxlib.__version__, jax.default_backend(), options(), static, tree, shapes),
                        protocol=5)
    return hashlib.sha256(blob).hexdigest()


def _write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{secrets.token_hex(4)}")
    try:
        temporary.write_bytes(data)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def _exported(path: Path, flat, avals):
    """The program at ``path``, or ``flat`` exported for ``avals`` and written there; None
    when JAX cannot export it (known from a ``PLAIN`` marker beside it after the first try)."""
    try:
        return export.deserialize(bytearray(zlib.decompress(path.read_bytes())))
    except Exception:  # noqa: BLE001  missing, half written by a killed run, or from another jax
        pass
    plain = path.with_suffix(PLAIN)
    if plain.exists():
        return None
    try:
        exported = export.export(jax.jit(flat))(*avals)
    except (ModelError, IntegrationError):
        raise
    except Exception:  # noqa: BLE001  not exportable: the plain jit runs it
        # a failed export has traced the whole function: the marker spares the next
        # process that trace (the time engine's solve: ~3 s of its second run on a CPU)
        try:
            _write(plain, b"")
        except OSError:
            pass
        return None
    try:
        _write(path, zlib.compress(exported.serialize(), 1))
    except Exception:  # noqa: BLE001  a full cache, an unserialisable output: still run it
        pass
    return exported


def jit(fun, static_argnums: tuple[int, ...] = ()):
    """``jax.jit(fun, static_argnums=...)`` whose traced programs persist (module docstring)."""
    plain = jax.jit(fun, static_argnums=static_argnums)
    loaded: dict[tuple, object] = {}

    @functools.wraps(fun)
    def call(*args):
        where = folder()
        dynamic = [a for i, a in enumerate(args) if i not in static_argnums]
        leaves, tree = jax.tree.flatten(dynamic)
        if where is None or jax.device_count() != 1 or any(isinstance(x, jax.core.Tracer) for x in leaves):
            return plain(*args)
        static = tuple(args[i] for i in static_argnums)
        shapes = tuple((np.shape(x), str(jax.numpy.result_type(x))) for x in leaves)
        signature = (where, static, tree, shapes, options())  # hashable, as jax.jit's own key
        if signature not in loaded:
            loaded[signature] = _load(fun, args, static_argnums, static, tree, shapes, where)
        run = loaded[signature]
        return plain(*args) if run is None else run(*leaves)

    return call


def _load(fun, args, static_argnums, static, tree, shapes, where):
    """The jitted call of ``fun``'s exported program for one signature, or None where it
    cannot be kept (an argument that does not pickle) or exported: the plain jit then runs."""
    try:
        name = key(fun, static, tree, list(shapes))
    except (pickle.PicklingError, TypeError, AttributeError):
        return None

    def flat(*values):
        given = iter(jax.tree.unflatten(tree, values))
        return fun(*(args[i] if i in static_argnums else next(given) for i in range(len(args))))

    avals = [jax.ShapeDtypeStruct(shape, dtype) for shape, dtype in shapes]
    exported = _exported(where / (name + SUFFIX), flat, avals)
    return None if exported is None else jax.jit(exported.call)
