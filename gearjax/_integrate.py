"""Time integration of Eq. 22 (diffrax) and its derivative in reverse mode.

``integrate`` runs one diffrax solve with the solver and PID controller of ``Settings``
and returns the state at the output times. How ``jax.grad`` goes through it is
``Settings.adjoint``:

- "stored" (the default; ``gearjax._adjoint``): a discrete adjoint over the accepted steps. The forward pass
  is the same diffrax solve, which also keeps the state at each accepted step. The
  backward pass walks those steps in reverse and takes each step's vector-Jacobian
  product once, through that step rebuilt by ``rk_step``; an output's cotangent enters
  through the vjp of the solver's dense interpolation, in the step that holds it. The
  step sizes are frozen, as in diffrax's own adjoint, so the gradients are the same to
  round-off (``tests/test_integrate.py``). On yu2017 it costs about 4 forward solves
  where "recursive" costs 5–7 (``benchmarks/gradients.py``): no step-size controller and
  no rejected steps on the way back, unrolled Runge–Kutta stages for the sequential
  recursion, and the parameters' share, taken ``CHUNK`` steps at a time under ``vmap``.
  Memory: at most ``STORED`` states of 2n floats, plus the times of all steps
  (``max_steps`` floats). A run with more accepted steps keeps every s-th state
  (s = ⌈accepted/STORED⌉) and recomputes the s − 1 in between on the way back. While it
  runs, the forward pass holds diffrax's buffer of every step (``max_steps`` states).
- "recursive": diffrax's ``RecursiveCheckpointAdjoint``, reverse mode through diffrax's
  own loop, replayed from up to ``STORED`` checkpoints.
- "forward": diffrax's ``ForwardMode``, for ``jax.jvp``/``jacfwd`` only (the stored
  adjoint, a ``custom_vjp``, has no forward mode).
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from ._dynamics import acceleration

SOLVERS = {"tsit5": diffrax.Tsit5, "kvaerno5": diffrax.Kvaerno5}
"""The classes of the names ``Settings.solver`` takes (``_simulate.SOLVERS``)."""
STORED = 20_000  # yu2017 at 420 rpm takes 10 400 accepted steps (12 000 with rejections)
CHUNK = 128  # steps per vmapped batch of parameter cotangents


def vector_field(t, y, reduced, coupling: str):
    """Eq. 22 in first order: y = (ω η, η̇) in the retained modes → ẏ."""
    omega = reduced.frequencies
    n = omega.shape[0]
    eta, deta = y[:n] / omega, y[n:]
    return jnp.concatenate([omega * deta, acceleration(reduced, t, eta, deta, coupling)])


def _term(coupling: str):
    return diffrax.ODETerm(lambda t, y, reduced: vector_field(t, y, reduced, coupling))


def _diffeqsolve(reduced, ts, settings, max_steps: int, saveat,
                 adjoint=diffrax.RecursiveCheckpointAdjoint(), y0=None, t1=None):  # noqa: B008 (immutable)
    if y0 is None:
        y0 = jnp.zeros(2 * reduced.frequencies.shape[0])  # at rest in the static deflection
    return diffrax.diffeqsolve(
        _term(settings.coupling), SOLVERS[settings.solver](), t0=0.0,
        t1=ts[-1] if t1 is None else t1, dt0=None,
        y0=y0, args=reduced, saveat=saveat, max_steps=max_steps, throw=False, adjoint=adjoint,
        stepsize_controller=diffrax.PIDController(rtol=settings.rtol, atol=settings.atol))


def result_code(result):
    """The integer code of a diffrax ``RESULTS`` item (0: successful): its one pytree leaf."""
    (code,) = jax.tree.leaves(result)
    return code


def _result(solution):
    """(states at the output times, diffrax result code, steps taken with rejections)."""
    ys = solution.ys[0] if isinstance(solution.ys, (list, tuple)) else solution.ys  # SubSaveAt first
    return ys, result_code(solution.result), solution.stats["num_steps"]


def _diffrax_adjoint(kind: str, max_steps: int):
    """``STORED`` checkpoints: at least one per step of a typical run, so each step is
    recomputed once on the way back; diffrax's default, ~√(2·max_steps) (780 for
    yu2017), recomputes most steps twice (the gradient took 20–30 % longer)."""
    if kind == "forward":
        return diffrax.ForwardMode()
    return diffrax.RecursiveCheckpointAdjoint(checkpoints=min(STORED, max_steps))


def integrate(reduced, ts, settings, max_steps: int, y0=None, t1=None):
    """(states at ``ts`` (time × 2n), diffrax result code, steps taken with rejections), from
    rest in the static deflection; or from the state ``y0`` (the state of ``vector_field``)
    to ``t1`` > ``ts``, with the state at t1 last: a sweep that continues each speed from the
    last, through diffrax's own adjoint."""
    if y0 is not None:
        return _result(_diffeqsolve(reduced, ts, settings, max_steps, diffrax.SaveAt(ts=ts, t1=True),
                                    y0=y0, t1=t1))
    if settings.adjoint == "stored":
        from ._adjoint import stored  # the adjoint builds on this module's solve and step

        return stored((reduced, ts), settings, max_steps, min(max_steps + 1, STORED))
    return _result(_diffeqsolve(reduced, ts, settings, max_steps, diffrax.SaveAt(ts=ts),
                                _diffrax_adjoint(settings.adjoint, max_steps)))


def rk_step(solver, field, t0, t1, y0, args, dense: bool = True, unroll: bool = True):
    """One step of ``solver`` from (t0, y0) to t1: (y1, the dense information its
    interpolation takes, or None without ``dense``), the same numbers as diffrax's
    ``solver.step`` (``tests/test_integrate.py``).

    An explicit Runge–Kutta solver is built from its own Butcher tableau (k_i = h·f_i,
    diffrax's convention). Unrolled, its stages differentiate about twice as fast as
    diffrax's loop over them one step at a time; as a loop (``unroll=False``) the
    derivative compiles several times faster, and under ``vmap`` runs as fast. Other
    solvers go through ``solver.step``."""
    if not isinstance(solver, diffrax.AbstractERK):
        term = diffrax.ODETerm(field)
        y1, _, info, _, _ = solver.step(term, t0, t1, y0, args, solver.init(term, t0, t1, y0, args), True)
        return y1, info if dense else None
    tableau, h = solver.tableau, t1 - t0
    stages = len(tableau.b_sol) if dense else 1 + max(i for i, w in enumerate(tableau.b_sol) if w)
    if unroll:
        k = [h * field(t0, y0, args)]
        for a, c in zip(tableau.a_lower[:stages - 1], tableau.c):
            stage = y0 + sum(float(w) * ki for w, ki in zip(a, k) if w)
            k.append(h * field(t0 + float(c) * h, stage, args))
        k = jnp.stack(k)
    else:
        a = np.zeros((stages, stages))
        for i, row in enumerate(tableau.a_lower[:stages - 1]):
            a[i + 1, :i + 1] = row
        c = np.concatenate([[0.0], tableau.c[:stages - 1]])

        def stage(k, x):
            i, a_i, c_i = x
            return k.at[i].set(h * field(t0 + c_i * h, y0 + a_i @ k, args)), None

        k = jax.lax.scan(stage, jnp.zeros((stages,) + y0.shape), (jnp.arange(stages), a, c))[0]
    y1 = y0 + jnp.asarray(tableau.b_sol[:stages]) @ k
    return y1, dict(y0=y0, y1=y1, k=k) if dense else None
