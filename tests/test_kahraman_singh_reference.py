"""Tests of the independent single-degree-of-freedom backlash reference (tests/kahraman_singh.py):
its linear limit against the closed form, its flanks, the softening hysteresis loop of its default
parameters, the convergence of its accuracy controls and the agreement of its two integrators,
and energy conservation with the closed-form free period of the conservative backlash oscillator."""

import math

import numpy as np
import pytest
from kahraman_singh import (
    Params,
    default_params,
    integrate,
    jumps,
    linear_rms,
    refine_jump,
    response_curve,
)
from scipy.optimize import brentq

P = default_params()
XS = P.static_deflection
WN = P.omega_n
RATIOS = np.linspace(0.5, 1.5, 41)  # ωm/ωn, steps of 0.025
# The jumps of the default case (module docstring of kahraman_singh), bisected to 1e-5.
JUMP_UP_SWEEP, JUMP_DOWN_SWEEP = 0.88821, 0.72082


def linear_state(params, omega):
    """(x, ẋ) at t = 0 on the linear steady state x = F̄/k̄ + A|H| sin(ωt + φ + ∠H)."""
    k, m, c = params.stiffness, params.mass, params.damping
    h = k / (k - m * omega**2 + 1j * c * omega)
    a, ph = params.error_amplitude * abs(h), params.error_phase + np.angle(h)
    return params.static_deflection + a * math.sin(ph), a * omega * math.cos(ph)


@pytest.fixture(scope="module")
def sweeps():
    omegas = RATIOS * WN
    return response_curve(P, omegas, "up"), response_curve(P, omegas, "down")


@pytest.mark.parametrize("backlash", [3 * XS, np.inf])
@pytest.mark.parametrize("contact_only", [True, False])
def test_linear_limit_matches_the_closed_form(backlash, contact_only):
    """Under a load that keeps the teeth in contact (F̄ = 30 x the default, p > 0 always) the
    mesh is linear: RMS = |k̄A|/|k̄ − m_e ω² + icω|/√2, a sinusoid (peak-to-peak = 2√2 RMS) about
    F̄/k̄, with no separation, whichever the damping law and the backlash."""
    params = P.replace(force=30 * P.force, backlash=backlash, damping_in_contact_only=contact_only,
                       error_phase=0.7)
    k, m, c, A = params.stiffness, params.mass, params.damping, params.error_amplitude
    for ratio in (0.5, 0.9, 1.0, 1.1, 2.0):
        omega = ratio * WN
        run = integrate(params, omega, params.static_deflection, 0.0, 170, record=20)
        h = k / (k - m * omega**2 + 1j * c * omega)
        closed = abs(k * A) / abs(k - m * omega**2 + 1j * c * omega) / math.sqrt(2)
        assert run.rms == pytest.approx(closed, rel=1e-9)
        assert linear_rms(params, omega) == pytest.approx(closed, rel=1e-15)
        # the time history too (phase included): x = F̄/k̄ + Im(H A e^{i(ωt + φ)})
        history = params.static_deflection + (h * A * np.exp(1j * (omega * run.t + 0.7))).imag
        np.testing.assert_allclose(run.x, history, rtol=0, atol=1e-9 * A)
        assert run.ptp == pytest.approx(2 * math.sqrt(2) * run.rms, rel=1e-9)
        assert run.mean == pytest.approx(params.static_deflection, rel=1e-12)
        assert run.separation == 0 and run.back_contact == 0 and run.crossings == 0


def test_linear_limit_by_the_ivp_integrator():
    params = P.replace(force=30 * P.force)
    run = integrate(params, WN, params.static_deflection, 0.0, 60, record=10, method="ivp")
    assert run.rms == pytest.approx(linear_rms(params, WN), rel=1e-6)


def test_huge_backlash_separates_but_never_reaches_the_back_flank():
    """At resonance under the light default load the teeth separate every period; with a
    backlash of 1000 x_s (or none at all: b = ∞) the back flank is never reached, while with
    b = x_s the same motion does reach it (so the zero is not vacuous)."""
    for backlash in (1e3 * XS, np.inf):
        run = integrate(P.replace(backlash=backlash), WN, XS, 0.0, 170, record=20)
        assert run.separation > 0.2
        assert run.impacts == 1.0
        assert run.back_contact == 0.0 and run.back_impacts == 0.0
        assert run.min > -10 * XS
    near = integrate(P.replace(backlash=XS), 0.9 * WN, XS, 0.0, 170, record=20)
    assert near.back_contact > 0.1 and near.back_impacts == 1.0


