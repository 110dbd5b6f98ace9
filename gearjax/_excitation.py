"""Mesh state along the time axis: kg(t), the unloaded static transmission error and
the eccentricity inertial forces (docs/theory.md §7–9; Eq. 17–19, 21-d/e, 25, 27–30).

A contact line m has its leading end (face side z = 0) at the transverse path
position s_m = (ξ mod pbt) + m·pbt and runs across the face to s_m − b·tan|βb|
(docs/theory.md §7.2); ξ = Rb1·|Ω1|·t is the mesh position. The active path of
contact is 0 ≤ s ≤ εα·pbt, s = 0 where the driven gear's tip circle cuts the
line of action.
"""

from __future__ import annotations

import jax.numpy as jnp

from ._mesh import normal_angle, structure_vector
from ._validation import is_zero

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
    """ξ(t) = Rb1·|Ω1|·t [m], the distance the contact pattern has moved (docs/theory.md §7)."""
    return geometry.base_radii[0] * jnp.abs(driving_speed) * t


def _line_fractions(xi, geometry):
    """Each contact line's leading end [base pitches] and the part of the face, [lo, hi] ⊂
    [0, 1], over which it lies in the active zone.

    In pitches a line sits at s = lead − εβ·z/b; 0 ≤ s ≤ εα is inside (a spur line is in
    for 0 ≤ s < εα, as in docs/theory.md §7.2). Working in pitches and face
    fractions keeps the clip bounds constant: these few operations run at every solver
    stage, and their derivatives at every stage of a reverse-mode gradient.
    """
    lead = jnp.mod(xi / geometry.base_pitch, 1.0) + jnp.arange(-1.0, _MAX_LINES)
    eps_alpha, eps_beta = geometry.contact_ratio_transverse, geometry.contact_ratio_overlap
    helical = eps_beta > 1e-12
    inverse = 1.0 / jnp.where(helical, eps_beta, 1.0)
    lo = jnp.where(helical, jnp.clip((lead - eps_alpha) * inverse, 0.0, 1.0), (lead >= eps_alpha) * 1.0)
    hi = jnp.where(helical, jnp.clip(lead * inverse, 0.0, 1.0), (lead >= 0.0) * 1.0)
    return lead, lo, jnp.maximum(hi, lo)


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


def contact_integrals(xi, pair, geometry, misalignment):
    """L(ξ) [m] and ∫ (e_f1 + e_f2 + e_m) dℓ [m²] over the contact lines (Eq. 15–16, 19,
    21-e, 27), exactly.

    Each line's part inside the active zone is z ∈ [z_lo, z_hi] at s = lead − slope·z;
    dℓ = dz / cos βb. Profile errors are functions of s and integrate themselves
    (``_profiles``: closed form, or the midpoint rule between kinks); misalignment is
    affine in the contact point (``misalignment_coefficients``, u = active_start + s,
    w = z − b/2), so the midpoint rule is exact for it. Divided by L(ξ) the integral is
    the contact-length-weighted mean ē of Eq. 25.
    """
    pitches, lo, hi = _line_fractions(xi, geometry)
    pbt, b = geometry.base_pitch, pair.face_width
    per_length = 1.0 / jnp.cos(geometry.base_helix_angle)
    length = b * per_length * jnp.sum(hi - lo)
    # In metres: s = lead − slope·z on z ∈ [z_lo, z_hi] (slope·b = εβ·pbt).
    lead, slope, z_lo, z_hi = pbt * pitches, jnp.abs(jnp.tan(geometry.base_helix_angle)), b * lo, b * hi
    zone = geometry.contact_ratio_transverse * pbt
    per_line = [shape.line_integral(lead, slope, z_lo, z_hi, pbt, zone) for shape in pair.profile_errors]
    if not is_zero(pair.misalignment):  # an aligned pair skips it, derivatives and all
        middle = 0.5 * (z_hi + z_lo)
        u = geometry.active_start + lead - slope * middle
        w = middle - 0.5 * b
        per_line.append((z_hi - z_lo) * (misalignment[0] + u * misalignment[1] + w * misalignment[2]))
    prescribed = sum(shape.mean_error(xi, pbt) for shape in pair.profile_errors
                     if hasattr(shape, "mean_error"))
    return length, jnp.sum(sum(per_line)) * per_length + prescribed * length


def profile_misalignment_integral(xi, pair, geometry, misalignment):
    """∫ (e_f1 + e_f2 + e_m) dℓ over the contact lines [m²] (``contact_integrals``)."""
    return contact_integrals(xi, pair, geometry, misalignment)[1]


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


_DEVIATIONS = ("amplitude", "depth", "deviation")
"""The fields that set a profile form's deviation (``_profiles``): all zero, no excitation."""


def rest_reason(system) -> str | None:
    """Why the steady state of ``system`` is rest, every output zero; None where it is not
    (or cannot be told: traced values, a mesh with backlash, whose smoothed contact law acts
    even at zero approach). With no input torque the mesh carries no static force for kg(t)
    to modulate, and with no profile error, misalignment or eccentricity nothing else excites
    the system (docs/theory.md §9)."""
    if any(pair.contact != "linear" for pair in system.pairs):
        return None
    deviations = [getattr(form, name) for pair in system.pairs for form in pair.profile_errors
                  for name in _DEVIATIONS if hasattr(form, name)]
    excitations = [system.torque, *deviations, *(pair.misalignment for pair in system.pairs),
                   *(disk.eccentricity for disk in system.disks)]
    if not all(is_zero(x) for x in excitations):
        return None
    return ("no load and no excitation: the input torque is 0 and no profile error, misalignment "
            "or eccentricity is set, so the steady state is rest and every output is 0; give "
            "--torque NM or an error (--set pair.profile_error_um=…, gear.driving.eccentricity_um=…)")
