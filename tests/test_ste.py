"""Static transmission error and mesh stiffness over one mesh cycle (gearjax._ste) against an
independent contact-line quadrature, the closed form of a free train, a dense static solve
of the assembled matrices, and the inverse of its harmonics."""

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from contact_lines import contact_length

import gearjax as gj
from gearjax._cli import main
from gearjax._ste import mesh_order_harmonics

SAMPLES = 65  # odd: orders 1 … 32 hold the whole sampled signal (no Nyquist term)
HARMONICS = (SAMPLES - 1) // 2
MISALIGNMENT = np.array([1e-4, -2e-4, 0.5e-4, 1e-4])  # θxm1, θym1, θxm2, θym2 [rad]
RELIEF_DEPTH, RELIEF_LENGTH = 5e-6, 2e-3  # driven gear's tip relief [m]
RIPPLE = (3e-6, 2, 0.7)  # driving flank's profile-form harmonic: A [m], order, phase [rad]


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    """yu2017 at 15 mm face width (εβ = 0.74, far from an integer, so the lines do not average
    the errors away), with a flank ripple, tip relief and misalignment, as a model file."""
    system = gj.apply_overrides(gj.load_model("yu2017"), {"pair.face_width_mm": 15.0})
    amplitude, order, phase = RIPPLE
    profiles = (gj.HarmonicProfile(amplitude=amplitude, order=order, phase=phase),
                gj.TipRelief(depth=RELIEF_DEPTH, length=RELIEF_LENGTH, gear=2))
    system = eqx.tree_at(lambda s: (s.pairs[0].profile_errors, s.pairs[0].misalignment), system,
                         (profiles, jnp.asarray(MISALIGNMENT)))
    path = tmp_path_factory.mktemp("ste") / "pair.toml"
    path.write_text(gj.model_to_toml(system))
    return path


@pytest.fixture(scope="module")
def system(model_file):
    return gj.load_model(str(model_file))


@pytest.fixture(scope="module")
def result(system):
    return gj.static_transmission_error(system, samples=SAMPLES, harmonics=HARMONICS)


def quadrature_error_integrals(xi, system, n=100_000):
    """∫ (ef1 + ef2 + em) dℓ over the contact lines [m²] at each mesh position ``xi``, by the
    midpoint rule across the face, each point's misalignment error from its own structure
    vector, em(Mj) = V(Mj)[θx1, θy1, θx2, θy2]ᵀ·um (Eq. 15)."""
    pair = system.pairs[0]
    g = gj.pair_geometry(pair, 1)
    pbt, b = float(g.base_pitch), float(pair.face_width)
    zone = float(g.contact_ratio_transverse) * pbt
    beta_b = float(g.base_helix_angle)
    z = (np.arange(n) + 0.5) * b / n
    # every line that can reach the zone: leading ends from −pbt to (εα + εβ)·pbt
    reach = float(g.contact_ratio_transverse + g.contact_ratio_overlap)
    lines = np.arange(-1, np.ceil(reach) + 1)[:, None, None] * pbt
    s = (np.asarray(xi)[:, None] % pbt) + lines - abs(np.tan(beta_b)) * z  # (lines, xi, n)
    u, w = float(g.active_start) + s, np.broadcast_to(z - b / 2, s.shape)
    slopes = jax.jit(jax.vmap(lambda u, w: gj.structure_vector(u, w, pair, g, 1)[jnp.array([3, 4, 9, 10])]))
    misaligned = np.asarray(slopes(jnp.asarray(u.ravel()), jnp.asarray(w.ravel()))) @ MISALIGNMENT
    amplitude, order, phase = RIPPLE
    error = (amplitude * np.sin(2 * np.pi * order * s / pbt + phase)
             - RELIEF_DEPTH * np.clip((RELIEF_LENGTH - s) / RELIEF_LENGTH, 0.0, 1.0)
             + misaligned.reshape(s.shape))
    inside = (s >= 0) & (s <= zone)
    return np.sum(error * inside, axis=(0, 2)) * (b / n) / np.cos(beta_b)


def test_stiffness_and_unloaded_ste_against_contact_line_quadrature(system, result):
    pair = system.pairs[0]
    g = gj.pair_geometry(pair, 1)
    k0 = float(pair.stiffness_per_length)
    assert result.mesh_cycle_deg == pytest.approx(7.2)  # 360° / 50 teeth
    assert result.roll_angle_deg[1] == pytest.approx(7.2 / SAMPLES, rel=1e-12)
    picked = np.array([0, 9, 31, 58])
    # the roll angle φ1 sets the mesh position ξ = Rb1·φ1 (docs/theory.md §7.1)
    xi = float(g.base_radii[0]) * np.radians(result.roll_angle_deg[picked])
    length = np.asarray(contact_length(xi, eps_alpha=g.contact_ratio_transverse,
                                       eps_beta=g.contact_ratio_overlap, base_pitch=g.base_pitch,
                                       face_width=pair.face_width, base_helix_angle=g.base_helix_angle))
    np.testing.assert_allclose(result.mesh_stiffness_n_per_m[picked], k0 * length, rtol=1e-12)
    # the midpoint rule errs by O(1/n) at the lines' ends and the relief's kink
    want = quadrature_error_integrals(xi, system) / length
    np.testing.assert_allclose(result.unloaded_ste_m[picked], want, rtol=0,
                               atol=1e-5 * np.max(np.abs(result.unloaded_ste_m)))
    # the mean of k0·L(ξ) over a cycle is k0·b·εα/cos βb (docs/theory.md §7.1)
    mean = k0 * float(pair.face_width * g.contact_ratio_transverse / np.cos(g.base_helix_angle))
    assert result.mean_mesh_stiffness_n_per_m == pytest.approx(mean, rel=1e-3)
    assert 0.5e-6 < result.unloaded_ste_pp_m < 20e-6  # the errors do not average away


