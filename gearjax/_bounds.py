"""Bounds by reparametrisation: the optimisers (fits, design optimisation) move an
unconstrained z ∈ ℝⁿ, and each parameter x(z) stays inside its interval by construction.

- [lo, hi] both finite: x = lo + (hi − lo)·σ(z), σ the logistic function;
- [lo, ∞): x = lo + s·exp(z) (and mirrored for (−∞, hi]);
- (−∞, ∞): x = x0 + s·z.

s is the distance of the start x0 from its bound (or |x0|, or 1 in the name's unit), so
z is O(1) around the start and one learning rate suits every parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ._validation import ModelError

_SIGNED_SUFFIXES = ("_deg", "_mrad", "addendum_modification", "addendum_modification_driving",
                    "addendum_modification_driven", "torque_nm")


def default_bounds(name: str) -> tuple[float, float]:
    """The physical range of a parameter [unit of its name]: angles, misalignments,
    addendum modifications and torque are signed; damping ratios lie in (0, 1); every
    other parameter (lengths, stiffnesses, masses, amplitudes) is ≥ 0."""
    if name.endswith(_SIGNED_SUFFIXES):
        return -math.inf, math.inf
    if name.startswith("damping."):
        return 0.0, 1.0
    return 0.0, math.inf


def parse_bounds(text: str) -> tuple[str, tuple[float, float]]:
    """``NAME=LO:HI`` (either side may be empty for unbounded) → (name, (lo, hi))."""
    name, sep, rng = text.partition("=")
    lo_text, colon, hi_text = rng.partition(":")
    if not sep or not colon or not name.strip():
        raise ModelError(f"bounds {text!r}: expected NAME=LO:HI, e.g. pair.helix_angle_deg=15:30")
    try:
        lo = float(lo_text) if lo_text.strip() else -math.inf
        hi = float(hi_text) if hi_text.strip() else math.inf
    except ValueError:
        raise ModelError(f"bounds {text!r}: LO and HI must be numbers") from None
    return name.strip(), (lo, hi)


@dataclass(frozen=True)
class Box:
    """The map z ↦ x for parameters with bounds ``lo``, ``hi`` started at ``start``."""

    lo: np.ndarray
    hi: np.ndarray
    start: np.ndarray
    scale: np.ndarray

    def to_x(self, z):
        """Parameters [name units] from the unconstrained z (pure JAX)."""
        lo, hi, x0, s = (jnp.asarray(a) for a in (self.lo, self.hi, self.start, self.scale))
        finite_lo, finite_hi = jnp.isfinite(lo), jnp.isfinite(hi)
        interval = jnp.where(finite_lo & finite_hi, 1.0, 0.0)
        safe_lo, safe_hi = jnp.where(finite_lo, lo, 0.0), jnp.where(finite_hi, hi, 1.0)
        boxed = safe_lo + (safe_hi - safe_lo) * jax.nn.sigmoid(z)
        above = safe_lo + s * jnp.exp(z)
        below = safe_hi - s * jnp.exp(z)
        free = x0 + s * z
        one_sided = jnp.where(finite_lo, above, jnp.where(finite_hi, below, free))
        return jnp.where(interval > 0, boxed, one_sided)

    def to_z(self, x) -> np.ndarray:
        """The z that maps to ``x`` (NumPy; x strictly inside its bounds)."""
        x = np.asarray(x, float)
        z = np.empty_like(x)
        for i, (lo, hi, x0, s) in enumerate(zip(self.lo, self.hi, self.start, self.scale)):
            if np.isfinite(lo) and np.isfinite(hi):
                p = (x[i] - lo) / (hi - lo)
                z[i] = math.log(p / (1 - p))
            elif np.isfinite(lo):
                z[i] = math.log((x[i] - lo) / s)
            elif np.isfinite(hi):
                z[i] = math.log((hi - x[i]) / s)
            else:
                z[i] = (x[i] - x0) / s
        return z


def box(names, start, bounds: dict | None = None) -> Box:
    """A ``Box`` for ``names`` from ``start`` [name units]; ``bounds`` {name: (lo, hi)}
    override ``default_bounds``. A start on or outside its bounds is moved inside (1 % of
    a finite interval, or one unit of the name) so that every reparametrisation is finite."""
    bounds = dict(bounds or {})
    unknown = set(bounds) - set(names)
    if unknown:
        raise ModelError(f"bounds given for {sorted(unknown)}, which are not among the "
                         f"parameters {list(names)}")
    lo, hi, x0, scale = [], [], [], []
    for name, x in zip(names, np.asarray(start, float)):
        a, b = bounds.get(name, default_bounds(name))
        if math.isnan(a) or math.isnan(b) or not a < b:
            raise ModelError(f"bounds of {name} = {a:g}:{b:g}; valid: LO < HI")
        if np.isfinite(a) and np.isfinite(b):
            x = min(max(x, a + 0.01 * (b - a)), b - 0.01 * (b - a))
            s = b - a
        elif np.isfinite(a):  # a start on the bound moves one unit of the name inside
            s = x - a if x > a else 1.0
            x = a + s
        elif np.isfinite(b):
            s = b - x if x < b else 1.0
            x = b - s
        else:
            s = abs(x) or 1.0
        lo.append(a)
        hi.append(b)
        x0.append(x)
        scale.append(s)
    return Box(*(np.asarray(v, float) for v in (lo, hi, x0, scale)))
