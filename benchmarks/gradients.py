"""Gradient benchmark: one response's gradient by reverse mode, forward mode and central
finite differences, against the cost of one forward solve.

Builds a ``Study`` of one response (default: DTE RMS of ``yu2017`` at 420 rpm) in a few
parameters, compiles the forward solve, the reverse-mode gradient (diffrax's
``RecursiveCheckpointAdjoint``) and the forward-mode Jacobian (``adjoint="forward"``,
``jax.jacfwd``) with the compile times reported apart, then times each, best of
``--repeats``, together with central finite differences (2 forward solves per
parameter), and prints the times, their ratios to one forward solve and the three
gradients side by side with their relative differences.

A last row measures the solver's own floor: the same diffrax solve (solver, tolerances,
checkpoints, save times, number of states) of a linear time-invariant right-hand side
built from the design's modal frequencies and damping, whose vector field costs almost
nothing, so its gradient-to-solve ratio is what reverse mode through diffrax costs by itself.

    python benchmarks/gradients.py [--rpm 420] [--repeats 3] [--fd-step 1e-3]

On a small CPU, run it pinned to one core (``taskset -c 0 python benchmarks/gradients.py``):
XLA's runtime spreads each solver step's small kernels over threads, which slows the
reverse pass (8x instead of 5.2x on 2 cores) but not the forward solve.
"""

from __future__ import annotations

import argparse
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import gearjax as gj
from gearjax._dynamics import reduce
from gearjax._simulate import _SOLVERS, _adjoint, _time_grid, check_status
from gearjax._study import RESPONSES, study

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


def compiled(fn, x):
    """``fn`` compiled for ``x``, and the compile time [s]."""
    t0 = time.perf_counter()
    exe = jax.jit(fn).lower(x).compile()
    return exe, time.perf_counter() - t0


def with_aux(out):
    """(value, (value, status)): the value to differentiate and both as auxiliary output."""
    return out[0], out


