"""Gear trains (docs/theory.md §14): topology checks, speeds, the torque path and the
static load, and one-pair systems unchanged."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import equinox as eqx
import numpy as np
import pytest
from systems import two_stage
from test_sanity import error

import gearjax as gj
from gearjax._dynamics import static_load
from gearjax._train import hunting_revolutions, speed_ratios


def rebuilt(system, **changes):
    """``system`` rebuilt with some constructor arguments changed (so that its checks run)."""
    args = dict(shafts=system.shafts, disks=system.disks, bearings=system.bearings,
                pairs=system.pairs, speed=system.speed, torque=system.torque)
    args.update(changes)
    return gj.System(**args)


@pytest.fixture(scope="module")
def train():
    return two_stage(teeth=(23, 41, 19, 37))


def test_speeds_follow_the_ratios(train):
    omega = np.asarray(train.shaft_speeds())
    w = 1000 * math.pi / 30
    np.testing.assert_allclose(omega, [w, -w * 23 / 41, w * 23 / 41 * 19 / 37], rtol=1e-15)
    assert speed_ratios(train) == (1, Fraction(23, 41), Fraction(23 * 19, 41 * 37))
    assert train.shaft_spin_signs() == (1, -1, 1)


def test_output_torque_is_the_input_torque_times_the_ratio(train):
    f = np.asarray(static_load(train))
    d = [train.dof(g.shaft, g.node) + 5 for g in train.disks]
    ratio = 41 / 23 * 37 / 19
    assert f[d[0]] == 150.0
    np.testing.assert_allclose(f[d[3]], -150.0 * ratio, rtol=1e-15)
    # the power balances: T_in Ω_in + T_out Ω_out = 0
    omega = np.asarray(train.shaft_speeds())
    assert abs(f[d[0]] * omega[0] + f[d[3]] * omega[2]) < 1e-12 * abs(f[d[0]] * omega[0])
    assert f[d[1]] == f[d[2]] == 0.0


def test_hunting_period_of_the_train(train):
    # stage 1 repeats after 41 input turns; the intermediate shaft turns 41/23 input turns a
    # revolution and stage 2 repeats after 37 of those; the output turns every 1517/437
    assert hunting_revolutions(train) == math.lcm(41, 41 * 37)
    assert hunting_revolutions(two_stage()) == 4  # 20/40, 20/40: 2 and 2·2 input turns
    yu = gj.load_model("yu2017")
    assert hunting_revolutions(eqx.tree_at(lambda s: s.pairs[0].teeth, yu, np.array([49.0, 51.0]))) == 51


def test_input_and_output_gears(train):
    # the torque between g1 and g3 (an intermediate shaft gear): stage 1 alone carries it
    f = np.asarray(static_load(rebuilt(train, output_gear=2)))
    d = [train.dof(g.shaft, g.node) + 5 for g in train.disks]
    np.testing.assert_allclose(f[d[2]], 150.0 * 41 / 23, rtol=1e-15)  # resists its −Z spin
    assert f[d[3]] == 0.0
    message = error(lambda: rebuilt(train, output_gear=1, input_gear=2))
    assert "system.output = 'g2' sits on the shaft of the input gear 'g3'" in message
    message = error(lambda: rebuilt(train, output_gear=7))
    assert "system.output_gear = 7 does not exist" in message


def test_a_loop_is_refused(train):
    # a third pair between the input and output shafts closes a loop
    extra = dataclasses.replace(train.pairs[0], driving=0, driven=3, name="bypass")
    message = error(lambda: rebuilt(train, pairs=train.pairs + (extra,)))
    assert message.startswith("pairs 'stage1', 'stage2', 'bypass' close a loop over the shafts")
    # two pairs between the same shafts: a loop too
    twin = dataclasses.replace(train.pairs[0], name="twin")
    assert "pairs 'stage1', 'twin' close a loop" in error(
        lambda: rebuilt(train, pairs=(train.pairs[0], twin, train.pairs[1])))


def test_an_unreached_shaft_is_refused(train):
    message = error(lambda: rebuilt(train, pairs=train.pairs[:1], output_gear=1))
    assert message.startswith("shaft 'output' is not reached from the input shaft 'input'")


def test_a_reversed_pair_on_the_torque_path_is_refused(train):
    flipped = dataclasses.replace(train.pairs[1], driving=3, driven=2)
    message = error(lambda: rebuilt(train, pairs=(train.pairs[0], flipped), output_gear=3))
    assert message.startswith("pair 'stage2': its driving gear 'g4' is on the output side of the "
                              "torque path from 'g1' to 'g4'")


def test_both_gears_on_one_shaft(train):
    same = dataclasses.replace(train.pairs[1], driven=1)
    assert "pair 'stage2': both gears sit on shaft 'intermediate'" in error(
        lambda: rebuilt(train, pairs=(train.pairs[0], same)))


def test_model_file_input_and_output_round_trip(train):
    text = gj.model_to_toml(rebuilt(train, output_gear=2))
    assert 'output = "g3"' in text
    back = gj.model_from_toml(text)
    assert back.output_gear == 2 and back.input_gear is None
    bad = text.replace('output = "g3"', 'output = "nope"')
    assert "no gear named 'nope'" in error(lambda: gj.model_from_toml(bad))


# The one-pair model's spectrum from before gear trains were supported (commit 762a9c8,
# single-threaded BLAS as the tests run), and its steady state since the retained modes are
# rounded up: a train's generalisation does not change them.
BEFORE = {
    "yu2017_modal": [635.6294014570948, 676.2467950479646, 742.7687325335678, 842.6361730901905,
                     1647.3785577335993, 3047.1779577647726],
    # with 15 retained modes, the 10 below the cut-off rounded up to a cluster's end
    # (_simulate.retained), and so 32 harmonics; with the 10 alone (and 16 harmonics) the
    # mesh-force RMS was 161.33 N, 1.1 % below the converged 163.140 N (cut-off 9 kHz)
    "harmonic": {"dte_rms_m": 3.322013970932027e-05, "dte_pp_m": 0.00011248722177050259,
                 "mesh_force_rms_n": 163.12263554236017, "mesh_force_mean_n": 2323.3686257447926,
                 "loa_rms_m": [2.2187462662221847e-06, 2.17983378487164e-06],
                 "oloa_rms_m": [5.486195969462587e-08, 5.356085031681738e-08]},
}


def test_one_pair_results_are_unchanged():
    yu = gj.load_model("yu2017")
    f = np.asarray(gj.natural_frequencies(yu))
    # to the rounding of the assembly's compiled program, which fuses its sums otherwise than op by op
    np.testing.assert_allclose(f[[1, 2, 3, 4, 7, 11]], BEFORE["yu2017_modal"], rtol=1e-11)
    summary = gj.simulate(yu, rpm=1200).summary()
    # to the rounding of the compiled programs, which the Newton iterations carry into the
    # small OLOA motion (2.6e-10 between a process with the suite's cache and one without)
    for key, value in BEFORE["harmonic"].items():
        np.testing.assert_allclose(summary[key], value, rtol=1e-9, err_msg=key)


# --------------------------------------------------------------------------- the engines on trains


def test_the_time_engine_refuses_a_long_train_period():
    message = error(lambda: gj.simulate(gj.load_model("reducer2"), method="time"))
    assert message.startswith("the train's period (all its stages' tooth pairings and shaft turns) "
                              "is 5846 revolutions of the driving gear")
    assert "use method='harmonic'" in message


def _compare(a, b, rtol, keys=("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_mean_n")):
    for name in a["pairs"]:
        for key in keys:
            np.testing.assert_allclose(a["pairs"][name][key], b["pairs"][name][key], rtol=rtol,
                                       err_msg=f"{name} {key}")


def test_harmonic_and_time_engines_agree_on_a_train():
    # 20/40 and 20/40 teeth: the train repeats after 4 input turns, which the time engine covers;
    # the first stage's mesh frequency is twice the second's, so their harmonics coincide
    train = two_stage(eccentricity_um=(20.0, 0.0, 0.0, 0.0))
    harmonic = gj.simulate(train, rpm=6000).summary()
    time = gj.simulate(train, rpm=6000, method="time", rtol=1e-8, atol=1e-13,
                       settle_time_constants=20.0, max_steps=2_000_000).summary()
    _compare(harmonic, time, 1e-4)
    for key in ("loa_rms_m", "oloa_rms_m"):  # the first pair's gear centres
        np.testing.assert_allclose(harmonic[key], time[key], rtol=1e-4, err_msg=key)


@pytest.fixture(scope="module")
def stiff_meshes():
    """A 20/41 · 20/40 train (41 input turns) with constant mesh stiffness and an eccentric
    output gear."""
    return two_stage(teeth=(20, 41, 20, 40), stiffness_model="constant", k0=(2e8, 3e8),
                     eccentricity_um=(0.0, 0.0, 0.0, 15.0))


def test_each_stage_carries_its_torque(stiff_meshes):
    """The mean mesh force of each stage is its transmitted torque / (Rb cos βb): 150 N m on
    stage 1's pinion, 150·41/20 N m on stage 2's. (A profile error would shift the sampled
    mean by its own sampling error, 32 samples of a kinked ē(ξ) a mesh period.)"""
    summary = gj.simulate(stiff_meshes, rpm=3000).summary()
    torques = (150.0, 150.0 * 41 / 20)
    for pair, torque in zip(stiff_meshes.pairs, torques):
        g = gj.pair_geometry(pair, 1)
        expected = torque / (float(g.base_radii[0]) * math.cos(float(g.base_helix_angle)))
        np.testing.assert_allclose(summary["pairs"][pair.name]["mesh_force_mean_n"], expected,
                                   rtol=1e-9, err_msg=pair.name)


def test_torus_statistics_equal_the_trajectory_s(stiff_meshes, monkeypatch):
    """Beyond the histories' window a train's statistics come from the torus: on this train
    (41 input turns, which the window holds) they equal the statistics of the samples along the
    trajectory over its whole period, because with 41 teeth the stages' frequencies coincide
    only beyond the 20th harmonic of the first mesh."""
    import gearjax._simulate as simulate

    train = gj.apply_overrides(stiff_meshes, {"gear.g1.eccentricity_um": 20.0,
                                              "pair.stage1.profile_error_um": 5.0,
                                              "pair.stage2.profile_error_um": 8.0})
    along = gj.simulate(train, rpm=3000, harmonics=16)
    monkeypatch.setattr(simulate, "TRAIN_WINDOW_SAMPLES", 640)  # one input turn
    torus = gj.simulate(train, rpm=3000, harmonics=16)
    assert along.statistics is None and torus.statistics is not None
    assert len(torus.time) == 20 * 32 and len(along.time) == 41 * 20 * 32
    a, b = torus.summary(), along.summary()
    # RMS of band-limited series: Parseval on the torus, exact (measured 1e-12)
    _compare(a, b, 1e-10, ("dte_rms_m",))
    for key in ("loa_rms_m", "oloa_rms_m"):
        np.testing.assert_allclose(a[key], b[key], rtol=1e-7, err_msg=key)
    # the force: other samples of the kinked ē(ξ) (72 and 32 a mesh period; measured 5e-4)
    _compare(a, b, 2e-3, ("mesh_force_rms_n", "mesh_force_mean_n"))
    # the peak-to-peak: the torus grid's samples and the 41 turns' are other points of the same
    # torus (measured −1.0 % and +0.5 %)
    _compare(a, b, 2e-2, ("dte_pp_m",))


def test_an_eccentricity_without_its_shaft_angle_is_a_failed_run(stiff_meshes):
    from gearjax._simulate import NO_ANGLE, Settings, _solve_jit, plan

    settings = Settings(harmonics=16)
    run = plan(stiff_meshes, settings)  # only the output gear is eccentric: one shaft angle
    late = gj.apply_overrides(stiff_meshes, {"gear.g1.eccentricity_um": 10.0})
    assert int(_solve_jit(late, settings, run)["status"]) == NO_ANGLE
    # planned for it, the input shaft has its angle too (and stage 2's mesh phase its own)
    assert run.grid.leading == 2
    assert plan(stiff_meshes, settings, varied=("gear.g1.eccentricity_um",)).grid.leading == 3


def test_a_stiff_intermediate_stage_reflects_its_inertia():
    """With every shaft, bearing and the second mesh made very stiff, the train's torsional
    mode is that of stage 1 alone with the rest reflected onto the intermediate shaft:
    ω² = k1 (Rb1²/J1 + Rb2²/J2), J2 = Ip2 + Ip3 + J_shaft,int + (Ip4 + J_shaft,out)(Rb3/Rb4)²,
    each shaft's own polar inertia ρ π d⁴ L / 32 turning with its gears."""
    k1 = 1e7
    train = two_stage(teeth=(20, 41, 20, 40), stiffness_model="constant", k0=(k1, 1e13),
                      helix_deg=0.0, bearing=1e13, shaft_modulus=1e14, torque=0.0)
    rb = [np.asarray(gj.pair_geometry(p, 1).base_radii) for p in train.pairs]
    ip = [float(d.polar_inertia) for d in train.disks]
    js = [float(s.density) * math.pi / 32 * float(np.sum(np.asarray(s.outer_diameters) ** 4
                                                           * np.asarray(s.lengths)))
          for s in train.shafts]
    j1 = ip[0] + js[0]
    j2 = ip[1] + ip[2] + js[1] + (ip[3] + js[2]) * (rb[1][0] / rb[1][1]) ** 2
    expected = math.sqrt(k1 * (rb[0][0] ** 2 / j1 + rb[0][1] ** 2 / j2)) / (2 * math.pi)
    f = np.asarray(gj.natural_frequencies(train))
    assert f[0] < 1e-6 and f[2] > 10 * expected  # the train's rotation (≈ 0 Hz), then this mode alone
    np.testing.assert_allclose(f[1], expected, rtol=1e-3)  # measured 1.4e-4


