"""Pseudo-arclength continuation of a branch of solutions of R(x, λ) = 0 round its folds.

A steady state that depends on a scalar parameter λ (the driving speed) is a curve in (x, λ).
Natural continuation — solve at λ, step λ, solve again from there — stops at a fold (a turning
point): there ∂R/∂x is singular and the curve turns back in λ, so past it no solution lies near
the last one. The response of a mesh that loses contact (docs/theory.md §15) bends over like
that, and the jump between its upper and lower sheets lies between two folds. Following the
curve by its arclength s, with x and λ on an equal footing, goes round the folds and traces
the unstable middle sheet as well.

Keller's pseudo-arclength method, in the scaled variables y = (x / x_scale, λ / lam_scale), so
that arclengths and angles between tangents weigh every direction alike whatever the units
(x ~ 1e-6 m against λ ~ 1e3 rpm would otherwise leave the curve flat in x, its folds sharp
corners that no step turns):

- tangent: the unit null vector t of the n × (n + 1) Jacobian J = [∂R/∂x | ∂R/∂λ] (scaled),
  from the bordered system [J; t₀ᵀ] v = e_{n+1} with t₀ the previous tangent, which also orients
  it (t₀ᵀ v = 1 > 0); dense, by ``jax.jacfwd`` (n up to ~1500);
- predictor: Euler along the tangent, y_p = y + h t;
- corrector: Newton on [R(y); tᵀ(y − y_p)] = 0, the curve's point on the hyperplane through
  y_p normal to t, converged when the scaled Newton correction is below ``tol`` (max-norm);
- step control: h grows by ``GROWTH`` after a corrector that took at most half of
  ``newton_steps``, and is halved after a failed one: no convergence, a correction that does not
  contract, a non-finite residual or Jacobian, or a tangent that turned by more than
  ``max_angle`` (a step that may have jumped to another sheet);
- folds: where the tangent's λ-component changes sign between two points, refined by regula
  falsi (the Illinois variant) on that component as a function of the step length from the
  earlier point, each trial a predictor–corrector step (``_fold``).

The same Newton step serves the corrector at fixed λ (border e_{n+1}): the correction of the
start and the last point, clipped onto ``lam_end``. Each Jacobian's rows are equilibrated
before the solve, so that the units of R do not matter either.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from ._validation import IntegrationError, ModelError, check_range

GROWTH = 1.5
"""Step growth after a fast corrector (one that took at most half of ``newton_steps``)."""

FOLD_NEAR = 0.1
"""A failure is reported as one at a fold when |tangent_lam| is below this there."""

FOLD_TRIALS = 30
"""Regula-falsi trials at most when refining a fold (each a predictor–corrector step)."""


class ContinuationError(IntegrationError):
    """The continuation could not go on: the start did not converge (``branch`` None), the step
    fell below ``min_step``, or ``max_points`` were used before ``lam_end`` (``branch``: the
    points traced until then). A failed steady-state solve, as an ``IntegrationError`` is (the
    command line's exit status 3)."""

    def __init__(self, message: str, branch: Branch | None = None):
        super().__init__(message)
        self.branch = branch


@dataclass(frozen=True)
class Branch:
    """A traced branch: its points (``x`` (points, n), ``lam`` (points,)), the λ-component of
    the unit tangent in the scaled variables at each (``tangent_lam``; its sign changes at each
    fold), the refined λ and x of the folds (``folds`` (k,), ``fold_x`` (k, n)), the index of
    the point after which each lies (``fold_index``), and the accepted and rejected
    predictor–corrector steps."""

    x: np.ndarray
    lam: np.ndarray
    tangent_lam: np.ndarray
    folds: np.ndarray
    fold_index: np.ndarray
    steps: int
    rejected: int
    fold_x: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


def _newton_step(scaled: Callable, y, border, target):
    """One Newton step of the bordered system [R(y); borderᵀ(y − target)] = 0 at y, and the
    unit tangent v of [J; borderᵀ] v = e_{n+1} there, oriented so that borderᵀ v > 0: one
    factorisation for both. Returns (y + Δy, max |Δy|, v). Each row of R and J is divided by
    the row's largest entry of J (rows of zeros are kept), which changes neither the Newton
    step nor the null vector but keeps the solve's pivots independent of R's units."""
    r = scaled(y)
    jac = jax.jacfwd(scaled)(y)
    size = jnp.max(jnp.abs(jac), axis=1)
    weight = 1.0 / jnp.where(size > 0, size, 1.0)
    matrix = jnp.concatenate([jac * weight[:, None], border[None, :]])
    rhs = jnp.zeros((y.size, 2)).at[:-1, 0].set(-r * weight)
    rhs = rhs.at[-1, 0].set(-border @ (y - target)).at[-1, 1].set(1.0)
    solution = jnp.linalg.solve(matrix, rhs)
    dy, v = solution[:, 0], solution[:, 1]
    return y + dy, jnp.max(jnp.abs(dy)), v / jnp.linalg.norm(v)


def _correct(step: Callable, y, border, target, *, tol: float, newton_steps: int):
    """Newton on the bordered system from y: (y, tangent, iterations) once the correction is
    below ``tol``, or (None, why, iterations) when it fails — not converged in
    ``newton_steps``, a correction that grows (Newton has left the basin: a smaller step
    will do better than more iterations) or a non-finite value."""
    last = math.inf
    for k in range(1, newton_steps + 1):
        new, size, v = (np.asarray(a) for a in step(y, border, target))
        if not (np.isfinite(size) and np.all(np.isfinite(new)) and np.all(np.isfinite(v))):
            return None, "the residual or its Jacobian is not finite, or the Jacobian is singular", k
        if size <= tol:
            return new, v, k
        if size >= last:
            return None, f"the Newton corrections stopped contracting ({last:.3g}, then {size:.3g})", k
        y, last = new, size
    return None, f"the corrector did not converge in newton_steps = {newton_steps} Newton steps", newton_steps


def _pseudo_arclength(step: Callable, y, t, h: float, **newton):
    """The predictor–corrector step of length h from y along its unit tangent t:
    (y, tangent, iterations) or (None, why, iterations) as ``_correct``."""
    predicted = y + h * t
    return _correct(step, predicted, t, predicted, **newton)


def scaled_newton_step(residual: Callable, scale: np.ndarray) -> Callable:
    """The jitted ``_newton_step`` of ``residual(x, lam)`` in the scaled variables
    y = (x, lam) / ``scale``, in which the continuation works."""

    def scaled(y):
        return residual(y[:-1] * scale[:-1], y[-1] * scale[-1]).astype(jnp.float64)

    return jax.jit(functools.partial(_newton_step, scaled))


def at_fixed(step: Callable, y, mu: float, **newton):
    """The corrector at fixed scaled λ = ``mu`` from y (border e_{n+1}); its tangent points
    towards increasing λ."""
    border = np.zeros(y.size)
    border[-1] = 1.0
    target = np.array(y, float)
    target[-1] = mu
    return _correct(step, target, border, target, **newton)


def _advance(step: Callable, y, t, h: float, *, max_angle: float, **newton):
    """``_pseudo_arclength``, and a step whose tangent turned by more than ``max_angle`` from t
    refused: it may have crossed to another sheet over a fold smaller than the step."""
    new, tangent, iterations = _pseudo_arclength(step, y, t, h, **newton)
    if new is not None:
        angle = math.acos(min(1.0, float(tangent @ t)))
        if angle > max_angle:
            return None, (f"the tangent turned by {math.degrees(angle):.3g}° in one step "
                          f"(max_angle = {math.degrees(max_angle):.3g}°)"), iterations
    return new, tangent, iterations


def _clip(step: Callable, y, new, t_new, mu_end: float, **newton):
    """The point at scaled λ = ``mu_end`` between y and ``new`` (either side of it) and its unit
    tangent oriented as ``t_new``: the corrector at fixed λ from their linear interpolation;
    None when it fails."""
    theta = (mu_end - y[-1]) / (new[-1] - y[-1])
    clipped, tangent, _ = at_fixed(step, y + theta * (new - y), mu_end, **newton)
    if clipped is None:
        return None
    return clipped, tangent if tangent @ t_new > 0 else -tangent


def _hermite_extremum(h: float, mu0: float, mu1: float, d0: float, d1: float) -> float:
    """The extremum in [0, h] of the cubic Hermite interpolant of μ(s) with μ(0) = mu0,
    μ(h) = mu1, μ'(0) = d0, μ'(h) = d1 (d0 d1 ≤ 0): the fallback of ``_fold``."""
    # μ'(τ h) = d0 + τ (6 (mu1 - mu0) / h - 4 d0 - 2 d1) + τ² (3 (d0 + d1) - 6 (mu1 - mu0) / h)
    slope = (mu1 - mu0) / h
    roots = np.roots([3 * (d0 + d1) - 6 * slope, 6 * slope - 4 * d0 - 2 * d1, d0])
    roots = [r.real for r in np.atleast_1d(roots) if abs(r.imag) < 1e-12 and -1e-12 <= r.real <= 1 + 1e-12]
    if not roots:
        return mu0 if abs(d0) < abs(d1) else mu1
    tau = min(max(roots[0], 0.0), 1.0)
    return (mu0 * (2 * tau**3 - 3 * tau**2 + 1) + h * d0 * (tau**3 - 2 * tau**2 + tau)
            + mu1 * (-2 * tau**3 + 3 * tau**2) + h * d1 * (tau**3 - tau**2))


def _fold(step: Callable, y, t, h: float, y1, t1, *, tol: float, newton_steps: int):
    """The fold between y (unit tangent t) and y1, a step h further (unit tangent t1), whose
    tangents' λ-components g have opposite signs: the point of the curve where g = 0.

    g is a function of the step length σ ∈ [0, h] of a predictor–corrector step from y (the
    corrector's hyperplane tᵀ(y' − y) = σ parameterises the curve between the two points),
    bracketed by g(0) and g(h); regula falsi, Illinois variant, until |g| ≤ ``tol``, the
    bracket is narrower than ``tol`` or after ``FOLD_TRIALS`` trials. λ is stationary at the
    fold, so an error δσ leaves O(δσ²) in its λ. Falls back to the extremum of the cubic
    Hermite interpolant of λ(σ) (with dλ/dσ = g / tᵀt' exact at both ends) if a trial's
    corrector fails. Returns (y at the fold or None, its scaled λ)."""
    a, ga, b, gb = 0.0, float(t[-1]), h, float(t1[-1])
    side, best = 0, None
    newton = dict(tol=tol, newton_steps=newton_steps)
    for _ in range(FOLD_TRIALS):
        sigma = (a * gb - b * ga) / (gb - ga)
        point, tangent, _ = _pseudo_arclength(step, y, t, sigma, **newton)
        if point is None:
            best = None
            break
        g, best = float(tangent[-1]), point
        if abs(g) <= tol or b - a <= tol:
            break
        if (g > 0) == (ga > 0):
            a, ga = sigma, g
            gb = gb / 2 if side == -1 else gb  # Illinois: halve the end that stayed
            side = -1
        else:
            b, gb = sigma, g
            ga = ga / 2 if side == 1 else ga
            side = 1
    if best is not None:
        return best, float(best[-1])
    return None, _hermite_extremum(h, float(y[-1]), float(y1[-1]), float(t[-1]),
                                   float(t1[-1]) / float(t @ t1))


def _check(x0, lam0, lam_end, x_scale, lam_scale, step, min_step, max_step, max_points, tol,
           newton_steps, max_angle):
    """The arguments of ``trace``, checked before anything is traced or compiled."""
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim != 1 or x0.size == 0:
        raise ModelError(f"x0 has shape {x0.shape}; expected (n,) with n >= 1")
    check_range("x0", x0)
    check_range("lam0", lam0)
    check_range("lam_end", lam_end)
    if float(lam_end) == float(lam0):
        raise ModelError(f"lam_end = {float(lam_end):g} equals lam0: the branch has no direction; "
                         "valid: any other finite number")
    x_scale = np.asarray(x_scale, dtype=float)
    if x_scale.shape not in ((), x0.shape):
        raise ModelError(f"x_scale has shape {x_scale.shape}; expected () or {x0.shape} (that of x0)")
    check_range("x_scale", x_scale, 0.0, lo_open=True)
    check_range("lam_scale", lam_scale, 0.0, lo_open=True)
    check_range("min_step", min_step, 0.0, lo_open=True)
    check_range("max_step", max_step, min_step)
    check_range("step", step, min_step, max_step, why="min_step <= step <= max_step")
    check_range("tol", tol, 0.0, lo_open=True)
    check_range("max_angle", max_angle, 0.0, math.pi / 2, lo_open=True, unit="rad")
    for name, value, lo in (("max_points", max_points, 2), ("newton_steps", newton_steps, 1)):
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < lo:
            raise ModelError(f"{name} = {value!r}; valid: an integer >= {lo}")
    return x0, np.broadcast_to(x_scale, x0.shape)


def trace(residual: Callable, x0, lam0: float, lam_end: float, *, x_scale, lam_scale: float,
          step: float = 0.02, min_step: float = 1e-6, max_step: float = 0.2, max_points: int = 2000,
          tol: float = 1e-10, newton_steps: int = 8, max_angle: float = 0.35) -> Branch:
    """The branch of R(x, λ) = 0 through (x0, lam0), traced by pseudo-arclength continuation
    until λ passes ``lam_end`` (the module's docstring states the method).

    ``residual(x, lam)``: a pure JAX function, (n,) floats of (n,) x and a scalar λ, traced
    once: one compiled Newton step serves every corrector, a dense Jacobian and one
    factorisation of order n + 1 each (n = 1500: 0.8 s on two shared CPU cores). ``x0``: a
    solution at ``lam0``, or near one; it is corrected at fixed λ first. The first tangent
    points towards ``lam_end``.

    ``x_scale`` (a positive scalar or (n,)) and ``lam_scale``: the typical sizes of x and λ
    along the branch; the arclength, the steps and the tangents are in x / x_scale and
    λ / lam_scale. Many unknowns that move together lengthen x's part of the arclength by √n:
    a scale √n times their size keeps λ's weight in the tangent (300 of them tied to one
    S-curve: 99 steps, against 384 with their size alone). ``step``: the first arclength step,
    ``min_step`` ≤ step ≤ ``max_step``. ``tol``: the corrector's convergence, on its scaled
    correction (max-norm), in at most ``newton_steps`` Newton steps. ``max_angle`` [rad]: the
    most the unit tangent may turn in one step. Folds: ``_fold`` (regula falsi on the
    tangent's λ-component, to ``tol``).

    The last point is clipped onto λ = ``lam_end`` exactly by a corrector at fixed λ from the
    interpolation of the two points either side; should that corrector fail (a fold on
    ``lam_end`` itself), the first point past ``lam_end`` is kept.

    Raises ``ModelError`` for an invalid argument, before anything is compiled;
    ``ContinuationError`` when the start does not converge, and, with the branch traced so
    far, when the step falls below ``min_step`` or when ``max_points`` points do not reach
    ``lam_end`` (the branch may have turned back for good: a closed curve, or a fold beyond
    which it does not return).
    """
    x0, x_scale = _check(x0, lam0, lam_end, x_scale, lam_scale, step, min_step, max_step, max_points,
                         tol, newton_steps, max_angle)
    n = x0.size
    out = jax.eval_shape(residual, jax.ShapeDtypeStruct((n,), jnp.float64),
                         jax.ShapeDtypeStruct((), jnp.float64))
    if getattr(out, "shape", None) != (n,):
        raise ModelError(f"residual(x0, lam0) has shape {getattr(out, 'shape', type(out).__name__)}; "
                         f"expected ({n},), that of x0")
    scale = np.append(x_scale, float(lam_scale))
    newton_step = scaled_newton_step(residual, scale)
    newton = dict(tol=tol, newton_steps=newton_steps)
    mu_end = float(lam_end) / float(lam_scale)
    direction = math.copysign(1.0, float(lam_end) - float(lam0))

    y, t, _ = at_fixed(newton_step, np.append(x0, float(lam0)) / scale, float(lam0) / float(lam_scale),
                        **newton)
    if y is None:
        raise ContinuationError(f"the start does not converge to a solution at lam0 = {float(lam0):g}: "
                                f"{t}; pass x0 nearer a solution there, or a lam0 that is not a fold")
    t = direction * t
    points, lams, tangents, folds = [y], [float(lam0)], [t], []
    steps, rejected, h = 0, 0, float(step)

    def branch():
        ys = np.array(points)
        return Branch(x=ys[:, :-1] * scale[:-1], lam=np.array(lams),
                      tangent_lam=np.array([v[-1] for v in tangents]),
                      folds=np.array([f[1] * scale[-1] for f in folds]),
                      fold_index=np.array([f[0] for f in folds], dtype=int), steps=steps,
                      rejected=rejected, fold_x=np.array([f[2] for f in folds]).reshape(len(folds), n))

    while True:
        if len(points) >= max_points:
            raise ContinuationError(
                f"continuation used max_points = {max_points} points, at λ = {lams[-1]:.6g}, without "
                f"reaching lam_end = {float(lam_end):g} (the branch may turn back for good); raise "
                "max_points or max_step", branch())
        new, tangent, iterations = _advance(newton_step, y, t, h, max_angle=max_angle, **newton)
        if new is None:
            rejected, h = rejected + 1, h / 2
            if h < min_step:
                where = (f"to turn the fold near λ = {lams[-1]:.6g}" if abs(t[-1]) < FOLD_NEAR
                         else f"at λ = {lams[-1]:.6g}")
                raise ContinuationError(
                    f"continuation failed {where} after {steps} steps: {tangent}, with every step down "
                    f"to min_step = {min_step:g}; try a smaller step or min_step, more newton_steps, a "
                    "larger max_angle or, for a harmonic-balance residual, more harmonics", branch())
            continue
        steps += 1
        fold, lam = None, float(new[-1]) * scale[-1]
        if (tangent[-1] > 0) != (t[-1] > 0):
            at, mu = _fold(newton_step, y, t, h, new, tangent, **newton)
            fold = (len(points) - 1, mu, (new if at is None else at)[:-1] * scale[:-1])
        done = direction * (new[-1] - mu_end) >= 0  # past lam_end: clip the point onto it, and stop
        if done and (clipped := _clip(newton_step, y, new, tangent, mu_end, **newton)) is not None:
            (new, tangent), lam = clipped, float(lam_end)
        if fold is not None and (tangent[-1] > 0) != (t[-1] > 0):  # else it lay past lam_end
            folds.append(fold)
        points.append(new)
        lams.append(lam)
        tangents.append(tangent)
        if done:
            return branch()
        y, t = new, tangent
        if iterations <= newton_steps // 2:
            h = min(h * GROWTH, float(max_step))
