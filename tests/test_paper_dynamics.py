"""The paper's Case 2 and Section 4 results (SPEC §11), asserted where the model supports
them. Where gearjax disagrees with a finding the test asserts what gearjax finds and the
notebook 03_dynamic_coupling explains why (helix angle, SPEC §11 'smaller β')."""

import numpy as np
import pytest

import gearjax as gj
from gearjax._assembly import assemble
from gearjax._modal import mass_normalised_modes, rigid_body_count
from gearjax._sweep import run_designs, sweep


def mesh_dominated_mode_hz(system):
    """The flexible mode with the largest share of its strain energy in the mesh."""
    mats = assemble(system)
    lam, phi = (np.asarray(x) for x in mass_normalised_modes(mats.mass, mats.total_stiffness()))
    n_rigid = rigid_body_count(lam)
    share = float(mats.mean_mesh_stiffness[0]) * (np.asarray(mats.mesh_vectors[0]) @ phi) ** 2
    share[n_rigid:] /= lam[n_rigid:]
    share[:n_rigid] = 0.0
    return float(np.sqrt(lam[np.argmax(share)]) / (2 * np.pi)), float(share.max())


def test_kubo_primary_resonance_where_mesh_frequency_meets_mesh_mode():
    """Fig. 7: the DTE peaks where Z1·n/60 equals the mesh-dominated natural frequency."""
    system = gj.load_model("kubo-icr1.4")
    f_mesh_mode, share = mesh_dominated_mode_hz(system)
    assert share > 0.4
    expected_rpm = f_mesh_mode * 60 / 50
    rpm = expected_rpm * np.linspace(0.85, 1.15, 7)
    result = sweep(system, rpm, coupling="simplified", chunk=7)
    peak = rpm[np.argmax(result.stats["dte_rms_m"])]
    assert abs(peak / expected_rpm - 1) <= 0.051  # within one grid step of 5 %
    assert result.stats["dte_rms_m"].max() > 2 * result.stats["dte_rms_m"][[0, -1]].max()


@pytest.fixture(scope="module")
def profile_error_study():
    """Fig. 9 at 420 rpm: ef = 0, 10, 20, 50, 100 µm, both coupling models."""
    base = gj.load_model("yu2017")
    designs = [gj.apply_overrides(base, {"pair.profile_error_um": e}) for e in (0, 10, 20, 50, 100)]
    return run_designs(designs, coupling="full"), run_designs(designs, coupling="simplified")


def gamma(full, simple, key):
    return (full[key] - simple[key]) / full[key]


def test_without_profile_error_coupled_and_uncoupled_coincide(profile_error_study):
    full, simple = profile_error_study
    g = gamma(full, simple, "oloa_rms_m")[:, 0]
    assert abs(g[0]) < 1e-4
    assert g[1] > 50 * abs(g[0])


def test_larger_profile_error_gives_stronger_coupling(profile_error_study):
    full, simple = profile_error_study
    g = gamma(full, simple, "oloa_rms_m")[:, 0]
    assert np.all(np.diff(g) > 0)


def test_gamma_loa_is_negligible(profile_error_study):
    full, simple = profile_error_study
    g_loa = gamma(full, simple, "loa_rms_m")[:, 0]
    g_oloa = gamma(full, simple, "oloa_rms_m")[:, 0]
    assert np.all(np.abs(g_loa) < 1e-4)
    assert np.all(np.abs(g_loa[1:]) < 1e-2 * g_oloa[1:])


def test_coupling_fades_at_high_speed():
    """Fig. 8/10: Γ_OLOA of the driving gear at 2400 rpm is far below its value at 420 rpm."""
    result = sweep(gj.load_model("yu2017"), [420.0, 2400.0], coupling="both", chunk=2)
    low, high = result.gamma_oloa[:, 0]
    assert low > 1e-3
    assert abs(high) < 1e-2 * low
    assert np.all(np.abs(result.gamma_loa[:, 0]) < 1e-4)


def test_driven_gear_eccentricity_does_not_touch_driving_gear_oloa():
    """Figs. 14–15: e2 and θ2e leave the driving gear's OLOA response alone; θ2e shifts
    only the phase of the driven gear's once-per-revolution vibration."""
    base = gj.load_model("yu2017")
    designs = [gj.apply_overrides(base, {"gear.driven.eccentricity_um": e2,
                                         "gear.driven.eccentricity_phase_deg": ph})
               for e2, ph in ((0, 0), (50, 0), (50, 90))]
    full = run_designs(designs, coupling="full")
    driving = full["oloa_rms_m"][:, 0]
    np.testing.assert_allclose(driving, driving[0], rtol=2e-2)
    driven = full["oloa_rms_m"][:, 1]
    assert driven[1] > 1.3 * driven[0]  # m e Ω² adds ~1.9 nm RMS at 420 rpm
    np.testing.assert_allclose(driven[2], driven[1], rtol=2e-2)