def test_separation_starts_at_the_closed_form_grazing_frequency():
    """On the linear branch p = x − e has amplitude A|H − 1| about x_s, H = k̄/(k̄ − m_e ω² + icω):
    just below the frequency where it equals x_s the motion never separates, just above it does."""
    k, m, c = P.stiffness, P.mass, P.damping

    def p_amplitude(w):
        return P.error_amplitude * abs(k / (k - m * w**2 + 1j * c * w) - 1)

    graze = brentq(lambda w: p_amplitude(w) - XS, 0.8 * WN, 0.9 * WN)
    assert graze / WN == pytest.approx(0.88391, abs=1e-5)
    below = integrate(P, graze * (1 - 1e-3), *linear_state(P, graze * (1 - 1e-3)), 170, record=20)
    above = integrate(P, graze * (1 + 1e-3), *linear_state(P, graze * (1 + 1e-3)), 170, record=20)
    assert below.separation == 0.0 and below.rms == pytest.approx(linear_rms(P, below.omega_m), 1e-12)
    assert above.separation > 1e-3 and above.impacts == 1.0


def test_default_parameters_show_a_softening_hysteresis_loop(sweeps):
    """Up and down sweeps agree outside the loop and differ inside it; the up-sweep jumps up at a
    higher frequency than the down-sweep jumps down (softening), at the documented frequencies."""
    up, down = sweeps
    np.testing.assert_array_equal(up.omega, RATIOS * WN)
    np.testing.assert_array_equal(down.omega, RATIOS * WN)
    ju, jd = jumps(up.omega, up.rms), jumps(down.omega, down.rms)
    assert ju.omega > jd.omega
    assert up.rms[ju.index + 1] > 1.3 * up.rms[ju.index]        # jump up on the way up
    assert down.rms[jd.index] < down.rms[jd.index + 1] / 1.3    # jump down on the way down
    assert RATIOS[ju.index] < JUMP_UP_SWEEP < RATIOS[ju.index + 1]
    assert RATIOS[jd.index] < JUMP_DOWN_SWEEP < RATIOS[jd.index + 1]
    band = np.zeros(len(RATIOS), bool)
    band[jd.index + 1: ju.index + 1] = True
    assert band.sum() == 7
    assert np.all(down.rms[band] > 1.3 * up.rms[band])
    np.testing.assert_allclose(up.rms[~band], down.rms[~band], rtol=1e-9)
    # inside the loop: the linear branch (sweeping up) and single-sided impacts (sweeping down)
    np.testing.assert_allclose(up.rms[band], linear_rms(P, up.omega[band]), rtol=1e-9)
    assert np.all(up.separation[band] == 0)
    assert np.all(down.separation[band] > 0.4) and np.all(down.impacts[band] == 1)
    assert np.all(up.back_contact == 0) and np.all(down.back_contact == 0)


def test_refined_jumps_match_the_documented_frequencies(sweeps):
    up, down = sweeps
    ru, rd = refine_jump(P, up, rtol=1e-4), refine_jump(P, down, rtol=1e-4)
    assert abs(ru.after - ru.before) <= 1e-4 * ru.omega
    assert ru.rms_after > 1.3 * ru.rms_before and rd.rms_after < rd.rms_before / 1.3
    assert ru.omega / WN == pytest.approx(JUMP_UP_SWEEP, rel=1e-4)
    assert rd.omega / WN == pytest.approx(JUMP_DOWN_SWEEP, rel=1e-4)


@pytest.mark.parametrize("branch", [0, 1], ids=["up-sweep", "down-sweep"])
def test_accuracy_controls_converge_inside_the_loop(sweeps, branch):
    """At ωm = 0.8 ωn on either branch: the exact integrator with its crossing-scan grid doubled,
    and the ivp one with its tolerance halved, change the RMS by < 1e-6 (in fact ~1e-14 and
    ~1e-10), and the two integrators agree."""
    curve = sweeps[branch]
    i = int(np.argmin(abs(RATIOS - 0.8)))
    omega, x0, v0 = curve.omega[i], curve.x_end[i], curve.v_end[i]
    exact = integrate(P, omega, x0, v0, 40, record=20)
    assert exact.rms == pytest.approx(curve.rms[i], rel=1e-9)  # the sweep's point had settled
    fine = integrate(P, omega, x0, v0, 40, record=20, scan=128)
    assert abs(fine.rms / exact.rms - 1) < 1e-12
    ivp = integrate(P, omega, x0, v0, 40, record=20, method="ivp", rtol=1e-10)
    ivp_fine = integrate(P, omega, x0, v0, 40, record=20, method="ivp", rtol=5e-11)
    assert abs(ivp_fine.rms / ivp.rms - 1) < 1e-6
    for run in (ivp, ivp_fine):
        assert run.rms == pytest.approx(exact.rms, rel=1e-8)
        assert run.max == pytest.approx(exact.max, rel=1e-8)
        assert run.separation == pytest.approx(exact.separation, abs=1e-9)
        assert run.impacts == exact.impacts


