"""Frequency response functions and the 1x unbalance response (gearjax._frf), against a dense
full-DOF solve of the assembled matrices, the modal-superposition closed form, the static
compliance and the Ω² law of the unbalance force."""

import json

import equinox as eqx
import jax
import numpy as np
import pytest
import scipy.linalg
from systems import kahraman

import gearjax as gj
from gearjax._cli import main
from gearjax._dynamics import undamped_spectrum
from gearjax._frf import DEFAULT_POINTS, UNIT_ECCENTRICITY_M, _reduction, frf, unbalance_response
from gearjax._plot import frf_figure, unbalance_figure

ALL_MODES_HZ = 1e9  # a cut-off above every mode: the reduction keeps the whole flexible space
TORSION_NM_PER_RAD = 2e5  # a load's torsional stiffness at the driven shaft's end
ZETA = 0.02


@pytest.fixture(scope="module")
def system():
    """Case 1 with two elements per segment (60 DOF) and a torsional restraint at one end of
    each shaft (a motor and a load), so that the gears cannot turn freely to take up the error
    and the mesh has a finite static compliance (rigid modes: the two axial). Read back from
    its model file, so that the command-line tests' model compiles to the same programs."""
    s = kahraman(n=2)
    stiffness = np.asarray(s.bearings[1].stiffness).copy()
    stiffness[5] = TORSION_NM_PER_RAD
    s = eqx.tree_at(lambda m: (m.bearings[1].stiffness, m.bearings[3].stiffness), s,
                    (stiffness, stiffness))
    return gj.model_from_toml(gj.model_to_toml(s))


@pytest.fixture(scope="module")
def dense(system):
    """The assembled M, K̄, V0, G per rad/s of the input shaft, and the Rayleigh a, b of Eq. 24
    from scipy's modes, built here independently of the reduction."""
    mats = jax.jit(gj.assemble)(eqx.tree_at(lambda s: s.speed, system, 1.0))
    m, k = np.asarray(mats.mass), np.asarray(mats.total_stiffness())
    lam, phi = scipy.linalg.eigh(k, m)
    flexible = lam > 1e-8 * lam.max()
    w1, w2 = np.sqrt(lam[flexible][:2])
    a, b = 2 * w1 * w2 * ZETA / (w1 + w2), 2 * ZETA / (w1 + w2)  # Eq. 24 with ζ1 = ζ2
    return dict(m=m, k=k, g=np.asarray(mats.gyroscopic), v=np.asarray(mats.mesh_vectors[0]),
                kg=float(mats.mean_mesh_stiffness[0]), a=a, b=b, lam=lam[flexible],
                phi=phi[:, flexible])


def dense_response(d, hz, speed, load):
    """X of (K̄ − ω²M + iω(aM + bK̄ + Ω G)) X = F at each frequency [Hz], Ω [rad/s]."""
    out = []
    for w in 2 * np.pi * np.atleast_1d(hz):
        z = d["k"] - w**2 * d["m"] + 1j * w * (d["a"] * d["m"] + d["b"] * d["k"] + speed * d["g"])
        out.append(np.linalg.solve(z, load))
    return np.array(out)


@pytest.fixture(scope="module")
def full(system):
    """The FRF on the whole flexible space at 3000 rpm (gyroscopic)."""
    return frf(system, hz=np.array([0.0, 150.0, 555.0, 1200.0, 2600.0, 4000.0]), rpm=3000.0,
               cutoff_hz=ALL_MODES_HZ)


def test_frf_matches_the_dense_solve_at_speed(full, dense):
    speed = 3000.0 * np.pi / 30
    x = dense_response(dense, full.frequency_hz[1:], speed, dense["kg"] * dense["v"])
    truth = x @ dense["v"]
    np.testing.assert_allclose(full.dte_per_error[1:], truth, rtol=1e-8)
    np.testing.assert_allclose(full.dte_per_force_m_per_n[1:], truth / dense["kg"], rtol=1e-8)
    # the mesh force per unit error, F = kg (ē − δ) (Rayleigh: no mesh damper, §10.3)
    np.testing.assert_allclose(full.mesh_force_per_error_n_per_m[1:], dense["kg"] * (1 - truth),
                               rtol=1e-8)
    assert full.rpm == 3000.0 and full.pair == "pair"


