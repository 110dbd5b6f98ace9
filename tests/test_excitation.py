"""Mesh excitations (SPEC §7–8) against brute-force integration and closed forms."""

import jax.numpy as jnp
import numpy as np
import pytest
from contact_lines import contact_length

import gearjax as gj
from gearjax._assembly import mean_mesh_stiffness
from gearjax._excitation import (
    eccentricity_deviation,
    misalignment_coefficients,
    profile_misalignment_integral,
)
from gearjax._mesh import local_frame, structure_vector


def contact_length_at(xi, pair, g):
    """L(ξ) by ``contact_lines.contact_length``, the reference the integrals are checked against."""
    return contact_length(xi, eps_alpha=g.contact_ratio_transverse, eps_beta=g.contact_ratio_overlap,
                          base_pitch=g.base_pitch, face_width=pair.face_width,
                          base_helix_angle=g.base_helix_angle)


def helical_pair(profiles=(gj.HarmonicProfile(), gj.HarmonicProfile()), misalignment=(0.0,) * 4,
                 helix_deg=21.0, face_width=0.025):
    return gj.GearPair(teeth=[31, 47], module=0.003, pressure_angle=np.radians(20),
                       helix_angle=np.radians(helix_deg), face_width=face_width, driving=0, driven=1,
                       profile_errors=profiles, misalignment=misalignment)


def brute_force_integral(xi, pair, geometry, error, n=400001):
    """∫ e dℓ over the contact lines by dense sampling across the face (midpoint rule)."""
    pbt = float(geometry.base_pitch)
    zone = float(geometry.contact_ratio_transverse) * pbt
    b = float(pair.face_width)
    slope = abs(np.tan(float(geometry.base_helix_angle)))
    z = (np.arange(n) + 0.5) * b / n
    total = 0.0
    for m in range(-1, 6):
        s = (xi % pbt) + m * pbt - slope * z
        inside = (s >= 0) & (s <= zone)
        total += np.sum(error(s[inside], z[inside])) * (b / n) / np.cos(float(geometry.base_helix_angle))
    return total


@pytest.mark.parametrize("xi_fraction", [0.0, 0.23, 0.61, 0.97])
def test_tip_relief_and_table_integrals_match_brute_force(xi_fraction):
    relief = gj.TipRelief(depth=8e-6, length=2e-3, gear=1)
    table = gj.ProfileTable(position=[0.0, 4e-3, 9e-3, 14e-3], deviation=[1e-6, -2e-6, 3e-6, 0.0])
    pair = helical_pair(profiles=(relief, table))
    g = gj.pair_geometry(pair, 1)
    xi = xi_fraction * float(g.base_pitch)
    zone = float(g.contact_ratio_transverse * g.base_pitch)

    def error(s, z):
        into_tip = np.clip((s - (zone - 2e-3)) / 2e-3, 0, 1)
        return -8e-6 * into_tip + np.interp(s, [0, 4e-3, 9e-3, 14e-3], [1e-6, -2e-6, 3e-6, 0])

    got = float(profile_misalignment_integral(xi, pair, g, misalignment_coefficients(pair, g, 1)))
    want = brute_force_integral(xi, pair, g, error)
    # The exact piecewise integral; the sampled one is off by O(1/n) at the zone's edges
    # (3.8e-4 at 400k points, 3.3e-5 at 4M, on a sum that cancels to 5 % of its terms).
    assert got == pytest.approx(want, rel=5e-4, abs=1e-12)


@pytest.mark.parametrize("xi_fraction", [0.0, 0.23, 0.61, 0.97])
def test_helical_profile_harmonics_match_brute_force(xi_fraction):
    """The closed-form line integral of a profile-form harmonic (two orders, εβ ≈ 1.1, where
    the lines average the first order almost away)."""
    first, second = gj.HarmonicProfile(amplitude=3e-6, phase=-1.0), \
        gj.HarmonicProfile(amplitude=6e-6, phase=0.7, order=2)
    pair = helical_pair(profiles=(second, first))
    g = gj.pair_geometry(pair, 1)
    pbt = float(g.base_pitch)
    xi = xi_fraction * pbt
    got = float(profile_misalignment_integral(xi, pair, g, jnp.zeros(3)))
    want = brute_force_integral(xi, pair, g, lambda s, z: 6e-6 * np.sin(4 * np.pi * s / pbt + 0.7)
                                + 3e-6 * np.sin(2 * np.pi * s / pbt - 1.0))
    assert got == pytest.approx(want, rel=2e-5)


def test_profile_table_positions_must_increase():
    message = r"profile_table.position = \[0.0, 0.004, 0.003\]; valid: strictly"
    with pytest.raises(gj.ModelError, match=message):
        gj.ProfileTable(position=[0.0, 4e-3, 3e-3], deviation=[0.0, 1e-6, 0.0])


