"""Scale-out benchmark: steady states per second of a parameter grid against the device count.

A grid of ``--points`` harmonic-balance steady states of ``yu2017`` (eccentricity × speed,
1000–3000 rpm) through ``gearjax.grid_sweep``, on 1, 2, 4 … devices: simulated CPU devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=N``, which share the machine's cores, so
that a 2-core machine shows its limit), and every count of a machine's real accelerators where
it has them, with the CPU rows of the same run beside them. Each row is a process of its own
(a process fixes its device count when JAX starts); it runs the grid twice, the second time on
nudged float values, which reuse the compiled code: "run" is that second call.

    python benchmarks/scale.py [--points 256] [--cpu-devices 1,2,4] [--method harmonic]
                               [--chunk N] [--gpu-points 16384]

The persistent compilation cache is off (compile times are cold) unless ``GEARJAX_CACHE`` names
a folder.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

ECC = "gear.driving.eccentricity_um"


def worker(devices: int, points: int, method: str, chunk: int | None):
    """One row: grid_sweep twice on ``devices`` devices; prints its timings as JSON."""
    import jax
    import numpy as np

    import gearjax as gj

    speeds = int(np.sqrt(points))
    designs = -(-points // speeds)
    system = gj.load_model("yu2017")
    ecc = np.linspace(0.0, 50.0, designs)
    rpm = np.linspace(1000.0, 3000.0, speeds)
    times, result = [], None
    for nudge in (1.0, 1.0 + 1e-9):
        t0 = time.perf_counter()
        result = gj.grid_sweep(system, {ECC: ecc * nudge}, rpm * nudge, devices=devices, chunk=chunk,
                               method=method, progress=False)
        times.append(time.perf_counter() - t0)
    print(json.dumps({"platform": jax.devices()[0].platform, "devices": devices,
                      "points": int(result.status.size), "chunk": result.meta["chunk"],
                      "first_s": times[0], "run_s": times[1],
                      "failed": int(np.count_nonzero(result.status))}))


def row(devices: int, points: int, method: str, chunk, platform: str) -> dict:
    env = {**os.environ, "JAX_PLATFORMS": platform}
    env.setdefault("GEARJAX_CACHE", "off")
    if platform == "cpu":
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}"
    command = [sys.executable, __file__, "--worker", str(devices), "--points", str(points),
               "--method", method] + (["--chunk", str(chunk)] if chunk else [])
    out = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{platform} × {devices}: failed\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def accelerators() -> tuple[str, int]:
    """(platform, count) of this machine's accelerators, ("", 0) without any."""
    probe = subprocess.run([sys.executable, "-c", "import jax; d = jax.devices(); "
                            "print(d[0].platform, len(d))"], capture_output=True, text=True)
    platform, count = (probe.stdout.split() or ["cpu", "0"])[:2]
    return ("", 0) if platform == "cpu" else (platform, int(count))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--points", type=int, default=256, help="steady states per CPU row")
    p.add_argument("--gpu-points", type=int, default=16384, help="steady states per accelerator row")
    p.add_argument("--cpu-devices", default="1,2,4", help="simulated CPU device counts")
    p.add_argument("--method", default="harmonic", choices=("harmonic", "time"))
    p.add_argument("--chunk", type=int, help="runs per device and batch (default: automatic)")
    p.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        return worker(args.worker, args.points, args.method, args.chunk)
    cpu = [int(n) for n in args.cpu_devices.split(",")]
    rows = [row(n, args.points, args.method, args.chunk, "cpu") for n in cpu]
    platform, count = accelerators()
    counts = sorted({1, count} | {n for n in (2, 4, 8) if n < count}) if count else []
    rows += [row(n, args.gpu_points, args.method, args.chunk, platform) for n in counts]
    print(f"yu2017 grid, {args.method} engine, eccentricity × 1000–3000 rpm; run = second call "
          "(compiled code reused)")
    print(f"| platform | devices | points | chunk | first call (compile + run) [s] | run [s] | "
          f"points/s | per minute | × one device |\n|{'---|' * 9}")
    for r in rows:
        base = next(b for b in rows if b["platform"] == r["platform"] and b["devices"] == 1)
        rate, base_rate = r["points"] / r["run_s"], base["points"] / base["run_s"]
        failed = f" ({r['failed']} failed)" if r["failed"] else ""
        print(f"| {r['platform']} | {r['devices']} | {r['points']}{failed} | {r['chunk']} | "
              f"{r['first_s']:.1f} | {r['run_s']:.2f} | {rate:.0f} | {60 * rate:.0f} | "
              f"{rate / base_rate:.2f} |")
    if not count:
        print("no accelerator on this machine: CPU rows only")


if __name__ == "__main__":
    main()
