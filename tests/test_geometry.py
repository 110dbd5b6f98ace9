"""Gear-pair geometry (gearjax._geometry, SPEC §5) against hand computations."""

import math

import numpy as np
import pytest
from systems import kubo_pair

import gearjax as gj
from gearjax._mesh import local_frame


def _spur(**kw):
    args = dict(teeth=[20, 40], module=0.003, pressure_angle=math.radians(20.0), helix_angle=0.0,
                face_width=0.025, driving=0, driven=1, mesh_stiffness=1e8)
    args.update(kw)
    return gj.GearPair(**args)


def test_standard_spur_pair_by_hand():
    """20/40 teeth, m = 3 mm, φ = 20°, x = 0, ha = 1, at the reference centre distance."""
    g = gj.pair_geometry(_spur(), rotation=1)
    phi = math.radians(20.0)
    r1, r2 = 0.030, 0.060
    rb1, rb2 = r1 * math.cos(phi), r2 * math.cos(phi)
    ra1, ra2 = 0.033, 0.063
    a = 0.090
    pbt = math.pi * 0.003 * math.cos(phi)
    approach = math.sqrt(ra2**2 - rb2**2) - a * math.sin(phi) + math.sqrt(ra1**2 - rb1**2)
    np.testing.assert_allclose(g.pitch_radii, [r1, r2], rtol=1e-15)
    np.testing.assert_allclose(g.base_radii, [rb1, rb2], rtol=1e-15)
    np.testing.assert_allclose(g.tip_radii, [ra1, ra2], rtol=1e-15)
    np.testing.assert_allclose(g.centre_distance, a, rtol=1e-15)
    np.testing.assert_allclose(g.base_pitch, pbt, rtol=1e-15)
    np.testing.assert_allclose(g.line_of_action, a * math.sin(phi), rtol=1e-14)
    np.testing.assert_allclose(g.contact_ratio_transverse, approach / pbt, rtol=1e-13)
    # The same by hand, to four digits: (17.1546 + 28.1091 − 30.7818) / 8.8564 [mm].
    np.testing.assert_allclose(float(g.contact_ratio_transverse), 1.6352, atol=1e-4)
    np.testing.assert_allclose(float(g.active_end - g.active_start), approach, rtol=1e-13)
    np.testing.assert_allclose(g.active_end, math.sqrt(ra1**2 - rb1**2), rtol=1e-14)
    assert float(g.contact_ratio_overlap) == 0.0
    assert 0 < float(g.active_start) < float(g.active_end) < float(g.line_of_action)


def test_addendum_modification_moves_tip_radii():
    g = gj.pair_geometry(_spur(addendum_modification=[0.2, -0.1]), rotation=1)
    np.testing.assert_allclose(g.tip_radii, [0.030 + 1.2 * 0.003, 0.060 + 0.9 * 0.003], rtol=1e-14)


@pytest.mark.parametrize("x, target", [(-0.21, 1.4), (-0.10, 1.6)])
def test_kubo_contact_ratios(x, target):
    """SPEC §12 point 3: with the addendum referred to the transverse module, x = −0.21
    gives Kubo's ICR 1.4 pair and x = −0.10 the ICR 1.6 pair."""
    g = gj.pair_geometry(kubo_pair(x), rotation=1)
    assert abs(float(g.contact_ratio_transverse) - target) < 0.03
    # By hand (mt = 3 mm, Z = 50, αt = 20°): ra = 75 + 3(1 + x) mm, rb = 75 cos 20° mm.
    ra, rb = 0.075 + 0.003 * (1 + x), 0.075 * math.cos(math.radians(20))
    hand = (2 * math.sqrt(ra**2 - rb**2) - 0.15 * math.sin(math.radians(20))) / (
        math.pi * 0.003 * math.cos(math.radians(20)))
    np.testing.assert_allclose(g.contact_ratio_transverse, hand, rtol=1e-13)
    # Referring the addendum to the normal module gives smaller ratios (1.29, 1.45).
    gn = gj.pair_geometry(kubo_pair(x, addendum_reference="normal"), rotation=1)
    assert float(gn.contact_ratio_transverse) < float(g.contact_ratio_transverse) - 0.1


@pytest.mark.parametrize("beta_deg", [25.323, -15.0, 8.0])
def test_overlap_ratio_two_forms(beta_deg):
    beta = math.radians(beta_deg)
    pair = kubo_pair(helix_angle=beta)
    g = gj.pair_geometry(pair, rotation=1)
    b, mt, phi = 0.02, 0.003, math.radians(20)
    mn = mt * math.cos(beta)
    beta_b = math.atan(math.tan(beta) * math.cos(phi))
    np.testing.assert_allclose(g.base_helix_angle, beta_b, rtol=1e-14)
    np.testing.assert_allclose(g.normal_module, mn, rtol=1e-15)
    by_module = b * abs(math.sin(beta)) / (math.pi * mn)
    by_base = b * abs(math.tan(beta_b)) / (math.pi * mt * math.cos(phi))
    np.testing.assert_allclose(by_module, by_base, rtol=1e-13)
    np.testing.assert_allclose(g.contact_ratio_overlap, by_module, rtol=1e-13)
    if beta_deg == 25.323:
        np.testing.assert_allclose(float(g.contact_ratio_overlap), 1.004, atol=1e-3)


@pytest.mark.parametrize("alpha", [0.0, 0.7, 2.5, 4.0])
@pytest.mark.parametrize("rotation", [1, -1])
def test_plane_of_action_angle(alpha, rotation):
    """ψ of Eq. 6, and what it means: the frame it gives closes the gear pair's geometry.

    O1 → tangent point T1 = Rb1·V, then along the line of action by ug·U to T2, and on
    to O2 = T2 + Rb2·V (O2Mj = −Rb2·V at uj = ug, Eq. 9) must land on the centre
    a·(cos α, sin α); and the driving gear's surface velocity at T1, Ω1 × Rb1·V, must
    point along +U (driving → driven).
    """
    phi = math.radians(20.0)
    pair = _spur(mounting_angle=alpha)
    g = gj.pair_geometry(pair, rotation=rotation)
    expected = alpha - phi if rotation == 1 else alpha + phi - math.pi
    np.testing.assert_allclose(g.plane_of_action_angle, expected, rtol=0, atol=1e-15)

    T = np.asarray(local_frame(g.plane_of_action_angle, rotation))
    U, V = T[0], T[1]
    rb1, rb2 = np.asarray(g.base_radii)
    o2 = (rb1 + rb2) * V + float(g.line_of_action) * U
    a = float(g.centre_distance)
    np.testing.assert_allclose(o2, [a * math.cos(alpha), a * math.sin(alpha), 0.0], atol=1e-15)
    spin = np.array([0.0, 0.0, float(rotation)])
    np.testing.assert_allclose(np.cross(spin, V), U, atol=1e-15)


def test_gear_blank_inertia():
    m, inertia, polar = gj.gear_blank_inertia(50, 0.003, 0.02, 7850.0)
    d = 0.15
    np.testing.assert_allclose(m, 7850 * 0.02 * math.pi * d**2 / 4, rtol=1e-14)
    np.testing.assert_allclose(polar, 0.5 * m * (d / 2) ** 2, rtol=1e-14)
    np.testing.assert_allclose(inertia, m * (3 * (d / 2) ** 2 + 0.02**2) / 12, rtol=1e-14)
