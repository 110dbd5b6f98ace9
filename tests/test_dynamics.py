"""Time-domain engine against independent truths: static solve, closed forms,
energy conservation, a frequency-response solve, other integrators."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import gearjax as gj
from gearjax._dynamics import acceleration, mode_count, reduce, static_load
from gearjax._profiles import HarmonicProfile
from gearjax._simulate import IntegrationError, simulate

STEEL = dict(youngs_modulus=206e9, poisson_ratio=0.3, density=7850.0)


def pair_system(*, helix_deg=0.0, kg=2e8, torque=100.0, ecc=0.0, ef=0.0, rpm=600.0,
                bearing=1e8, stiffness_model="constant", zeta=0.03, diameter=0.04):
    """Two shafts, a gear in the middle of each, bearings at the ends (kθz = 0; kz = 0 if spur)."""
    shafts = tuple(gj.Shaft(lengths=[0.1, 0.1], outer_diameters=[diameter] * 2,
                            inner_diameters=[0.0, 0.0], elements=(2, 2), name=n, **STEEL)
                   for n in ("driving shaft", "driven shaft"))
    disks = (gj.Disk(mass=2.0, transverse_inertia=3e-3, polar_inertia=6e-3, shaft=0, node=2,
                     eccentricity=ecc, name="driving gear"),
             gj.Disk(mass=2.0, transverse_inertia=3e-3, polar_inertia=6e-3, shaft=1, node=2,
                     name="driven gear"))
    # A helical mesh pushes its gears axially: the bearings carry that thrust (kz > 0).
    kb = [bearing, bearing, bearing if helix_deg else 0.0, 0.0, 0.0, 0.0]
    bearings = tuple(gj.Bearing(stiffness=kb, shaft=j, node=k) for j in (0, 1) for k in (0, 4))
    pair = gj.GearPair(teeth=[30, 30], module=0.003, pressure_angle=np.radians(20),
                       helix_angle=np.radians(helix_deg), face_width=0.02, driving=0, driven=1,
                       mesh_stiffness=kg, stiffness_per_length=1.2e10,
                       stiffness_model=stiffness_model,
                       profile_errors=(HarmonicProfile(amplitude=ef, form="transmission"),
                                       HarmonicProfile()))
    return gj.System(shafts=shafts, disks=disks, bearings=bearings, pairs=(pair,),
                     speed=rpm * np.pi / 30, torque=torque,
                     damping=gj._model.Damping(ratios=(zeta, zeta)))


def test_static_deflection_matches_static_solve_and_rigid_closed_form():
    """Mean DTE under T1 equals V0ᵀ K⁺ F0 (numpy pseudo-inverse) and, on rigid supports,
    −T1/(Rb1·kg)."""
    torque, kg = 120.0, 2e8
    system = pair_system(torque=torque, kg=kg, bearing=1e13, diameter=0.2)
    mats = gj.assemble(system)
    K = np.asarray(mats.total_stiffness())
    u = np.linalg.pinv(K, rcond=1e-12) @ np.asarray(static_load(system))
    v0 = np.asarray(mats.mesh_vectors[0])
    response = simulate(system, rpm=300.0, periods=1, method="time")
    rb1 = float(gj.pair_geometry(system.pairs[0], 1).base_radii[0])
    assert np.mean(response.dte) == pytest.approx(v0 @ u, rel=1e-6)
    assert np.mean(response.dte) == pytest.approx(-torque / (rb1 * kg), rel=2e-3)
    assert np.mean(response.mesh_force) == pytest.approx(torque / rb1, rel=2e-3)


def _rayleigh_damping(M, K, z):
    """C = a M + b K with ratio z in the first two flexible modes, as the engine builds it."""
    lam = np.linalg.eigvalsh(np.linalg.solve(np.linalg.cholesky(M), np.linalg.solve(
        np.linalg.cholesky(M), K).T))
    n_rigid = int(np.sum(lam < 1e-10 * lam.max()))
    w = np.sqrt(lam[n_rigid:n_rigid + 2])
    a, b = 2 * w[0] * w[1] * (z * w[1] - z * w[0]) / (w[1] ** 2 - w[0] ** 2), \
        2 * (z * w[1] - z * w[0]) / (w[1] ** 2 - w[0] ** 2)
    return a * M + b * K


def test_transmission_error_response_matches_frequency_response():
    """Constant kg, a harmonic ē at the mesh frequency: the DTE amplitude equals
    |V0ᵀ (K − ω²M + iωC + iG)⁻¹ V0| kg A from a direct complex solve of the full model."""
    amplitude = 5e-6
    system = pair_system(ef=amplitude, torque=0.0, rpm=2400.0)
    response = simulate(system, periods=2, method="time")
    mats = gj.assemble(system)
    M, K = np.asarray(mats.mass), np.asarray(mats.total_stiffness())
    C = _rayleigh_damping(M, K, 0.03)
    G = np.asarray(mats.gyroscopic)
    omega_m = 30 * 2400 * np.pi / 30
    v0 = np.asarray(mats.mesh_vectors[0])
    kg = float(mats.mean_mesh_stiffness[0])
    # Regularise the rigid modes (unloaded) with a tiny stiffness along them.
    H = K - omega_m**2 * M + 1j * omega_m * (C + G)
    x = np.linalg.lstsq(H, v0 * kg * amplitude, rcond=None)[0]
    expected_rms = abs(v0 @ x) / np.sqrt(2)
    assert gj_rms(response.dte) == pytest.approx(expected_rms, rel=1e-2)


def test_mesh_damper_response_matches_frequency_response():
    """Damping model "mesh": C = c·V0·V0ᵀ + bearing dampers, c = 2 ζm √(k̄g·me),
    me = 1/(Rb1²/Ip1 + Rb2²/Ip2), no Rayleigh part; the DTE amplitude again equals the
    complex solve of the full model."""
    amplitude, zeta_m = 5e-6, 0.08
    base = pair_system(ef=amplitude, torque=0.0, rpm=2400.0)
    bearings = tuple(eqx.tree_at(lambda b: b.damping, b, jnp.array([3e3, 3e3, 0, 0, 0, 0.0]))
                     for b in base.bearings)
    system = eqx.tree_at(lambda s: (s.damping, s.bearings), base,
                         (gj.Damping(mesh_ratio=zeta_m, model="mesh"), bearings))
    response = simulate(system, periods=2, method="time")
    mats = gj.assemble(system)
    M, K, G = (np.asarray(a) for a in (mats.mass, mats.total_stiffness(),
                                       mats.gyroscopic + mats.bearing_damping))
    v0 = np.asarray(mats.mesh_vectors[0])
    kg = float(mats.mean_mesh_stiffness[0])
    rb = np.asarray(gj.pair_geometry(system.pairs[0], 1).base_radii)
    me = 1 / (rb[0] ** 2 / 6e-3 + rb[1] ** 2 / 6e-3)
    C = 2 * zeta_m * np.sqrt(kg * me) * np.outer(v0, v0)
    omega_m = 30 * 2400 * np.pi / 30
    H = K - omega_m**2 * M + 1j * omega_m * (C + G)
    x = np.linalg.lstsq(H, v0 * kg * amplitude, rcond=None)[0]
    assert gj_rms(response.dte) == pytest.approx(abs(v0 @ x) / np.sqrt(2), rel=1e-2)


def gj_rms(x):
    x = np.asarray(x)
    return float(np.sqrt(np.mean((x - x.mean()) ** 2)))


def test_eccentric_gear_at_low_speed_transmits_its_runout():
    """With free torsion (kθz = 0) and a low speed the gears follow the runout
    kinematically: DTE ≈ ē = e1 cos βb sin(Φ1 − ψ), RMS e1 cos βb/√2 (Eq. 18)."""
    e1 = 40e-6
    system = pair_system(ecc=e1, torque=50.0, rpm=60.0, helix_deg=15.0)
    response = simulate(system, method="time")
    beta_b = float(gj.pair_geometry(system.pairs[0], 1).base_helix_angle)
    assert gj_rms(response.dte) == pytest.approx(e1 * np.cos(beta_b) / np.sqrt(2), rel=2e-2)


def test_coupled_and_simplified_agree_exactly_without_eccentricity():
    system = pair_system(ef=5e-6, helix_deg=20.0, stiffness_model="contact_length", rpm=900.0)
    full = simulate(system, coupling="full", method="time")
    simple = simulate(system, coupling="simplified", method="time")
    np.testing.assert_allclose(full.dte, simple.dte, rtol=0, atol=1e-15)
    np.testing.assert_allclose(full.oloa, simple.oloa, rtol=0, atol=1e-15)


def _reduced(system, cutoff=4000.0):
    n_rigid, n_keep = mode_count(system, cutoff)
    return reduce(system, n_rigid, n_keep)


def test_energy_is_conserved_without_damping_and_forcing():
    """½η̇ᵀη̇ + ½Σω²η² is constant for the undamped, unforced, gyroscopic system."""
    system = pair_system(zeta=0.0, torque=0.0, rpm=3000.0)
    reduced = _reduced(system)
    n = reduced.frequencies.shape[0]

    def field(t, y, args):
        return jnp.concatenate([y[n:], acceleration(reduced, t, y[:n], y[n:], "full")])

    y0 = jnp.concatenate([1e-4 * jnp.ones(n) / reduced.frequencies, jnp.zeros(n)])
    sol = diffrax.diffeqsolve(diffrax.ODETerm(field), diffrax.Tsit5(), 0.0, 0.02, None, y0,
                              saveat=diffrax.SaveAt(ts=jnp.linspace(0, 0.02, 50)),
                              stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-16),
                              max_steps=200_000)
    eta, deta = sol.ys[:, :n], sol.ys[:, n:]
    energy = 0.5 * jnp.sum(deta**2, axis=1) + 0.5 * jnp.sum((reduced.frequencies * eta) ** 2, axis=1)
    assert float(jnp.ptp(energy) / energy[0]) < 1e-7


def test_explicit_implicit_and_scipy_integrators_agree():
    """Tsit5, Kvaerno5 and scipy's DOP853 on the same right-hand side."""
    system = pair_system(ecc=30e-6, ef=3e-6, helix_deg=20.0, stiffness_model="contact_length",
                         rpm=1500.0)
    reduced = _reduced(system, 3000.0)
    n = reduced.frequencies.shape[0]

    @jax.jit
    def field(t, y, args=None):
        return jnp.concatenate([y[n:], acceleration(reduced, t, y[:n], y[n:], "full")])

    t1 = 0.01
    ts = jnp.linspace(0.0, t1, 21)
    y0 = jnp.zeros(2 * n)
    results = []
    for solver in (diffrax.Tsit5(), diffrax.Kvaerno5()):
        sol = diffrax.diffeqsolve(diffrax.ODETerm(field), solver, 0.0, t1, None, y0,
                                  saveat=diffrax.SaveAt(ts=ts),
                                  stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-14),
                                  max_steps=500_000)
        results.append(np.asarray(sol.ys @ jnp.concatenate([reduced.mesh_modal[0], jnp.zeros(n)])))
    ref = solve_ivp(lambda t, y: np.asarray(field(t, jnp.asarray(y))), (0.0, t1), np.zeros(2 * n),
                    method="DOP853", t_eval=np.asarray(ts), rtol=1e-10, atol=1e-14)
    scipy_dte = ref.y.T @ np.concatenate([np.asarray(reduced.mesh_modal[0]), np.zeros(n)])
    scale = np.max(np.abs(scipy_dte))
    assert scale > 0
    for dte in results:
        assert np.max(np.abs(dte - scipy_dte)) < 1e-5 * scale