def test_decoupled_stages_leave_stage_1_as_a_single_stage():
    """Stage 2 with a negligible constant mesh stiffness (1e3 N/m against stage 1's ~2e8) and no
    errors, no torque: stage 1's response is the single-stage system's whose intermediate shaft
    carries g3 as an extra disk (the output shaft dropped). Mesh damping and damped bearings in
    both, so that their damping does not depend on the other modes; a high cut-off, so that
    the two different modal bases are both converged."""
    base = gj.apply_overrides(two_stage(teeth=(20, 41, 20, 40), torque=0.0),
                              {"pair.stage1.profile_error_um": 5.0})
    weak = dataclasses.replace(base.pairs[1], stiffness_model="constant", mesh_stiffness=1e3)
    bearings = tuple(dataclasses.replace(b, damping=[2e3, 2e3, 2e3, 0, 0, 0]) for b in base.bearings)
    common = dict(speed=base.speed, damping=gj.Damping(model="mesh", mesh_ratio=0.05))
    train = gj.System(shafts=base.shafts, disks=base.disks, bearings=bearings,
                      pairs=(base.pairs[0], weak), **common)
    single = gj.System(shafts=base.shafts[:2], disks=base.disks[:3], pairs=base.pairs[:1],
                       bearings=tuple(b for b in bearings if b.shaft < 2), **common)
    options = dict(rpm=3000, harmonics=16, cutoff_hz=23000.0)  # 64 and 48 modes
    a, b = gj.simulate(train, **options).summary(), gj.simulate(single, **options).summary()
    np.testing.assert_allclose(a["dte_rms_m"], b["dte_rms_m"], rtol=1e-4)  # measured 3e-6
    for key in ("dte_pp_m", "mesh_force_rms_n", "loa_rms_m", "oloa_rms_m"):  # 2e-6 to 3.8e-4
        np.testing.assert_allclose(a[key], b[key], rtol=1e-3, err_msg=key)