def test_static_limit_is_the_static_compliance(system, full, dense):
    # K̄ is singular (free axial motion), V0 orthogonal to its null space: pinv solves K̄ x = V0
    compliance = dense["v"] @ np.linalg.pinv(dense["k"]) @ dense["v"]
    assert 0.05 < dense["kg"] * compliance < 0.95  # a finite, non-trivial static compliance
    assert full.dte_per_error[0] == pytest.approx(dense["kg"] * compliance, rel=1e-9)
    assert full.mesh_force_per_error_n_per_m[0] == pytest.approx(
        dense["kg"] * (1 - dense["kg"] * compliance), rel=1e-8)


def test_default_axis_with_mesh_dampers(system, dense):
    """The mesh-damper model (c = 2 ζm √(k̄g me) along V0, docs/theory.md §9.4) at the default
    axis and cut-off: part of the modes and the residual vectors, against the dense solve."""
    damped = eqx.tree_at(lambda s: s.damping, system, gj.Damping(model="mesh", mesh_ratio=0.05))
    result = frf(damped, rpm=2000.0)
    # 0 to 1.5 × its highest mode: the mesh-dominated mode's peak is on it
    assert result.frequency_hz[0] == 0.0 and len(result.frequency_hz) == DEFAULT_POINTS
    shares = dense["kg"] * (dense["v"] @ dense["phi"]) ** 2 / dense["lam"]
    mesh_hz = np.sqrt(dense["lam"][np.argmax(shares)]) / (2 * np.pi)
    assert result.frequency_hz[-1] >= 1.5 * mesh_hz * (1 - 1e-9)
    assert result.peak_hz == pytest.approx(mesh_hz, rel=0.02)
    assert result.retained_modes < len(dense["lam"]) / 2
    ip = damped.disks[0].polar_inertia  # two equal gears of radius Rb: me = Ip/(2 Rb²)
    rb = gj.pair_geometry(damped.pairs[0], 1).base_radii[0]
    c = 2 * 0.05 * np.sqrt(dense["kg"] * ip / (2 * rb**2))
    picks = slice(50, None, 50)
    speed = 2000.0 * np.pi / 30
    w = 2 * np.pi * result.frequency_hz[picks]
    truth = []
    for omega in w:
        z = dense["k"] - omega**2 * dense["m"] + 1j * omega * (c * np.outer(dense["v"], dense["v"])
                                                              + speed * dense["g"])
        truth.append(dense["kg"] * dense["v"] @ np.linalg.solve(z, dense["v"]))
    truth = np.array(truth)
    np.testing.assert_allclose(result.dte_per_error[picks], truth, rtol=1e-5)
    np.testing.assert_allclose(result.mesh_force_per_error_n_per_m[picks],
                               dense["kg"] * (1 - truth) - 1j * w * c * truth, rtol=1e-5)
    # the residual vectors give the exact statics whatever the cut-off
    static = dense["kg"] * dense["v"] @ np.linalg.pinv(dense["k"]) @ dense["v"]
    assert result.dte_per_error[0].real == pytest.approx(static, rel=1e-9)


