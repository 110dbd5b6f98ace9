"""Gear-pair geometry (docs/theory.md §5; Eq. 4, 6, Fig. 2 of Yu, Mechefske & Timusk 2017)."""

from __future__ import annotations

import equinox as eqx
import numpy as np
from jaxtyping import Array, Float

from ._validation import namespace

Scalar = Float[Array, ""]


class PairGeometry(eqx.Module):
    """Derived geometry of one gear pair; lengths in m, angles in rad.

    ``active_start`` and ``active_end`` bound the path of contact on the line of
    action, measured from the driving gear's tangent point (the U coordinate of
    docs/theory.md §6): contact begins where the driven gear's tip circle cuts the line of
    action and ends where the driving gear's does (docs/theory.md §12 point 8).
    """

    pitch_radii: Float[Array, 2]
    base_radii: Float[Array, 2]
    tip_radii: Float[Array, 2]
    centre_distance: Scalar
    base_helix_angle: Scalar
    normal_module: Scalar
    base_pitch: Scalar
    line_of_action: Scalar
    active_start: Scalar
    active_end: Scalar
    contact_ratio_transverse: Scalar
    contact_ratio_overlap: Scalar
    plane_of_action_angle: Scalar

    @property
    def contact_ratio_total(self):
        return self.contact_ratio_transverse + self.contact_ratio_overlap


def plane_of_action_angle(mounting_angle, pressure_angle, rotation: int):
    """ψ of Eq. 6: α − φ when Ω1 points along +Z, α + φ − π along −Z."""
    if rotation == 1:
        return mounting_angle - pressure_angle
    return mounting_angle + pressure_angle - np.pi


def pair_geometry(pair, rotation: int) -> PairGeometry:
    """Base radii, tip radii, line of action, contact ratios and ψ of a pair (docs/theory.md §5).

    **Arguments**
    - ``pair``: a ``GearPair``.
    - ``rotation``: +1 when the driving gear spins about +Z, −1 about −Z (Eq. 6).

    Pitch radius r = mt·Z/2, base radius Rb = r cos φ, tan βb = tan β cos φ,
    pbt = π mt cos φ, ug = (Rb1 + Rb2) tan φ, tip radius ra = r + (ha + x)·m with m
    the normal module (``addendum_reference="normal"``, ISO 53 practice) or the
    transverse one. εα = (√(ra1²−Rb1²) + √(ra2²−Rb2²) − a sin φ)/pbt with a = r1 + r2
    (the gears mesh at the reference centre distance), εβ = b|tan βb|/pbt.
    """
    xp, (pair,) = namespace(pair)
    mt, phi, beta = pair.module, pair.pressure_angle, pair.helix_angle
    mn = mt * xp.cos(beta)
    r = mt * pair.teeth / 2
    rb = r * xp.cos(phi)
    m_addendum = mn if pair.addendum_reference == "normal" else mt
    ra = r + (pair.addendum + pair.addendum_modification) * m_addendum
    a = r[0] + r[1]
    beta_b = xp.arctan(xp.tan(beta) * xp.cos(phi))
    pbt = xp.pi * mt * xp.cos(phi)
    ug = (rb[0] + rb[1]) * xp.tan(phi)
    reach = xp.sqrt(xp.maximum(ra**2 - rb**2, 0.0))
    start = ug - reach[1]
    end = reach[0]
    eps_alpha = (end - start) / pbt
    eps_beta = pair.face_width * xp.abs(xp.tan(beta_b)) / pbt
    return PairGeometry(
        pitch_radii=r,
        base_radii=rb,
        tip_radii=ra,
        centre_distance=a,
        base_helix_angle=beta_b,
        normal_module=mn,
        base_pitch=pbt,
        line_of_action=ug,
        active_start=start,
        active_end=end,
        contact_ratio_transverse=eps_alpha,
        contact_ratio_overlap=eps_beta,
        plane_of_action_angle=plane_of_action_angle(pair.mounting_angle, phi, rotation),
    )


def involute(alpha):
    """inv α = tan α − α, the polar angle of the involute at pressure angle α (ISO 21771)."""
    xp, (alpha,) = namespace(alpha)
    return xp.tan(alpha) - alpha


def tip_thickness(pair, geometry: PairGeometry):
    """Transverse tooth thickness at the tip circle s_at [m] of both gears (ISO 21771).

    At the reference circle s_t = mt·π/2 + 2·x·m·tan αt, the profile shift x·m with m
    the module the addendum refers to (as for the tip radius in ``pair_geometry``); an
    involute tooth thins towards the tip as s_y = d_y·(s_t/d + inv αt − inv α_y) with
    cos α_y = d_b/d_y. At the tip d_y = d_a; s_at ≤ 0 is a pointed tooth.
    """
    xp, (pair, geometry) = namespace(pair, geometry)
    mt, phi = pair.module, pair.pressure_angle
    m_addendum = geometry.normal_module if pair.addendum_reference == "normal" else mt
    reference = mt * xp.pi / 2 + 2 * pair.addendum_modification * m_addendum * xp.tan(phi)
    d, da = 2 * geometry.pitch_radii, 2 * geometry.tip_radii
    alpha_tip = xp.arccos(xp.clip(geometry.base_radii / geometry.tip_radii, -1.0, 1.0))
    return da * (reference / d + involute(phi) - involute(alpha_tip))


def gear_blank_inertia(teeth, module, face_width, density, bore_diameter=0.0):
    """Mass [kg], transverse I and polar Ip [kg m²] of a gear blank (docs/theory.md §4).

    The blank is a cylinder of the pitch diameter d = mt·Z and the face width,
    less a bore: m = ρ b π (d² − d_i²)/4, Ip = m (d² + d_i²)/8,
    I = Ip/2 + m b²/12 (about a diameter through the centre).
    """
    _, (teeth, module, face_width, density, bore_diameter) = namespace(
        teeth, module, face_width, density, bore_diameter)
    d = module * teeth
    mass = density * face_width * np.pi * (d**2 - bore_diameter**2) / 4
    polar = mass * (d**2 + bore_diameter**2) / 8
    transverse = polar / 2 + mass * face_width**2 / 12
    return mass, transverse, polar
