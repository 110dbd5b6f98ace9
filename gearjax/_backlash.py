"""Tooth separation and back-side contact: the mesh's force law with backlash (docs/theory.md §15).

The linear mesh carries F = kg(t)·p − c·δ̇ whatever the sign of the approach p = ē − δ
(positive in compression: the elastic approach of the flanks less the unloaded transmission
error; δ = V0ᵀu as everywhere in gearjax). With backlash b the teeth touch on the drive
flanks while p > 0, are apart for −b < p ≤ 0, and touch on the back flanks for p ≤ −b:

    F = kg(t)·f(p) − c·δ̇·f′(p),   f(p) = p, 0, p + b,

the mesh damper acting in contact only. f is smoothed over a length s so that Newton's
method, the Floquet multipliers and gradients see a differentiable law:

    f_s(p) = s·softplus(p/s) − s·softplus(−(p + b)/s),   f_s′(p) = σ(p/s) + σ(−(p + b)/s),

which equals f to round-off once |p| and |p + b| exceed about 37 s (exp(−37) < 1e-16), and
is p to round-off for b = 0 (the back flanks touch at once: the linear law). Both engines add
the difference F − F_linear to the linear mesh's loads, so that a mesh in full drive-side
contact gives the linear results unchanged.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def law(p, backlash, smoothing):
    """(f_s(p), f_s′(p)): the smoothed contact law [m] and its slope [1] at approach p [m]
    (positive in compression) with total backlash b and smoothing length s [m]."""
    drive, back = p / smoothing, -(p + backlash) / smoothing
    f = smoothing * (jax.nn.softplus(drive) - jax.nn.softplus(back))
    return f, jax.nn.sigmoid(drive) + jax.nn.sigmoid(back)


def approach(kg, excitation, delta):
    """p = ē − δ [m] from kg [N/m], the mesh excitation kg·ē [N] and δ [m]."""
    return excitation / kg - delta


def mesh_force(pair, kg, excitation, delta, rate, damper):
    """The mesh force F [N] (positive in compression) of ``pair`` at stiffness kg [N/m], mesh
    excitation kg·ē [N], δ [m] and δ̇ = ``rate`` [m/s], with the mesh damper c = ``damper``
    [N s/m]: kg (ē − δ) − c δ̇ for the linear mesh, kg f_s(p) − c δ̇ f_s′(p) with backlash."""
    if pair.contact == "linear":
        return -(kg * delta - excitation + damper * rate)
    f, slope = law(approach(kg, excitation, delta), pair.backlash, pair.contact_smoothing)
    return kg * f - damper * rate * slope


def correction(pair, kg, excitation, delta, rate, damper):
    """F − F_linear (``mesh_force``): what backlash adds to the linear mesh's load, zero in
    drive-side contact."""
    p = approach(kg, excitation, delta)
    if pair.contact == "linear":
        return jnp.zeros_like(p)
    f, slope = law(p, pair.backlash, pair.contact_smoothing)
    return kg * (f - p) - damper * rate * (slope - 1.0)


def linearised(pair, kg, p, rate, damper):
    """(∂F/∂δ, ∂F/∂δ̇) of a backlash mesh's force along the motion (p = ē − δ): the stiffness
    kg f_s′(p) − c δ̇ f_s″(p) and the damping c f_s′(p) that the variational equations of a
    periodic solution see (``_harmonic.floquet_max``)."""
    slope_of = lambda q: law(q, pair.backlash, pair.contact_smoothing)[1]  # noqa: E731
    slope, curvature = jax.jvp(slope_of, (p,), (jnp.ones_like(p),))
    return kg * slope - damper * rate * curvature, damper * slope


def contact_fractions(pair, p, revolutions):
    """Of samples p (time first, uniform over whole periods) of a pair with backlash: the
    fractions of the period in separation (−b < p ≤ 0) and in back-side contact (p ≤ −b),
    and the impacts per driving-gear revolution — entries into contact on either flank from
    separation, counted round the periodic record — over ``revolutions``. NumPy or JAX."""
    xp = jnp if isinstance(p, jax.Array) else np
    state = xp.where(p > 0, 1, xp.where(p > -pair.backlash, 0, -1))
    before = xp.roll(state, 1, axis=0)
    impacts = xp.sum((before == 0) & (state != 0), axis=0)
    return {"separation_fraction": xp.mean(state == 0, axis=0),
            "back_contact_fraction": xp.mean(state == -1, axis=0),
            "impacts_per_revolution": impacts / revolutions}


RESOLUTION = 10.0
"""The largest step of the approach between two samples of the harmonic engine's time grid
near a kink of the law (``kink_step``), in smoothing lengths s, up to which the kinks count as
resolved (docs/theory.md §15.5): on the mesh oscillator at its natural frequency the DTE RMS is
1.6e-7, 1.1e-5 and 1.9e-4 off the time engine's at 2.7, 5.2 and 10.3 s, 1.2e-4 to 7.5e-4 at
20–80 s; its response curve with 16 harmonics and s = 0.01 µm (125 s) has spurious folds,
with 32 harmonics and s = 0.1 µm (7.2 s) none."""

BEND = 37.0
"""How far from a kink, in smoothing lengths, the smoothed law differs from f (exp(−37) < 1e-16)."""


def kink_step(p, backlash, smoothing):
    """The largest step |p(t_{k+1}) − p(t_k)| [m] between consecutive samples p (…, samples:
    the last axis one period, periodic) over the intervals that come within ``BEND`` s of a kink
    of the law (p = 0 or p = −b); 0 where none does, and for b = 0 (the linear law). Compared
    with ``RESOLUTION`` s it says whether the time grid resolves the kinks. NumPy or JAX."""
    xp = jnp if isinstance(p, jax.Array) else np
    after = xp.roll(p, -1, axis=-1)
    low, high = xp.minimum(p, after), xp.maximum(p, after)
    reach = BEND * smoothing
    near = (((low <= reach) & (high >= -reach))
            | ((low <= -backlash + reach) & (high >= -backlash - reach)))
    step = xp.max(xp.where(near, high - low, 0.0), axis=-1)
    return xp.where(backlash > 0, step, 0.0)
