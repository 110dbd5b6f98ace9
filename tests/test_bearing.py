"""Cross-coupled bearings (kxy ≠ kyx, cxy ≠ cyx; docs/theory.md §3): assembly, the
non-symmetric modal solve against closed forms, and the reduced dynamics against a direct
frequency-response solve of the full non-symmetric model."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax as gj
from gearjax._dynamics import (
    _static_coefficients,
    acceleration,
    modal_damping,
    mode_count,
    reduce,
    static_load,
)
from gearjax._mesh import local_frame
from gearjax._profiles import HarmonicProfile
from gearjax._simulate import simulate
from gearjax._validation import ModelError

MASS, K = 100.0, 1e7
STUB = dict(length=0.01, diameter=0.01, density=7800.0)
# the rotor's lateral mass: the disk and the stub shaft, which moves rigidly with it
M_EFF = MASS + STUB["density"] * np.pi / 4 * STUB["diameter"] ** 2 * STUB["length"]


def rigid_disk(kxx=K, kyy=K, cross_k=(0.0, 0.0), cxx=0.0, cyy=0.0, cross_c=(0.0, 0.0), split=1):
    """A 100 kg disk at the bearing node of a 10 mm stub shaft: its x, y motion is the 2-DOF
    m ẍ + C ẋ + K x = 0 (every other mode is far above: axial, tilt and torsion at 1e9, the
    stub's bending at tens of kHz). ``split`` bearings share the coefficients at that node."""
    shaft = gj.Shaft(lengths=[STUB["length"]], outer_diameters=[STUB["diameter"]],
                     inner_diameters=[0.0], elements=(1,), youngs_modulus=2.1e11,
                     poisson_ratio=0.3, density=STUB["density"], name="stub")
    disk = gj.Disk(mass=MASS, transverse_inertia=1.0, polar_inertia=2.0, shaft=0, node=0)
    bearings = tuple(
        gj.Bearing(stiffness=np.array([kxx, kyy, 1e9, 1e9, 1e9, 1e9]) / split,
                   damping=np.array([cxx, cyy, 0.0, 0.0, 0.0, 0.0]) / split,
                   cross_stiffness=np.asarray(cross_k) / split,
                   cross_damping=np.asarray(cross_c) / split, shaft=0, node=0, name=f"b{i}")
        for i in range(split))
    return gj.System(shafts=(shaft,), disks=(disk,), bearings=bearings, pairs=())


def two_dof_eigenvalues(kxx, kyy, cross_k, cxx, cyy, cross_c):
    """Roots of det(s² m I + s C + K) = 0 with Im s > 0, from the 4×4 state matrix."""
    stiffness = np.array([[kxx, cross_k[0]], [cross_k[1], kyy]])
    damping = np.array([[cxx, cross_c[0]], [cross_c[1], cyy]])
    state = np.block([[np.zeros((2, 2)), np.eye(2)], [-stiffness / M_EFF, -damping / M_EFF]])
    s = np.linalg.eigvals(state)
    s = s[s.imag > 0]
    return s[np.argsort(s.imag)]


def test_assembly_adds_cross_terms_at_x_y_unsymmetrised():
    plain = gj.assemble(rigid_disk())
    crossed = gj.assemble(rigid_disk(cross_k=(2e6, -3e6), cross_c=(50.0, -80.0)))
    dk = np.asarray(crossed.stiffness - plain.stiffness)
    dc = np.asarray(crossed.bearing_damping - plain.bearing_damping)
    expected_k, expected_c = np.zeros_like(dk), np.zeros_like(dc)
    expected_k[0, 1], expected_k[1, 0] = 2e6, -3e6  # f = −[[kxx, kxy], [kyx, kyy]]·(x, y)
    expected_c[0, 1], expected_c[1, 0] = 50.0, -80.0
    np.testing.assert_array_equal(dk, expected_k)
    np.testing.assert_array_equal(dc, expected_c)


@pytest.mark.parametrize("split", [1, 2])
def test_rigid_disk_damped_modes_match_the_two_dof_closed_form(split):
    """Anisotropic, cross-coupled stiffness and damping: ω_d = Im s and ζ = −Re s/|s| of the
    two lateral modes agree with the closed form to 1e-6 (two half bearings: the same)."""
    coefficients = dict(kxx=K, kyy=1.3 * K, cross_k=(2e6, -3e6), cxx=200.0, cyy=300.0,
                        cross_c=(50.0, -80.0))
    result = gj.modal(rigid_disk(split=split, **coefficients), n_modes=2)
    s = two_dof_eigenvalues(**coefficients)
    assert result.rigid_body_modes == 0
    assert result.labels == ("1st lateral, stub",) * 2
    np.testing.assert_allclose(result.frequencies_hz, s.imag / (2 * np.pi), rtol=1e-6)
    np.testing.assert_allclose(result.damping_ratios, -s.real / np.abs(s), rtol=1e-6)
    np.testing.assert_allclose(result.eigenvalues, s, rtol=1e-6)


@pytest.mark.parametrize("q", [4e4, 1e6])
def test_skew_cross_coupling_destabilises_the_forward_mode(q):
    """Isotropic k, c and kxy = −kyx = q: with z = x + iy, m z̈ + c ż + (k − iq) z = 0, so
    s = (−c ± √(c² − 4m(k − iq)))/(2m); the forward root grows when q > c·ω (ω = √(k/m))."""
    c = 1e3
    result = gj.modal(rigid_disk(cross_k=(q, -q), cxx=c, cyy=c), n_modes=2)
    root = np.sqrt(c**2 - 4 * M_EFF * (K - 1j * q))
    roots = (-c + np.array([root, -root])) / (2 * M_EFF)
    forward = roots[np.argmax(roots.imag)]  # z ∝ e^{st}, Im s > 0: counter-clockwise about +Z
    backward = np.conj(roots[np.argmin(roots.imag)])  # the same mode as a real motion, Im s > 0
    i = result.whirl.index("forward")
    assert result.whirl[1 - i] == "backward"
    assert result.eigenvalues[i] == pytest.approx(forward, rel=1e-6)
    assert result.eigenvalues[1 - i] == pytest.approx(backward, rel=1e-6)
    unstable = q > c * np.sqrt(K / M_EFF)
    assert (forward.real > 0) == unstable
    assert (result.damping_ratios[i] < 0) == unstable
    assert result.damping_ratios[1 - i] > 0


def test_symmetric_cross_terms_are_kept_and_a_skew_pair_is_not_symmetrised():
    """kxy = kyx: a symmetric K, solved as before (undamped, ``damping_ratios`` None), with
    ω² the eigenvalues of K/m. kxy ≠ kyx: ω² = (kxx + kyy)/2 ± √(((kxx − kyy)/2)² + kxy·kyx)
    over m, not the symmetrised pair's ((kxy + kyx)/2)² under the root."""
    kxx, kyy = K, 1.5 * K

    def closed(product):
        mean, half = (kxx + kyy) / 2, (kxx - kyy) / 2
        return np.sqrt((mean + np.array([-1.0, 1.0]) * np.sqrt(half**2 + product)) / M_EFF) / (
            2 * np.pi)

    symmetric = gj.modal(rigid_disk(kxx, kyy, cross_k=(2e6, 2e6)), n_modes=2)
    assert symmetric.damping_ratios is None
    np.testing.assert_allclose(symmetric.frequencies_hz, closed(2e6 * 2e6), rtol=1e-6)

    a, b = 4e6, 1e6
    skew = gj.modal(rigid_disk(kxx, kyy, cross_k=(a, b)), n_modes=2)
    symmetrised = gj.modal(rigid_disk(kxx, kyy, cross_k=((a + b) / 2,) * 2), n_modes=2)
    np.testing.assert_allclose(skew.frequencies_hz, closed(a * b), rtol=1e-6)
    np.testing.assert_allclose(symmetrised.frequencies_hz, closed(((a + b) / 2) ** 2), rtol=1e-6)
    np.testing.assert_allclose(skew.frequencies_hz - symmetrised.frequencies_hz,
                               closed(a * b) - closed(((a + b) / 2) ** 2), rtol=1e-4)
    assert np.all(np.abs(skew.frequencies_hz / symmetrised.frequencies_hz - 1) > 5e-3)
    np.testing.assert_allclose(skew.damping_ratios, 0.0, atol=1e-12)


def test_natural_frequencies_and_campbell_follow_the_cross_terms():
    """Concrete values take the non-symmetric solve; traced ones are refused, not symmetrised."""
    coefficients = dict(kxx=K, kyy=1.3 * K, cross_k=(2e6, -3e6), cxx=200.0, cyy=300.0)
    system = rigid_disk(**coefficients)
    s = two_dof_eigenvalues(cross_c=(0.0, 0.0), **coefficients)
    np.testing.assert_allclose(np.asarray(gj.natural_frequencies(system))[:2],
                               s.imag / (2 * np.pi), rtol=1e-6)
    campbell = gj.campbell(system, [0.0, 3000.0], n_modes=2)
    np.testing.assert_allclose(campbell.frequencies_hz, np.tile(s.imag / (2 * np.pi), (2, 1)),
                               rtol=1e-6)  # the disk sits at the node: no gyroscopic coupling
    np.testing.assert_allclose(campbell.damping_ratios[0], -s.real / np.abs(s), rtol=1e-6)
    with pytest.raises(Exception, match="kxy != kyx"):
        jax.block_until_ready(jax.jit(gj.natural_frequencies)(system))
    plain = rigid_disk(**{**coefficients, "cross_k": (2e6, 2e6)})
    np.testing.assert_allclose(np.asarray(jax.jit(gj.natural_frequencies)(plain)),
                               np.asarray(gj.natural_frequencies(plain)), rtol=1e-8)


STEEL = dict(youngs_modulus=206e9, poisson_ratio=0.3, density=7850.0)


def pair_on_cross_coupled_bearings(q, cq, ef=0.0, torque=0.0, c=2e4):
    """Two shafts, a spur pair at mid-span, bearings at the ends with kxy = q, kyx = −q/2,
    cxy = cq, cyx = −cq; mesh damper (no Rayleigh part); a transmission-error harmonic ef."""
    shafts = tuple(gj.Shaft(lengths=[0.1, 0.1], outer_diameters=[0.04] * 2,
                            inner_diameters=[0.0, 0.0], elements=(2, 2), name=n, **STEEL)
                   for n in ("driving shaft", "driven shaft"))
    disks = tuple(gj.Disk(mass=2.0, transverse_inertia=3e-3, polar_inertia=6e-3, shaft=j, node=2,
                          name=n) for j, n in enumerate(("driving gear", "driven gear")))
    bearings = tuple(gj.Bearing(stiffness=[1e8, 1e8, 0, 0, 0, 0], damping=[c, c, 0, 0, 0, 0],
                                cross_stiffness=[q, -0.5 * q], cross_damping=[cq, -cq],
                                shaft=j, node=k) for j in (0, 1) for k in (0, 4))
    pair = gj.GearPair(teeth=[30, 30], module=0.003, pressure_angle=np.radians(20),
                       helix_angle=0.0, face_width=0.02, driving=0, driven=1, mesh_stiffness=2e8,
                       profile_errors=(HarmonicProfile(amplitude=ef, form="transmission"),
                                       HarmonicProfile()))
    return gj.System(shafts=shafts, disks=disks, bearings=bearings, pairs=(pair,),
                     speed=2400 * np.pi / 30, torque=torque,
                     damping=gj.Damping(mesh_ratio=0.08, model="mesh"))


_reduce = jax.jit(reduce, static_argnums=(1, 2, 3))
_acceleration = jax.jit(acceleration, static_argnums=4)


def test_reduction_carries_the_skew_stiffness_and_is_unchanged_without_it():
    """u_s solves the full K̄ u_s = F0 (skew part included) in all flexible modes; without
    cross terms the static part is Λ⁻¹Φᵀ F0 bit for bit and the skew term of the modal
    equations adds exactly nothing; a small cross coupling changes u_s a little."""
    system = pair_on_cross_coupled_bearings(5e7, 0.0, torque=100.0)
    n_rigid, n_keep = mode_count(system, 2000.0)
    reduced = _reduce(system, n_rigid, n_keep, False)
    K = np.asarray(gj.assemble(system).total_stiffness())
    u = np.linalg.lstsq(K, np.asarray(static_load(system)), rcond=1e-12)[0]
    static = np.asarray(reduced.static)
    lateral = np.arange(system.n_dof).reshape(-1, 6)[:, :2].ravel()
    assert np.max(np.abs(static[lateral] - u[lateral])) < 1e-8 * np.max(np.abs(u[lateral]))

    flexible, omega = jnp.eye(6)[:, 1:], jnp.arange(1.0, 6.0)
    load, dofs = jnp.linspace(1.0, 2.0, 6), np.array([[0, 1], [3, 4]])
    np.testing.assert_array_equal(
        _static_coefficients(flexible, omega, load, dofs, jnp.zeros((4, 4))),
        (flexible.T @ load) / omega**2)

    plain = _reduce(pair_on_cross_coupled_bearings(0.0, 0.0, torque=100.0), n_rigid, n_keep, False)
    assert not np.any(np.asarray(plain.cross_skew))
    n = plain.frequencies.shape[0]
    eta, deta = jnp.linspace(-1e-6, 1e-6, n), jnp.linspace(1e-4, -1e-4, n)
    without = eqx.tree_at(lambda r: r.cross_rows, plain, jnp.zeros_like(plain.cross_rows))
    np.testing.assert_array_equal(np.asarray(_acceleration(plain, 1e-3, eta, deta, "full")),
                                  np.asarray(_acceleration(without, 1e-3, eta, deta, "full")))
    small = _reduce(pair_on_cross_coupled_bearings(1e3, 0.1, torque=100.0), n_rigid, n_keep, False)
    change = np.max(np.abs(np.asarray(small.static - plain.static))) / np.max(np.abs(plain.static))
    assert 0 < change < 1e-4


def test_forced_response_carries_the_cross_coupled_bearings():
    """A transmission-error harmonic at the mesh frequency: the simulated gear-centre and DTE
    RMS equal |H⁻¹ V0 kg A|/√2, H = K − ω²M + iω(C + G) of the full non-symmetric model,
    within 2 %; the symmetrised K predicts an off-line-of-action motion half as large."""
    amplitude = 5e-6
    system = pair_on_cross_coupled_bearings(5e7, 3e3, ef=amplitude)
    response = simulate(system, periods=2, cutoff_hz=8000.0)
    mats = gj.assemble(system)
    M, K = np.asarray(mats.mass), np.asarray(mats.total_stiffness())
    v0, kg = np.asarray(mats.mesh_vectors[0]), float(mats.mean_mesh_stiffness[0])
    rb = np.asarray(gj.pair_geometry(system.pairs[0], 1).base_radii)
    c_mesh = 2 * 0.08 * np.sqrt(kg / (rb[0] ** 2 / 6e-3 + rb[1] ** 2 / 6e-3))
    C = np.asarray(mats.gyroscopic + mats.bearing_damping) + c_mesh * np.outer(v0, v0)
    w = 30 * 2400 * np.pi / 30
    geometry = gj.pair_geometry(system.pairs[0], 1)
    frame = np.asarray(local_frame(geometry.plane_of_action_angle, 1))

    def predicted(stiffness):
        x = np.linalg.lstsq(stiffness - w**2 * M + 1j * w * C, v0 * kg * amplitude, rcond=None)[0]
        rows = [system.dof(d.shaft, d.node) + np.arange(3) for d in system.disks]
        centres = np.array([np.abs(frame[:2] @ x[i]) for i in rows]) / np.sqrt(2)
        return centres, abs(v0 @ x) / np.sqrt(2)

    def rms(x):
        x = np.asarray(x)
        return np.sqrt(np.mean((x - x.mean()) ** 2))

    centres, dte = predicted(K)
    assert rms(response.dte) == pytest.approx(dte, rel=2e-2)
    for g in (0, 1):
        assert rms(response.loa[:, g]) == pytest.approx(centres[g, 0], rel=2e-2)
        assert rms(response.oloa[:, g]) == pytest.approx(centres[g, 1], rel=2e-2)
    symmetrised, _ = predicted(0.5 * (K + K.T))
    assert np.all(symmetrised[:, 1] < 0.6 * centres[:, 1])


def test_a_mode_destabilised_by_cross_coupling_is_refused_before_integrating():
    """Light bearing damping and a strong skew stiffness: the reduced equations' damped modes
    include one with ζ < 0, and simulate refuses the design instead of integrating it."""
    system = pair_on_cross_coupled_bearings(5e7, 0.0, ef=1e-6, c=2e2)
    n_rigid, n_keep = mode_count(system, 2000.0)
    _, zeta, reach, _ = modal_damping(system, n_rigid, n_keep)
    assert np.any((zeta < 0) & (reach > 1e-12))
    with pytest.raises(ModelError, match="grows"):
        simulate(system, periods=1)

