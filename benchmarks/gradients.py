"""Gradient benchmark: one response's gradient by reverse mode, forward mode and central
finite differences, against the cost of one forward solve.

Builds a ``Study`` of one response (default: DTE RMS of ``yu2017`` at 420 rpm) in a few
parameters and compiles the forward solve, the reverse-mode gradient by gearjax's
stored-step adjoint (the default) and by diffrax's ``RecursiveCheckpointAdjoint``
(``adjoint="recursive"``), and the forward-mode Jacobian (``adjoint="forward"``,
``jax.jacfwd``), with the compile times reported apart. It times each, best of
``--repeats``, together with central finite differences (2 forward solves per
parameter), and prints the times, their ratios to one forward solve and the gradients
side by side with their relative differences.

    python benchmarks/gradients.py [--rpm 420] [--repeats 3] [--fd-step 1e-3]

On a small CPU, run it pinned to one core (``taskset -c 0 python benchmarks/gradients.py``):
XLA's runtime spreads each solver step's small kernels over threads, which slows the
reverse pass (by 1.5x on 2 cores) but not the forward solve.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import gearjax as gj
from gearjax._simulate import check_status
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
        check_status(np.array([s_up, s_down]), f"the finite difference in parameter {i}")
        grad[i] = (float(up) - float(down)) / (2 * h)
    return grad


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
    recursive = study(system, names, [args.rpm], response=args.response, adjoint="recursive")
    forward = study(system, names, [args.rpm], response=args.response, adjoint="forward")
    x = reverse.nominal()
    xj = jnp.asarray(x)
    print(f"gearjax: {args.model}, {args.response} at {args.rpm:g} rpm, {len(names)} parameters, "
          f"{reverse.run.n_keep} flexible modes, {jax.devices()[0].platform.upper()}")

    solve_exe, c_solve = compiled(reverse, xj)
    grad_exe, c_grad = compiled(jax.value_and_grad(reverse, has_aux=True), xj)
    rec_exe, c_rec = compiled(jax.value_and_grad(recursive, has_aux=True), xj)
    jac_exe, c_jac = compiled(jax.jacfwd(lambda v: with_aux(forward(v)), has_aux=True), xj)
    print(f"\ncompile [s]: forward solve {c_solve:.1f}, reverse gradient {c_grad:.1f} (stored steps), "
          f"{c_rec:.1f} (recursive checkpoints), forward-mode Jacobian {c_jac:.1f}")

    t_solve, (value, status) = best_time(lambda: solve_exe(xj), args.repeats)
    check_status(status, f"{args.rpm:g} rpm")
    t_grad, ((_, status), g_rev) = best_time(lambda: grad_exe(xj), args.repeats)
    check_status(status, "the reverse-mode gradient")
    t_rec, ((_, status), g_rec) = best_time(lambda: rec_exe(xj), args.repeats)
    check_status(status, "the reverse-mode gradient by recursive checkpoints")
    t_jac, (g_fwd, (_, status)) = best_time(lambda: jac_exe(xj), args.repeats)
    check_status(status, "the forward-mode Jacobian")
    steps = args.fd_step * np.where(x != 0, np.abs(x), 1.0)
    t_fd, g_fd = best_time(lambda: central_differences(solve_exe, x, steps), args.repeats)
    g_rev, g_rec, g_fwd = np.asarray(g_rev), np.asarray(g_rec), np.asarray(g_fwd)

    print(f"\n{'method':<34} {'time [s]':>9} {'x forward solve':>16}")
    rows = (("forward solve (value only)", t_solve),
            ("reverse mode, stored steps", t_grad),
            ("reverse mode, recursive (diffrax)", t_rec),
            ("forward mode: jacfwd", t_jac),
            (f"central differences ({2 * len(x)} solves)", t_fd))
    for label, t in rows:
        print(f"{label:<34} {t:>9.3f} {t / t_solve:>15.2f}x")
    print(f"(best of {args.repeats}; target: reverse-mode gradient <= 5x one forward solve)")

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
    rel_rec = np.max(np.abs(g_rev - g_rec) * scale) / np.max(np.abs(g_rec * scale))
    print(f"\nmax |reverse − FD| / max |FD| (scaled as above): {rel_fd:.1e}; "
          f"max |reverse − forward| / max |forward|: {rel_fwd:.1e}; "
          f"stored steps against recursive checkpoints: {rel_rec:.1e}")


if __name__ == "__main__":
    main()
