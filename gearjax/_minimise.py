"""The optimisation driver of ``fit`` and ``optimise``: one loop over an unconstrained z.

Both workflows hand ``minimise`` the same contract: ``evaluate(z)`` → (loss, ∂loss/∂z, aux),
or None when the evaluation fails (a failed solve, a non-finite value), and get back a
``Minimum`` with the path it took. They differ in the update rule, ``method``:

- "lbfgs" (``fit``): the direction from ``optax.scale_by_lbfgs``, the step length from a
  backtracking Armijo line search run here, in Python, around ``evaluate`` (the fit's loss
  is a least-squares sum whose Gauss–Newton scale is known, and a line search makes it
  converge in tens of evaluations);
- "adam" (``optimise``): ``optax.adam`` with a fixed learning rate on the gradient in
  units of the starting loss, one evaluation per step (a design objective has no natural
  scale, and adam's step is about ``learning_rate`` in z whatever the gradient's size).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

METHODS = ("lbfgs", "adam")


@dataclass(frozen=True)
class Minimum:
    """The end of one start of ``minimise``: z, the loss there, what ``evaluate`` returned
    with it, the accepted steps (``iterations``), the calls of ``evaluate`` and the
    (z, loss) of every accepted iterate, the start first (``path``)."""

    z: np.ndarray
    loss: float
    aux: object
    iterations: int
    evaluations: int
    path: list = field(default_factory=list)


@functools.cache
def _lbfgs(memory: int):
    """(init, compiled update) of ``optax.scale_by_lbfgs``: the update only combines
    p-vectors, so it compiles in well under a second and never contains the solve."""
    import optax  # here, not at the top: only fit and optimise need it (~0.2 s of a start)

    transform = optax.scale_by_lbfgs(memory_size=memory)
    return transform.init, jax.jit(transform.update)


def _descent(memory: int, state, grad, z, restart: bool):
    """(d, state): the L-BFGS descent direction −H·∇loss at z and the memory after it.

    The memory restarts (d = −∇loss/max(1, |∇loss|)) when asked to, because the last step
    had non-positive curvature sᵀy, or when its direction is not one of descent: both
    come from a noisy or non-convex loss and would spoil the inverse-Hessian estimate."""
    init, update = _lbfgs(memory)
    for fresh in ((True,) if restart else (False, True)):
        direction, new = update(jnp.asarray(grad), init(jnp.asarray(z)) if fresh else state, jnp.asarray(z))
        d = -np.asarray(direction)
        if grad @ d < 0:
            break
    return d, new


def _line_search(evaluate, z, loss, grad, d, *, cap, halvings, c1, negligible, noise):
    """(accepted trial or None, step, evaluations): backtracking Armijo from α = 1, the
    step shortened first so that no component exceeds ``cap``, a trial accepted if it
    meets the Armijo condition to within ``noise`` (the loss's own scatter); None once a
    trial's predicted decrease −α·∇loss·d falls below ``negligible`` or ``halvings``
    halvings fail."""
    alpha, slope, calls = min(1.0, cap / np.max(np.abs(d))), float(grad @ d), 0
    for _ in range(halvings + 1):
        if -alpha * slope < negligible:
            break
        trial = evaluate(z + alpha * d)
        calls += 1
        if trial is not None and trial[0] <= loss + c1 * alpha * slope + noise:
            return trial, alpha * d, calls
        alpha /= 2
    return None, None, calls


def _by_lbfgs(evaluate, z, first, *, steps, memory, ftol, noise, floor, halvings, cap, c1):
    (loss, grad, aux), evaluations, iterations = first, 1, 0
    path = [(z, float(loss))]
    state, restart = _lbfgs(memory)[0](jnp.asarray(z)), False
    while iterations < steps:
        d, state = _descent(memory, state, grad, z, restart)
        if not grad @ d < 0:  # a zero gradient: nothing lowers the loss to first order
            break
        trial, step, calls = _line_search(evaluate, z, loss, grad, d, cap=cap, halvings=halvings, c1=c1,
                                          negligible=ftol * loss + floor, noise=noise * loss + floor)
        evaluations += calls
        if trial is None:
            break
        restart = not step @ (trial[1] - grad) > 0
        decrease = loss - trial[0]
        z, (loss, grad, aux), iterations = z + step, trial, iterations + 1
        path.append((z, float(loss)))
        if decrease < ftol * (loss + decrease) + floor:
            break
    return Minimum(z, float(loss), aux, iterations, evaluations, path)


def _by_adam(evaluate, z, first, *, steps, learning_rate, tol, on_step):
    import optax

    optimiser = optax.adam(learning_rate)
    z = jnp.asarray(z, float)
    state = optimiser.init(z)
    path, norm, evaluations, result = [], None, 1, first
    for step in range(steps + 1):
        if step:
            result = evaluate(z)
            evaluations += 1
            if result is None:
                break
        value, grad, aux = result
        path.append((np.asarray(z), value))
        on_step(step, value)
        if norm is None:
            norm = abs(value) or 1.0  # the objective in units of its start: O(1) gradients
        elif abs(value - path[-2][1]) < tol * norm:
            break
        if step == steps:
            break
        updates, state = optimiser.update(jnp.asarray(grad) / norm, state)
        z = optax.apply_updates(z, updates)
    best = min(range(len(path)), key=lambda k: path[k][1])
    return Minimum(path[best][0], path[best][1], aux, len(path) - 1, evaluations, path)


def minimise(evaluate: Callable, z0, *, steps: int, method: str = "lbfgs", memory: int = 10,
             ftol: float = 1e-5, noise: float = 0.0, floor: float = 0.0, halvings: int = 8,
             cap: float = 1.0, c1: float = 1e-4, learning_rate: float = 0.2, tol: float = 1e-4,
             on_step: Callable = lambda step, loss: None) -> Minimum | None:
    """Minimise a loss of the unconstrained z from ``z0``; None if ``evaluate(z0)`` fails.

    ``evaluate(z)`` → (loss, ∂loss/∂z, aux) or None when it fails. ``steps``: accepted
    steps at most. ``method`` (``METHODS``):

    - "lbfgs": one call gives the value and the gradient, so the accepted trial of a line
      search is the next iterate without a further call. Each line search tries α = 1
      first, shortened so that no component of the step in z exceeds ``cap`` (1: a phase
      moves at most 57°, a one-sided parameter by a factor e; an amplitude whose phase
      starts far off would otherwise jump towards 0, where its phase has no gradient), and
      halves α up to ``halvings`` times until loss(z + αd) ≤ loss(z) + c1·α·∇loss·d + ε; a
      failed evaluation is a rejected trial. ε = noise·loss + floor is the loss's own
      scatter (0 for a smooth loss; an adaptive solve scatters it by a small fraction of
      its value, and ``floor`` is that scatter of a loss near 0): without it, the last step
      of a converging start is rejected on noise and the search halves on in vain. Stops
      after ``steps`` accepted steps, when a step lowers the loss by less than
      ftol·loss + floor, when the predicted decrease −α·∇loss·d of the next trial is below
      that, or when the line search fails. ``memory``: past steps of the L-BFGS estimate.
    - "adam": every step is accepted (the returned z is the best iterate of the path);
      stops after ``steps`` updates, once a step changes the loss by less than ``tol`` of
      its start, or at a failed evaluation. ``on_step(step, loss)`` is called at each.
    """
    if method not in METHODS:
        raise ValueError(f"method = {method!r}; valid values: {', '.join(METHODS)}")
    z = np.asarray(z0, float)
    first = evaluate(jnp.asarray(z) if method == "adam" else z)
    if first is None:
        return None
    if method == "adam":
        return _by_adam(evaluate, z, first, steps=steps, learning_rate=learning_rate, tol=tol,
                        on_step=on_step)
    return _by_lbfgs(evaluate, z, first, steps=steps, memory=memory, ftol=ftol, noise=noise,
                     floor=floor, halvings=halvings, cap=cap, c1=c1)