def test_modal_truncation_converges():
    system = pair_system(ecc=30e-6, ef=3e-6, helix_deg=20.0, stiffness_model="contact_length",
                         rpm=1200.0)
    coarse = simulate(system, cutoff_hz=2000.0, method="time")
    fine = simulate(system, cutoff_hz=8000.0, method="time")
    assert coarse.modes < fine.modes
    assert gj_rms(coarse.dte) == pytest.approx(gj_rms(fine.dte), rel=5e-3)


def test_retained_modes_are_shared_by_speeds_and_sharpen_the_reduction(monkeypatch):
    """yu2017 from 400 to 3000 rpm: 10 to 15 modes lie below the cut-off (twice the mesh
    frequency, at least 2 kHz), and every speed retains the same 15, so that one compiled
    program serves them. 16 would split the 5340 Hz triple of repeated modes. The modes added
    bring the mesh-force RMS at 1200 rpm from 1.1 % to 1e-4 of its value at a 9 kHz cut-off."""
    import gearjax._simulate as simulate_module
    from gearjax._dynamics import undamped_spectrum
    from gearjax._units import rpm_to_rad_per_s

    system, settings = gj.load_model("yu2017"), simulate_module.Settings()
    speeds = rpm_to_rad_per_s(np.linspace(400.0, 3000.0, 10))
    cutoffs = np.maximum(2 * simulate_module.mesh_frequencies(system, speeds)[:, 0], 2000.0)
    below = [mode_count(system, cutoff)[1] for cutoff in cutoffs]
    assert below == [10] * 5 + [11, 14, 14, 15, 15]
    assert {simulate_module.plan(system, settings, w).n_keep for w in speeds} == {15}
    spectrum = undamped_spectrum(system)
    f = spectrum.flexible_hz(spectrum.rigid.count)
    assert f[15] == pytest.approx(f[16], rel=1e-9) and f[14] < 0.9 * f[15]

    def force(**settings):
        return simulate(system, rpm=1200.0, **settings).summary()["mesh_force_rms_n"]

    converged, rounded = force(cutoff_hz=9000.0), force()
    monkeypatch.setattr(simulate_module, "MODE_BUCKET", 1)  # the modes below the cut-off alone
    alone = force()
    assert abs(rounded / converged - 1) < 3e-4 and abs(alone / converged - 1) > 5e-3


