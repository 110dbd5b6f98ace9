"""Mode shapes, modal damping and log decrements, critical speeds and the tracked Campbell
diagram (gearjax._modal, docs/analyses.md), against closed forms and independent computations."""

import dataclasses
import json

import equinox as eqx
import numpy as np
import pytest
from systems import jeffcott, kahraman

import gearjax as gj
from gearjax._cli import main
from gearjax._modal import line_crossings, log_decrement
from gearjax._plot import campbell_figure

ROTOR = eqx.tree_at(lambda s: s.damping, jeffcott(n=(2, 4)),
                    gj.Damping(ratios=(0.02, 0.05), modes=(1, 3)))
"""Rayleigh damping fitted at flexible modes 1 and 3: modes 1 and 2 are the isotropic rotor's
two planes at one frequency, where Eq. 24 has no solution."""
SPEEDS = np.linspace(1000.0, 150000.0, 8)
"""Wide enough that the 3rd forward and 3rd backward branches of ``ROTOR`` cross (at ~1.5 kHz)."""


@pytest.fixture(scope="module")
def diagram():
    return gj.campbell(ROTOR, SPEEDS, n_modes=8)


@pytest.fixture(scope="module")
def geared():
    """Kahraman's pair with one element a segment: mesh lines, two shafts."""
    return kahraman(n=1)


def mass_mac(mass, a, b):
    """|aᴴ M b|² / ((aᴴ M a)(bᴴ M b)), computed here apart from gearjax's ``mac``."""
    return abs(np.conj(a) @ mass @ b) ** 2 / (np.real(np.conj(a) @ mass @ a) * np.real(np.conj(b) @ mass @ b))


def test_log_decrement_is_the_amplitude_ratio_over_one_damped_period():
    """δ = ln(x(t)/x(t + T_d)) = σ·2π/ω_d for λ = −σ + iω_d, of every damped mode, and the
    closed form 2πζ/√(1 − ζ²) at given ζ."""
    result = gj.modal(ROTOR, rpm=6000.0, n_modes=6, damping=True)
    s = result.eigenvalues
    np.testing.assert_allclose(result.log_decrements, -2 * np.pi * s.real / s.imag, rtol=1e-9)
    np.testing.assert_allclose(result.damping_ratios, -s.real / np.abs(s), rtol=1e-12)
    np.testing.assert_allclose(log_decrement([0.0, 0.02, 0.5, -0.1]),
                               [0.0, 0.12568, 3.62760, -0.63148], atol=1e-5)
    assert np.isinf(log_decrement(1.0)) and not result.unstable.any()


def test_rayleigh_damping_ratios_follow_the_closed_form():
    """At rest and without bearing damping, C = aM + bK gives ζ_k = a/(2ω_k) + b·ω_k/2 with
    a, b of Eq. 24 fitted to ζ = 0.02, 0.05 at flexible modes 1 and 3 (docs/theory.md §9.4)."""
    undamped = gj.modal(ROTOR, rpm=0.0)
    damped = gj.modal(ROTOR, rpm=0.0, n_modes=8, damping=True)
    w = 2 * np.pi * undamped.frequencies_hz
    (w1, z1), (w2, z2) = (w[0], 0.02), (w[2], 0.05)
    a = 2 * w1 * w2 * (z1 * w2 - z2 * w1) / (w2**2 - w1**2)
    b = 2 * (z2 * w2 - z1 * w1) / (w2**2 - w1**2)
    wn = np.abs(damped.eigenvalues)
    np.testing.assert_allclose(wn, w[:8], rtol=1e-9)  # proportional damping keeps |λ| = ω
    np.testing.assert_allclose(damped.damping_ratios, a / (2 * wn) + b * wn / 2, rtol=1e-7)
    np.testing.assert_allclose(damped.damping_ratios[[0, 1, 2]], [0.02, 0.02, 0.05], rtol=1e-7)
    np.testing.assert_allclose(damped.frequencies_hz,
                               undamped.frequencies_hz[:8] * np.sqrt(1 - damped.damping_ratios**2),
                               rtol=1e-9)
    assert damped.damping == "model" and undamped.damping_ratios is None