def test_contact_length_is_the_integral_of_one():
    table = gj.ProfileTable(position=[0.0, 1.0], deviation=[1.0, 1.0])
    pair = helical_pair(profiles=(table, gj.HarmonicProfile()))
    g = gj.pair_geometry(pair, 1)
    for xi in np.linspace(0, float(g.base_pitch), 7):
        got = float(profile_misalignment_integral(xi, pair, g, misalignment_coefficients(pair, g, 1)))
        assert got == pytest.approx(float(contact_length_at(xi, pair, g)), rel=1e-12)


def test_spur_profile_harmonic_is_a_harmonic_of_the_mesh_position():
    """Spur lines sit at s ≡ ξ (mod pbt), so a harmonic of s gives ē = A sin(2πξ/pbt + φ)."""
    amplitude, phase = 7e-6, 0.4
    pair = helical_pair(profiles=(gj.HarmonicProfile(amplitude=amplitude, phase=phase),
                                  gj.HarmonicProfile()), helix_deg=0.0)
    g = gj.pair_geometry(pair, 1)
    pbt = float(g.base_pitch)
    for xi in np.linspace(0.01, 0.99, 5) * pbt:
        integral = float(profile_misalignment_integral(xi, pair, g, jnp.zeros(3)))
        mean = integral / float(contact_length_at(xi, pair, g))
        assert mean == pytest.approx(amplitude * np.sin(2 * np.pi * xi / pbt + phase), rel=1e-9)


def test_transmission_form_prescribes_the_line_average():
    pair = helical_pair(profiles=(gj.HarmonicProfile(amplitude=5e-6, phase=1.0, form="transmission"),
                                  gj.HarmonicProfile()))
    g = gj.pair_geometry(pair, 1)
    pbt = float(g.base_pitch)
    xi = 0.37 * pbt
    mean = float(profile_misalignment_integral(xi, pair, g, jnp.zeros(3)) / contact_length_at(xi, pair, g))
    assert mean == pytest.approx(5e-6 * np.sin(2 * np.pi * 0.37 + 1.0), rel=1e-12)


def test_misalignment_deviation_matches_the_structure_vector_pointwise():
    """em(Mj) = Vm(Mj)ᵀ um (Eq. 15–16) integrated along the lines, with u = start + s, w = z − b/2."""
    um = np.array([2e-4, -1e-4, 0.5e-4, 3e-4])
    pair = helical_pair(misalignment=um)
    g = gj.pair_geometry(pair, 1)

    def error(s, z):
        out = []
        for si, zi in zip(s[::50], z[::50]):
            v = np.asarray(structure_vector(float(g.active_start) + si, zi - float(pair.face_width) / 2,
                                            pair, g, 1))
            out.append(v[[3, 4, 9, 10]] @ um)
        return np.repeat(out, 50)[: len(s)]

    xi = 0.41 * float(g.base_pitch)
    got = float(profile_misalignment_integral(xi, pair, g, misalignment_coefficients(pair, g, 1)))
    want = brute_force_integral(xi, pair, g, error, n=20000)
    assert got == pytest.approx(want, rel=5e-3)


def test_eccentricity_deviation_is_the_offset_projected_on_the_line_of_action():
    """Eq. 18: e sin(Φ − ψ) is the eccentricity vector e(cos Φ, sin Φ) along U (row 0 of T)."""
    pair = helical_pair()
    g = gj.pair_geometry(pair, 1)
    u_axis = np.asarray(local_frame(g.plane_of_action_angle, 1))[0]
    phases = jnp.array([0.3, 2.1])
    ecc = jnp.array([40e-6, 15e-6])
    along_u = sum(float(e) * (u_axis[0] * np.cos(p) + u_axis[1] * np.sin(p)) for e, p in zip(ecc, phases))
    got = float(eccentricity_deviation(phases, ecc, pair, g))
    assert got == pytest.approx(np.cos(float(g.base_helix_angle)) * along_u, rel=1e-12)


def test_iso6336_stiffness_model_reproduces_the_worked_example():
    """ISO/TR 6336-30 example 1 through a GearPair: mean kg = cγα·b with the published
    c′th = 17.856 N/(mm·µm), CM = 0.8, CR = 1, CB = 0.975 (hfP = 1.25 mn), cos β."""
    beta = np.radians(15.8)
    alpha_t = np.arctan(np.tan(np.radians(20)) / np.cos(beta))
    pair = gj.GearPair(teeth=[17, 103], module=0.008 / np.cos(beta), pressure_angle=alpha_t,
                       helix_angle=beta, face_width=0.1, driving=0, driven=1,
                       addendum_modification=[0.145, 0.0], stiffness_model="iso6336")
    g = gj.pair_geometry(pair, 1)
    eps = float(g.contact_ratio_transverse)
    c_gamma = 17.856 * 0.8 * 0.975 * np.cos(beta) * (0.75 * eps + 0.25) * 1e9  # N/m²
    assert float(mean_mesh_stiffness(pair, g)) == pytest.approx(c_gamma * 0.1, rel=1e-4)
