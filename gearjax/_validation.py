"""Input checks that name the field, its value and the valid range.

Checks run on concrete values only: a model built inside ``jax.jit`` or
``jax.vmap`` carries tracers, which were checked when the concrete model was
built, so tracers pass through untouched.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np


class ModelError(ValueError):
    """An invalid model field, case name, model file or command-line argument."""


class IntegrationError(RuntimeError):
    """The time integration failed (step size collapse, max steps, non-finite state)."""


class RangeError(ModelError):
    """A value out of its valid range (``check_range``), which it carries, so that a caller
    that knows the value in other units (an override's) can state the range in those."""

    def __init__(self, message, lo=None, hi=None, lo_open=False, hi_open=False, unit=""):
        super().__init__(message)
        self.lo, self.hi, self.lo_open, self.hi_open, self.unit = lo, hi, lo_open, hi_open, unit


def _is_concrete(value) -> bool:
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(value))


def namespace(*values):
    """(jax.numpy, ``values``) under a trace; (NumPy, ``values`` with NumPy leaves) for
    concrete ones. Reading and checking a model evaluates its geometry, node positions and
    frames eagerly, where every JAX operation's first use in a process is lowered and compiled
    (~10 ms each on a CPU, dozens per model: 0.2-0.3 s of every command's second run); NumPy
    gives the same float64 numbers at once."""
    if any(isinstance(v, jax.core.Tracer) for v in jax.tree.leaves(values)):
        return jnp, values
    return np, jax.tree.map(np.asarray, values)


def floats(x):
    """``x`` as a float64 JAX array (a model's fields). Concrete values are put on the device as
    they are: jnp.asarray would lower a conversion for every new shape."""
    xp, (x,) = namespace(x)
    return jnp.asarray(x, dtype=float) if xp is jnp else jax.device_put(np.asarray(x, dtype=float))


def is_zero(value) -> bool:
    """A concrete value that is exactly zero everywhere: a term it multiplies can be left
    out of the traced computation (and of its derivatives), exactly."""
    return _is_concrete(value) and not np.any(np.asarray(value))


def _describe(lo, hi, lo_open, hi_open) -> str:
    if lo is not None and hi is not None:
        return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return "any finite number"


def check_range(name: str, value, lo=None, hi=None, *, lo_open=False, hi_open=False, unit="",
                why=""):
    """Raise ``ModelError`` unless every element of ``value`` is finite and in range.

    ``why``, when given, follows the valid range in the message: the reason for the bound.
    """
    if not _is_concrete(value):
        return
    arr = np.asarray(value, dtype=float)
    valid = _describe(lo, hi, lo_open, hi_open) + (f" {unit}" if unit else "") + (
        f" ({why})" if why else "")
    shown = arr.tolist() if arr.ndim else float(arr)
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} = {shown} is not a finite number; valid range: {valid}")
    bad = np.zeros(arr.shape, bool)
    if lo is not None:
        bad |= (arr <= lo) if lo_open else (arr < lo)
    if hi is not None:
        bad |= (arr >= hi) if hi_open else (arr > hi)
    if np.any(bad):
        raise RangeError(f"{name} = {shown} is out of range; valid range: {valid}", lo, hi, lo_open,
                         hi_open, unit)


def check_increasing(name: str, value, unit=""):
    """Raise ``ModelError`` unless the 1-D ``value`` increases strictly."""
    if _is_concrete(value) and np.any(np.diff(np.asarray(value, dtype=float)) <= 0):
        raise ModelError(f"{name} = {np.asarray(value).tolist()}; valid: strictly increasing"
                         + (f" [{unit}]" if unit else ""))


def check_positive(name: str, value, unit=""):
    check_range(name, value, 0.0, lo_open=True, unit=unit)


def check_nonnegative(name: str, value, unit=""):
    check_range(name, value, 0.0, unit=unit)


def check_index(name: str, value: int, count: int, what: str):
    """An index into ``count`` things (nodes, shafts, gears)."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
        raise ModelError(f"{name} = {value!r} must be an integer {what} index in [0, {count - 1}]")
    if not 0 <= value < count:
        raise ModelError(
            f"{name} = {value} does not exist: valid {what} indices are 0 to {count - 1}"
        )


def check_shape(name: str, value, shape: tuple[int, ...]):
    if not _is_concrete(value):
        return
    got = np.shape(value)
    if got != shape:
        raise ModelError(f"{name} has shape {got}; expected {shape}")


def deg(x) -> float:
    """Degrees from radians, for messages."""
    return float(np.degrees(x)) if _is_concrete(x) else math.nan