def test_loaded_ste_is_the_free_train_closed_form(system, result):
    """On free torsion (kθzθz = 0) the mesh carries F = T1/(Rb1·cos βb) whatever kg, so
    V0ᵀu = ē − F/kg at every phase (docs/theory.md §10.2–10.3)."""
    g = gj.pair_geometry(system.pairs[0], 1)
    force = float(system.torque) / float(g.base_radii[0] * np.cos(g.base_helix_angle))
    want = result.unloaded_ste_m - force / result.mesh_stiffness_n_per_m
    np.testing.assert_allclose(result.loaded_ste_m, want, rtol=1e-9, atol=0)
    assert result.torque_nm == 150.0 and result.loaded_ste_mean_m < -5e-6  # the DTE's sign


def test_loaded_ste_against_a_dense_static_solve(system, result):
    """[K + kg(ξ)·V0V0ᵀ]·u = F0 + kg(ξ)·ē(ξ)·V0 by numpy's least squares on the assembled
    matrices (the free rotation of the train is K's null space, which the balanced load and
    V0 do not reach)."""
    mats = jax.jit(gj.assemble)(system)
    stiffness, v0 = np.asarray(mats.stiffness), np.asarray(mats.mesh_vectors[0])
    pair = system.pairs[0]
    f0 = np.zeros(system.n_dof)  # T1 on θz of gear 1, T1·Z2/Z1 on gear 2, same sign (§9.2)
    t1 = float(system.torque)
    for gear, torque in ((pair.driving, t1), (pair.driven, t1 * float(pair.teeth[1] / pair.teeth[0]))):
        disk = system.disks[gear]
        f0[system.dof(disk.shaft, disk.node) + 5] = torque
    for j in (0, 17, 44):
        kg, error = result.mesh_stiffness_n_per_m[j], result.unloaded_ste_m[j]
        u = np.linalg.lstsq(stiffness + kg * np.outer(v0, v0), f0 + kg * error * v0, rcond=1e-13)[0]
        assert result.loaded_ste_m[j] == pytest.approx(v0 @ u, rel=1e-9)


def test_harmonics_reconstruct_the_curves(result):
    phase = 2 * np.pi * result.roll_angle_deg / result.mesh_cycle_deg
    order = result.order[:, None]
    for stem, unit in (("mesh_stiffness", "n_per_m"), ("unloaded_ste", "m"), ("loaded_ste", "m")):
        curve = getattr(result, f"{stem}_{unit}")
        amplitude = getattr(result, f"{stem}_amplitude_{unit}")
        theta = np.radians(getattr(result, f"{stem}_phase_deg"))
        rebuilt = np.mean(curve) + np.sum(amplitude[:, None] * np.sin(order * phase + theta[:, None]), axis=0)
        np.testing.assert_allclose(rebuilt, curve, rtol=0, atol=1e-12 * np.max(np.abs(curve)))
        # Parseval: the variance is half the sum of the squared amplitudes
        assert np.var(curve) == pytest.approx(0.5 * np.sum(amplitude**2), rel=1e-10)