def test_a_skew_seal_makes_the_forward_mode_unstable():
    """kxy = −kyx = q at the disk (a seal, docs/theory.md §3) feeds the forward whirl: beyond
    the damping it grows, ζ < 0 and δ < 0, flagged; the backward mode is damped the more."""
    seal = gj.Bearing(stiffness=[1e3, 1e3, 0.0, 0.0, 0.0, 0.0], shaft=0, node=2,
                      cross_stiffness=np.array([1e5, -1e5]), name="seal")
    crossed = eqx.tree_at(lambda s: s.bearings, ROTOR, ROTOR.bearings + (seal,))
    result = gj.modal(crossed, rpm=3000.0, n_modes=2, damping=True)
    assert result.whirl == ("backward", "forward")
    assert list(result.unstable) == [False, True]
    assert result.eigenvalues[1].real > 0 and result.log_decrements[1] < 0
    assert result.damping_ratios[0] > 0.02  # the Rayleigh fit's 0.02 without the seal
    assert "UNSTABLE" in result.table().splitlines()[-1]


def test_critical_speeds_are_the_branch_crossings_of_the_excitation_lines(diagram):
    """Linear: against an independent linear interpolation of the tracked branches and the 1×
    line. Cubic (with the branches' exact slopes, the default): a mode of a second ``campbell``
    at each reported speed sits on the line, to 1 % on this coarse grid (21 000 rpm steps) where
    the linear one is up to 8 % off in speed."""
    (line,) = diagram.excitations  # the rotor's 1x: no gear pair
    assert line.name == "shaft rotor 1x" and line.hz_per_rpm == pytest.approx(1 / 60, rel=1e-14)
    expected = []
    for b in range(diagram.branches_hz.shape[1]):
        g = diagram.branches_hz[:, b] - SPEEDS / 60
        for i in np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:])):
            bracket = sorted([(g[i], SPEEDS[i]), (g[i + 1], SPEEDS[i + 1])])
            expected.append((np.interp(0.0, *zip(*bracket)), b + 1))
    linear = dataclasses.replace(diagram, branch_slopes_hz_per_rpm=None).critical_speeds()
    assert [c.branch for c in linear] == [b for _, b in sorted(expected)]
    np.testing.assert_allclose([c.rpm for c in linear], sorted(r for r, _ in expected), rtol=1e-12)
    cubic = diagram.critical_speeds()
    assert len(cubic) == len(linear) >= 6
    assert {c.whirl for c in cubic} == {"forward", "backward"}
    np.testing.assert_allclose([c.frequency_hz for c in cubic], [c.rpm / 60 for c in cubic],
                               rtol=1e-14)
    exact = gj.campbell(ROTOR, [c.rpm for c in cubic], n_modes=10).frequencies_hz
    errors = [np.min(np.abs(f - c.frequency_hz)) / c.frequency_hz for c, f in zip(cubic, exact)]
    assert max(errors) < 1e-2 and np.median(errors) < 1e-4
    worst = max(abs(a.rpm / b.rpm - 1) for a, b in zip(linear, cubic))
    assert 0.03 < worst < 0.1
    np.testing.assert_allclose(line_crossings([0.0, 1.0, 2.0], [2.0, 1.0, 4.0], 1.0), [1.0])


def test_branch_slopes_are_the_derivative_over_speed():
    """The exact df/d(rpm) of every branch (Hellmann–Feynman) against a central difference."""
    step = 2.0
    result = gj.campbell(ROTOR, [20000.0 - step, 20000.0, 20000.0 + step], n_modes=8)
    difference = (result.branches_hz[2] - result.branches_hz[0]) / (2 * step)
    np.testing.assert_allclose(result.branch_slopes_hz_per_rpm[1], difference, rtol=1e-5)
    assert np.max(np.abs(difference)) > 1e-2  # the forward 3rd mode rises by ~0.02 Hz per rpm