def test_failed_integration_raises():
    with pytest.raises(IntegrationError, match="time integration failed"):
        simulate(pair_system(ecc=30e-6, ef=3e-6), max_steps=20, method="time")


def test_bad_settings_are_rejected_before_compiling():
    with pytest.raises(gj.ModelError, match="coupling"):
        simulate(pair_system(), coupling="partial")
    with pytest.raises(gj.ModelError, match="rpm"):
        simulate(pair_system(), rpm=-5.0)


def test_torque_override_scales_mean_mesh_force():
    system = pair_system(torque=10.0)
    low = simulate(eqx.tree_at(lambda s: s.torque, system, jnp.asarray(10.0)))
    high = simulate(system, torque=30.0)
    assert np.mean(high.mesh_force) == pytest.approx(3 * np.mean(low.mesh_force), rel=1e-3)


def test_dynamic_factor_matches_frequency_response():
    """Constant kg, torque T1 and a harmonic ē: the mesh force is T1/Rb1 (torque balance) plus
    −kg·(D − A) e^{iωt}, D = V0ᵀ (K − ω²M + iωC + iG)⁻¹ V0 kg A, so Kv = 1 + kg |D − A| Rb1/T1;
    at a low speed the mesh force is static and Kv = 1."""
    amplitude, torque = 5e-6, 100.0
    for rpm, expected in ((2400.0, None), (60.0, 1.0)):
        system = pair_system(ef=amplitude, torque=torque, rpm=rpm)
        response = simulate(system)
        assert response.teeth == (30.0, 30.0)  # the spectrum's sidebands (Response.figure)
        summary = response.summary()
        rb1 = float(gj.pair_geometry(system.pairs[0], 1).base_radii[0])
        assert summary["mesh_force_mean_n"] == pytest.approx(torque / rb1, rel=1e-9)
        if expected is None:
            mats = gj.assemble(system)
            M, K, G = (np.asarray(a) for a in (mats.mass, mats.total_stiffness(), mats.gyroscopic))
            C = _rayleigh_damping(M, K, 0.03)
            omega_m = 30 * rpm * np.pi / 30
            v0 = np.asarray(mats.mesh_vectors[0])
            kg = float(mats.mean_mesh_stiffness[0])
            x = np.linalg.lstsq(K - omega_m**2 * M + 1j * omega_m * (C + G), v0 * kg * amplitude,
                                rcond=None)[0]
            expected = 1 + kg * abs(v0 @ x - amplitude) * rb1 / torque
            assert expected > 1.05  # a dynamic force of 9 % of the static one
        assert summary["dynamic_factor"] == pytest.approx(expected, rel=1e-3)
        assert summary["mesh_force_max_n"] == pytest.approx(expected * torque / rb1, rel=1e-3)


