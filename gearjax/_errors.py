"""Tooth profile-error shapes (SPEC §8, local errors e_f1, e_f2 of Eq. 19).

A profile error is a deviation of one gear's flank from the perfect involute,
positive along the outer normal (material added), as a function of the
transverse position s [m] on the line of action, measured from the start of
the active path of contact (s = 0 where the driven tip circle cuts the line of
action, s = εα·pbt where the driving one does). Each shape is an equinox
module whose floats are differentiable leaves.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._validation import ModelError, check_nonnegative, check_range, check_shape


def _f(x):
    return jnp.asarray(x, dtype=float)


class HarmonicProfile(eqx.Module):
    """A harmonic error of amplitude ``amplitude`` [m], ``phase`` [rad], ``order`` (1 = mesh).

    ``form = "profile"``: a flank undulation e(s) = A sin(2π·order·s/pbt + phase) at
    every contact point, averaged along the contact lines like any profile error
    (a helical pair with εβ near an integer averages it almost away).
    ``form = "transmission"``: the line-averaged error itself is the harmonic,
    ē(ξ) = A sin(2π·order·ξ/pbt + phase) — the 2D reading of the paper's single
    "ef" amplitude (SPEC §12 point 5).
    """

    amplitude: Float[Array, ""] = eqx.field(converter=_f, default=0.0)
    phase: Float[Array, ""] = eqx.field(converter=_f, default=0.0)
    order: int = eqx.field(static=True, default=1)
    form: str = eqx.field(static=True, default="profile")

    def __check_init__(self):
        check_nonnegative("profile_error.amplitude", self.amplitude, "m")
        check_range("profile_error.phase", self.phase, unit="rad")
        if self.form not in ("profile", "transmission"):
            raise ModelError(f"profile_error.form = {self.form!r}; valid values: profile, transmission")
        if not isinstance(self.order, int) or self.order < 1:
            raise ModelError(f"profile_error.order = {self.order!r}; valid range: integer >= 1")

    def __call__(self, s, base_pitch, active_length):
        if self.form == "transmission":
            return 0.0 * s
        return self.amplitude * jnp.sin(2 * jnp.pi * self.order * s / base_pitch + self.phase)

    def breakpoints(self, base_pitch, active_length):
        """Path positions where the shape has a kink [m]: none (it is smooth)."""
        return jnp.zeros((0,))

    def mean_error(self, xi, base_pitch):
        """The prescribed line-averaged error ē(ξ) of the "transmission" form [m]."""
        if self.form != "transmission":
            return 0.0 * xi
        return self.amplitude * jnp.sin(2 * jnp.pi * self.order * xi / base_pitch + self.phase)


class TipRelief(eqx.Module):
    """Linear tip relief: depth ``depth`` [m] at the tip, over ``length`` [m] of the path.

    Material is removed (negative e) on the last ``length`` of this gear's path
    of contact toward its tip: for the driving gear the end of the path
    (s → εα·pbt), for the driven gear its start (s → 0); ``gear`` says which.
    """

    depth: Float[Array, ""] = eqx.field(converter=_f)
    length: Float[Array, ""] = eqx.field(converter=_f)
    gear: int = eqx.field(static=True, default=1)

    def __check_init__(self):
        check_nonnegative("tip_relief.depth", self.depth, "m")
        check_range("tip_relief.length", self.length, 0.0, lo_open=True, unit="m")
        if self.gear not in (1, 2):
            raise ModelError(f"tip_relief.gear = {self.gear!r}; valid values: 1, 2")

    def __call__(self, s, base_pitch, active_length):
        into_tip = (s - (active_length - self.length)) if self.gear == 1 else (self.length - s)
        return -self.depth * jnp.clip(into_tip / self.length, 0.0, 1.0)

    def breakpoints(self, base_pitch, active_length):
        """The start of the relief on the path [m] (its one kink)."""
        start = active_length - self.length if self.gear == 1 else self.length
        return jnp.reshape(start, (1,))


class ProfileTable(eqx.Module):
    """A measured profile: deviations ``deviation`` [m] at path positions ``position`` [m].

    Linear interpolation, held constant outside the table.
    """

    position: Float[Array, " n"] = eqx.field(converter=_f)
    deviation: Float[Array, " n"] = eqx.field(converter=_f)

    def __check_init__(self):
        n = jnp.shape(self.position)
        check_shape("profile_table.deviation", self.deviation, n)
        if len(n) != 1 or n[0] < 2:
            raise ModelError(f"profile_table.position has shape {n}; needs at least 2 points")
        check_range("profile_table.position", self.position, unit="m")
        check_range("profile_table.deviation", self.deviation, unit="m")

    def __call__(self, s, base_pitch, active_length):
        return jnp.interp(s, self.position, self.deviation)

    def breakpoints(self, base_pitch, active_length):
        """The table's positions [m]: the interpolant's kinks."""
        return self.position


ProfileShape = HarmonicProfile | TipRelief | ProfileTable
