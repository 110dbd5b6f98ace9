"""Differentiability (STYLE: "jax.grad with respect to [a System] works without special
code"): gradients of a natural frequency against central finite differences."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from systems import kahraman

import gearjax as gj

BASE = kahraman(8)
FIRST_FLEXIBLE = 3  # after the two axial and one torsional rigid-body modes


def _first_flexible(mesh_stiffness, driving_diameters, driven_inner, rpm):
    system = eqx.tree_at(
        lambda s: (s.pairs[0].mesh_stiffness, s.shafts[0].outer_diameters,
                   s.shafts[1].inner_diameters, s.speed),
        BASE, (mesh_stiffness, driving_diameters, driven_inner, rpm * math.pi / 30))
    return gj.natural_frequencies(system)[FIRST_FLEXIBLE]


_value = jax.jit(_first_flexible)
_grad = jax.jit(jax.grad(_first_flexible, argnums=(0, 1, 2)))


@pytest.mark.parametrize("rpm", [0.0, 10000.0])
def test_gradient_vs_finite_differences(rpm):
    kg = jnp.asarray(1e8)
    do = jnp.asarray([0.037, 0.037])
    di = jnp.asarray([0.010, 0.010])
    d_kg, d_do, d_di = _grad(kg, do, di, rpm)
    assert np.all(np.isfinite(np.asarray(d_do))) and np.isfinite(float(d_kg))
    h = 1e-4  # relative step
    fd_kg = (_value(kg * (1 + h), do, di, rpm) - _value(kg * (1 - h), do, di, rpm)) / (2 * h * kg)
    np.testing.assert_allclose(d_kg, fd_kg, rtol=1e-5)
    for i in range(2):
        up, down = do.at[i].mul(1 + h), do.at[i].mul(1 - h)
        fd = (_value(kg, up, di, rpm) - _value(kg, down, di, rpm)) / (2 * h * do[i])
        np.testing.assert_allclose(d_do[i], fd, rtol=1e-5)
        # The first mode hardly feels the driven shaft's bore (−4.9 Hz/m): a step of
        # 1e-4·di moves it by 1e-8 relative, the eigensolver's round-off. A larger step
        # with Richardson extrapolation (error O(h⁴)) resolves it to a few 1e-5.
        def central(step, i=i):
            up, down = di.at[i].mul(1 + step), di.at[i].mul(1 - step)
            return (_value(kg, do, up, rpm) - _value(kg, do, down, rpm)) / (2 * step * di[i])
        richardson = (4 * central(2e-3) - central(4e-3)) / 3
        np.testing.assert_allclose(d_di[i], richardson, rtol=1e-4)
    # the coupled mode stiffens with the mesh and with a thicker driving shaft
    assert float(d_kg) > 0 and np.all(np.asarray(d_do) > 0)
