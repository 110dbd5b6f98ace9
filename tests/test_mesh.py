"""3D mesh model (gearjax._mesh, SPEC §6): frame, structure vector, its average."""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sl
from systems import kubo_pair

import gearjax as gj
from gearjax._mesh import normal_angle

OPTIONS = list(itertools.product(["base", "reference"], ["base", "pitch"], [1, -1]))


def _pair(helix="base", lever="base", beta_deg=25.323, alpha=0.6):
    return kubo_pair(-0.1, helix_in_normal=helix, lever_radius=lever,
                     helix_angle=math.radians(beta_deg), mounting_angle=alpha)


def _points(g, n=5):
    u = np.linspace(float(g.active_start), float(g.active_end), n)
    w = np.linspace(-0.01, 0.01, n)
    return [(a, b) for a in u for b in w]


@pytest.mark.parametrize("helix, lever, rotation", OPTIONS)
def test_structure_vector_is_eq11(helix, lever, rotation):
    pair = _pair(helix, lever)
    g = gj.pair_geometry(pair, rotation)
    beta = math.atan(math.tan(math.radians(25.323)) * math.cos(math.radians(20)))
    beta = beta if helix == "base" else math.radians(25.323)
    np.testing.assert_allclose(normal_angle(pair, g), beta, rtol=1e-15)
    r1, r2 = np.asarray(g.base_radii if lever == "base" else g.pitch_radii)
    ug = float(g.line_of_action)
    c, s = math.cos(beta), math.sin(beta)
    for u, w in _points(g):
        eq11 = [-c, 0, s, r1 * s, -w * c - u * s, r1 * c,
                c, 0, -s, r2 * s, w * c - (ug - u) * s, r2 * c]
        E = gj.structure_vector_local(u, w, pair, g)
        np.testing.assert_allclose(E, eq11, rtol=0, atol=1e-15)


@pytest.mark.parametrize("rotation", [1, -1])
@pytest.mark.parametrize("psi", [0.0, 0.3, -2.0, 4.5])
def test_local_frame_orthogonal_right_handed(rotation, psi):
    T = np.asarray(gj.local_frame(psi, rotation))
    np.testing.assert_allclose(T @ T.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(T), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.cross(T[0], T[1]), T[2], atol=1e-15)
    # W is the axis, oriented against the driving gear's spin (Eq. 7).
    np.testing.assert_allclose(T[2], [0, 0, -rotation], atol=0)


@pytest.mark.parametrize("helix, lever, rotation", OPTIONS)
def test_global_structure_vector(helix, lever, rotation):
    pair = _pair(helix, lever)
    g = gj.pair_geometry(pair, rotation)
    T = np.asarray(gj.local_frame(g.plane_of_action_angle, rotation))
    xi = sl.block_diag(T, T, T, T)
    np.testing.assert_allclose(gj.pair_transform(g.plane_of_action_angle, rotation), xi, atol=0)
    for u, w in _points(g, 3):
        E = np.asarray(gj.structure_vector_local(u, w, pair, g))
        V = np.asarray(gj.structure_vector(u, w, pair, g, rotation))
        np.testing.assert_allclose(V, xi.T @ E, rtol=0, atol=1e-15)
        # δ = Vᵀu = Eᵀ(Ξu) for any global displacement.
        q = np.random.default_rng(0).normal(size=12)
        np.testing.assert_allclose(V @ q, E @ (xi @ q), rtol=1e-13)


def _contact_line_direction(pair, g, rotation):
    """Direction of a contact line in U-V-W, derived from the driving gear's lead.

    β > 0 is a left-hand driving gear (Eq. 4): its flank at axial position Z is turned
    by −2πZ/pz (counter-clockwise about +Z), lead pz = 2π r1/tan|β|. A flank turned
    ahead by θ' in the sense of the spin meets the line of action Rb1·θ' further along
    U; W = −rotation·Z (Eq. 7). Two points of the line at Z = ±b/2 give its direction.
    """
    beta = float(pair.helix_angle)
    r1, rb1 = float(g.pitch_radii[0]), float(g.base_radii[0])
    lead = 2 * math.pi * r1 / math.tan(abs(beta))
    hand = -1.0 if beta > 0 else 1.0  # left-hand helix: θ(Z) decreases along +Z
    points = []
    for Z in (-0.01, 0.01):
        turn_ccw = hand * 2 * math.pi * Z / lead
        ahead = rotation * turn_ccw  # the same turn measured in the sense of the spin
        points.append(np.array([rb1 * ahead, rb1, -rotation * Z]))
    d = points[1] - points[0]
    return np.sign(d[2]) * d / np.linalg.norm(d)  # oriented along +W


@pytest.mark.parametrize("rotation", [1, -1])
@pytest.mark.parametrize("beta_deg", [25.323, -15.0])
def test_normal_perpendicular_to_contact_lines(rotation, beta_deg):
    """SPEC §12 point 7: with βb in Eq. 11 the normal n1 lies in the base plane at right
    angles to the contact lines, (sin βb, 0, cos βb); with β it does not."""
    pair = _pair("base", beta_deg=beta_deg)
    g = gj.pair_geometry(pair, rotation)
    line = _contact_line_direction(pair, g, rotation)
    bb = float(g.base_helix_angle)
    np.testing.assert_allclose(line, [math.sin(bb), 0, math.cos(bb)], atol=1e-15)
    n1 = np.asarray(gj.structure_vector_local(0.0, 0.0, pair, g))[:3]
    np.testing.assert_allclose(np.linalg.norm(n1), 1.0, rtol=1e-15)
    assert abs(n1 @ line) < 1e-15
    assert abs(n1[1]) == 0.0  # in the plane of action (U-W)
    n1_ref = np.asarray(gj.structure_vector_local(0.0, 0.0, _pair("reference", beta_deg=beta_deg),
                                                  g))[:3]
    b = math.radians(beta_deg)
    np.testing.assert_allclose(abs(n1_ref @ line), abs(math.sin(b - bb)), rtol=1e-13)
    assert abs(n1_ref @ line) > 0.01