@pytest.fixture(scope="module")
def at_rest(system):
    """Fine frequencies around the mesh-dominated mode, and the engine's modal data, at rest."""
    survey = undamped_spectrum(system)
    n_rigid = survey.rigid.count
    n_flexible = len(survey.eigenvalues) - n_rigid
    # the engine's modes and modal damping ζk = (ΦᵀCΦ)kk/(2ωk) (``_dynamics.modal_damping``),
    # from gj.reduce as frf compiles it
    reduced, _ = _reduction(system, n_rigid, n_flexible, False)
    omega = np.asarray(reduced.frequencies)
    zeta = 0.5 * np.diag(np.asarray(reduced.damping)) / omega
    phi_v = np.asarray(reduced.mesh_modal[0])
    kg = float(reduced.mean_kg[0])
    mesh_mode = int(np.argmax(kg * phi_v**2 / omega**2))
    f_mesh = omega[mesh_mode] / (2 * np.pi)
    hz = np.concatenate([[10.0, 300.0], np.linspace(0.985, 1.015, 61) * f_mesh])
    return dict(result=frf(system, hz=hz, rpm=0.0, cutoff_hz=ALL_MODES_HZ), omega=omega,
                zeta=zeta, phi_v=phi_v, kg=kg, mesh_mode=mesh_mode, f_mesh=f_mesh)


def test_modal_superposition_and_single_mode(at_rest, dense):
    r, omega, zeta, phi_v, kg = (at_rest[k] for k in ("result", "omega", "zeta", "phi_v", "kg"))
    w = 2 * np.pi * r.frequency_hz[:, None]
    terms = kg * phi_v**2 / (omega**2 - w**2 + 2j * zeta * omega * w)
    np.testing.assert_allclose(r.dte_per_error, terms.sum(axis=1), rtol=1e-9)
    # Rayleigh damping with ζ1 = ζ2 = 0.02 at modes 1 and 2
    assert zeta[:2] == pytest.approx([ZETA, ZETA], rel=1e-9)
    # at the isolated mesh-dominated resonance, its single term alone is within 5 %
    k = at_rest["mesh_mode"]
    band = slice(2, None)
    peak = np.argmax(r.dte_per_error_amplitude_m_per_m[band])
    single = terms[band, k][peak]
    assert abs(single / r.dte_per_error[band][peak] - 1) < 0.05
    # the peak sits at the damped resonance ω_n √(1 − 2ζ²) of a modal analysis' (scipy's) ω_n
    modal_hz = np.sqrt(dense["lam"]) / (2 * np.pi)
    nearest = modal_hz[np.argmin(np.abs(modal_hz - at_rest["f_mesh"]))]
    assert 0.03 < zeta[k] < 0.1  # Rayleigh's b·ω/2 above the fitted modes: a 0.3 % shift
    assert r.frequency_hz[band][peak] == pytest.approx(nearest * np.sqrt(1 - 2 * zeta[k] ** 2),
                                                       rel=5e-4)
    assert np.any(np.abs(r.natural_frequencies_hz - nearest) < 1e-6 * nearest)
    # at the resonance the phase passes −90° (the receptance of a lightly damped mode)
    assert r.dte_per_error_phase_deg[band][peak] == pytest.approx(-90.0, abs=20.0)


@pytest.fixture(scope="module")
def unbalance(system):
    rpm = np.array([10.0, 20.0, 26000.0])
    return rpm, unbalance_response(system, rpm, cutoff_hz=ALL_MODES_HZ)


def test_unbalance_low_speed_is_the_static_deflection_times_omega_squared(system, dense, unbalance):
    rpm, result = unbalance
    assert result.assumed and result.gears == ("driving gear", "driven gear")
    np.testing.assert_array_equal(result.eccentricity_m, UNIT_ECCENTRICITY_M)
    ratios = np.asarray(system.shaft_speeds(1.0))  # +1 and −Z1/Z2 = −1
    compliance = np.linalg.pinv(dense["k"])
    frame = np.asarray(gj.local_frame(gj.pair_geometry(system.pairs[0], 1).plane_of_action_angle, 1))
    for g, disk in enumerate(system.disks):
        i = system.dof(disk.shaft, disk.node)
        spin = ratios[disk.shaft] * rpm * np.pi / 30
        force = disk.mass * UNIT_ECCENTRICITY_M * spin**2
        np.testing.assert_allclose(result.force_n[:, g], force, rtol=1e-12)
        unit = np.zeros(len(dense["v"]), complex)
        unit[i], unit[i + 1] = 1.0, -1j * np.sign(ratios[disk.shaft])
        static = compliance @ unit
        loa, oloa = np.abs(frame[:2] @ static[i:i + 3])
        for k in (0, 1):  # 10 and 20 rpm: 0.17 and 0.33 Hz, far below the first mode
            assert result.loa_amplitude_m[k, g] == pytest.approx(force[k] * loa, rel=1e-6)
            assert result.oloa_amplitude_m[k, g] == pytest.approx(force[k] * oloa, rel=1e-6)
        assert result.loa_amplitude_m[1, g] / result.loa_amplitude_m[0, g] == pytest.approx(4.0, rel=1e-6)


