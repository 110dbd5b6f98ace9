"""The mesh with backlash (docs/theory.md §15): the force law, both engines against the linear mesh
where the teeth never separate, and both engines' hysteresis loops against an independent
integration of the one-degree-of-freedom mesh oscillator (``kahraman_singh``)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from kahraman_singh import Params, refine_jump, response_curve
from systems import MESH_OSCILLATOR, line_inertia, mesh_oscillator

import gearjax as gj
from gearjax import _backlash as backlash
from gearjax import _harmonic as harmonic
from gearjax._response_curve import UnresolvedContactWarning

RB = 0.045 * np.cos(np.radians(20.0))  # the oscillator's base radius [m]
TORQUE = 10.0
STATIC = TORQUE / RB / MESH_OSCILLATOR["kg"]  # its static approach x_s [m]
MASS = 1 / np.sum(RB**2 / line_inertia())
RPM_N = np.sqrt(MESH_OSCILLATOR["kg"] / MASS) / (2 * np.pi) * 60 / MESH_OSCILLATOR["teeth"]
"""The speed [rpm] whose mesh frequency is the oscillator's natural frequency."""


ERROR = 0.1 * STATIC
"""The transmission error's amplitude: a softening loop at 0.93–0.97 of ``RPM_N``, on the drive
flanks alone (b = 3 x_s), that 16 harmonics resolve (a larger error adds back-flank sheets)."""


def loop_system(**kw):
    """The oscillator with its hysteresis loop: e = 0.1 x_s, b = 3 x_s."""
    return mesh_oscillator(torque=TORQUE, error=ERROR, backlash=3 * STATIC, **kw)


def reference():
    """The same oscillator as ``kahraman_singh.Params``: gearjax's mesh damper c = 2 ζm √(k̄ me)
    takes me from the gears' own polar inertias (docs/theory.md §10.4)."""
    gears = MESH_OSCILLATOR["polar_inertia"] / (2 * RB**2)
    return Params(mass=MASS, stiffness=MESH_OSCILLATOR["kg"],
                  damping=2 * MESH_OSCILLATOR["mesh_ratio"] * np.sqrt(MESH_OSCILLATOR["kg"] * gears),
                  force=TORQUE / RB, backlash=3 * STATIC, error_amplitude=ERROR)


def omega(rpm):
    return np.asarray(rpm) * np.pi / 30 * MESH_OSCILLATOR["teeth"]


@pytest.fixture(scope="module")
def jumps():
    """The reference's jump speeds [rpm]: the up-sweep's (jump up) and the down-sweep's (jump
    down), bisected to 1e-5 (0.9675 and 0.9303 of ``RPM_N``)."""
    params = reference()
    grid = np.linspace(0.85, 1.1, 26) * RPM_N
    out = {}
    for direction in ("up", "down"):
        curve = response_curve(params, omega(grid), direction=direction)
        out[direction] = refine_jump(params, curve, rtol=1e-5).omega / omega(1.0)
    return out


