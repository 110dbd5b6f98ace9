"""Design optimisation (gearjax._optimise, ``gearjax optimise``): the adam loop on closed
forms, and a DTE reduction on ``yu2017`` confirmed by independent re-simulation."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax as gj
from gearjax._bounds import box
from gearjax._cli import main
from gearjax._optimise import descend, optimise
from gearjax._validation import IntegrationError, ModelError

HELIX, WIDTH = "pair.helix_angle_deg", "pair.face_width_mm"
RPM = (400.0, 500.0)
FAST = {"cutoff_hz": 1500.0, "rtol": 1e-4, "atol": 1e-4 * 1e-6,  # as the CLI's --rtol 1e-4
        "method": "time"}


def _quadratic(space, centre):
    """f(x) = 1 + Σ (x − centre)², minimum 1 at ``centre``, in the box's z."""
    def f(z):
        return 1.0 + jnp.sum((space.to_x(z) - centre) ** 2), jnp.asarray(0)
    return jax.jit(jax.value_and_grad(f, has_aux=True))


def test_adam_in_the_box_finds_a_quadratic_minimum_and_stops():
    centre = np.array([3.0, -2.0])
    space = box(("a", "b_deg"), [8.0, 5.0], {"a": (0.0, 10.0)})  # b signed: unbounded
    visited = descend(_quadratic(space, centre), space.to_z(space.start), steps=500,
                       learning_rate=0.1, tol=1e-9)
    assert len(visited) < 501  # stopped on the small change, not the step count
    z, value = min(visited, key=lambda v: v[1])
    np.testing.assert_allclose(np.asarray(space.to_x(z)), centre, atol=5e-3)
    assert value == pytest.approx(1.0, abs=2e-5)


def test_minimum_outside_the_bounds_ends_on_the_bound():
    space = box(("a",), [5.0], {"a": (4.0, 6.0)})
    visited = descend(_quadratic(space, np.array([0.0])), space.to_z(space.start), steps=60,
                       learning_rate=0.5, tol=0.0)
    x = [float(space.to_x(z)[0]) for z, _ in visited]
    assert all(4.0 < v < 6.0 for v in x) and x[-1] < 4.05  # f(4) = 17 is the constrained minimum


def test_a_failed_solve_at_any_step_raises():
    calls = []

    def failing(z):
        calls.append(z)
        return (1.0, 0 if len(calls) < 3 else 2), jnp.ones_like(z)

    with pytest.raises(IntegrationError, match="optimisation step 2"):
        descend(failing, np.zeros(1), steps=10, learning_rate=0.1, tol=0.0)

    def nan_gradient(z):
        return (1.0, 0), jnp.full_like(z, jnp.nan)

    with pytest.raises(IntegrationError, match="step 0: the gradient is not finite"):
        descend(nan_gradient, np.zeros(1), steps=10, learning_rate=0.1, tol=0.0)


@pytest.mark.parametrize("kwargs, needle", [
    ({"bounds": {HELIX: (30.0, 15.0)}}, "LO < HI"),
    ({"bounds": {WIDTH: (10.0, 30.0)}}, "not among the parameters"),
    ({"steps": 0}, "steps = 0"),
    ({"learning_rate": -1.0}, "learning_rate"),
    ({"response": "dte"}, "response = 'dte'"),
])
def test_bad_input_raises_before_any_solve(kwargs, needle):
    with pytest.raises(ModelError, match=needle):
        optimise(gj.load_model("yu2017"), [HELIX], RPM, **kwargs)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("extra, needle", [
    (("--params", HELIX, "--bounds", f"{HELIX}=30:15"), "LO < HI"),
    (("--params", HELIX, "--bounds", f"{HELIX}=15-30"), "NAME=LO:HI"),
    (("--params", "pair.helix_angel_deg"), "did you mean"),
    (("--params", "pair.teeth"), "whole number of teeth"),
    (("--params", HELIX, "--objective", "dte"), "invalid choice"),
    (("--params", HELIX, "--steps", "0"), "out of range"),
])
def test_cli_bad_arguments_exit_2(capsys, extra, needle):
    code, out, err = run(capsys, "optimise", "yu2017", "--rpm", "400:500:2", *extra, "--json")
    assert code == 2 and out == "" and needle in err and "Traceback" not in err


def _mean_dte_by_sweep(parameters):
    design = gj.apply_overrides(gj.load_model("yu2017"), parameters)
    return float(np.mean(gj.sweep(design, np.array(RPM), **FAST).stats["dte_rms_m"]))


def test_optimise_reduces_dte_and_the_resimulation_agrees(capsys, tmp_path):
    plot = tmp_path / "optimise.png"
    code, out, err = run(capsys, "optimise", "yu2017", "--rpm", "400:500:2", "--params", f"{HELIX},{WIDTH}",
                         "--bounds", f"{HELIX}=15:30", "--bounds", f"{WIDTH}=15:30", "--steps", "2",
                         "--learning-rate", "1", "--cutoff-hz", "1500", "--rtol", "1e-4", "--method", "time",
                         "--json", "--plot", str(plot))
    assert code == 0, err
    data = json.loads(out)
    assert data["objective"] == "dte_rms" and data["unit"] == "m" and data["rpm"] == list(RPM)
    assert data["initial_parameters"] == pytest.approx({HELIX: 25.0, WIDTH: 20.0}, rel=1e-12)
    history = data["history"]
    assert [h["step"] for h in history] == [0, 1, 2]
    assert data["final"] == min(h["objective"] for h in history) == history[data["best_step"]]["objective"]
    assert data["parameters"] == history[data["best_step"]]["parameters"]
    assert all(15 < h["parameters"][n] < 30 for h in history for n in (HELIX, WIDTH))
    # In this model the DTE falls with the helix angle (35.1 µm at 15° to 32.0 µm at 30°,
    # notebook 04), so the optimiser must raise it, and gain a few per cent in two steps.
    assert data["parameters"][HELIX] > 27.0
    assert data["final"] < 0.98 * data["initial"]
    # an independent re-simulation, the ordinary sweep path, confirms both ends
    initial, final = _mean_dte_by_sweep(data["initial_parameters"]), _mean_dte_by_sweep(data["parameters"])
    np.testing.assert_allclose([initial, final], [data["initial"], data["final"]], rtol=1e-6)
    check = data["check"]
    np.testing.assert_allclose([check["initial"], check["final"]], [initial, final], rtol=1e-12)
    assert check["improved"] is True and len(check["final_per_speed"]) == 2
    assert plot.stat().st_size > 10_000
