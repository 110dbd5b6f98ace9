"""Time integration of Eq. 22 (diffrax) and its derivative in reverse mode.

``integrate`` runs one diffrax solve with the solver and PID controller of ``Settings``
and returns the state at the output times. How ``jax.grad`` goes through it is
``Settings.adjoint``:

- "stored" (the default): a discrete adjoint over the accepted steps. The forward pass
  is the same diffrax solve, which also keeps the state at each accepted step. The
  backward pass walks those steps in reverse and takes each step's vector-Jacobian
  product once, through that step recomputed by ``rk_step``. An output's cotangent
  enters through the vjp of the solver's dense interpolation, in the step that holds it.
  The step sizes are frozen, as in diffrax's own adjoint, so the gradients are the same
  to round-off (``tests/test_sensitivity.py``). It costs about 4 forward solves where
  "recursive" costs 5–6 (``benchmarks/gradients.py``): no step-size controller, no
  rejected steps and no checkpoint bookkeeping on the way back, and the Runge–Kutta
  stages are unrolled. Memory: at most ``STORED`` states of 2n floats, plus the times
  of all steps (``max_steps`` floats). A run with more accepted steps keeps every s-th
  state (s = ⌈accepted/STORED⌉) and recomputes the s − 1 in between on the way back.
- "recursive": diffrax's ``RecursiveCheckpointAdjoint``, reverse mode through diffrax's
  own loop, replayed from up to ``STORED`` checkpoints.
- "forward": diffrax's ``ForwardMode``, for ``jax.jvp``/``jacfwd`` only (the stored
  adjoint, a ``custom_vjp``, has no forward mode).
"""

from __future__ import annotations

import functools
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from ._dynamics import acceleration

SOLVERS = {"tsit5": diffrax.Tsit5, "kvaerno5": diffrax.Kvaerno5}
ADJOINTS = ("stored", "recursive", "forward")
STORED = 20_000  # yu2017 at 420 rpm takes 10 400 accepted steps (12 000 with rejections)


def vector_field(t, y, reduced, coupling: str):
    """Eq. 22 in first order: y = (ω η, η̇) in the retained modes → ẏ."""
    omega = reduced.frequencies
    n = omega.shape[0]
    eta, deta = y[:n] / omega, y[n:]
    return jnp.concatenate([omega * deta, acceleration(reduced, t, eta, deta, coupling)])


def _term(coupling: str):
    return diffrax.ODETerm(lambda t, y, reduced: vector_field(t, y, reduced, coupling))


def _diffeqsolve(reduced, ts, settings, max_steps: int, saveat,
                 adjoint=diffrax.RecursiveCheckpointAdjoint()):  # noqa: B008 (immutable)
    y0 = jnp.zeros(2 * reduced.frequencies.shape[0])  # at rest in the static deflection
    return diffrax.diffeqsolve(
        _term(settings.coupling), SOLVERS[settings.solver](), t0=0.0, t1=ts[-1], dt0=None,
        y0=y0, args=reduced, saveat=saveat, max_steps=max_steps, throw=False, adjoint=adjoint,
        stepsize_controller=diffrax.PIDController(rtol=settings.rtol, atol=settings.atol))


def _diffrax_adjoint(kind: str, max_steps: int):
    """``STORED`` checkpoints: at least one per step of a typical run, so each step is
    recomputed once on the way back; diffrax's default, ~√(2·max_steps) (780 for
    yu2017), recomputes most steps twice (the gradient took 20–30 % longer)."""
    if kind == "forward":
        return diffrax.ForwardMode()
    return diffrax.RecursiveCheckpointAdjoint(checkpoints=min(STORED, max_steps))


def integrate(reduced, ts, settings, max_steps: int):
    """(states at ``ts`` (time × 2n), diffrax result code, steps taken with rejections)."""
    if settings.adjoint == "stored":
        return _stored((reduced, ts), settings, max_steps)
    solution = _diffeqsolve(reduced, ts, settings, max_steps, diffrax.SaveAt(ts=ts),
                            _diffrax_adjoint(settings.adjoint, max_steps))
    return solution.ys, solution.result._value, solution.stats["num_steps"]


def rk_step(solver, field, t0, t1, y0, args, dense: bool = True):
    """One step of ``solver`` from (t0, y0) to t1: (y1, the dense information its
    interpolation takes), the same numbers as diffrax's ``solver.step``.

    An explicit Runge–Kutta solver is unrolled from its own Butcher tableau (k_i = h·f_i,
    diffrax's convention), which is about twice as fast to differentiate as diffrax's
    loop over stages; other solvers go through ``solver.step``."""
    if isinstance(solver, diffrax.AbstractERK):
        tableau, h = solver.tableau, t1 - t0
        stages = len(tableau.b_sol) if dense else 1 + max(i for i, w in enumerate(tableau.b_sol) if w)
        k = [h * field(t0, y0, args)]
        for a, c in zip(tableau.a_lower[:stages - 1], tableau.c):
            stage = y0 + sum(float(w) * ki for w, ki in zip(a, k) if w)
            k.append(h * field(t0 + float(c) * h, stage, args))
        y1 = y0 + sum(float(w) * ki for w, ki in zip(tableau.b_sol, k) if w)
        return y1, dict(y0=y0, y1=y1, k=jnp.stack(k)) if dense else None
    term = diffrax.ODETerm(field)
    y1, _, dense, _, _ = solver.step(term, t0, t1, y0, args, solver.init(term, t0, t1, y0, args), True)
    return y1, dense