def test_law_is_the_piecewise_law_and_its_slope():
    """f_s → f away from the kinks (37 s), p for b = 0 to round-off, and f_s′ is f_s's derivative."""
    b, s = 3e-6, 1e-9
    p = jnp.array([5e-6, 1e-6, -1e-6, -2.9e-6, -3.1e-6, -8e-6])
    f, slope = backlash.law(p, b, s)
    np.testing.assert_allclose(f, jnp.where(p > 0, p, jnp.where(p > -b, 0.0, p + b)), rtol=0, atol=1e-21)
    np.testing.assert_allclose(slope, jnp.where((p > 0) | (p < -b), 1.0, 0.0), rtol=0, atol=1e-16)
    q = jnp.linspace(-5e-6, 2e-6, 41)
    np.testing.assert_allclose(backlash.law(q, 0.0, s)[0], q, rtol=1e-15, atol=0)
    grad = jax.vmap(jax.grad(lambda x: backlash.law(x, b, 1e-7)[0]))(q)
    np.testing.assert_allclose(grad, backlash.law(q, b, 1e-7)[1], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("method", ["time", "harmonic"])
def test_a_mesh_that_never_separates_equals_the_linear_mesh(method):
    """Backlash 1 mm (never on the back flanks) and a load that keeps the drive flanks in
    contact: every statistic equals the linear mesh's to 1e-9."""
    linear = gj.simulate(mesh_oscillator(contact="linear", torque=200.0), rpm=300.0, method=method)
    contact = gj.simulate(mesh_oscillator(torque=200.0, backlash=1e-3), rpm=300.0, method=method)
    a, b = linear.summary(), contact.summary()
    assert b["separation_fraction"] == 0 and b["back_contact_fraction"] == 0
    for key in ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_mean_n", "mesh_force_min_n"):
        assert b[key] == pytest.approx(a[key], rel=1e-9), key
    np.testing.assert_allclose(contact.oloa, linear.oloa, rtol=0, atol=1e-9 * np.ptp(linear.oloa))


def test_time_engine_sweeps_find_both_branches_of_the_loop(jumps):
    """Up- and down-sweeps of the time engine against the reference's: the same branch at every
    speed (RMS within 3 %: the oscillator's shafts and bearings are stiff, not rigid, and its
    mesh mode sits 0.1 % below the one-degree-of-freedom ωn, which near the resonance moves the
    RMS by 1–2 %), and each jump within 1 % of the reference's — on its branch 1 % before,
    jumped 1 % after."""
    system = loop_system()
    params = reference()
    up, down = jumps["up"], jumps["down"]
    for direction, speeds in (("up", [0.85 * RPM_N, 0.92 * RPM_N, 0.99 * up, 1.01 * up]),
                              ("down", [1.08 * RPM_N, 0.95 * RPM_N, 1.01 * down, 0.99 * down])):
        order = np.argsort(speeds)
        result = gj.sweep(system, np.asarray(speeds)[order], method="time", direction=direction)
        rms = np.asarray(result.stats["dte_rms_m"])[np.argsort(order)]
        truth = response_curve(params, omega(np.sort(speeds)), direction=direction).rms[np.argsort(order)]
        np.testing.assert_allclose(rms, truth, rtol=3e-2, err_msg=direction)
        before, after = rms[2], rms[3]
        assert after > 1.2 * before if direction == "up" else after < before / 1.2, (direction, rms)


@pytest.fixture(scope="module")
def curve():
    """The harmonic engine's response curve of the loop, 16 harmonics (the default smoothing,
    0.01 µm, which 16 harmonics do not resolve: ``test_unresolved_contact_is_warned_about``)."""
    with pytest.warns(UnresolvedContactWarning, match=r"pair 'pair'.* 16 harmonics.*0\.01 µm"):
        return gj.response_curve(loop_system(), 0.9 * RPM_N, 1.05 * RPM_N, harmonics=16)


def test_unresolved_contact_is_warned_about(curve):
    """With the default smoothing, 0.01 µm, the approach steps by 1.25 µm between two of the 72
    time samples near a kink (125 s, ``_backlash.RESOLUTION`` is 10): the curve says so, in its
    JSON too, and the warning (given by the ``curve`` fixture) names what to do."""
    assert not curve.resolved and curve.contact_smoothing_m == 1e-8
    assert curve.approach_step_m > 50 * curve.contact_smoothing_m
    data = curve.to_json()
    assert data["resolved"] is False and data["approach_step_m"] == curve.approach_step_m
    message = curve.resolution_warning("pair 'pair'")
    assert "raise pair.contact_smoothing_um to at least 0.13 µm, or --harmonics to about" in message


def test_kink_step_is_the_largest_step_near_a_kink():
    """Steps of the approach near p = 0 or p = −b only; none near either, or b = 0: 0."""
    b, s = 3e-6, 1e-9
    p = np.array([2e-6, 5e-7, -2e-7, -2.9e-6, -3.1e-6, -2.6e-6, -1e-6, -1e-7, 3e-7, 1e-6])
    assert backlash.kink_step(p, b, s) == pytest.approx(7e-7)  # 5e-7 → −2e-7, not −2e-7 → −2.9e-6
    assert backlash.kink_step(p[[0]].repeat(3) + [0.0, 1e-6, 2e-6], b, s) == 0.0
    assert backlash.kink_step(p, 0.0, s) == 0.0


def test_harmonic_response_curve_folds_and_stability(jumps, curve):
    """The harmonic engine's response curve: its two outer folds within 1 % of the reference's
    jump speeds, unstable points only between them, and its points outside them on the
    reference's (5 %: next to the folds the 0.1 % lower mesh mode moves the RMS most). (16
    harmonics add small spurious folds on the unstable sheet: docs/theory.md §15.5.)"""
    folds = np.sort(curve.folds_rpm)
    assert folds[0] == pytest.approx(jumps["down"], rel=1e-2)
    assert folds[-1] == pytest.approx(jumps["up"], rel=1e-2)
    unstable = curve.rpm[~curve.stable]
    assert unstable.size and folds[0] * 0.999 <= unstable.min() and unstable.max() <= folds[-1] * 1.001
    params = reference()
    outside = curve.stable & ((curve.rpm < folds[0]) | (curve.rpm > folds[-1]))  # one steady state
    for rpm, rms in zip(curve.rpm[outside][::4], curve.dte_rms_m[outside][::4]):
        # each branch of the reference followed to this speed in small steps
        lower = response_curve(params, omega(np.linspace(0.88 * RPM_N, rpm, 8)), direction="up").rms[-1]
        upper = response_curve(params, omega(np.linspace(rpm, 1.08 * RPM_N, 8)), direction="down").rms[0]
        assert min(abs(rms - lower), abs(rms - upper)) < 5e-2 * rms, rpm


def test_gradient_through_the_contact_law():
    """d(DTE RMS)/d(torque) and d/d(error amplitude) of a separating steady state (harmonic
    engine, past the loop where it is the only one) against central differences of the engine
    itself. (The backlash itself does not matter while the back flanks stay apart.)"""
    system = loop_system()
    settings = gj.Settings(harmonics=16)
    speed = 1.0 * RPM_N * np.pi / 30
    run = gj._simulate.plan(system, settings, np.array([speed]))

    def rms(torque, error):
        profile = dataclasses.replace(system.pairs[0].profile_errors[0], amplitude=error)
        errors = (profile, system.pairs[0].profile_errors[1])
        pair = dataclasses.replace(system.pairs[0], profile_errors=errors)
        return gj.steady_state(dataclasses.replace(system, pairs=(pair,), torque=torque), settings, run,
                               speed)["dte_rms_m"]

    x0 = (TORQUE, ERROR)
    stats = gj.steady_state(system, settings, run, speed)
    assert int(stats["status"]) == 0 and float(stats["separation_fraction"]) > 0.1
    # an ordinary point: no real Floquet multiplier at all (the fold test's measure is inf)
    assert float(stats["fold_margin"]) > harmonic.FOLD
    grad = jax.grad(rms, argnums=(0, 1))(*x0)
    for k in range(2):
        h = 1e-4 * x0[k]
        up, down = list(x0), list(x0)
        up[k], down[k] = x0[k] + h, x0[k] - h
        assert float(grad[k]) == pytest.approx(float((rms(*up) - rms(*down)) / (2 * h)), rel=1e-5), k


def test_fold_margin_measures_real_multipliers_only():
    """|μ − 1| of the real multiplier nearest +1; a complex pair near +1 (an undamped mode at a
    multiple of the mesh frequency) is no fold; none real: inf."""
    pair = np.exp(np.array([1e-3j, -1e-3j]))
    assert float(harmonic.fold_margin(jnp.asarray([*pair, 0.5, 1.02, -0.999]))) == pytest.approx(0.02)
    assert float(harmonic.fold_margin(jnp.asarray([*pair, 0.3 + 0.1j]))) == np.inf


def test_sensitivity_at_a_fold_is_refused(curve):
    """At the up-sweep's fold of the harmonic curve (the end of the lower branch, which the
    harmonic engine reaches from the linear mesh's state) the steady state's real multiplier is
    within ``_harmonic.FOLD`` of +1 (measured 0.021; 0.011 at 1e-4 of the speed before it, and
    no real multiplier at all at 0.96 of ``RPM_N``): the gradient is refused, naming the fold.
    At the down-sweep's fold the engine's steady state is the lower branch, an ordinary point."""
    fold = float(np.max(curve.folds_rpm))
    with pytest.raises(gj.IntegrationError, match=r"at a fold \(turning point\) of the response curve"):
        gj.sensitivity(loop_system(), ["system.torque_nm", "pair.profile_error_um"], rpm=fold, harmonics=16)


def test_cli_sensitivity_at_a_fold_exits_3_naming_it(monkeypatch, tmp_path):
    """The command line's wiring of that failure (the library call stood in for: the real one
    is ``test_sensitivity_at_a_fold_is_refused``): exit 3 and the reason on stderr."""
    import contextlib
    import io

    import gearjax._sensitivity as sensitivity_module
    from gearjax._cli import main
    from gearjax._simulate import AT_FOLD, failure_reason

    def at_the_fold(*args, **kw):
        raise gj.IntegrationError(f"the dte_rms response (run index [0]): {failure_reason([AT_FOLD])}")

    monkeypatch.setattr(sensitivity_module, "sensitivity", at_the_fold)
    path = tmp_path / "loop.toml"
    path.write_text(gj.model_to_toml(loop_system()), encoding="utf-8")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["sensitivity", str(path), "--params", "system.torque_nm", "--rpm", "330"])
    assert code == 3
    assert err.getvalue().startswith("gearjax: error: ") and "at a fold (turning point)" in err.getvalue()


@pytest.mark.parametrize("change, message", [
    (dict(backlash=-1e-6), "backlash"),
    (dict(contact_smoothing=0.0), "contact_smoothing"),
    (dict(contact_smoothing=1e-5), "contact_smoothing"),
    (dict(backlash=2e-8, contact_smoothing=1e-8), "below 4"),
    (dict(contact="hertz"), "contact"),
])
def test_bad_contact_input(change, message):
    with pytest.raises(gj.ModelError, match=message):
        dataclasses.replace(mesh_oscillator().pairs[0], **change)


def test_bad_sweep_and_curve_input():
    system = loop_system()
    with pytest.raises(gj.ModelError, match="direction"):
        gj.sweep(system, [300.0], direction="sideways")
    with pytest.raises(gj.ModelError, match="method='time'"):
        gj.sweep(system, [300.0], direction="up")
    with pytest.raises(gj.ModelError, match="rpm_start"):
        gj.response_curve(system, 300.0, 300.0)
    with pytest.raises(gj.ModelError, match="rpm_start"):
        gj.response_curve(system, -1.0, 300.0)
