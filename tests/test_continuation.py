"""Pseudo-arclength continuation (gearjax._continuation) against curves known in closed form.

The S-curve x³ − 3x = λ (folds at λ = ±2, x = ∓1), the one-harmonic balance of a hardening
Duffing oscillator against its frequency-response equation, whose folds are where that
equation's cubic in A² has a double root (its discriminant vanishes), the S-curve in the units
of a gear mesh (x ~ 1e-6 m, λ ~ 1e3 rpm), and the failures: bad arguments, a branch that ends
and one that never reaches ``lam_end``.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from numpy.polynomial import Polynomial

from gearjax._continuation import ContinuationError, _hermite_extremum, trace
from gearjax._validation import IntegrationError, ModelError


def s_curve(x, lam):
    return x**3 - 3 * x - lam


@pytest.mark.parametrize("lam0, lam_end, x0", [(-4.0, 4.0, -2.2), (4.0, -4.0, 2.2)])
def test_s_curve_turns_both_folds(lam0, lam_end, x0):
    b = trace(s_curve, np.array([x0]), lam0, lam_end, x_scale=1.0, lam_scale=1.0)
    x = b.x[:, 0]
    # every point on the curve, the start corrected from x0 (x0 is only near a solution)
    assert np.max(np.abs(s_curve(x, b.lam))) < 1e-12
    assert b.lam[0] == lam0 and b.lam[-1] == lam_end and abs(s_curve(x[-1], lam_end)) < 1e-12
    # the curve is a graph over x: x is monotone along it, through all three sheets
    assert np.all(np.diff(x) * np.sign(x0) < 0) and x.min() < -2 and x.max() > 2
    # the folds, first the one that λ meets first, refined, and in the step that holds them
    expected = np.sign(lam_end) * np.array([2.0, -2.0])
    np.testing.assert_allclose(b.folds, expected, atol=1e-10)
    np.testing.assert_allclose(b.fold_x[:, 0], -np.sign(expected), atol=1e-6)
    for k, i in enumerate(b.fold_index):
        assert np.sign(b.tangent_lam[i]) != np.sign(b.tangent_lam[i + 1])
        assert (x[i] - b.fold_x[k, 0]) * (x[i + 1] - b.fold_x[k, 0]) < 0
    # λ monotone on each sheet, within [-2, 2] on the middle one, never past the ends
    for sheet in np.split(b.lam, b.fold_index + 1):
        assert np.all(np.diff(sheet) > 0) or np.all(np.diff(sheet) < 0)
    assert np.all(np.abs(b.lam) <= 4.0) and np.max(np.abs(b.lam[np.abs(x) <= 1])) <= 2.0 + 1e-12
    # no other sign change of tangent_lam; one fewer steps than points
    assert np.count_nonzero(np.diff(b.tangent_lam > 0)) == 2
    assert b.steps == len(b.lam) - 1 and b.x.shape == (len(b.lam), 1)


def test_a_long_step_does_not_jump_over_a_small_hysteresis():
    # x³ − εx = λ with ε = 0.01: folds at λ = ±(2ε/3)√(ε/3) = ±3.85e-4, a loop much smaller than
    # the steps; a step across the loop lands on the far sheet, and only the tangent's turn
    # (max_angle) tells
    eps = 0.01
    b = trace(lambda x, lam: x**3 - eps * x - lam, np.array([-1.0]), -1.0, 1.0, x_scale=1.0,
              lam_scale=1.0, step=0.1, max_step=0.5)
    np.testing.assert_allclose(b.folds, 2 * eps / 3 * np.sqrt(eps / 3) * np.array([1, -1]), rtol=1e-9)
    assert b.rejected > 0


ZETA, GAMMA, FORCE = 0.05, 0.1, 0.3  # hardening, with a jump between ω ≈ 1.15 and 1.21


def duffing(ab, omega):
    """x'' + 2ζx' + x + γx³ = F cos ωt with x = a cos ωt + b sin ωt: the cos and sin balances
    (the first harmonic of x³ is ¾A²x, A² = a² + b²)."""
    a, b = ab
    k = 1 - omega**2 + 0.75 * GAMMA * (a**2 + b**2)
    return jnp.stack([k * a + 2 * ZETA * omega * b - FORCE, k * b - 2 * ZETA * omega * a])


def duffing_folds():
    """The ω where A²[(1 − ω² + ¾γA²)² + (2ζω)²] = F², a cubic in p = A², has a double
    positive root: the zeros of its discriminant, a polynomial in w = ω²."""
    c, w = 0.75 * GAMMA, Polynomial([0.0, 1.0])
    a3, a2, a0 = Polynomial([c * c]), 2 * c * (1 - w), Polynomial([-FORCE**2])
    a1 = (1 - w) ** 2 + 4 * ZETA**2 * w
    disc = 18 * a3 * a2 * a1 * a0 - 4 * a2**3 * a0 + a2**2 * a1**2 - 4 * a3 * a1**3 - 27 * a3**2 * a0**2
    folds = []
    for r in disc.roots():
        if abs(r.imag) < 1e-12 and r.real > 0:
            p = np.roots([c * c, 2 * c * (1 - r.real), (1 - r.real) ** 2 + 4 * ZETA**2 * r.real, -FORCE**2])
            p = np.sort(p[np.abs(p.imag) < 1e-6].real)
            if np.min(np.diff(p)) < 1e-3 * p.max() and p.min() > 0:  # a positive double root
                folds.append(np.sqrt(r.real))
    return np.array(folds)


def test_duffing_harmonic_balance_folds_match_the_frequency_response_equation():
    expected = duffing_folds()
    assert expected.size == 2  # the data have a jump, so the test sees two folds
    b = trace(duffing, np.array([0.4, 0.0]), 0.5, 2.0, x_scale=1.0, lam_scale=1.0)
    p = np.sum(b.x**2, axis=1)
    fre = p * ((1 - b.lam**2 + 0.75 * GAMMA * p) ** 2 + (2 * ZETA * b.lam) ** 2) - FORCE**2
    assert np.max(np.abs(fre)) < 1e-12
    # up the upper sheet past the linear resonance, the jump-down fold first, then back
    np.testing.assert_allclose(b.folds, np.sort(expected)[::-1], rtol=1e-9)
    assert b.lam[-1] == 2.0 and p[np.argmax(p)] > 6.0  # over the peak, A² ≈ 6 at the top fold


def gear_units(x, rpm):
    """The S-curve in a mesh's units: x [m] ~ 1e-6, λ [rpm] ~ 1e3, R in N (100 N per unit)."""
    u = x / 1e-6
    return 100.0 * (u**3 - 3 * u - rpm / 1e3)


