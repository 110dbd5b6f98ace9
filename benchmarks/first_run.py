"""First and second run: the persistent compilation cache and the no-recompilation rule.

1. Each command of the README's tour (read from README.md), run twice as a fresh process
   with one new, empty cache folder (``GEARJAX_CACHE``): the first run compiles and fills the
   cache, the second loads its compiled programs from there. Wall time of each, side by side
   (target: second ≤ 3 s).
2. Ten speeds through ``gj.simulate`` one by one in one process: the first call compiles, the
   others reuse the compiled code (a speed is a float value, not a static one).

    python benchmarks/first_run.py [--only commands|speeds] [--skip NAME,…]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def tour() -> dict[str, str]:
    """The README's command-line tour, {short name: arguments after ``gearjax``}: every
    ``gearjax`` line of its code blocks but the set-up one, ``\\`` continuations joined and
    comments dropped; a repeated command is numbered (``sweep-2``). ``simulate`` writes the
    history that ``fit`` reads as its measurement (``rig.csv``)."""
    text = README.read_text(encoding="utf-8").replace("\\\n", " ")
    found: dict[str, str] = {}
    for line in text.splitlines():
        line = line.split(" #")[0].strip()
        if not line.startswith("gearjax ") or " && " in line:
            continue
        argv = line.split()[1:]
        if argv[0] == "simulate":
            argv = [("rig.csv" if w.endswith(".csv") else w) for w in argv]
        name, k = argv[0], 2
        while name in found:
            name, k = f"{argv[0]}-{k}", k + 1
        found[name] = " ".join(argv)
    return found


def _run(argv: list[str], folder: Path, env: dict) -> float:
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "gearjax", *argv], cwd=folder, env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"gearjax {' '.join(argv)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return wall


def commands(skip: set[str]):
    print("1. The README's commands, each run twice with one new compilation cache "
          "(wall time of the process)")
    print(f"{'command':<12} {'first [s]':>10} {'second [s]':>11} {'first/second':>13}  target")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        env = {**os.environ, "GEARJAX_CACHE": str(folder / "cache")}
        for name, line in tour().items():
            if name in skip:
                continue
            argv = line.split()
            first = _run(argv, folder, env)
            if "--param" in argv:  # a grid resumes from its chunks: a second run starts afresh
                output = argv[argv.index("--output") + 1]
                for path in folder.glob(output + "*"):
                    subprocess.run(["rm", "-rf", str(path)], check=True)
            second = _run(argv, folder, env)
            print(f"{name:<12} {first:>10.1f} {second:>11.1f} {first / second:>13.1f}  "
                  f"second <= 3 s: {'met' if second <= 3 else 'missed'}", flush=True)


SPEEDS_SCRIPT = """
import time, numpy as np, gearjax as gj
system = gj.load_model("yu2017")
for k, rpm in enumerate(np.linspace(400, 3000, 10)):
    t0 = time.perf_counter()
    gj.simulate(system, rpm=float(rpm))
    print(f"{k + 1:>5} {rpm:>8.1f} {time.perf_counter() - t0:>9.2f}", flush=True)
"""


def speeds():
    print("\n2. Ten speeds through gj.simulate one by one (yu2017, harmonic engine, one process, "
          "no persistent cache)")
    print(f"{'call':>5} {'rpm':>8} {'time [s]':>9}")
    env = {**os.environ, "GEARJAX_CACHE": "off"}
    subprocess.run([sys.executable, "-c", SPEEDS_SCRIPT], env=env, check=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("commands", "speeds"))
    parser.add_argument("--skip", default="", help="commands to leave out, by short name")
    args = parser.parse_args()
    print(f"gearjax first/second-run benchmark, {os.cpu_count()} CPU cores")
    if args.only in (None, "commands"):
        commands(set(filter(None, args.skip.split(","))))
    if args.only in (None, "speeds"):
        speeds()


if __name__ == "__main__":
    main()