def test_tracked_branches_cross_where_the_sorted_frequencies_swap(diagram):
    """The 3rd forward branch (6) rises through the 3rd backward one (7): sorted modes 6 and 7
    swap whirl and shape between the first and last speed, the tracked branches keep theirs
    (from ``modal``'s shapes and whirl at the two speeds, apart from the tracking). The
    backward branch keeps its shape (MAC > 0.9); the forward one veers with the forward
    branch above it, a gradual change that the tracking follows step by step."""
    sorted_hz, branches = diagram.frequencies_hz, diagram.branches_hz
    assert np.all(np.diff(sorted_hz, axis=1) >= 0)
    crossing = branches[:, 5] - branches[:, 6]
    assert crossing[0] < 0 < crossing[-1]  # the branches cross, as a set the same two modes
    np.testing.assert_allclose(np.sort(branches[:, 5:7], axis=1), sorted_hz[:, 5:7], rtol=1e-12)
    assert diagram.branch_whirl[5:7] == ("forward", "backward")
    mass = np.asarray(gj.assemble(ROTOR).mass)
    first, last = (gj.modal(ROTOR, rpm=r, n_modes=10) for r in (SPEEDS[0], SPEEDS[-1]))

    def mode(result, hz):
        k = np.argmin(np.abs(result.frequencies_hz - hz))
        return result.mode_shapes[:, k], result.whirl[k]

    for b in (5, 6):
        assert mode(first, branches[0, b])[1] == mode(last, branches[-1, b])[1] == diagram.branch_whirl[b]
    assert mode(first, sorted_hz[0, 5])[1] == "forward" and mode(last, sorted_hz[-1, 5])[1] == "backward"
    start, end = mode(first, branches[0, 6])[0], mode(last, branches[-1, 6])[0]
    assert mass_mac(mass, start, end) > 0.9
    assert mass_mac(mass, start, mode(last, sorted_hz[-1, 6])[0]) < 0.1  # where sorted mode 7 ends
    assert np.all(diagram.branch_mac[1:, 5:7] > 0.5)


def test_mode_shapes_are_normalised_along_the_shaft():
    """At rest the shapes are real: |x| = |u_x|/max|u_x, u_y| at every node, θz likewise, and
    the largest lateral value is 1 in every mode."""
    result = gj.modal(ROTOR, rpm=0.0, n_modes=4)
    (shaft,) = result.shapes
    nodes = result.mode_shapes.reshape(-1, 6, 4)
    lateral = np.max(np.abs(nodes[:, :2]), axis=(0, 1))
    np.testing.assert_allclose(np.abs(shaft.x), (np.abs(nodes[:, 0]) / lateral).T, atol=1e-12)
    np.testing.assert_allclose(np.abs(shaft.y), (np.abs(nodes[:, 1]) / lateral).T, atol=1e-12)
    np.testing.assert_allclose(np.max(np.maximum(np.abs(shaft.x), np.abs(shaft.y)), axis=1), 1.0)
    np.testing.assert_allclose(shaft.position_mm, [0, 100, 200, 300, 400, 500, 600], atol=1e-9)
    assert shaft.gears_mm == (200.0,) and shaft.bearings_mm == (0.0, 600.0)


