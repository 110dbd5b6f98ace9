"""The stored-step adjoint (gearjax._integrate) against diffrax: its Runge–Kutta step
against diffrax's own ``Tsit5.step``, and its gradients against diffrax's
``RecursiveCheckpointAdjoint`` (an independent reverse pass through the same solve),
with every state kept and with recomputed segments, and through the output times."""

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax as gj
import gearjax._integrate as integration
from gearjax._dynamics import reduce
from gearjax._simulate import _time_grid
from gearjax._study import study

NAMES = ("gear.driving.eccentricity_um", "damping.ratio", "shaft.*.segment[0].outer_diameter_mm")
OPTIONS = dict(cutoff_hz=1500.0, rtol=1e-6, atol=1e-12, method="time")
RPM = 1000.0


@pytest.fixture(scope="module")
def case():
    """kahraman1992 under load with a runout at 1000 rpm (the spur case: the shortest
    compile), with its reduced model and output times."""
    loaded = gj.apply_overrides(gj.load_model("kahraman1992"),
                                {"system.torque_nm": 100.0, "gear.driving.eccentricity_um": 20.0})
    s = study(loaded, NAMES, [RPM], **OPTIONS)
    system = eqx.tree_at(lambda q: q.speed, s.system, jnp.asarray(RPM * np.pi / 30))
    reduced = reduce(system, s.run.n_rigid, s.run.n_keep)
    return s, reduced, _time_grid(system, reduced, s.settings, s.run)[1]


def test_rk_step_is_diffrax_tsit5_step(case):
    """Unrolled and as a loop over stages, the step is diffrax's: the same y1 and stages."""
    s, reduced, ts = case
    solver = diffrax.Tsit5()
    term = diffrax.ODETerm(lambda t, y, r: integration.vector_field(t, y, r, "full"))
    y0 = jax.random.normal(jax.random.PRNGKey(0), (2 * reduced.frequencies.shape[0],)) * 1e-6
    t0, t1 = 0.05, 0.05 + 2e-5
    y1, _, dense, _, _ = solver.step(term, t0, t1, y0, reduced, solver.init(term, t0, t1, y0, reduced), True)
    for unroll in (True, False):
        mine, info = integration.rk_step(solver, term.vector_field, t0, t1, y0, reduced, unroll=unroll)
        scale = np.max(np.abs(np.asarray(dense["k"])))
        np.testing.assert_allclose(mine, y1, rtol=0, atol=1e-13 * np.max(np.abs(np.asarray(y1))))
        np.testing.assert_allclose(info["k"], dense["k"], rtol=0, atol=1e-11 * scale)
        short, none = integration.rk_step(solver, term.vector_field, t0, t1, y0, reduced, dense=False,
                                          unroll=unroll)
        assert none is None
        np.testing.assert_allclose(short, mine, rtol=1e-14, atol=0)


def _gradient(s, adjoint):
    subject = dataclasses.replace(s, settings=dataclasses.replace(s.settings, adjoint=adjoint))
    value_grad = jax.jit(jax.value_and_grad(subject, has_aux=True))
    (value, status), grad = value_grad(jnp.asarray(s.nominal()))
    assert int(status) == 0
    return float(value), np.asarray(grad)


def test_stored_adjoint_equals_diffrax_recursive_checkpoints(case, monkeypatch):
    """The same discrete gradient two ways, to round-off; and again when only every
    third state is kept (``STORED`` below the step count), the rest recomputed."""
    s, reduced, ts = case
    value, stored = _gradient(s, "stored")
    reference_value, reference = _gradient(s, "recursive")
    assert value == reference_value
    assert np.all(reference != 0)
    round_off = 1e-10 * np.max(np.abs(reference))
    np.testing.assert_allclose(stored, reference, rtol=1e-9, atol=round_off)
    steps = int(integration.integrate(reduced, ts, s.settings, s.run.max_steps)[2])
    monkeypatch.setattr(integration, "STORED", steps // 3)
    _, strided = _gradient(s, "stored")
    np.testing.assert_allclose(strided, reference, rtol=1e-9, atol=round_off)


def test_output_time_cotangents_equal_diffrax(case):
    """d/dτ of outputs taken at ts + τ (the times move with the speed): the dense
    interpolation's time derivative, as diffrax's adjoint gives it to the tolerance (the
    last step ends at ts[-1]: diffrax differentiates that step's length, the stored
    adjoint keeps its steps fixed, an O(rtol) difference)."""
    s, reduced, ts = case
    weights = jnp.cos(jnp.arange(ts.shape[0] * reduced.frequencies.shape[0] * 2) * 0.1)

    def response(shift, adjoint):
        settings = dataclasses.replace(s.settings, adjoint=adjoint)
        ys = integration.integrate(reduced, ts + shift, settings, s.run.max_steps)[0]
        return jnp.sum(weights * ys.ravel())

    grads = [float(jax.jit(jax.grad(response), static_argnums=1)(0.0, a)) for a in ("stored", "recursive")]
    assert grads[1] != 0
    assert grads[0] == pytest.approx(grads[1], rel=10 * OPTIONS["rtol"])
