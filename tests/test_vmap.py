"""jit and vmap (STYLE: "write every function for one sample; batching is jax.vmap
outside"): compiled and batched results equal the one-at-a-time eager ones."""

import math

import jax
import jax.numpy as jnp
import numpy as np
from systems import kahraman

import gearjax as gj

N_RIGID = 3
DESIGNS = [(1e8, 0.037), (2e8, 0.035), (5e7, 0.040), (1.5e8, 0.037)]


def _designs():
    return [kahraman(8, mesh_stiffness=k, driving_diameter=d) for k, d in DESIGNS]


def _compare(a, b):
    a, b = np.asarray(a), np.asarray(b)
    np.testing.assert_allclose(a[..., N_RIGID:], b[..., N_RIGID:], rtol=1e-10)
    # the rigid-body frequencies are round-off (a small fraction of a Hz)
    assert np.abs(a[..., :N_RIGID]).max() < 1.0 and np.abs(b[..., :N_RIGID]).max() < 1.0


def test_jit_equals_eager():
    system = kahraman(8, speed=5000 * math.pi / 30)
    _compare(jax.jit(gj.natural_frequencies)(system), gj.natural_frequencies(system))


def test_vmap_over_designs():
    systems = _designs()
    batch = jax.tree.map(lambda *x: jnp.stack(x), *systems)
    batched = jax.jit(jax.vmap(gj.natural_frequencies))(batch)
    assert batched.shape == (len(DESIGNS), systems[0].n_dof)
    single = jax.jit(gj.natural_frequencies)
    one_at_a_time = np.stack([np.asarray(single(s)) for s in systems])
    _compare(batched, one_at_a_time)
    # the designs do differ: a stiffer mesh raises the first (coupled) mode
    f1 = np.asarray(batched)[:, N_RIGID]
    assert f1[3] > f1[0] and abs(f1[1] / f1[0] - 1) > 1e-3


def test_campbell_equals_modal():
    system = kahraman(8)
    rpm = np.array([0.0, 6000.0, 20000.0])
    c = gj.campbell(system, rpm, n_modes=13)
    assert c.rigid_body_modes == N_RIGID
    assert c.frequencies_hz.shape == (3, 13)
    for i, speed in enumerate(rpm):
        r = gj.modal(system, rpm=float(speed), n_modes=13)
        np.testing.assert_allclose(c.frequencies_hz[i], r.frequencies_hz, rtol=1e-9)
    # 28 teeth on the input shaft: fm = 28·rpm/60
    np.testing.assert_allclose(c.mesh_frequency_per_rpm, 28 / 60, rtol=1e-15)