def test_scaled_variables_find_the_folds_in_gear_units():
    b = trace(gear_units, np.array([-2.2e-6]), -4000.0, 4000.0, x_scale=1e-6, lam_scale=1e3)
    np.testing.assert_allclose(b.folds, [2000.0, -2000.0], rtol=1e-12)
    np.testing.assert_allclose(b.fold_x[:, 0], [-1e-6, 1e-6], rtol=1e-6)
    assert np.max(np.abs(gear_units(b.x[:, 0], b.lam))) < 1e-9
    # x left unscaled: in x [m] the curve is a flat line in λ with a sharp corner at each fold,
    # where the corrector fails
    with pytest.raises(ContinuationError) as info:
        trace(gear_units, np.array([-2.2e-6]), -4000.0, 4000.0, x_scale=1.0, lam_scale=1e3)
    assert info.value.branch.folds.size == 0 and info.value.branch.lam.max() <= 2000.0 + 1e-6


def test_an_x_scale_per_unknown():
    """Three unknowns of sizes 1e-6, 1e-3 and 1e2, each tied to the S-curve's u."""
    size = np.array([1e-6, 1e-3, 1e2])

    def residual(x, rpm):
        u = x / size
        return jnp.stack([u[0] ** 3 - 3 * u[0] - rpm / 1e3, u[1] - u[0], u[2] + u[0] ** 2])

    x0 = size * np.array([-2.2, -2.2, -4.84])
    b = trace(residual, x0, -4000.0, 4000.0, x_scale=size, lam_scale=1e3)
    np.testing.assert_allclose(b.folds, [2000.0, -2000.0], rtol=1e-12)
    np.testing.assert_allclose(b.fold_x, [[-1e-6, -1e-3, -1e2], [1e-6, 1e-3, -1e2]], rtol=1e-6)


def test_the_hermite_fallback_is_exact_for_a_cubic():
    # μ(σ) = −(σ − 0.3)² + 0.1 σ³ on [0, 1]: its Hermite interpolant is itself
    mu = lambda s: -((s - 0.3) ** 2) + 0.1 * s**3  # noqa: E731
    dmu = lambda s: -2 * (s - 0.3) + 0.3 * s**2  # noqa: E731
    s = np.roots([0.3, -2.0, 0.6])
    s = s[(s > 0) & (s < 1)][0]
    assert _hermite_extremum(1.0, mu(0.0), mu(1.0), dmu(0.0), dmu(1.0)) == pytest.approx(mu(s), abs=1e-14)


