"""ISO 6336-1:2006 method B estimate of the mesh stiffness (docs/theory.md §7.4).

Pure JAX, float64 (the package enables x64), jit/vmap/grad-friendly. SI units
throughout: rad, and N/m² for stiffness per unit length. The contact-line length L(xi)
itself is computed by ``_excitation`` (docs/theory.md §7.2).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._units import N_PER_MM_UM  # 1 N/(mm·µm), ISO 6336's unit of c', in SI (N/m²)

__all__ = [
    "N_PER_MM_UM",
    "iso6336_basic_rack_factor",
    "iso6336_theoretical_single_pair_stiffness",
    "iso6336_single_pair_stiffness",
    "iso6336_mesh_stiffness",
    "k0_from_iso6336",
]


# ISO 6336-1:2006 §9.3.2 (method B), coefficients of q' [mm·µm/N].
_ISO_C = (0.04723, 0.15551, 0.25791, -0.00635, -0.11654, -0.00193, -0.24188, 0.00529, 0.00182)


# --------------------------------------------------------------------------- ISO 6336-1, method B


def iso6336_basic_rack_factor(*, hfp_over_mn=1.25, normal_pressure_angle=np.deg2rad(20.0)):
    """Basic rack factor C_B [-] (ISO 6336-1:2006 §9.3.2, method B).

        C_B = [1 + 0.5 (1.2 − hfP/mn)] [1 − 0.02 (20° − αPn)]

    Arguments:
        hfp_over_mn: basic-rack dedendum over normal module hfP/mn [-]
            (1.25 for ISO 53 profiles A–C, giving C_B = 0.975; 1.4 for profile D,
            giving C_B = 0.9).
        normal_pressure_angle: basic-rack pressure angle αPn [rad].
    For a pair with different racks use the mean of the two gears' values.
    """
    alpha_deg = jnp.rad2deg(jnp.asarray(normal_pressure_angle, dtype=float))
    return (1.0 + 0.5 * (1.2 - hfp_over_mn)) * (1.0 - 0.02 * (20.0 - alpha_deg))


def iso6336_theoretical_single_pair_stiffness(*, z1, z2, helix_angle,
                                              normal_pressure_angle=np.deg2rad(20.0),
                                              x1=0.0, x2=0.0):
    """Theoretical single-pair stiffness c′th [N/m²] (ISO 6336-1:2006 §9.3.2, method B).

        q′ = C1 + C2/zn1 + C3/zn2 + C4 x1 + C5 x1/zn1 + C6 x2 + C7 x2/zn2
             + C8 x1² + C9 x2²                                   [mm·µm/N]
        zn = z / (cos²βb cos β),  sin βb = sin β cos αn,  c′th = 1/q′

    C1…C9 as in docs/theory.md §7. Returned in SI: 1 N/(mm·µm) = 1e9 N/m² (per metre of
    face width, per metre of normal deflection). External gears, steel/steel.

    Arguments:
        z1, z2: tooth numbers of pinion and wheel.
        helix_angle: reference helix angle β [rad] (sign irrelevant).
        normal_pressure_angle: αn [rad].
        x1, x2: profile-shift coefficients [-].
    """
    beta = jnp.abs(jnp.asarray(helix_angle, dtype=float))
    beta_b = jnp.arcsin(jnp.sin(beta) * jnp.cos(normal_pressure_angle))
    scale = 1.0 / (jnp.cos(beta_b) ** 2 * jnp.cos(beta))
    zn1, zn2 = z1 * scale, z2 * scale
    c = _ISO_C
    q = (c[0] + c[1] / zn1 + c[2] / zn2 + c[3] * x1 + c[4] * x1 / zn1 + c[5] * x2
         + c[6] * x2 / zn2 + c[7] * x1 ** 2 + c[8] * x2 ** 2)
    return N_PER_MM_UM / q


def iso6336_single_pair_stiffness(*, z1, z2, helix_angle, normal_pressure_angle=np.deg2rad(20.0),
                                  x1=0.0, x2=0.0, cm=0.8, cr=1.0, cb=None, hfp_over_mn=1.25,
                                  line_load_n_per_mm=None, load_exponent=0.25):
    """Single-pair (maximum) tooth stiffness c′ [N/m²] (ISO 6336-1:2006 §9.3.2, method B).

        c′ = c′th · C_M · C_R · C_B · cos β · f_load,
        f_load = [(Ft KA / b) / (100 N/mm)]^load_exponent  if Ft KA / b < 100 N/mm, else 1.

    Arguments:
        z1, z2, helix_angle [rad], normal_pressure_angle [rad], x1, x2: as
            ``iso6336_theoretical_single_pair_stiffness``.
        cm: theoretical-to-measured correction C_M (0.8).
        cr: gear blank factor C_R (1 for solid blanks).
        cb: basic rack factor C_B; None computes it from ``hfp_over_mn`` and
            ``normal_pressure_angle`` (``iso6336_basic_rack_factor``).
        line_load_n_per_mm: Ft·KA/b [N/mm]; None applies no load correction.
        load_exponent: exponent of the low-load correction. 0.25 is the
            ISO 6336-1:2006 form; 1.0 gives the plain proportional reduction.
    """
    if cb is None:
        cb = iso6336_basic_rack_factor(hfp_over_mn=hfp_over_mn,
                                       normal_pressure_angle=normal_pressure_angle)
    c_th = iso6336_theoretical_single_pair_stiffness(
        z1=z1, z2=z2, helix_angle=helix_angle, normal_pressure_angle=normal_pressure_angle,
        x1=x1, x2=x2)
    c = c_th * cm * cr * cb * jnp.cos(jnp.asarray(helix_angle, dtype=float))
    if line_load_n_per_mm is not None:
        w = jnp.asarray(line_load_n_per_mm, dtype=float) / 100.0
        c = c * jnp.where(w < 1.0, jnp.maximum(w, 0.0) ** load_exponent, 1.0)
    return c


def iso6336_mesh_stiffness(*, eps_alpha, **single_pair_kwargs):
    """Mean mesh stiffness per unit face width cγα [N/m²] (ISO 6336-1:2006 §9.3.3, method B).

        cγα = c′ (0.75 εα + 0.25)

    Arguments:
        eps_alpha: transverse contact ratio εα [-].
        **single_pair_kwargs: forwarded to ``iso6336_single_pair_stiffness``.
    The mesh stiffness of the pair is cγα·b [N/m].
    """
    return iso6336_single_pair_stiffness(**single_pair_kwargs) * (0.75 * eps_alpha + 0.25)


def k0_from_iso6336(c_gamma_alpha, *, eps_alpha, base_helix_angle):
    """Stiffness per unit contact length k0 [N/m²] matching ISO's mean mesh stiffness.

    Modelling choice (docs/theory.md §7): the mean of kg(t) = k0 L(t) equals the ISO mesh
    stiffness cγα·b, i.e. k0 L̄ = cγα b with L̄ = b εα / cos βb, so

        k0 = cγα b / L̄ = cγα cos βb / εα.

    Arguments:
        c_gamma_alpha: cγα [N/m²] (``iso6336_mesh_stiffness``).
        eps_alpha: transverse contact ratio εα [-].
        base_helix_angle: βb [rad].
    """
    return c_gamma_alpha * jnp.cos(base_helix_angle) / eps_alpha