@pytest.mark.parametrize("helix, lever, rotation", OPTIONS)
def test_averaged_structure_vector_over_active_rectangle(helix, lever, rotation):
    """V0 (Eq. 26) against the midpoint-rule average of V over the active rectangle."""
    pair = _pair(helix, lever)
    g = gj.pair_geometry(pair, rotation)
    n = 40
    du = (float(g.active_end) - float(g.active_start)) / n
    u = float(g.active_start) + du * (np.arange(n) + 0.5)
    w = -0.01 + 0.02 / n * (np.arange(n) + 0.5)
    U, W = (a.ravel() for a in np.meshgrid(u, w))
    V = jax.vmap(lambda a, b: gj.structure_vector(a, b, pair, g, rotation))(jnp.asarray(U),
                                                                            jnp.asarray(W))
    V0 = gj.averaged_structure_vector(pair, g, rotation)
    np.testing.assert_allclose(V0, np.mean(np.asarray(V), axis=0), rtol=0, atol=1e-13)


def test_averaged_structure_vector_over_contact_lines():
    """V0 against V averaged along the moving contact lines of the helical pair.

    Lines u = ξ + k·pbt + w·tan βb, clipped to the active zone, weighted by their length
    (dℓ = dw / cos βb), sampled over one mesh period ξ ∈ [0, pbt).
    """
    pair, rotation = _pair("base", "base"), 1
    g = gj.pair_geometry(pair, rotation)
    pbt, tb = float(g.base_pitch), math.tan(float(g.base_helix_angle))
    s, e = float(g.active_start), float(g.active_end)
    nxi, nw = 400, 200
    xi = pbt * (np.arange(nxi) + 0.5) / nxi
    w = -0.01 + 0.02 * (np.arange(nw) + 0.5) / nw
    k = np.arange(-10, 11)
    u = xi[:, None, None] + k[None, :, None] * pbt + tb * w[None, None, :]
    inside = (u >= s) & (u <= e)
    uu = u[inside]
    ww = np.broadcast_to(w[None, None, :], u.shape)[inside]
    V = jax.vmap(lambda a, b: gj.structure_vector(a, b, pair, g, rotation))(jnp.asarray(uu),
                                                                            jnp.asarray(ww))
    V0 = np.asarray(gj.averaged_structure_vector(pair, g, rotation))
    np.testing.assert_allclose(np.mean(np.asarray(V), axis=0), V0, rtol=0,
                               atol=2e-5 * np.abs(V0).max())
    # The mean contact length of the same sampling: L̄ = b·εα / cos βb (Eq. 27).
    length = inside.sum() / nxi * (0.02 / nw) / math.cos(float(g.base_helix_angle))
    np.testing.assert_allclose(length, 0.02 * float(g.contact_ratio_transverse)
                               / math.cos(float(g.base_helix_angle)), rtol=2e-3)


def _approach(pair, rotation, motion_of):
    """δ at several contact points for the global pair displacement motion_of(O2)."""
    g = gj.pair_geometry(pair, rotation)
    a, alpha = float(g.centre_distance), float(pair.mounting_angle)
    o2 = np.array([a * math.cos(alpha), a * math.sin(alpha), 0.0])
    q = motion_of(o2, g)
    return [float(np.asarray(gj.structure_vector(u, w, pair, g, rotation)) @ q)
            for u, w in _points(g, 3)]


@pytest.mark.parametrize("helix, lever, rotation", OPTIONS)
def test_common_translation_and_train_rotation_give_no_approach(helix, lever, rotation):
    pair = _pair(helix, lever)
    rng = np.random.default_rng(1)
    for _ in range(3):
        d = rng.normal(size=3) * 1e-5
        def translation(o2, g, d=d):
            return np.concatenate([d, np.zeros(3), d, np.zeros(3)])
        assert np.max(np.abs(_approach(pair, rotation, translation))) < 1e-20

    def train(o2, g):
        r = np.asarray(g.base_radii if lever == "base" else g.pitch_radii)
        theta = 1e-4
        q = np.zeros(12)
        q[5], q[11] = theta, -theta * r[0] / r[1]
        return q
    assert np.max(np.abs(_approach(pair, rotation, train))) < 1e-20
    # whereas a rotation of gear 1 alone does approach the flanks
    assert abs(_approach(pair, rotation, lambda o2, g: np.eye(12)[5] * 1e-4)[0]) > 1e-7


@pytest.mark.parametrize("helix", ["base", "reference"])
@pytest.mark.parametrize("rotation", [1, -1])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_rigid_rotation_of_both_gears_gives_no_approach(helix, rotation, axis):
    """Both gears turned together as one rigid body about an axis through O1.

    Holds with the base-circle lever arms (Eq. 9), whose O1Mj − O2Mj = O1O2; the
    "pitch" option trades that consistency for the 2D references' lever (Case 1).
    """
    pair = _pair(helix, "base")

    def rigid(o2, g):
        theta = np.eye(3)[axis] * 1e-4
        return np.concatenate([np.zeros(3), theta, np.cross(theta, o2), theta])
    assert np.max(np.abs(_approach(pair, rotation, rigid))) < 1e-19
