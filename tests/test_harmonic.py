"""The harmonic-balance steady state (docs/theory.md §16) against an independent solver —
the time engine, integrated tightly over long settling and whole hunting periods — its
implicit gradients against its own central differences, and its stability verdict against
the growth of the time response."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax as gj
from gearjax._dynamics import reduce
from gearjax._integrate import integrate
from gearjax._simulate import Settings, plan
from gearjax._units import rpm_to_rad_per_s

REFERENCE = dict(method="time", rtol=1e-9, atol=1e-14, settle_time_constants=14)
"""The time engine as the reference: tight tolerances, 14 time constants of settling."""

STATISTICS = ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "loa_rms_m", "oloa_rms_m")


def _system(case, **overrides):
    system = gj.load_model(case)
    for name, value in overrides.items():
        system = gj.override(system, name.replace("__", "."), value)
    return system


def _relative(a, b):
    a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
    return np.abs(a - b) / np.abs(b)


# (case, rpm, overrides, tolerance): through resonance, long hunting periods (the torus),
# and a spur mesh whose contact-length stiffness jumps (a rectangular kg)
AGREEMENT = [
    ("yu2017", 3000, {}, 1e-4),
    ("kubo-icr1.4", 5000, {}, 1e-4),
    ("kubo-icr1.6", 5000, {}, 1e-4),
    ("yu2017", 6000, {"pair__teeth_driving": 49, "pair__teeth_driven": 51}, 1e-4),
    ("yu2017", 6000, {"pair__teeth_driving": 23, "pair__teeth_driven": 67}, 1e-4),
    ("yu2017", 3000, {"pair__helix_angle_deg": 0}, 1e-3),
]


@pytest.mark.parametrize("case, rpm, overrides, tolerance", AGREEMENT)
def test_agrees_with_the_time_engine(case, rpm, overrides, tolerance):
    system = _system(case, **overrides)
    harmonic = gj.simulate(system, rpm=rpm, method="harmonic")
    time = gj.simulate(system, rpm=rpm, **REFERENCE)
    assert harmonic.method == "harmonic" and harmonic.residual <= 1e-10
    assert harmonic.floquet_max < 1
    summary, reference = harmonic.summary(), time.summary()
    keys = STATISTICS
    if system.pairs[0].helix_angle == 0:
        # A spur pair's kg jumps on samples (a line enters at each mesh period's start): there
        # round-off puts each engine's sample on either side, so the mesh force compares on
        # the other samples (most of them).
        same = np.isclose(harmonic.mesh_stiffness, time.mesh_stiffness, rtol=1e-12)
        assert same.mean() > 0.9
        forces = [harmonic.rms(r.mesh_force[same]) for r in (harmonic, time)]
        assert _relative(*forces) < tolerance
        keys = tuple(k for k in keys if k != "mesh_force_rms_n")
    for key in keys:
        assert np.all(_relative(summary[key], reference[key]) < tolerance), key


def test_gamma_agrees_with_the_time_engine():
    """Γ = (R′ − R)/R′ (Eq. 31) of both gears at 600 rpm, where the coupling terms matter
    (Γ_OLOA ≈ 1.5 %): within 1e-5 absolute; the statistics within 1e-4."""
    system = gj.load_model("yu2017")
    runs = {}
    for coupling in ("full", "simplified"):
        harmonic = gj.simulate(system, rpm=600, coupling=coupling, method="harmonic").summary()
        reference = gj.simulate(system, rpm=600, coupling=coupling, **REFERENCE).summary()
        for key in STATISTICS:
            assert np.all(_relative(harmonic[key], reference[key]) < 1e-4), (coupling, key)
        runs[coupling] = harmonic, reference
    for key in ("loa_rms_m", "oloa_rms_m"):
        gamma = [(np.asarray(full[key]) - np.asarray(simple[key])) / np.asarray(full[key])
                 for full, simple in zip(runs["full"], runs["simplified"])]
        assert np.all(np.abs(gamma[0] - gamma[1]) < 1e-5), key
    assert abs(gamma[1][0]) > 1e-3  # the driving gear's eccentricity is felt: not a vacuous check


def test_low_speed_needs_the_band_above_the_modes():
    """At 420 rpm the mesh harmonics reach the highest retained mode (4.5 kHz) only from
    the 13th on: the automatic count (twice that band) agrees with the time engine sampled
    finely enough that its statistics resolve the same content (64 samples per mesh)."""
    system = gj.load_model("yu2017")
    harmonic = gj.simulate(system, rpm=420, method="harmonic", samples_per_mesh=64)
    reference = gj.simulate(system, rpm=420, samples_per_mesh=64, **REFERENCE).summary()
    assert harmonic.harmonics >= 24
    summary = harmonic.summary()
    for key in STATISTICS:
        assert np.all(_relative(summary[key], reference[key]) < 1e-4), key


NAMES = (
    "pair.profile_error_um",
    "pair.profile_error_phase_deg",
    "gear.driving.eccentricity_um",
    "pair.helix_angle_deg",
    "pair.face_width_mm",
    "damping.ratio",
    "bearing.*.radial_stiffness_n_per_m",
    "pair.stiffness_per_length_n_per_m2",
)


def test_implicit_gradient_matches_central_differences():
    """Reverse mode through R(Q) = 0 (implicit function theorem) against central differences
    of the harmonic engine itself, every parameter of benchmarks/gradients.py, the weak ones
    (damping, bearing stiffness, a phase at an extremum) included."""
    study = gj.study(gj.load_model("yu2017"), NAMES, [3000], method="harmonic",
                     harmonic_tol=1e-13)
    nominal = jnp.asarray(study.nominal())
    value = jax.jit(lambda v: study(v)[0])
    gradient = np.asarray(jax.jit(jax.grad(lambda v: study(v)[0]))(nominal))
    steps = 1e-4 * np.where(nominal != 0, np.abs(nominal), 1.0)
    central = np.array([(float(value(nominal.at[i].add(h))) - float(value(nominal.at[i].add(-h))))
                        / (2 * h) for i, h in enumerate(steps)])
    error = np.abs(gradient - central)
    assert np.all((error < 1e-5 * np.abs(central)) | (error < 1e-7 * np.max(np.abs(central)))), (
        gradient, central)
    assert abs(central[1]) < 1e-6 * np.max(np.abs(central))  # the phase sits at an extremum


def _free_growth(system, rpm, windows=4, periods=10):
    """max |state| over consecutive windows of ``periods`` mesh periods of the time engine,
    from rest in the static deflection: the growth of the response per window."""
    settings = Settings(method="time", rtol=1e-8, atol=1e-13)
    system = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(rpm_to_rad_per_s(rpm)))
    run = plan(system, settings)
    reduced = reduce(system, run.n_rigid, run.n_keep, run.bearing_ritz)
    mesh_period = 2 * np.pi / (rpm_to_rad_per_s(rpm) * float(system.pairs[0].teeth[0]))
    ts = mesh_period * np.arange(1, windows * periods * 16 + 1) / 16
    ys, code, _ = jax.jit(integrate, static_argnums=(2, 3))(reduced, jnp.asarray(ts), settings, 2_000_000)
    assert int(code) == 0
    peaks = np.max(np.abs(np.asarray(ys)).reshape(windows, -1, ys.shape[-1]), axis=(1, 2))
    return peaks[1:] / peaks[:-1]


def test_stability_map_matches_the_time_response():
    """A spur variant of yu2017 (contact-length stiffness: kg jumps) with light damping has a
    parametric resonance band near fm ≈ 2 fn: at 9500 rpm the harmonic engine calls the
    steady state unstable (|μ| > 1) and refuses it; the time response grows there by about
    |μ| per mesh period, while at 10 500 rpm, next to the band, it stays bounded."""
    system = _system("yu2017", pair__helix_angle_deg=0, damping__ratio=0.005)
    with pytest.raises(gj.IntegrationError, match="unstable"):
        gj.simulate(system, rpm=9500, method="harmonic")
    mu = {}
    for rpm in (9500, 10500):
        settings = Settings(method="harmonic")
        at = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(rpm_to_rad_per_s(rpm)))
        run = plan(at, settings)
        mu[rpm] = float(gj._harmonic.floquet_max(reduce(at, run.n_rigid, run.n_keep,
                                                        run.bearing_ritz), run.grid))
    assert mu[9500] > 1.05 and mu[10500] < 1
    growth = _free_growth(system, 9500)
    assert np.all(growth > 2)
    assert abs(np.log(growth[-1]) / 10 - np.log(mu[9500])) < 0.1 * np.log(mu[9500])
    assert np.all(_free_growth(system, 10500, windows=3, periods=60) < 1.1)


def test_bad_settings_are_refused_before_compiling():
    with pytest.raises(gj.ModelError, match="harmonics = 0; valid range: integer 1"):
        Settings(method="harmonic", harmonics=0)
    with pytest.raises(gj.ModelError, match="harmonic_tol = 1; valid range"):
        Settings(method="harmonic", harmonic_tol=1)
    with pytest.raises(gj.ModelError, match="method = 'fourier'; valid values: time, harmonic"):
        Settings(method="fourier")


def test_a_hunting_period_beyond_the_time_engine_is_refused_with_the_way_out():
    system = _system("yu2017", pair__teeth_driving=97, pair__teeth_driven=101)
    with pytest.raises(gj.ModelError, match=r"hunting period is 101 revolutions.*method='harmonic'"):
        gj.simulate(system, rpm=30, method="time")


def test_centre_rms_from_the_coefficients_equals_the_samples():
    """A sweep's LOA/OLOA RMS come from the coefficients (``_harmonic.sampled_rms``), not from
    the 80 000 samples of a 49/51 hunting period: the same number, to round-off."""
    from gearjax._simulate import solve
    from gearjax._steady import _rms

    system = _system("yu2017", pair__teeth_driving=49, pair__teeth_driven=51)
    settings = Settings()
    run = plan(system, settings)
    out = jax.jit(lambda: solve(system, settings, run))()
    for key in ("loa", "oloa", "pair_loa", "pair_oloa"):
        np.testing.assert_allclose(out[f"{key}_rms_m"], _rms(out[key]), rtol=1e-12)