def test_harmonics_read_back_a_known_signal():
    phi = np.arange(48) / 48
    signal = 2.0 + 3.0 * np.sin(2 * np.pi * phi + 0.4) - 0.5 * np.cos(2 * np.pi * 5 * phi)
    amplitude, phase = mesh_order_harmonics(signal, 6)
    np.testing.assert_allclose(amplitude, [3.0, 0, 0, 0, 0.5, 0], atol=1e-13)
    # −0.5 cos x = 0.5 sin(x − 90°); orders without amplitude have phase 0
    np.testing.assert_allclose(phase, [np.degrees(0.4), 0, 0, 0, -90.0, 0], atol=1e-9)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_json_csv_and_plot(capsys, tmp_path, model_file, system, result):
    csv, png = tmp_path / "ste.csv", tmp_path / "ste.png"
    code, out, err = run(capsys, "ste", str(model_file), "--samples", str(SAMPLES), "--harmonics",
                         str(HARMONICS), "--torque", "300", "--output", str(csv), "--plot", str(png),
                         "--json")
    assert code == 0, err
    data = json.loads(out)
    assert set(data) >= {"roll_angle_deg", "mesh_stiffness_n_per_m", "unloaded_ste_m", "loaded_ste_m",
                         "mean_mesh_stiffness_n_per_m", "mesh_stiffness_pp_n_per_m", "unloaded_ste_pp_m",
                         "loaded_ste_pp_m", "loaded_ste_mean_m", "mesh_cycle_deg", "torque_nm", "harmonics",
                         "plot"}
    assert set(data["harmonics"]) == {"order", "mesh_stiffness_amplitude_n_per_m", "mesh_stiffness_phase_deg",
                                      "unloaded_ste_amplitude_m", "unloaded_ste_phase_deg",
                                      "loaded_ste_amplitude_m", "loaded_ste_phase_deg"}
    assert data["harmonics"]["order"] == list(range(1, HARMONICS + 1)) and data["torque_nm"] == 300.0
    np.testing.assert_allclose(data["unloaded_ste_m"], result.unloaded_ste_m, rtol=1e-12)
    # twice the torque: the free train's closed form at 300 N m
    g = gj.pair_geometry(system.pairs[0], 1)
    force = 300.0 / float(g.base_radii[0] * np.cos(g.base_helix_angle))
    want = result.unloaded_ste_m - force / result.mesh_stiffness_n_per_m
    np.testing.assert_allclose(data["loaded_ste_m"], want, rtol=1e-9)
    header = csv.read_text().splitlines()[0]
    assert header == "roll_angle_deg,mesh_stiffness_n_per_m,unloaded_ste_m,loaded_ste_m"
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert table.shape == (SAMPLES, 4)
    np.testing.assert_allclose(table[:, 1], result.mesh_stiffness_n_per_m, rtol=1e-9)
    assert png.stat().st_size > 10_000
    code, out, _ = run(capsys, "ste", str(model_file), "--samples", str(SAMPLES), "--harmonics", "3")
    assert code == 0 and "mean mesh stiffness" in out and "N/µm" in out
    assert len([line for line in out.splitlines() if line.split()[:1] in (["1"], ["2"], ["3"])]) == 3


def test_figure_axes_and_lines(result):
    fig = result.figure(title="pair")
    stiffness, ste, bars = fig.axes
    assert stiffness.get_ylabel() == "mesh stiffness [N/µm]"
    assert ste.get_xlabel() == "roll angle of the driving gear [deg]" and ste.get_ylabel() == "STE [µm]"
    assert bars.get_xlabel() == "mesh order" and bars.get_ylabel() == "STE amplitude [µm]"
    np.testing.assert_allclose(stiffness.lines[0].get_ydata(), 1e-6 * result.mesh_stiffness_n_per_m)
    labels = [line.get_label() for line in ste.lines]
    assert labels[0].startswith("unloaded") and labels[1].startswith("loaded")
    np.testing.assert_allclose(ste.lines[1].get_ydata(), 1e6 * result.loaded_ste_m)
    assert len(bars.patches) == 2 * HARMONICS
    assert all(ax.get_legend() is not None for ax in fig.axes)


def test_xarray_carries_units(result):
    pytest.importorskip("xarray")
    data = result.to_xarray()
    assert data["loaded_ste_m"].attrs["units"] == "m" and data["roll_angle_deg"].attrs["units"] == "deg"
    assert data["mesh_stiffness_amplitude_n_per_m"].attrs["units"] == "N/m"
    assert data["unloaded_ste_phase_deg"].attrs["units"] == "deg"
    np.testing.assert_array_equal(data["loaded_ste_m"].values, result.loaded_ste_m)
    assert data.sizes == {"roll_angle_deg": SAMPLES, "order": HARMONICS}


@pytest.mark.parametrize("argv, words", [
    (("--samples", "0"), ("--samples", "0", ">= 4")),
    (("--pair", "nope"), ("--pair", "'nope'", "mesh")),
    (("--torque", "nan"), ("--torque", "nan", "finite")),
    (("--samples", "8", "--harmonics", "4"), ("harmonics = 4", "1 to 3")),
])
def test_cli_bad_input(capsys, argv, words):
    code, out, err = run(capsys, "ste", "yu2017", *argv)
    assert code == 2 and out == "" and err.startswith("gearjax: error:")
    assert all(w in err for w in words), err


@pytest.mark.parametrize("kwargs, words", [
    ({"samples": 3}, ("samples = 3", ">= 4")),
    ({"samples": 16.0}, ("samples = 16.0", "integer")),
    ({"harmonics": 0}, ("harmonics = 0", "1 to 127")),
    ({"torque": float("nan")}, ("torque = nan", "finite")),
    ({"pair": "stage9"}, ("pair = 'stage9'", "mesh")),
])
def test_bad_arguments_raise_model_error(kwargs, words):
    with pytest.raises(gj.ModelError) as err:
        gj.static_transmission_error(gj.load_model("yu2017"), **kwargs)
    assert all(w in str(err.value) for w in words), str(err.value)