def test_unbalance_at_speed_matches_the_dense_forward_solve(system, dense, unbalance):
    rpm, result = unbalance
    ratios = np.asarray(system.shaft_speeds(1.0))
    speed = rpm[2] * np.pi / 30
    frame = np.asarray(gj.local_frame(gj.pair_geometry(system.pairs[0], 1).plane_of_action_angle, 1))
    for g, disk in enumerate(system.disks):
        i = system.dof(disk.shaft, disk.node)
        spin = ratios[disk.shaft] * speed
        load = np.zeros(len(dense["v"]), complex)
        load[i], load[i + 1] = 1.0, -1j * np.sign(spin)
        x = dense_response(dense, abs(spin) / (2 * np.pi), speed, disk.mass * UNIT_ECCENTRICITY_M
                           * spin**2 * load)[0]
        loa, oloa = np.abs(frame[:2] @ x[i:i + 3])
        assert result.loa_amplitude_m[2, g] == pytest.approx(loa, rel=1e-7)
        assert result.oloa_amplitude_m[2, g] == pytest.approx(oloa, rel=1e-7)
        assert result.dte_amplitude_m[2, g] == pytest.approx(abs(dense["v"] @ x), rel=1e-7)
        assert result.frequency_hz[2, g] == pytest.approx(abs(spin) / (2 * np.pi), rel=1e-12)


def test_figures_show_their_content(full, unbalance):
    fig = frf_figure(full)
    amplitude, phase = fig.axes
    assert amplitude.get_yscale() == "log" and "[m/m]" in amplitude.get_ylabel()
    assert phase.get_xlabel() == "frequency [Hz]" and "[deg]" in phase.get_ylabel()
    # the FRF and one dotted line per natural frequency in range, on both panels
    assert len(full.natural_frequencies_hz) > 3
    assert len(amplitude.lines) == len(phase.lines) == 1 + len(full.natural_frequencies_hz)
    np.testing.assert_allclose(amplitude.lines[0].get_ydata(), full.dte_per_error_amplitude_m_per_m)
    _, result = unbalance
    centre, dte = unbalance_figure(result).axes
    assert "[rpm]" in centre.get_xlabel() and "[µm]" in centre.get_ylabel() and "[µm]" in dte.get_ylabel()
    assert len(centre.lines) == 4 and len(dte.lines) == 2  # LOA and OLOA per gear; DTE per gear
    assert "unit eccentricity" in centre.get_title()


def test_python_input_errors(system):
    with pytest.raises(gj.ModelError, match=r"hz = \[-1.0\] is out of range"):
        frf(system, hz=[-1.0])
    with pytest.raises(gj.ModelError, match="rpm = -5.0 is out of range"):
        frf(system, rpm=-5.0)
    with pytest.raises(gj.ModelError, match="pair = 'nope'; valid names: pair"):
        frf(system, pair="nope")
    with pytest.raises(gj.ModelError,
                       match=r"eccentricity_m = -1e-06 is out of range; valid range: \[0, 0.01\] m"):
        unbalance_response(system, [100.0], eccentricity_m=-1e-6)
    with pytest.raises(gj.ModelError, match="rpm = .*nan"):
        unbalance_response(system, [np.nan])


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def model_file(system, tmp_path_factory):
    path = tmp_path_factory.mktemp("frf") / "small.toml"
    path.write_text(gj.model_to_toml(eqx.tree_at(lambda s: s.disks[0].eccentricity, system, 2e-5)))
    return path