def test_mode_shape_figure_has_a_panel_per_mode_with_each_direction(geared):
    result = gj.modal(geared, rpm=0.0, n_modes=4)
    fig = gj.mode_shape_figure(result, modes=[1, 2, 3])
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 3
    for k, ax in enumerate(axes):
        assert ax.get_xlabel() == "axial position [mm]" and "[–]" in ax.get_ylabel()
        assert f"{result.frequencies_hz[k]:.2f} Hz" in ax.get_title()
        assert result.labels[k] in ax.get_title()
        names = [line.get_label() for line in ax.get_lines()]
        for shaft in ("driving shaft", "driven shaft"):
            assert f"{shaft}: gear" in names and f"{shaft}: bearing" in names
        assert any(": x" in n for n in names) or any(": θz" in n for n in names)
        for line in ax.get_lines():
            if line.get_linestyle() != "None":
                assert np.max(np.abs(line.get_ydata())) <= 1.0 + 1e-12
    # mode 1 is coupled lateral-torsional: both families drawn, each peaking at 1
    names = [line.get_label() for line in axes[0].get_lines()]
    assert {"driving shaft: x", "driving shaft: y", "driving shaft: θz"} <= set(names)
    peaks = [np.max(np.abs(line.get_ydata())) for line in axes[0].get_lines() if "θz" in line.get_label()]
    assert max(peaks) == pytest.approx(1.0)
    with pytest.raises(gj.ModelError, match="modes = \\[0, 5\\]; valid: mode numbers 1 to 4"):
        gj.mode_shape_figure(result, modes=[0, 5])


def test_campbell_figure_shows_whirl_lines_and_critical_speeds(geared):
    result = gj.campbell(geared, np.linspace(0.0, 20000.0, 5), n_modes=6)
    fig = campbell_figure(result, title="kahraman")
    (ax,) = fig.axes
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "critical speed" in legend and {(line.kind, line.order) for line in result.excitations} == {
        ("mesh", 1), ("mesh", 2), ("shaft", 1)}
    for line in result.excitations:  # the pair's 1x and 2x mesh, each shaft's 1x
        assert line.name in legend
    assert ax.get_xlabel() == "input-shaft speed [rpm]" and fig.axes[0].get_ylabel() == "frequency [Hz]"
    markers = [line for line in ax.get_lines() if line.get_label() == "critical speed"]
    critical = result.critical_speeds()
    assert len(critical) > 0 and len(markers[0].get_xdata()) == len(critical)
    assert ax.get_legend().get_bbox_to_anchor().x0 > ax.get_window_extent().x1 - 1  # outside
    spun = campbell_figure(gj.campbell(ROTOR, SPEEDS[:3], n_modes=4))
    legend = [t.get_text() for t in spun.axes[0].get_legend().get_texts()]
    assert {"forward whirl", "backward whirl", "shaft rotor 1x"} <= set(legend)
    colours = {line.get_label(): line.get_color() for line in spun.axes[0].get_lines()}
    assert colours["forward whirl"] != colours["backward whirl"]


def test_cli_json_keys_and_critical_csv(capsys, tmp_path, geared):
    model = tmp_path / "pair.toml"
    model.write_text(gj.model_to_toml(geared))
    shapes, criticals = tmp_path / "shapes.png", tmp_path / "critical.csv"
    assert main(["modal", str(model), "--modes", "3", "--damped", "--shapes", str(shapes),
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"damping_ratios", "log_decrements", "unstable", "shapes", "shapes_plot"} <= set(data)
    np.testing.assert_allclose(data["log_decrements"], log_decrement(data["damping_ratios"]), rtol=1e-12)
    assert set(data["shapes"]["driving shaft"]) == {"position_mm", "x_normalised", "y_normalised",
                                                    "theta_z_normalised", "gears_mm", "bearings_mm"}
    assert shapes.read_bytes()[:4] == b"\x89PNG"
    assert main(["campbell", str(model), "--rpm", "0:20000:3", "--modes", "4", "--criticals",
                 str(criticals), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"critical_speeds", "branches_hz", "branch_labels", "branch_whirl", "criticals"} <= set(data)
    rows = criticals.read_text().splitlines()
    assert rows[0] == "excitation,branch,label,whirl,rpm,frequency_hz"
    assert len(rows) == 1 + len(data["critical_speeds"]) > 1
    first = data["critical_speeds"][0]
    assert set(first) == {"excitation", "branch", "label", "whirl", "rpm", "frequency_hz"}
    assert float(rows[1].split(",")[-2]) == pytest.approx(first["rpm"], rel=1e-9)
