"""Tooth profile-error shapes (docs/theory.md §8, local errors e_f1, e_f2 of Eq. 19).

A profile error is a deviation of one gear's flank from the perfect involute,
positive along the outer normal (material added), as a function of the
transverse position s [m] on the line of action, measured from the start of
the active path of contact (s = 0 where the driven tip circle cuts the line of
action, s = εα·pbt where the driving one does). Each shape is an equinox
module whose floats are differentiable leaves.
Their ranges are those that the schema declares for the profile-error keys
(``_schema.PROFILE``), checked in SI.

Each shape also integrates itself exactly along contact lines (``line_integral``): a
line with leading end at ``lead`` sits at s = lead − slope·z across the face, so a
harmonic integrates in closed form and a piecewise-linear shape by the midpoint rule
between its kinks. The dynamics evaluate these integrals at every solver stage, and
their derivatives at every stage of a reverse-mode gradient, so they are kept to a few
operations per line.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._schema import PROFILE, PROFILE_FORMS, check_key
from ._validation import ModelError, check_increasing, check_shape, floats, is_zero


def _piecewise_linear_integral(shape, kinks, lead, slope, z_lo, z_hi, base_pitch, active_length):
    """∫ e(lead − slope·z) dz over [z_lo, z_hi] of each line, exact for a shape that is
    linear in s between the increasing ``kinks``: the midpoint rule on each piece.

    Kink s_k is crossed at z = (lead − s_k)/slope, decreasing in k, so the pieces' ends
    need no sort; a spur line (slope 0) has one s and one piece.
    """
    helical = slope > 1e-12
    z_k = (lead[:, None] - kinks[::-1][None, :]) / jnp.where(helical, slope, 1.0)
    z_k = jnp.where(helical, jnp.clip(z_k, z_lo[:, None], z_hi[:, None]), z_lo[:, None])
    ends = jnp.concatenate([z_lo[:, None], z_k, z_hi[:, None]], axis=1)
    length = ends[:, 1:] - ends[:, :-1]
    s = lead[:, None] - slope * 0.5 * (ends[:, 1:] + ends[:, :-1])
    return jnp.sum(length * shape(s, base_pitch, active_length), axis=1)


class HarmonicProfile(eqx.Module):
    """A harmonic error of amplitude ``amplitude`` [m], ``phase`` [rad], ``order`` (1 = mesh).

    ``form = "profile"``: a flank undulation e(s) = A sin(2π·order·s/pbt + phase) at
    every contact point, averaged along the contact lines like any profile error
    (a helical pair with εβ near an integer averages it almost away).
    ``form = "transmission"``: the line-averaged error itself is the harmonic,
    ē(ξ) = A sin(2π·order·ξ/pbt + phase) — the 2D reading of the paper's single
    "ef" amplitude (docs/theory.md §12 point 5).
    """

    amplitude: Float[Array, ""] = eqx.field(converter=floats, default=0.0)
    phase: Float[Array, ""] = eqx.field(converter=floats, default=0.0)
    order: int = eqx.field(static=True, default=1)
    form: str = eqx.field(static=True, default="profile")

    def __check_init__(self):
        check_key("profile_error", self, PROFILE, "amplitude_um")
        check_key("profile_error", self, PROFILE, "phase_deg")
        if self.form not in PROFILE_FORMS:
            raise ModelError(f"profile_error.form = {self.form!r}; valid values: {', '.join(PROFILE_FORMS)}")
        lowest = PROFILE["order"].lo
        if not isinstance(self.order, int) or self.order < lowest:
            raise ModelError(f"profile_error.order = {self.order!r}; valid range: integer >= {lowest:g}")

    def __call__(self, s, base_pitch, active_length):
        if self.form == "transmission":
            return 0.0 * s
        return self.amplitude * jnp.sin(2 * jnp.pi * self.order * s / base_pitch + self.phase)

    def line_integral(self, lead, slope, z_lo, z_hi, base_pitch, active_length):
        """∫ e dz along each contact line s = lead − slope·z, z ∈ [z_lo, z_hi] [m²], exactly:
        ∫ A sin(c − a z) dz = h A sin(c − a z̄) sinc(a h / 2), a = k·slope, h = z_hi − z_lo,
        z̄ the midpoint (sinc(x) = sin x / x, so spur lines need no special case)."""
        if self.form == "transmission" or is_zero(self.amplitude):
            return jnp.zeros_like(lead)
        k = 2 * jnp.pi * self.order / base_pitch
        h = z_hi - z_lo
        centre = k * (lead - 0.5 * slope * (z_hi + z_lo)) + self.phase
        return h * self.amplitude * jnp.sin(centre) * jnp.sinc(k * slope * h / (2 * jnp.pi))

    def mean_error(self, xi, base_pitch):
        """The prescribed line-averaged error ē(ξ) of the "transmission" form [m]."""
        if self.form != "transmission" or is_zero(self.amplitude):
            return jnp.zeros_like(xi)
        return self.amplitude * jnp.sin(2 * jnp.pi * self.order * xi / base_pitch + self.phase)


class TipRelief(eqx.Module):
    """Linear tip relief: depth ``depth`` [m] at the tip, over ``length`` [m] of the path.

    Material is removed (negative e) on the last ``length`` of this gear's path
    of contact toward its tip: for the driving gear the end of the path
    (s → εα·pbt), for the driven gear its start (s → 0); ``gear`` says which.
    """

    depth: Float[Array, ""] = eqx.field(converter=floats)
    length: Float[Array, ""] = eqx.field(converter=floats)
    gear: int = eqx.field(static=True, default=1)

    def __check_init__(self):
        check_key("tip_relief", self, PROFILE, "depth_um")
        check_key("tip_relief", self, PROFILE, "length_mm")
        if self.gear not in (1, 2):
            raise ModelError(f"tip_relief.gear = {self.gear!r}; valid values: 1, 2")

    def __call__(self, s, base_pitch, active_length):
        into_tip = (s - (active_length - self.length)) if self.gear == 1 else (self.length - s)
        return -self.depth * jnp.clip(into_tip / self.length, 0.0, 1.0)

    def line_integral(self, lead, slope, z_lo, z_hi, base_pitch, active_length):
        """∫ e dz along each contact line [m²], exact: linear on either side of the relief's
        start (its other kink is the end of the path, where the lines' parts end)."""
        if is_zero(self.depth):
            return jnp.zeros_like(lead)
        start = active_length - self.length if self.gear == 1 else self.length
        return _piecewise_linear_integral(self, jnp.reshape(start, (1,)), lead, slope, z_lo, z_hi,
                                          base_pitch, active_length)


class ProfileTable(eqx.Module):
    """A measured profile: deviations ``deviation`` [m] at path positions ``position`` [m].

    Linear interpolation, held constant outside the table.
    """

    position: Float[Array, " n"] = eqx.field(converter=floats)
    deviation: Float[Array, " n"] = eqx.field(converter=floats)

    def __check_init__(self):
        n = jnp.shape(self.position)
        check_shape("profile_table.deviation", self.deviation, n)
        if len(n) != 1 or n[0] < 2:
            raise ModelError(f"profile_table.position has shape {n}; needs at least 2 points")
        check_key("profile_table", self, PROFILE, "position_mm")
        check_key("profile_table", self, PROFILE, "deviation_um")
        check_increasing("profile_table.position", self.position, "m")

    def __call__(self, s, base_pitch, active_length):
        return jnp.interp(s, self.position, self.deviation)

    def line_integral(self, lead, slope, z_lo, z_hi, base_pitch, active_length):
        """∫ e dz along each contact line [m²], exact: linear between the table's positions."""
        if is_zero(self.deviation):
            return jnp.zeros_like(lead)
        return _piecewise_linear_integral(self, self.position, lead, slope, z_lo, z_hi,
                                          base_pitch, active_length)