def best_time(fn, repeats):
    """(best wall time [s] over ``repeats`` calls, the last result)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times), out


def central_differences(value, x, steps):
    """∂value/∂x_i by (f(x + h_i e_i) − f(x − h_i e_i)) / 2h_i, checking every solve."""
    grad = np.zeros(len(x))
    for i, h in enumerate(steps):
        e = np.zeros(len(x))
        e[i] = h
        (up, s_up), (down, s_down) = value(jnp.asarray(x + e)), value(jnp.asarray(x - e))
        check_status(np.array([s_up, s_down]), 0, f"the finite difference in parameter {i}")
        grad[i] = (float(up) - float(down)) / (2 * h)
    return grad


def solver_floor(subject, repeats):
    """(forward time, reverse-gradient time, steps) of the same diffrax solve as ``subject``'s
    first speed, with the right-hand side replaced by M η̈ + C η̇ + K η = b sin(ωm t) in the
    design's retained modes (ωm its mesh frequency): the cost of the machinery alone."""
    settings, run = subject.settings, subject.run
    system = eqx.tree_at(lambda q: q.speed, subject.system, jnp.asarray(subject.rpm[0] * np.pi / 30))
    reduced = reduce(system, run.n_rigid, run.n_keep)
    _, ts = _time_grid(system, reduced, settings, run)
    mesh = float(system.pairs[0].teeth[0]) * float(system.speed)  # rad/s
    force = reduced.mesh_modal[0] * reduced.mean_kg[0] * 1e-6

    def response(p):
        omega, damping, b = p
        n = omega.shape[0]

        def field(t, y, args):
            return jnp.concatenate([omega * y[n:], -omega * y[:n] - damping @ y[n:] + b * jnp.sin(mesh * t)])

        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field), _SOLVERS[settings.solver](), 0.0, ts[-1], None, jnp.zeros(2 * n),
            saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.PIDController(rtol=settings.rtol, atol=settings.atol),
            max_steps=run.max_steps, throw=False, adjoint=_adjoint(settings.adjoint, run.max_steps))
        return jnp.sqrt(jnp.mean(sol.ys[:, :n] ** 2)), sol.stats["num_steps"]

    p = (reduced.frequencies, reduced.damping, force)
    solve_exe = jax.jit(response).lower(p).compile()
    grad_exe = jax.jit(jax.value_and_grad(response, has_aux=True)).lower(p).compile()
    t_solve, (_, steps) = best_time(lambda: solve_exe(p), repeats)
    t_grad, _ = best_time(lambda: grad_exe(p), repeats)
    return t_solve, t_grad, int(steps)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="yu2017")
    parser.add_argument("--rpm", type=float, default=420.0)
    parser.add_argument("--response", default="dte_rms", choices=list(RESPONSES))
    parser.add_argument("--params", default=",".join(NAMES), help="comma-separated parameter names")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--fd-step", type=float, default=1e-3,
                        help="central-difference step relative to each value (absolute in the "
                             "name's unit where the value is 0)")
    args = parser.parse_args()
    names = [n.strip() for n in args.params.split(",") if n.strip()]
    system = gj.load_model(args.model)
    reverse = study(system, names, [args.rpm], response=args.response)
    forward = study(system, names, [args.rpm], response=args.response, adjoint="forward")
    x = reverse.nominal()
    xj = jnp.asarray(x)
    print(f"gearjax: {args.model}, {args.response} at {args.rpm:g} rpm, {len(names)} parameters, "
          f"{reverse.run.n_keep} flexible modes, {jax.devices()[0].platform.upper()}")

    solve_exe, c_solve = compiled(reverse, xj)
    grad_exe, c_grad = compiled(jax.value_and_grad(reverse, has_aux=True), xj)
    jac_exe, c_jac = compiled(jax.jacfwd(lambda v: with_aux(forward(v)), has_aux=True), xj)
    print(f"\ncompile [s]: forward solve {c_solve:.1f}, reverse gradient {c_grad:.1f}, "
          f"forward-mode Jacobian {c_jac:.1f}")

    t_solve, (value, status) = best_time(lambda: solve_exe(xj), args.repeats)
    check_status(status, 0, f"{args.rpm:g} rpm")
    t_grad, ((_, status), g_rev) = best_time(lambda: grad_exe(xj), args.repeats)
    check_status(status, 0, "the reverse-mode gradient")
    t_jac, (g_fwd, (_, status)) = best_time(lambda: jac_exe(xj), args.repeats)
    check_status(status, 0, "the forward-mode Jacobian")
    steps = args.fd_step * np.where(x != 0, np.abs(x), 1.0)
    t_fd, g_fd = best_time(lambda: central_differences(solve_exe, x, steps), args.repeats)
    g_rev, g_fwd = np.asarray(g_rev), np.asarray(g_fwd)

    print(f"\n{'method':<34} {'time [s]':>9} {'x forward solve':>16}")
    rows = (("forward solve (value only)", t_solve),
            ("reverse mode: value_and_grad", t_grad),
            ("forward mode: jacfwd", t_jac),
            (f"central differences ({2 * len(x)} solves)", t_fd))
    for label, t in rows:
        print(f"{label:<34} {t:>9.3f} {t / t_solve:>15.2f}x")
    print(f"(best of {args.repeats}; target: reverse-mode gradient <= 5x one forward solve)")
    f_solve, f_grad, f_steps = solver_floor(reverse, args.repeats)
    print(f"solver floor, a linear right-hand side ({f_steps} steps): solve {f_solve:.3f} s, reverse "
          f"gradient {f_grad:.3f} s = {f_grad / f_solve:.2f}x its own solve")

    # Sensitivities per step of each parameter's own size compare across units.
    scale = np.where(x != 0, np.abs(x), 1.0)
    norm = np.max(np.abs(g_fd * scale))
    print(f"\nresponse {float(value):.6e}; d(response) per 1x each |value| (per 1 unit where 0), "
          f"relative differences of the gradients")
    print(f"{'parameter':<36} {'value':>11} {'reverse':>12} {'forward':>12} {'central FD':>12} "
          f"{'rev/FD-1':>9} {'rev/fwd-1':>9}")
    for i, name in enumerate(names):
        print(f"{name:<36} {x[i]:>11.4g} {g_rev[i] * scale[i]:>12.4e} {g_fwd[i] * scale[i]:>12.4e} "
              f"{g_fd[i] * scale[i]:>12.4e} {g_rev[i] / g_fd[i] - 1:>9.1e} {g_rev[i] / g_fwd[i] - 1:>9.1e}")
    rel_fd = np.max(np.abs(g_rev - g_fd) * scale) / norm
    rel_fwd = np.max(np.abs(g_rev - g_fwd) * scale) / np.max(np.abs(g_fwd * scale))
    print(f"\nmax |reverse − FD| / max |FD| (scaled as above): {rel_fd:.1e}; "
          f"max |reverse − forward| / max |forward|: {rel_fwd:.1e}")


if __name__ == "__main__":
    main()