def test_integrators_agree_with_double_sided_impacts_and_with_damping_in_separation():
    """b = x_s at 0.9 ωn (from rest: the impacting branch, reaching the back flank), and the
    damper acting in separation too (the 1990 form): closed form and solve_ivp agree."""
    for params, back in ((P.replace(backlash=XS), True), (P.replace(damping_in_contact_only=False), False)):
        settled = integrate(params, 0.9 * WN, XS, 0.0, 150, record=10)
        exact = integrate(params, 0.9 * WN, settled.x_end, settled.v_end, 30, record=20)
        ivp = integrate(params, 0.9 * WN, settled.x_end, settled.v_end, 30, record=20, method="ivp")
        assert exact.separation > 0.05
        assert (exact.back_contact > 0.1) == back
        assert ivp.rms == pytest.approx(exact.rms, rel=1e-8)
        assert ivp.back_contact == pytest.approx(exact.back_contact, abs=1e-9)
        assert ivp.impacts == exact.impacts and ivp.back_impacts == exact.back_impacts


@pytest.mark.parametrize("method", ["exact", "ivp"])
def test_conservative_free_vibration_keeps_its_energy(method):
    """c = 0, A = 0, F̄ = 0, released at rest at x = X = b/2 in drive contact: a quarter
    oscillation to p = 0, flight across the gap at ωn X, half an oscillation on the back flank,
    flight back, quarter oscillation: period (2π + 2b/X)/ωn. With ωm set to that period, every
    mesh period holds one cycle: separation 2b/X / (2π + 2b/X) of the time, back contact
    π/(2π + 2b/X), two impacts; and ½ m_e ẋ² + k̄ ∫f stays constant."""
    params = P.replace(damping=0.0, error_amplitude=0.0, force=0.0)
    b, X = params.backlash, 0.5 * params.backlash
    cycle = (2 * np.pi + 2 * b / X) / WN
    run = integrate(params, 2 * np.pi / cycle, X, 0.0, 30, samples_per_period=64, record=30,
                    method=method)
    k, x = params.stiffness, run.x
    potential = np.where(x > 0, 0.5 * k * x**2, np.where(x < -b, 0.5 * k * (x + b) ** 2, 0.0))
    energy = 0.5 * params.mass * run.v**2 + potential
    e0 = 0.5 * k * X**2
    tol = 1e-12 if method == "exact" else 1e-8
    assert np.max(np.abs(energy / e0 - 1)) < tol
    assert run.separation == pytest.approx(2 * b / X / (2 * np.pi + 2 * b / X), abs=tol)
    assert run.back_contact == pytest.approx(np.pi / (2 * np.pi + 2 * b / X), abs=tol)
    assert run.impacts == 2.0 and run.back_impacts == 1.0
    assert run.max == pytest.approx(X, rel=tol) and run.min == pytest.approx(-b - X, rel=tol)


@pytest.mark.parametrize("phase", [0.0, 1.0])
def test_rectangular_stiffness_wave_exact_matches_ivp(phase):
    """k(t) of a spur pair with εα = 1.6: levels k̄·2/1.6 for 60 % of the period and k̄·1/1.6
    (mean k̄); the piecewise closed form and solve_ivp agree through separations."""
    params = P.replace(contact_ratio=1.6, stiffness_phase=phase)
    t = np.linspace(0, 1, 100_000, endpoint=False) * 2 * np.pi / WN
    k = params.stiffness_at(t, WN)
    assert k.mean() == pytest.approx(P.stiffness, rel=1e-4)
    assert set(np.unique(k)) == {P.stiffness / 1.6, 2 * P.stiffness / 1.6}
    exact = integrate(params, 0.9 * WN, XS, 0.0, 40, record=10)
    ivp = integrate(params, 0.9 * WN, XS, 0.0, 40, record=10, method="ivp")
    assert exact.separation > 0.05
    assert ivp.rms == pytest.approx(exact.rms, rel=1e-8)
    assert ivp.separation == pytest.approx(exact.separation, abs=1e-9)
    # an integer contact ratio is a constant stiffness
    whole = integrate(P.replace(contact_ratio=2.0), 0.8 * WN, XS, 0.0, 40, record=10)
    const = integrate(P, 0.8 * WN, XS, 0.0, 40, record=10)
    assert whole.rms == pytest.approx(const.rms, rel=1e-12)


