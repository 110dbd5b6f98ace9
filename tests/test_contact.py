"""The contact-line length L(xi) of tests/contact_lines.py (the exact form against the Fourier
series), kg = k0 L (Eq. 27), and gearjax._contact's ISO 6336-1 estimate."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from contact_lines import contact_length, contact_length_fourier, mesh_stiffness  # noqa: E402
from scipy.integrate import quad  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

from gearjax._contact import (  # noqa: E402
    N_PER_MM_UM,
    iso6336_basic_rack_factor,
    iso6336_mesh_stiffness,
    iso6336_single_pair_stiffness,
    iso6336_theoretical_single_pair_stiffness,
    k0_from_iso6336,
)


def _helical(face_width=20e-3, eps_alpha=1.4):
    """Kubo-like pair (SPEC §11 Case 2): mt = 3 mm, αt = 20°, β = 25.323°."""
    mt, alpha_t, beta = 3e-3, np.deg2rad(20.0), np.deg2rad(25.323)
    pbt = np.pi * mt * np.cos(alpha_t)
    beta_b = np.arctan(np.tan(beta) * np.cos(alpha_t))
    return dict(eps_alpha=eps_alpha, eps_beta=face_width * np.tan(beta_b) / pbt,
                base_pitch=pbt, face_width=face_width, base_helix_angle=beta_b)


def _spur(eps_alpha=1.6):
    return dict(eps_alpha=eps_alpha, eps_beta=0.0, base_pitch=np.pi * 3e-3 * np.cos(np.deg2rad(20.0)),
                face_width=20e-3, base_helix_angle=0.0)


def _mean_length(g):
    return g["face_width"] * g["eps_alpha"] / np.cos(g["base_helix_angle"])


def _grid(g, n):
    return (np.arange(n) + 0.5) / n * g["base_pitch"]  # midpoints of one period


# ----------------------------------------------------------------------------- exact vs series


def test_exact_matches_fourier_spur_away_from_jumps():
    g = _spur(1.6)
    p = g["base_pitch"]
    xi = _grid(g, 4000)
    exact = np.asarray(contact_length(xi, **g))
    series = np.asarray(contact_length_fourier(xi, **g, harmonics=2000))
    # Jumps at s0 = 0 (a line enters) and s0 = (εα - 1) p (a line leaves).
    jumps = np.array([0.0, (g["eps_alpha"] - 1.0) * p, p])
    far = np.min(np.abs(xi[:, None] - jumps[None, :]), axis=1) > 0.02 * p
    err = np.abs(exact - series) / _mean_length(g)
    assert far.sum() > 3500
    assert err[far].max() < 1e-4  # measured 3.1e-6
    # Over the whole period (Gibbs included) the RMS error is still small.
    assert np.sqrt(np.mean(err ** 2)) < 5e-3  # measured 1.3e-3


@pytest.mark.parametrize("face_width", [20e-3, 30e-3])  # εβ ≈ 1.004 (Kubo) and ≈ 1.506
def test_exact_matches_fourier_helical(face_width):
    g = _helical(face_width)
    xi = np.linspace(-g["base_pitch"], 2 * g["base_pitch"], 3001)
    exact = np.asarray(contact_length(xi, **g))
    series = np.asarray(contact_length_fourier(xi, **g, harmonics=2000))
    assert np.max(np.abs(exact - series)) / _mean_length(g) < 1e-4
    # L is not constant here (ripple 0.3 % of L̄ for Kubo's εβ ≈ 1.004, 19 % at
    # εβ ≈ 1.5): the series must resolve the ripple, not just the mean.
    assert np.max(np.abs(exact - series)) < 1e-2 * np.ptp(exact)


# ----------------------------------------------------------------------------- exact geometry


@pytest.mark.parametrize("eps_alpha", [1.6, 1.35])
def test_spur_rectangular_wave(eps_alpha):
    g = _spur(eps_alpha)
    b = g["face_width"]
    n = 10000
    L = np.asarray(contact_length(_grid(g, n), **g))
    one, two = np.isclose(L, b, rtol=1e-12), np.isclose(L, 2 * b, rtol=1e-12)
    assert np.all(one | two)
    assert abs(two.mean() - (eps_alpha - 1.0)) <= 1.0 / n
    # ξ = 0: a line enters while the previous one is still in the zone (two pairs).
    assert float(contact_length(0.0, **g)) == pytest.approx(2 * b, rel=1e-12)


@pytest.mark.parametrize("eps_beta", [1.0, 2.0])
def test_integer_overlap_gives_constant_length(eps_beta):
    g = _helical()
    g["face_width"] = eps_beta * g["base_pitch"] / np.tan(g["base_helix_angle"])
    g["eps_beta"] = g["face_width"] * np.tan(g["base_helix_angle"]) / g["base_pitch"]
    assert g["eps_beta"] == pytest.approx(eps_beta, rel=1e-14)
    L = np.asarray(contact_length(np.linspace(-1e-2, 1e-2, 2001), **g))
    np.testing.assert_allclose(L, _mean_length(g), rtol=1e-12)


@pytest.mark.parametrize("g", [_spur(1.6), _spur(1.35), _helical(20e-3), _helical(30e-3, 1.7)],
                         ids=["spur1.6", "spur1.35", "kubo", "helical_b30"])
def test_mean_over_period_is_b_eps_alpha_over_cos(g):
    """Integrate one period exactly (L is piecewise linear; quad is told its kinks)."""
    p = g["base_pitch"]
    f = jax.jit(lambda x: contact_length(x, **g))
    kinks = np.mod(np.array([0.0, g["eps_beta"], g["eps_alpha"], g["eps_alpha"] + g["eps_beta"]]) * p, p)
    kinks = np.unique(kinks[(kinks > 1e-12 * p) & (kinks < p * (1 - 1e-12))])
    integral, _ = quad(lambda x: float(f(x)), 0.0, p, points=kinks, limit=200, epsabs=0, epsrel=1e-13)
    assert integral / p == pytest.approx(_mean_length(g), rel=1e-10)


def test_periodic_in_base_pitch():
    rng = np.random.default_rng(0)
    for g in (_spur(1.6), _helical(), _helical(30e-3)):
        p = g["base_pitch"]
        xi = rng.uniform(-3 * p, 3 * p, 500)
        L0 = np.asarray(contact_length(xi, **g))
        np.testing.assert_allclose(np.asarray(contact_length(xi + p, **g)), L0, rtol=1e-10)
        np.testing.assert_allclose(np.asarray(contact_length(xi - 7 * p, **g)), L0, rtol=1e-10)


def test_max_lines_is_checked_for_concrete_inputs():
    g = _helical(face_width=0.3)  # εβ ≈ 15
    with pytest.raises(ValueError, match="max_lines"):
        contact_length(0.0, **g, max_lines=16)
    assert np.isfinite(float(contact_length(0.0, **g, max_lines=20)))


# ----------------------------------------------------------------------------- JAX transforms


def test_jit_and_vmap_match_eager():
    g = _helical(30e-3)
    xi = np.linspace(0.0, 2 * g["base_pitch"], 257)
    eager = np.asarray(contact_length(xi, **g))
    jitted = jax.jit(lambda x: contact_length(x, **g))(xi)
    mapped = jax.vmap(lambda x: contact_length(x, **g))(jnp.asarray(xi))
    np.testing.assert_allclose(jitted, eager, rtol=1e-14)
    np.testing.assert_allclose(mapped, eager, rtol=1e-14)
    # vmap over a parameter (face width, with εβ following it) inside jit.
    tb = np.tan(g["base_helix_angle"]) / g["base_pitch"]

    def at_width(b):
        return contact_length(0.3 * g["base_pitch"], eps_alpha=g["eps_alpha"], eps_beta=b * tb,
                              base_pitch=g["base_pitch"], face_width=b,
                              base_helix_angle=g["base_helix_angle"])

    widths = jnp.array([15e-3, 20e-3, 30e-3])
    np.testing.assert_allclose(jax.jit(jax.vmap(at_width))(widths),
                               [float(at_width(float(b))) for b in widths], rtol=1e-14)


def test_grad_of_mean_stiffness_wrt_face_width():
    g = _helical(30e-3)
    k0 = 1.2e10
    xi = jnp.asarray(_grid(g, 512))
    tb = np.tan(g["base_helix_angle"]) / g["base_pitch"]

    def mean_kg(b):
        return jnp.mean(mesh_stiffness(xi, k0, eps_alpha=g["eps_alpha"], eps_beta=b * tb,
                                       base_pitch=g["base_pitch"], face_width=b,
                                       base_helix_angle=g["base_helix_angle"]))

    b0, h = 30e-3, 1e-7
    grad = float(jax.grad(mean_kg)(b0))
    fd = (float(mean_kg(b0 + h)) - float(mean_kg(b0 - h))) / (2 * h)
    assert grad == pytest.approx(fd, rel=1e-6)
    # The exact mean is k0 b εα / cos βb, so its derivative is k0 εα / cos βb.
    assert grad == pytest.approx(k0 * g["eps_alpha"] / np.cos(g["base_helix_angle"]), rel=1e-3)


# ----------------------------------------------------------------------------- ISO 6336-1 method B


def _iso_example_eps_alpha():
    """εα of ISO/TR 6336-30 example 1 from the geometry (SPEC §5, working centre distance).

    mn = 8 mm, αn = 20°, z = 17/103, x = 0.145/0, β = 15.8°, a = 500 mm; tip radii
    ra = r + (1 + x) mn (no tip shortening); εα uses the working transverse
    pressure angle αwt from a cos αwt = (r1 + r2) cos αt.
    """
    mn, an, z1, z2, x1, x2 = 8.0, np.deg2rad(20.0), 17, 103, 0.145, 0.0
    beta, a = np.deg2rad(15.8), 500.0
    at = np.arctan(np.tan(an) / np.cos(beta))
    mt = mn / np.cos(beta)
    r1, r2 = mt * z1 / 2, mt * z2 / 2
    rb1, rb2 = r1 * np.cos(at), r2 * np.cos(at)
    awt = np.arccos((r1 + r2) * np.cos(at) / a)
    # Cross-check: the profile shifts imply a working centre distance of 500 mm.
    inv = lambda t: np.tan(t) - t  # noqa: E731
    awt_x = brentq(lambda t: inv(t) - inv(at) - 2 * np.tan(an) * (x1 + x2) / (z1 + z2), 0.2, 0.6)
    assert (r1 + r2) * np.cos(at) / np.cos(awt_x) == pytest.approx(a, abs=0.01)
    ra1, ra2 = r1 + (1 + x1) * mn, r2 + (1 + x2) * mn
    pbt = np.pi * mt * np.cos(at)
    return (np.sqrt(ra1**2 - rb1**2) + np.sqrt(ra2**2 - rb2**2) - a * np.sin(awt)) / pbt


ISO_EX1 = dict(z1=17, z2=103, x1=0.145, x2=0.0, helix_angle=np.deg2rad(15.8),
               normal_pressure_angle=np.deg2rad(20.0))


def test_iso6336_worked_example_1():
    """ISO/TR 6336-30 example 1: c′th = 17.856, c′ = 12.370, cγα = 17.465 N/(mm·µm).

    c′ = 12.370 needs C_B = 0.9, i.e. the example's ISO 53 profile D basic rack
    (hfP = 1.4 mn); the load correction is inactive there (Ft = 127 352 N,
    Ft KA/b ≈ 1274 N/mm > 100 N/mm). With hfP = 1.25 mn (C_B = 0.975) c′ would
    be 13.401. cγα from the geometric εα = 1.54934 is 17.467 (0.013 % off); the
    published value implies εα = 1.54909.
    """
    c_th = float(iso6336_theoretical_single_pair_stiffness(**ISO_EX1)) / N_PER_MM_UM
    assert c_th == pytest.approx(17.856, abs=5e-4)

    assert float(iso6336_basic_rack_factor(hfp_over_mn=1.4)) == pytest.approx(0.9, rel=1e-14)
    assert float(iso6336_basic_rack_factor()) == pytest.approx(0.975, rel=1e-14)
    c1 = float(iso6336_single_pair_stiffness(**ISO_EX1, hfp_over_mn=1.4,
                                             line_load_n_per_mm=127352.0 / 100.0)) / N_PER_MM_UM
    assert c1 == pytest.approx(12.370, abs=5e-4)
    c_default = float(iso6336_single_pair_stiffness(**ISO_EX1)) / N_PER_MM_UM
    assert c_default == pytest.approx(12.370 * 0.975 / 0.9, rel=1e-4)

    eps_alpha = _iso_example_eps_alpha()
    assert eps_alpha == pytest.approx(1.5491, abs=5e-4)
    c_ga = float(iso6336_mesh_stiffness(eps_alpha=eps_alpha, **ISO_EX1, hfp_over_mn=1.4))
    assert c_ga / N_PER_MM_UM == pytest.approx(17.465, rel=1e-3)
    c_ga_implied = float(iso6336_mesh_stiffness(eps_alpha=1.54909, **ISO_EX1, hfp_over_mn=1.4))
    assert c_ga_implied / N_PER_MM_UM == pytest.approx(17.465, abs=5e-4)

    # k0 = cγα cos βb / εα makes the mean of k0 L(ξ) equal to cγα b.
    beta, an = ISO_EX1["helix_angle"], ISO_EX1["normal_pressure_angle"]
    at = np.arctan(np.tan(an) / np.cos(beta))
    beta_b = np.arctan(np.tan(beta) * np.cos(at))
    mn, b = 8e-3, 0.1
    pbt = np.pi * mn / np.cos(beta) * np.cos(at)
    g = dict(eps_alpha=eps_alpha, eps_beta=b * np.tan(beta_b) / pbt, base_pitch=pbt,
             face_width=b, base_helix_angle=beta_b)
    assert g["eps_beta"] == pytest.approx(b * np.sin(beta) / (np.pi * mn), rel=1e-12)
    k0 = float(k0_from_iso6336(c_ga, eps_alpha=eps_alpha, base_helix_angle=beta_b))
    mean_kg = float(jnp.mean(mesh_stiffness(_grid(g, 20000), k0, **g)))
    assert mean_kg == pytest.approx(c_ga * b, rel=1e-6)


def test_iso6336_load_correction():
    full = float(iso6336_single_pair_stiffness(**ISO_EX1))
    at = lambda w, **kw: float(iso6336_single_pair_stiffness(**ISO_EX1, line_load_n_per_mm=w, **kw))  # noqa: E731
    assert at(150.0) == pytest.approx(full, rel=1e-15)
    assert at(100.0) == pytest.approx(full, rel=1e-15)
    assert at(50.0) == pytest.approx(full * 0.5 ** 0.25, rel=1e-14)
    assert at(50.0, load_exponent=1.0) == pytest.approx(full * 0.5, rel=1e-14)
    # Traceable: the correction works under jit on a traced line load.
    jitted = jax.jit(lambda w: iso6336_single_pair_stiffness(**ISO_EX1, line_load_n_per_mm=w))
    assert float(jitted(50.0)) == pytest.approx(full * 0.5 ** 0.25, rel=1e-14)
