"""Fig. 8 sweep benchmark: gearjax's vmapped sweep against scipy's solve_ivp (RK45).

Runs the Γ sweep of the paper's Fig. 8 (``yu2017``, both coupling models) over
SPEEDS speeds, timing compilation separately from the run, then integrates the
same right-hand side (the same jitted ``acceleration``, the same scaled state,
tolerances, time window and outputs) with scipy's RK45 on a subset of the
speeds, and prints per-speed times, the speed-up and the outputs side by side.

    python benchmarks/sweep.py [--speeds 50] [--scipy-speeds 3]
"""

from __future__ import annotations

import argparse
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

import gearjax as gj
from gearjax._dynamics import acceleration, reduce
from gearjax._simulate import Settings, _outputs, _time_grid, plan
from gearjax._sweep import _batched_jit, statistics, sweep


def scipy_run(system, settings, run):
    """The same steady-state run with scipy's RK45 on the same jitted right-hand side."""
    reduced = reduce(system, run.n_rigid, run.n_keep)
    omega = reduced.frequencies
    n = omega.shape[0]
    start, ts = _time_grid(system, reduced, settings, run)

    @jax.jit
    def field(t, y):
        eta, deta = y[:n] / omega, y[n:]
        return jnp.concatenate([omega * deta, acceleration(reduced, t, eta, deta, settings.coupling)])

    field(0.0, jnp.zeros(2 * n)).block_until_ready()
    t0 = time.perf_counter()
    sol = solve_ivp(lambda t, y: np.asarray(field(t, y)), (0.0, float(ts[-1])), np.zeros(2 * n),
                    method="RK45", t_eval=np.asarray(ts), rtol=settings.rtol, atol=settings.atol)
    elapsed = time.perf_counter() - t0
    ys = jnp.asarray(sol.y.T)
    out = _outputs(reduced, ts, ys[:, :n] / omega, ys[:, n:])
    out.update(status=jnp.asarray(0 if sol.success else 1), steps=jnp.asarray(len(sol.t)))
    return elapsed, {k: np.asarray(v) for k, v in statistics(out).items()}, sol.nfev


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", type=int, default=50)
    parser.add_argument("--scipy-speeds", type=int, default=3)
    parser.add_argument("--rpm", default="200:3000", help="START:STOP [rpm]")
    parser.add_argument("--chunk", type=int, default=25)
    args = parser.parse_args()
    lo, hi = (float(x) for x in args.rpm.split(":"))
    rpm = np.linspace(lo, hi, args.speeds)
    system = gj.load_model("yu2017")
    print(f"gearjax {gj.__name__}: yu2017, {args.speeds} speeds {lo:g}–{hi:g} rpm, both couplings, "
          f"{jax.devices()[0].platform.upper()} ({jax.device_count()} device)")

    # Compile once per coupling on one chunk's shape, timed apart from the run.
    compile_s = 0.0
    for coupling in ("full", "simplified"):
        settings = Settings(coupling=coupling)
        run = plan(system, settings, rpm * np.pi / 30)
        speeds = jnp.asarray(rpm[: args.chunk] * np.pi / 30)
        t0 = time.perf_counter()
        _batched_jit.lower(system, speeds, settings, run).compile()
        compile_s += time.perf_counter() - t0
        # Populate jit's own cache too (the lowering above measured the compile).
        jax.block_until_ready(_batched_jit(system, speeds[:1].repeat(args.chunk), settings, run))
    t0 = time.perf_counter()
    result = sweep(system, rpm, coupling="both", chunk=args.chunk, progress=False)
    sweep_s = time.perf_counter() - t0
    per_speed = sweep_s / (2 * len(rpm))
    print(f"\ncompile (both couplings): {compile_s:8.2f} s")
    print(f"sweep run ({2 * len(rpm)} runs):   {sweep_s:8.2f} s  -> {per_speed * 1e3:.1f} ms per speed "
          f"and coupling; total with compile {compile_s + sweep_s:.1f} s")

    picks = np.unique(np.linspace(0, len(rpm) - 1, args.scipy_speeds).round().astype(int))
    print(f"\n{'rpm':>8} {'coupling':>10} {'scipy RK45 [s]':>15} {'rhs evals':>10} "
          f"{'gearjax [s]':>12} {'speed-up':>9} {'DTE RMS scipy [µm]':>19} {'gearjax [µm]':>13} "
          f"{'OLOA1 rel. diff':>15}")
    ratios, scipy_times = [], []
    for i in picks:
        for coupling, stats in (("full", result.stats), ("simplified", result.simplified)):
            settings = Settings(coupling=coupling)
            run = plan(system, settings, rpm * np.pi / 30)
            one = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(rpm[i] * np.pi / 30))
            elapsed, ref, nfev = scipy_run(one, settings, run)
            ratios.append(elapsed / per_speed)
            scipy_times.append(elapsed)
            rel = abs(ref["oloa_rms_m"][0] / stats["oloa_rms_m"][i, 0] - 1)
            print(f"{rpm[i]:>8.0f} {coupling:>10} {elapsed:>15.2f} {nfev:>10d} {per_speed:>12.3f} "
                  f"{elapsed / per_speed:>8.0f}x {ref['dte_rms_m'] * 1e6:>19.5f} "
                  f"{stats['dte_rms_m'][i] * 1e6:>13.5f} {rel:>15.1e}")
    # gearjax's per-speed time is the sweep's average (the batch runs in lockstep), so the
    # like-for-like ratio divides scipy's average over the sampled speeds by it.
    print(f"\nspeed-up per speed point: mean scipy time over the sampled speeds / gearjax mean "
          f"= {np.mean(scipy_times) / per_speed:.0f}x (target >= 50x); per sampled speed "
          f"{np.min(ratios):.0f}x to {np.max(ratios):.0f}x")
    print(f"whole {2 * len(rpm)}-run sweep including compile: {compile_s + sweep_s:.1f} s (target < 60 s)")


if __name__ == "__main__":
    main()
