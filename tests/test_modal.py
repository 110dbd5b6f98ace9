"""Modal analysis (gearjax._modal, SPEC §10) against scipy's state-space eigenproblem."""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sl
from systems import jeffcott, kahraman

import gearjax as gj


def _state_space(system, rpm):
    """Eigenvalues and eigenvectors of [[0, I], [−M⁻¹K, −M⁻¹G]], independently of gearjax's
    modal stages: positive imaginary parts only, ascending."""
    system = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(rpm * math.pi / 30))
    m = gj.assemble(system)
    M, K, G = (np.asarray(x) for x in (m.mass, m.total_stiffness(), m.gyroscopic))
    q = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((q, q)), np.eye(q)], [-Minv @ K, -Minv @ G]])
    w, v = sl.eig(A)
    keep = w.imag > 1.0  # drops the rigid-body (zero) eigenvalues
    w, v = w[keep], v[:q, keep]
    order = np.argsort(w.imag)
    return w[order], v[:, order]


def _orbit_sense(system, shapes, node):
    """+1 for a counter-clockwise orbit about +Z of the amplitude (x, y) e^{iωt}, −1 clockwise."""
    i = system.dof(0, node)
    x, y = shapes[i], shapes[i + 1]
    return -np.sign(np.imag(np.conj(x) * y))


@pytest.mark.parametrize("rotation", [1, -1])
def test_gyroscopic_splitting_and_whirl(rotation):
    system = jeffcott(rotation)
    rest = gj.modal(system, rpm=0.0, n_modes=6)
    spin = gj.modal(system, rpm=10000.0, n_modes=6)
    # At rest the bending modes are degenerate pairs (isotropic bearings).
    np.testing.assert_allclose(rest.frequencies_hz[0], rest.frequencies_hz[1], rtol=1e-9)
    assert rest.whirl[:2] == ("", "")
    # At speed the pair splits: backward whirl falls, forward rises.
    f0 = rest.frequencies_hz[0]
    low, high = spin.frequencies_hz[:2]
    assert low < f0 * 0.97 and high > f0 * 1.03
    assert spin.whirl[:4] == ("backward", "forward", "backward", "forward")

    w, v = _state_space(system, 10000.0)
    np.testing.assert_allclose(spin.frequencies_hz, w.imag[:6] / (2 * np.pi), rtol=1e-6)
    assert np.abs(w.real).max() < 1e-6 * np.abs(w.imag).max()  # undamped: purely imaginary
    # the whirl labels against the orbit sense of scipy's eigenvectors at the disk
    for k in range(4):
        sense = _orbit_sense(system, v[:, k], node=4) * rotation
        assert spin.whirl[k] == ("forward" if sense > 0 else "backward")


def test_state_space_agreement_over_speed():
    system = jeffcott()
    for rpm in (3000.0, 30000.0):
        r = gj.modal(system, rpm=rpm, n_modes=10)
        w, _ = _state_space(system, rpm)
        np.testing.assert_allclose(r.frequencies_hz, w.imag[:10] / (2 * np.pi), rtol=1e-6)
    # without free axial and torsional motion, no mode is rigid
    fixed = jeffcott(fixed_axial_torsion=True)
    r = gj.modal(fixed, rpm=3000.0, n_modes=10)
    assert r.rigid_body_modes == 0
    w, _ = _state_space(fixed, 3000.0)
    np.testing.assert_allclose(r.frequencies_hz, w.imag[:10] / (2 * np.pi), rtol=1e-6)


def test_rigid_body_modes_reported_apart():
    system = jeffcott()
    r = gj.modal(system, rpm=5000.0)
    assert r.rigid_body_modes == 2
    assert r.frequencies_hz[0] > 30.0
    assert len(r.frequencies_hz) == system.n_dof - 2
    # The rigid shapes span axial translation and rotation about the axis.
    shapes = r.rigid_body_shapes
    assert shapes.shape == (system.n_dof, 2)
    n = system.n_dof // 6
    axial, torsion = np.zeros(system.n_dof), np.zeros(system.n_dof)
    axial[2::6], torsion[5::6] = 1.0, 1.0
    for target in (axial, torsion):
        coef, *_ = np.linalg.lstsq(shapes, target, rcond=None)
        np.testing.assert_allclose(shapes @ coef, target, atol=1e-10 * n)


def test_mode_shapes_solve_the_eigenproblem_at_rest():
    system = kahraman(8)
    r = gj.modal(system, n_modes=13)
    m = gj.assemble(system)
    M, K = np.asarray(m.mass), np.asarray(m.total_stiffness())
    assert np.abs(r.mode_shapes.imag).max() < 1e-12
    for f, phi in zip(r.frequencies_hz, r.mode_shapes.T):
        phi = phi.real
        residual = (K - (2 * np.pi * f) ** 2 * M) @ phi
        assert np.linalg.norm(residual) < 1e-8 * np.linalg.norm(K @ phi)
    # mass-orthogonal, including within the degenerate pairs
    Phi = r.mode_shapes.real
    gram = Phi.T @ M @ Phi
    off = gram - np.diag(np.diag(gram))
    assert np.abs(off).max() < 1e-9 * np.abs(np.diag(gram)).max()
    lam = sl.eigh(K, M, eigvals_only=True)
    np.testing.assert_allclose(r.frequencies_hz, np.sqrt(lam[3:16]) / (2 * np.pi), rtol=1e-9)