def harmonic_balance(params, omega, n=30):
    """Fourier coefficients X_j, j = −n..n, of the periodic response of the linear mesh with
    harmonic stiffness (always in contact): (−m_e j²ω² + icjω)X_j + Σ K_{j−l}(X_l − E_l) = F̄δ_j0,
    K_0 = k̄, K_{±r} = k̄ αr e^{±iψr}/2, E_{±1} = A e^{±iφ}/(±2i)."""
    j = np.arange(-n, n + 1)
    kf = np.zeros(4 * n + 1, complex)  # K_d at index d + 2n
    kf[2 * n] = params.stiffness
    for r, alpha, psi in params.stiffness_harmonics:
        kf[2 * n + r] += params.stiffness * alpha * np.exp(1j * psi) / 2
        kf[2 * n - r] += params.stiffness * alpha * np.exp(-1j * psi) / 2
    K = kf[(j[:, None] - j[None, :]) + 2 * n]
    E = np.zeros(2 * n + 1, complex)
    E[n + 1] = params.error_amplitude * np.exp(1j * params.error_phase) / 2j
    E[n - 1] = np.conj(E[n + 1])
    rhs = K @ E
    rhs[n] += params.force
    X = np.linalg.solve(np.diag(-params.mass * (j * omega) ** 2 + 1j * params.damping * j * omega) + K, rhs)
    return j, X


def test_harmonic_stiffness_matches_harmonic_balance_in_the_linear_limit():
    """k(t) = k̄(1 + 0.2 cos(ωm t + 0.3) + 0.05 cos 2ωm t) under a load that keeps contact: the ivp
    integrator's steady state equals an independent harmonic balance (30 harmonics)."""
    params = P.replace(force=30 * P.force, error_phase=0.4,
                       stiffness_harmonics=((1, 0.2, 0.3), (2, 0.05, 0.0)))
    t = np.linspace(0.0, 1.0, 7, endpoint=False) / WN
    np.testing.assert_allclose(params.stiffness_at(t, WN), P.stiffness * (
        1 + 0.2 * np.cos(WN * t + 0.3) + 0.05 * np.cos(2 * WN * t)), rtol=1e-15)
    omega = 0.8 * WN
    run = integrate(params, omega, params.static_deflection, 0.0, 80, record=10)
    j, X = harmonic_balance(params, omega)
    assert run.separation == 0 and run.crossings == 0
    assert run.rms == pytest.approx(np.sqrt(np.sum(np.abs(X[j != 0]) ** 2)), rel=1e-8)
    assert abs(run.rms / linear_rms(params, omega) - 1) > 1e-2  # the ripple matters
    history = (X[None, :] * np.exp(1j * j[None, :] * omega * run.t[:, None])).sum(axis=1).real
    np.testing.assert_allclose(run.x, history, rtol=0, atol=1e-9 * params.static_deflection)


def test_harmonic_stiffness_runs_on_the_ivp_integrator():
    zero = integrate(P.replace(stiffness_harmonics=((1, 0.0, 0.0),)), 0.8 * WN, XS, 0.0, 40,
                     record=10)
    const = integrate(P, 0.8 * WN, XS, 0.0, 40, record=10)
    assert zero.rms == pytest.approx(const.rms, rel=1e-8)
    params = P.replace(stiffness_harmonics=((1, 0.2, 0.3), (2, 0.05, 0.0)))
    a = integrate(params, 0.9 * WN, XS, 0.0, 40, record=10)
    b = integrate(params, 0.9 * WN, XS, 0.0, 40, record=10, rtol=5e-11)
    assert a.separation > 0.05
    assert abs(b.rms / a.rms - 1) < 1e-6
    with pytest.raises(ValueError, match="ivp"):
        integrate(params, WN, XS, 0.0, 2, method="exact")


def test_crossings_inside_one_scan_cell_are_found():
    """Just past grazing the separations are short (a few % of the period): a scan grid of only
    4 points per period finds them all through the guard's minimum inside a cell, and gives the
    run of the 64-point grid."""
    omega = 0.8848 * WN
    coarse = integrate(P, omega, *linear_state(P, omega), 170, record=20, scan=4)
    fine = integrate(P, omega, *linear_state(P, omega), 170, record=20, scan=64)
    assert 0 < fine.separation < 0.1 and fine.impacts == 1.0
    assert coarse.crossings == fine.crossings
    assert coarse.rms == pytest.approx(fine.rms, rel=1e-12)


def test_jumps_finds_the_largest_relative_step():
    omegas = np.arange(10.0)
    rms = np.array([1.0, 1.1, 1.2, 1.3, 3.0, 2.9, 2.8, 0.5, 0.45, 0.4])
    j = jumps(omegas, rms)
    assert (j.index, j.omega) == (6, 6.5) and j.ratio == pytest.approx(2.3 / 0.5)


def test_parameters_are_checked():
    with pytest.raises(ValueError):
        Params(mass=1.0, stiffness=1.0, damping=0.0, force=0.0, backlash=1.0,
               stiffness_harmonics=((1, 0.1, 0.0),), contact_ratio=1.5)
    with pytest.raises(ValueError):
        P.replace(contact_ratio=0.9)
    with pytest.raises(ValueError):
        response_curve(P, [2.0, 1.0])
    assert P.zeta == pytest.approx(0.05) and P.mass == pytest.approx(1.67774, rel=1e-5)