def _damping_of(modes, ratios):
    """A stand-in with the one field ``_rayleigh`` and ``check_rayleigh_modes`` read."""
    from types import SimpleNamespace

    return SimpleNamespace(damping=SimpleNamespace(model="rayleigh", modes=modes, ratios=ratios))


def test_rayleigh_coefficients_stay_exact_as_the_two_modes_meet():
    """Eq. 24 against exact rational arithmetic: a/(2ω) + bω/2 = ζ at both modes, also when
    they are 1e-9 apart (Eq. 24's quotients lost four digits there) or equal, with equal
    ratios (a = ζω, b = ζ/ω for ω1 = ω2 = ω)."""
    from fractions import Fraction

    from gearjax._dynamics import _rayleigh

    def exact(w1, w2, z1, z2):
        w1, w2, z1, z2 = map(Fraction, (w1, w2, z1, z2))
        return (float(2 * w1 * w2 * (z1 * w2 - z2 * w1) / (w2**2 - w1**2)),
                float(2 * (z2 * w2 - z1 * w1) / (w2**2 - w1**2)))

    for w1, w2, z1, z2 in ((300.0, 2000.0, 0.02, 0.05), (5300.0, 5300.0 + 1e-6, 0.03, 0.03),
                           (50.0, 50.0 + 1e-9, 0.01, 0.01)):
        a, b = _rayleigh(_damping_of((1, 2), (z1, z2)), jnp.asarray([w1, w2]))
        np.testing.assert_allclose([a, b], exact(w1, w2, z1, z2), rtol=1e-13)
    a, b = _rayleigh(_damping_of((1, 2), (0.03, 0.03)), jnp.asarray([100.0, 100.0]))
    np.testing.assert_allclose([a, b], [0.03 * 100.0, 0.03 / 100.0], rtol=1e-15)
    # the gradient in a ratio is the closed form's: ∂b/∂ζ2 = 2ω2/(ω2² − ω1²)
    db = jax.grad(lambda z2: _rayleigh(_damping_of((1, 2), (0.02, z2)), jnp.asarray([300.0, 2000.0]))[1])
    np.testing.assert_allclose(db(0.02), 2 * 2000.0 / (2000.0**2 - 300.0**2), rtol=1e-14)


def test_two_ratios_at_one_frequency_are_refused():
    from gearjax._dynamics import check_rayleigh_modes

    with pytest.raises(gj.ModelError, match=r"damping.modes = \(1, 2\) are at one frequency"):
        check_rayleigh_modes(_damping_of((1, 2), (0.02, 0.05)), np.asarray([843.0, 843.0, 1700.0]))
    check_rayleigh_modes(_damping_of((1, 2), (0.02, 0.02)), np.asarray([843.0, 843.0]))  # one ratio
    check_rayleigh_modes(_damping_of((1, 3), (0.02, 0.05)), np.asarray([843.0, 843.0, 1700.0]))
