"""Global assembly (gearjax._assembly, SPEC §1–4, 9): structure, rigid modes, invariances."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sl
from systems import kahraman, kubo

import gearjax as gj
from gearjax._assembly import pair_dofs


@pytest.fixture(scope="module")
def case1():
    system = kahraman(8, speed=3000 * math.pi / 30)
    return system, gj.assemble(system)


def test_matrix_structure(case1):
    _, m = case1
    M, K, G = (np.asarray(x) for x in (m.mass, m.total_stiffness(), m.gyroscopic))
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * np.abs(M).max())
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-14 * np.abs(K).max())
    np.testing.assert_allclose(G, -G.T, rtol=0, atol=1e-14 * np.abs(G).max())
    assert np.abs(G).max() > 0
    assert np.linalg.eigvalsh(M).min() > 0
    k = np.linalg.eigvalsh(K)
    assert k.min() > -1e-11 * k.max()


def _rigid(system, shaft, kind):
    """Rigid motion of one shaft: 'x'/'y'/'z' translation, 'tz' rotation about its axis,
    'tx'/'ty' rotation about the X/Y axis through the shaft's node 0."""
    q = np.zeros(system.n_dof)
    z = np.asarray(system.shafts[shaft].node_positions())
    for node, zn in enumerate(z):
        i = system.dof(shaft, node)
        if kind in "xyz":
            q[i + "xyz".index(kind)] = 1.0
        elif kind == "tz":
            q[i + 5] = 1.0
        elif kind == "tx":
            q[i + 3], q[i + 1] = 1.0, -zn
        elif kind == "ty":
            q[i + 4], q[i + 0] = 1.0, zn
    return q


def test_mass_stiffness_totals(case1):
    """Rigid-motion quadratic forms against hand totals of Table 1's data."""
    system, m = case1
    M, K = np.asarray(m.mass), np.asarray(m.stiffness)
    rho, L = 7806.0, 0.254
    for j, di in enumerate((0.0, 0.010)):
        A = math.pi * (0.037**2 - di**2) / 4
        J = math.pi * (0.037**4 - di**4) / 32
        mass = rho * A * L + 1.84
        for kind in "xyz":
            r = _rigid(system, j, kind)
            np.testing.assert_allclose(r @ M @ r, mass, rtol=1e-13)
        r = _rigid(system, j, "tz")
        np.testing.assert_allclose(r @ M @ r, rho * J * L + 0.0018, rtol=1e-13)
        # about X through node 0: ∫ρ(A z² + I) dz + m zg² + I_gear, zg = 0.127 m
        r = _rigid(system, j, "tx")
        np.testing.assert_allclose(r @ M @ r, rho * (A * L**3 / 3 + J / 2 * L)
                                   + 1.84 * 0.127**2 + 0.0009, rtol=1e-12)
        # two bearings of 1e9 N/m, the shaft itself not strained
        r = _rigid(system, j, "x")
        np.testing.assert_allclose(r @ K @ r, 2e9, rtol=1e-12)
        r = _rigid(system, j, "z")
        assert abs(r @ K @ r) < 1e-3


def test_mesh_placement(case1):
    system, m = case1
    pair = system.pairs[0]
    geometry, rotation = gj.pair_geometry(pair, 1), 1
    v0 = np.asarray(gj.averaged_structure_vector(pair, geometry, rotation))
    dofs = pair_dofs(system, pair)
    expected = np.zeros(system.n_dof)
    expected[dofs] = v0
    np.testing.assert_allclose(m.mesh_vectors[0], expected, atol=0)
    np.testing.assert_allclose(m.total_stiffness() - m.stiffness, 1e8 * np.outer(expected, expected),
                               rtol=0, atol=1e-6)
    assert list(dofs[:6]) == list(range(6 * 8, 6 * 8 + 6))  # gear 1 at node 8 of shaft 0
    assert dofs[6] == 6 * (17 + 8)  # gear 2 at node 8 of shaft 1 (17 nodes on shaft 0)


def test_rigid_body_modes_of_case1(case1):
    """kzz = kθzθz = 0: two axial modes and one torsional mode of the gear train."""
    system, m = case1
    M, K = np.asarray(m.mass), np.asarray(m.total_stiffness())
    lam = sl.eigh(K, M, eigvals_only=True)
    assert np.sum(lam < 1e-10 * lam.max()) == 3
    assert lam[3] > (2 * math.pi * 500) ** 2
    r = np.asarray(gj.pair_geometry(system.pairs[0], 1).pitch_radii)  # lever = pitch
    train = _rigid(system, 0, "tz") - r[0] / r[1] * _rigid(system, 1, "tz")
    for v in (_rigid(system, 0, "z"), _rigid(system, 1, "z"), train):
        assert np.linalg.norm(K @ v) < 1e-9 * np.linalg.norm(K) * np.linalg.norm(v)
    # the same count from modal() at zero speed
    assert gj.modal(kahraman(8), n_modes=3).rigid_body_modes == 3