def test_harmonic_gradient_of_stage_1_in_stage_2_parameters():
    """The implicit gradient through a train's torus (with the output shaft's angle for g4's
    runout): stage 1's mesh-force RMS in stage 2's profile error and mesh stiffness, against
    central differences of the same engine (two elements a segment: a smaller model, as good
    a test). The runout's own effect on it, 3e-8 of the RMS, is below what differences of
    converged solves resolve."""
    from gearjax._study import study

    train = gj.apply_overrides(two_stage(teeth=(20, 41, 20, 40), eccentricity_um=(0, 0, 0, 10.0),
                                         n=2), {"pair.stage2.profile_error_um": 10.0})
    names = ["pair.stage2.profile_error_um", "pair.stage2.stiffness_per_length_n_per_m2"]
    options = dict(response="mesh_force_rms", pair="stage1", harmonics=16)
    exact = gj.sensitivity(train, names, rpm=3000, **options).gradient_per_unit
    subject = study(train, names, 3000, **options)
    x0 = subject.nominal()
    for i, name in enumerate(names):
        step = np.zeros_like(x0)
        step[i] = 1e-4 * abs(x0[i])
        central = (float(subject(x0 + step)[0]) - float(subject(x0 - step)[0])) / (2 * step[i])
        np.testing.assert_allclose(exact[name], central, rtol=1e-3, err_msg=name)