def test_cli_frf_json_csv_plot(capsys, model_file, tmp_path):
    csv, png = tmp_path / "frf.csv", tmp_path / "frf.png"
    code, out, err = run(capsys, "frf", str(model_file), "--hz", "0:3000:7", "--rpm", "3000",
                         "--cutoff-hz", "1e9", "--json", "--output", str(csv), "--plot", str(png))
    assert code == 0, err
    data = json.loads(out)
    assert data["frequency_hz"] == [0.0, 500.0, 1000.0, 1500.0, 2000.0, 2500.0, 3000.0]
    assert data["rpm"] == 3000.0 and data["pair"] == "pair" and data["plot"] == str(png)
    assert len(data["dte_per_error_amplitude_m_per_m"]) == 7 and data["natural_frequencies_hz"]
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:3] == ["frequency_hz", "dte_per_error_amplitude_m_per_m", "dte_per_error_phase_deg"]
    assert "dte_per_force_amplitude_m_per_n" in header and "mesh_force_per_error_amplitude_n_per_m" in header
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 1], data["dte_per_error_amplitude_m_per_m"], rtol=1e-9)
    assert png.stat().st_size > 10_000


def test_cli_unbalance(capsys, model_file, tmp_path):
    csv = tmp_path / "unbalance.csv"
    code, out, err = run(capsys, "unbalance", str(model_file), "--rpm", "0:6000:3", "--cutoff-hz",
                         "1e9", "--json", "--output", str(csv))
    assert code == 0, err
    data = json.loads(out)
    # the model's eccentricity, on the driving gear only
    assert not data["assumed_eccentricity"] and list(data["gears"]) == ["driving gear"]
    gear = data["gears"]["driving gear"]
    assert gear["eccentricity_m"] == 2e-5 and gear["loa_amplitude_m"][0] == 0.0
    assert gear["force_n"][2] == pytest.approx(1.84 * 2e-5 * (6000 * np.pi / 30) ** 2, rel=1e-12)
    assert csv.read_text().splitlines()[0] == (
        "rpm,driving gear_frequency_hz,driving gear_force_n,driving gear_loa_amplitude_m,"
        "driving gear_oloa_amplitude_m,driving gear_dte_amplitude_m")
    # --eccentricity sets every gear's; the table in µm
    code, out, err = run(capsys, "unbalance", str(model_file), "--rpm", "1000:1000:1",
                         "--cutoff-hz", "1e9", "--eccentricity", "1e-5")
    assert code == 0, err
    assert "gear 'driving gear'" in out and "gear 'driven gear'" in out and "eccentricity 10 um" in out


@pytest.mark.parametrize("argv, message", [
    (("frf", "--hz", "10:5:3"), "argument --hz: 10:5:3 is out of range (START = 10, STOP = 5)"),
    (("frf", "--hz", "0:100:3", "--rpm", "-1"), "argument --rpm: -1 is out of range"),
    (("frf", "--pair", "nope"), "--pair 'nope': the model has no gear pair of that name"),
    (("unbalance", "--rpm", "0:100:3", "--eccentricity=-1e-6"),
     "argument --eccentricity: -1e-6 is out of range; valid range: 0 to 0.01 m"),
    (("unbalance",), "the following arguments are required: --rpm"),
])
def test_cli_bad_input(capsys, model_file, argv, message):
    code, out, err = run(capsys, argv[0], str(model_file), *argv[1:])
    assert code == 2 and out == ""
    assert err.startswith("gearjax: error: ") and message in err and err.count("\n") == 1