def test_a_branch_that_ends_fails_at_min_step():
    # x = √(1 − λ) ends at λ = 1 with a vertical tangent, and has no solution beyond
    with pytest.raises(ContinuationError) as info:
        trace(lambda x, lam: x - jnp.sqrt(1 - lam), np.array([1.0]), 0.0, 2.0, x_scale=1.0, lam_scale=1.0,
              min_step=1e-5)
    message = str(info.value)
    assert "failed to turn the fold near λ = 1 " in message and "min_step = 1e-05" in message
    assert isinstance(info.value, IntegrationError)
    b = info.value.branch
    assert b.lam[-1] == pytest.approx(1.0, abs=1e-8) and b.rejected > 0 and b.folds.size == 0


def test_a_branch_that_turns_back_for_good_stops_at_max_points():
    # x² + λ = 0: one fold at λ = 0, beyond which λ never reaches lam_end = 1
    with pytest.raises(ContinuationError, match=r"max_points = 40 points.*lam_end = 1\b") as info:
        trace(lambda x, lam: x**2 + lam, np.array([-1.1]), -1.0, 1.0, x_scale=1.0, lam_scale=1.0,
              max_points=40)
    b = info.value.branch
    assert len(b.lam) == 40 and abs(b.folds[0]) < 1e-12 and abs(b.fold_x[0, 0]) < 1e-6
    assert np.all(b.lam <= 1e-12) and np.max(np.abs(b.x[:, 0] ** 2 + b.lam)) < 1e-12


def test_a_start_without_a_solution_is_refused():
    with pytest.raises(ContinuationError, match="the start does not converge to a solution at lam0 = 0"):
        trace(lambda x, lam: x**2 + 1 + lam, np.array([0.5]), 0.0, 1.0, x_scale=1.0, lam_scale=1.0)


@pytest.mark.parametrize("change, needles", [
    (dict(x0=np.array([np.nan])), ["x0 = [nan] is not a finite number"]),
    (dict(x0=np.zeros((1, 1))), ["x0 has shape (1, 1)", "expected (n,)"]),
    (dict(lam0=np.inf), ["lam0 = inf is not a finite number"]),
    (dict(lam_end=-4.0), ["lam_end = -4 equals lam0"]),
    (dict(x_scale=-1.0), ["x_scale = -1.0 is out of range; valid range: > 0"]),
    (dict(x_scale=np.ones(3)), ["x_scale has shape (3,)", "expected () or (1,)"]),
    (dict(lam_scale=0.0), ["lam_scale = 0.0 is out of range; valid range: > 0"]),
    (dict(step=0.5), ["step = 0.5 is out of range; valid range: [1e-06, 0.2]"]),
    (dict(step=1e-7), ["step = 1e-07 is out of range; valid range: [1e-06, 0.2]"]),
    (dict(min_step=0.0), ["min_step = 0.0 is out of range; valid range: > 0"]),
    (dict(max_step=1e-7), ["max_step = 1e-07 is out of range; valid range: >= 1e-06"]),
    (dict(max_points=1), ["max_points = 1; valid: an integer >= 2"]),
    (dict(max_points=2.5), ["max_points = 2.5; valid: an integer >= 2"]),
    (dict(newton_steps=0), ["newton_steps = 0; valid: an integer >= 1"]),
    (dict(tol=-1e-9), ["tol = -1e-09 is out of range; valid range: > 0"]),
    (dict(max_angle=2.0), ["max_angle = 2.0 is out of range; valid range: (0, 1.5708] rad"]),
])
def test_bad_arguments_are_refused_before_anything_is_traced(change, needles):
    calls = []

    def residual(x, lam):
        calls.append(1)
        return s_curve(x, lam)

    args = dict(x0=np.array([-2.2]), lam0=-4.0, lam_end=4.0, x_scale=1.0, lam_scale=1.0)
    args.update(change)
    with pytest.raises(ModelError) as info:
        trace(residual, args.pop("x0"), args.pop("lam0"), args.pop("lam_end"), **args)
    for needle in needles:
        assert needle in str(info.value)
    assert not calls


def test_a_residual_of_the_wrong_shape_is_refused():
    with pytest.raises(ModelError, match=r"residual\(x0, lam0\) has shape \(2,\); expected \(1,\)"):
        trace(lambda x, lam: jnp.concatenate([x, x]) - lam, np.array([0.0]), 0.0, 1.0, x_scale=1.0,
              lam_scale=1.0)