@eqx.filter_custom_vjp
def _stored(diff, settings, max_steps):
    reduced, ts = diff
    solution = _diffeqsolve(reduced, ts, settings, max_steps, diffrax.SaveAt(ts=ts))
    return solution.ys, solution.result._value, solution.stats["num_steps"]


def _stored_fwd(perturbed, diff, settings, max_steps):
    del perturbed
    reduced, ts = diff
    saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts), diffrax.SubSaveAt(t0=True, steps=True)])
    solution = _diffeqsolve(reduced, ts, settings, max_steps, saveat)
    (ys, states), (_, times) = solution.ys, solution.ts
    accepted = solution.stats["num_accepted_steps"]
    keep = min(max_steps + 1, STORED)
    stride = jnp.maximum(1, -(-accepted // keep))
    checkpoints = states[jnp.minimum(jnp.arange(keep) * stride, max_steps)]
    out = (ys, solution.result._value, solution.stats["num_steps"])
    return out, (times, checkpoints, accepted, stride)


def _stored_bwd(residuals, cotangents, perturbed, diff, settings, max_steps):
    """Reverse over the accepted steps: λ_n = (∂y_{n+1}/∂y_n)ᵀ λ_{n+1} + the outputs'
    cotangents in step n, with the parameters' cotangents summed along the way."""
    del perturbed
    times, checkpoints, accepted, stride = residuals
    ys_bar = cotangents[0]
    reduced, ts = diff
    if ys_bar is None:
        ys_bar = jnp.zeros((ts.shape[0], 2 * reduced.frequencies.shape[0]))
    params, static = eqx.partition(reduced, eqx.is_inexact_array)
    solver = SOLVERS[settings.solver]()
    term = _term(settings.coupling)
    per_segment = math.ceil(max_steps / checkpoints.shape[0])  # the largest stride

    def step(n, y, p, dense=True):
        return rk_step(solver, term.vector_field, times[n], times[n + 1], y, eqx.combine(p, static), dense)

    def outputs_in(n, dense, carry):
        """Add the cotangents of the outputs in step n (after its start, or all
        that are left at the first step) to those of its dense information and of ts."""
        def inside(c):
            j = c[0]
            return (j >= 0) & ((ts[jnp.maximum(j, 0)] > times[n]) | (n == 0))

        def interpolation(d, t):
            return solver.interpolation_cls(t0=times[n], t1=times[n + 1], **d).evaluate(t)

        def add(c):
            j, dense_bar, ts_bar = c
            d_bar, t_bar = jax.vjp(interpolation, dense, ts[j])[1](ys_bar[j])
            return j - 1, jax.tree.map(jnp.add, dense_bar, d_bar), ts_bar.at[j].set(t_bar)

        return jax.lax.while_loop(inside, add, (carry[0], jax.tree.map(jnp.zeros_like, dense), carry[1]))

    def back_step(n, y, c, outputs: bool):
        j, lam, p_bar, ts_bar = c
        if outputs:
            (_, dense), vjp = jax.vjp(lambda y, p: step(n, y, p), y, params)
            j, dense_bar, ts_bar = outputs_in(n, dense, (j, ts_bar))
            y_bar, p_step = vjp((lam, dense_bar))
        else:  # a settling step: no outputs, so no dense information (one stage fewer)
            y_bar, p_step = jax.vjp(lambda y, p: step(n, y, p, False)[0], y, params)[1](lam)
        return j, y_bar, jax.tree.map(jnp.add, p_bar, p_step), ts_bar

    def back(c, outputs: bool):
        n, states, rest = c[0], c[1], c[2:]
        # Segment m holds steps m·stride … m·stride + stride − 1 from checkpoint m: on
        # reaching its last step, recompute the states of the others.
        m, i = n // stride, n % stride
        refill = (i == stride - 1) | (n == accepted - 1)
        states = states.at[0].set(jnp.where(refill, checkpoints[m], states[0]))
        states = jax.lax.fori_loop(
            1, jnp.where(refill, i + 1, 1),
            lambda k, s: s.at[k].set(step(m * stride + k - 1, s[k - 1], params, False)[0]), states)
        return (n - 1, states) + back_step(n, states[i], rest, outputs)

    start = (accepted - 1, jnp.zeros((per_segment,) + checkpoints.shape[1:]), ts.shape[0] - 1,
             jnp.zeros(checkpoints.shape[1]), jax.tree.map(jnp.zeros_like, params), jnp.zeros_like(ts))
    settling = jnp.sum(times[1:] < ts[0])  # the steps that end before the first output
    carry = jax.lax.while_loop(lambda c: c[0] >= settling, functools.partial(back, outputs=True), start)
    *_, p_bar, ts_bar = jax.lax.while_loop(lambda c: c[0] >= 0, functools.partial(back, outputs=False), carry)
    return p_bar, ts_bar


_stored.def_fwd(_stored_fwd)
_stored.def_bwd(_stored_bwd)