def test_geometry_of_every_pair():
    from gearjax._assembly import geometry_summary

    info = geometry_summary(gj.load_model("reducer2"))
    assert info["pair"] == "stage1" and list(info["pairs"]) == ["stage1", "stage2"]
    assert info["pairs"]["stage2"]["teeth"] == [21, 74]
    # stage 2's pinion turns at 23/79 of the input: its mesh frequency 21·1500·23/79/60 Hz
    np.testing.assert_allclose(info["pairs"]["stage2"]["mesh_frequency_hz"], 21 * 25 * 23 / 79,
                               rtol=1e-12)
    assert "pairs" not in geometry_summary(gj.load_model("yu2017"))


def test_contact_loss_in_any_stage_warns():
    from gearjax._simulate import contact_warning

    def stage(low, tension):
        return {"mesh_force_min_n": low, "tension_fraction": tension}

    run = {"rpm": 1000.0, **stage(900.0, 0.0), "pairs": {"stage1": stage(900.0, 0.0),
                                                          "stage2": stage(-50.0, 0.25)}}
    assert contact_warning(run).startswith("warning: the mesh force is negative (min -50 N) for "
                                           "25 % of the period at 1000 rpm")
    sweep = {"rpm": [1000.0, 2000.0], **stage(np.array([900.0, 800.0]), np.zeros(2)),
             "pair_mesh_force_min_n": np.array([[900.0, 10.0], [800.0, -3.0]]),
             "pair_tension_fraction": np.array([[0.0, 0.0], [0.0, 0.1]])}
    assert "at 1 of 2 speeds (2000 rpm" in contact_warning(sweep)
