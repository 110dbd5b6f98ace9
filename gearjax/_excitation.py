"""Mesh state along the time axis: kg(t), the unloaded static transmission error and
the eccentricity inertial forces (SPEC §7–9; Eq. 17–19, 21-d/e, 25, 27–30).

A contact line m has its leading end (face side z = 0) at the transverse path
position s_m = (ξ mod pbt) + m·pbt and runs across the face to s_m − b·tan|βb|
(see ``_contact``); ξ = Rb1·|Ω1|·t is the mesh position. The active path of
contact is 0 ≤ s ≤ εα·pbt, s = 0 where the driven gear's tip circle cuts the
line of action.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._contact import contact_length
from ._mesh import normal_angle, structure_vector

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(6)
_MAX_LINES = 5
"""Contact lines summed: enough for εα + εβ ≤ 4 (checked by ``check_line_count``)."""


def check_line_count(geometry, where: str):
    """Raise ``ModelError`` when εα + εβ exceeds what the static line count covers."""
    from ._validation import ModelError

    total = float(geometry.contact_ratio_transverse + geometry.contact_ratio_overlap)
    if total > _MAX_LINES - 1:
        raise ModelError(f"{where}: total contact ratio εα + εβ = {total:.3f}; the dynamics "
                         f"support up to {_MAX_LINES - 1}")


def mesh_position(t, pair, geometry, driving_speed):
    """ξ(t) = Rb1·|Ω1|·t [m], the distance the contact pattern has moved (SPEC §7)."""
    return geometry.base_radii[0] * jnp.abs(driving_speed) * t


def contact_length_at(xi, pair, geometry):
    """L(ξ) [m] of the pair by exact contact-line geometry (Eq. 27)."""
    return contact_length(
        xi,
        eps_alpha=geometry.contact_ratio_transverse,
        eps_beta=geometry.contact_ratio_overlap,
        base_pitch=geometry.base_pitch,
        face_width=pair.face_width,
        base_helix_angle=geometry.base_helix_angle,
        max_lines=_MAX_LINES,
    )


def mesh_stiffness_at(xi, pair, geometry, mean_stiffness, k0):
    """kg(ξ) [N/m]: k0·L(ξ) (Eq. 27), or the constant kg of a ``constant`` pair."""
    if pair.stiffness_model == "constant":
        return mean_stiffness + 0.0 * xi
    return k0 * contact_length_at(xi, pair, geometry)


def _line_segments(xi, pair, geometry):
    """Face interval [z_lo, z_hi] ⊂ [0, b] of every contact line inside the active zone."""
    pbt = geometry.base_pitch
    zone = geometry.contact_ratio_transverse * pbt
    b = pair.face_width
    lead = jnp.mod(xi, pbt) + pbt * jnp.arange(-1, _MAX_LINES)
    slope = jnp.abs(jnp.tan(geometry.base_helix_angle))
    helical = slope > 1e-12
    safe = jnp.where(helical, slope, 1.0)
    # Line position at face z is s = lead − slope·z; keep 0 ≤ s ≤ zone.
    z_lo = jnp.where(helical, jnp.clip((lead - zone) / safe, 0.0, b), jnp.where(lead <= zone, 0.0, b))
    z_hi = jnp.where(helical, jnp.clip(lead / safe, 0.0, b), jnp.where(lead >= 0.0, b, 0.0))
    return lead, slope, z_lo, jnp.maximum(z_hi, z_lo)


def misalignment_coefficients(pair, geometry, rotation):
    """(a, b_u, b_w) with em(Mj) = a + b_u·u + b_w·w = Vm(Mj)ᵀ um (Eq. 15–16).

    Vm, the bending-slope entries of V(Mj), is affine in the contact point, so
    three evaluations give it everywhere; computed once per design.
    """

    def em(u, w):
        v = structure_vector(u, w, pair, geometry, rotation)
        return v[jnp.array([3, 4, 9, 10])] @ pair.misalignment

    zero = 0.0 * pair.face_width
    base = em(zero, zero)
    return jnp.stack([base, em(zero + 1.0, zero) - base, em(zero, zero + 1.0) - base])


def _pieces(lead, slope, z_lo, z_hi, kinks):
    """Split each line's face interval at the z where it crosses a profile kink.

    A line sits at s = lead − slope·z, so kink s_k is at z = (lead − s_k)/slope; between
    kinks the profile shapes are smooth and Gauss–Legendre converges fast. Returns the
    pieces' ends (lines, pieces + 1), sorted; empty pieces have zero length.
    """
    if kinks.shape[0] == 0:
        return jnp.stack([z_lo, z_hi], axis=1)
    helical = slope > 1e-12
    z_k = (lead[:, None] - kinks[None, :]) / jnp.where(helical, slope, 1.0)
    z_k = jnp.where(helical, jnp.clip(z_k, z_lo[:, None], z_hi[:, None]), z_lo[:, None])
    return jnp.sort(jnp.concatenate([z_lo[:, None], z_k, z_hi[:, None]], axis=1), axis=1)


def profile_misalignment_integral(xi, pair, geometry, misalignment):
    """∫ (e_f1 + e_f2 + e_m) dℓ over the contact lines [m²] (Eq. 15–16, 19, 21-e).

    Gauss–Legendre points on each line's part inside the active zone, split at the
    profile shapes' kinks (tip-relief start, table points) so each piece is smooth;
    profile errors are functions of the path position s, misalignment of the contact
    point (``misalignment_coefficients``), with u = active_start + s and w = z − b/2.
    Divided by L(ξ) this is the contact-length-weighted mean ē of Eq. 25.
    """
    lead, slope, z_lo, z_hi = _line_segments(xi, pair, geometry)
    zone = geometry.contact_ratio_transverse * geometry.base_pitch
    kinks = jnp.concatenate([jnp.zeros((0,))] + [shape.breakpoints(geometry.base_pitch, zone)
                                                 for shape in pair.profile_errors])
    ends = _pieces(lead, slope, z_lo, z_hi, kinks)
    half = 0.5 * (ends[:, 1:] - ends[:, :-1])  # (lines, pieces)
    z = 0.5 * (ends[:, 1:] + ends[:, :-1])[..., None] + half[..., None] * _GAUSS_X
    s = lead[:, None, None] - slope * z
    e = sum(shape(s, geometry.base_pitch, zone) for shape in pair.profile_errors)
    u = geometry.active_start + s
    w = z - 0.5 * pair.face_width
    e = e + misalignment[0] + u * misalignment[1] + w * misalignment[2]
    weights = half[..., None] * _GAUSS_W / jnp.cos(geometry.base_helix_angle)
    prescribed = sum(shape.mean_error(xi, geometry.base_pitch) for shape in pair.profile_errors
                     if hasattr(shape, "mean_error"))
    return jnp.sum(weights * e) + prescribed * contact_length_at(xi, pair, geometry)


def eccentricity_deviation(phases, eccentricities, pair, geometry):
    """ē_e = cos β·Σ_i e_i sin(Φ_i − ψ) (Eq. 18), the same at every contact point [m]."""
    beta = normal_angle(pair, geometry)
    psi = geometry.plane_of_action_angle
    return jnp.cos(beta) * jnp.sum(eccentricities * jnp.sin(phases - psi))


def eccentricity_force(mass, eccentricity, phase, spin, rate, accel, coupling: str):
    """Eccentricity inertial force (Fx, Fy) on a gear centre [N] (Eq. 28–30).

    ``phase`` Φ = Ω t + θz + θe, ``spin`` the signed Ω, ``rate`` θ̇z, ``accel`` θ̈z.
    ``coupling="full"`` gives m e [(Ω+θ̇z)² cos Φ + θ̈z sin Φ, (Ω+θ̇z)² sin Φ − θ̈z cos Φ]
    (Eq. 28); ``"simplified"`` the standard centrifugal term m e Ω² (cos Φ, sin Φ)
    (Eq. 30). The dynamics move the θ̈z part to the left-hand side (pass accel=0
    there and use ``eccentricity_mass_row``).
    """
    c, s = jnp.cos(phase), jnp.sin(phase)
    if coupling == "simplified":
        return mass * eccentricity * spin**2 * jnp.stack([c, s])
    w2 = (spin + rate) ** 2
    return mass * eccentricity * jnp.stack([w2 * c + accel * s, w2 * s - accel * c])


def eccentricity_mass_row(mass, eccentricity, phase):
    """Coefficient of θ̈z in the (x, y) equations once moved to the left (Eq. 28):
    m ẍ − m e sin Φ θ̈z … and m ÿ + m e cos Φ θ̈z …, i.e. m e (−sin Φ, cos Φ)."""
    return mass * eccentricity * jnp.stack([-jnp.sin(phase), jnp.cos(phase)])