def test_gyroscopic_totals():
    """Σ_j Ω_j (ρJL + Ip) from rigid tilts, with Ω2 = −Ω1·Z1/Z2 on the 20/40 pair."""
    system = _two_disks("base", speed=1000.0)
    G = np.asarray(gj.assemble(system).gyroscopic)
    for j, (spin, polar) in enumerate(((1000.0, 0.001), (-500.0, 0.013))):
        tx, ty = _rigid(system, j, "tx"), _rigid(system, j, "ty")
        J = math.pi * 0.03**4 / 32
        np.testing.assert_allclose(tx @ G @ ty, spin * (1000.0 * J * 0.02 + polar), rtol=1e-12)


@pytest.mark.parametrize("make, rpm", [(lambda a: kahraman(8, mounting_angle=a), 0.0),
                                       (lambda a: kubo(-0.21, mounting_angle=a), 3000.0)])
def test_frequencies_independent_of_mounting_angle(make, rpm):
    """Isotropic bearings: turning the gear pair about the axes changes nothing."""
    freqs = jax.jit(gj.natural_frequencies)
    base = None
    for alpha in (0.0, 1.0, 3.0):
        system = eqx.tree_at(lambda s: s.speed, make(alpha), jnp.asarray(rpm * math.pi / 30))
        f = np.asarray(freqs(system))
        n_rigid = int(np.sum(f < 1e-3 * f.max()))
        if base is None:
            base = f[n_rigid:]
            assert n_rigid in (1, 3)
        else:
            np.testing.assert_allclose(f[n_rigid:], base, rtol=1e-8)


def _two_disks(lever, speed=0.0):
    """Two gears (20/40 teeth, m = 4 mm) on short, stiff, light shafts on stiff bearings.

    The shafts (E = 2e13 Pa, ρ = 1000 kg/m³) turn almost rigidly, so only the mesh
    (kg = 1e8 N/m) twists the train.
    """
    shafts = tuple(gj.Shaft(lengths=[0.01, 0.01], outer_diameters=[0.03] * 2,
                            inner_diameters=[0.0, 0.0], elements=(1, 1), youngs_modulus=2e13,
                            poisson_ratio=0.3, density=1000.0, name=nm)
                   for nm in ("driving shaft", "driven shaft"))
    disks = (gj.Disk(mass=1.0, transverse_inertia=0.0005, polar_inertia=0.001, shaft=0, node=1),
             gj.Disk(mass=4.0, transverse_inertia=0.007, polar_inertia=0.013, shaft=1, node=1))
    kb = [1e12, 1e12, 0.0, 0.0, 0.0, 0.0]
    bearings = tuple(gj.Bearing(stiffness=kb, shaft=j, node=k) for j in (0, 1) for k in (0, 2))
    pair = gj.GearPair(teeth=[20, 40], module=0.004, pressure_angle=math.radians(20),
                       helix_angle=0.0, face_width=0.02, driving=0, driven=1, mesh_stiffness=1e8,
                       lever_radius=lever)
    return gj.System(shafts=shafts, disks=disks, bearings=bearings, pairs=(pair,), speed=speed)


@pytest.mark.parametrize("lever", ["base", "pitch"])
def test_torsional_mesh_frequency(lever):
    """ω² = kg (r1²/Ip1 + r2²/Ip2), r the lever radius, Ip gear plus (rigid) shaft."""
    system = _two_disks(lever)
    m = gj.assemble(system)
    lam = sl.eigh(np.asarray(m.total_stiffness()), np.asarray(m.mass), eigvals_only=True)
    assert np.sum(lam < 1e-10 * lam.max()) == 3
    g = gj.pair_geometry(system.pairs[0], 1)
    r = np.asarray(g.base_radii if lever == "base" else g.pitch_radii)
    shaft_polar = 1000.0 * math.pi * 0.03**4 / 32 * 0.02
    ip = np.array([0.001, 0.013]) + shaft_polar
    omega = math.sqrt(1e8 * (r[0] ** 2 / ip[0] + r[1] ** 2 / ip[1]))
    np.testing.assert_allclose(math.sqrt(lam[3]), omega, rtol=5e-3)
    # In fact closer: what is left (−1.7e-4) is the gears' give along the line of action,
    # through the stub shafts' shear stiffness κGA/L ≈ 5e11 N/m and the bearings.
    np.testing.assert_allclose(math.sqrt(lam[3]), omega, rtol=3e-4)
