"""Regenerate the figure gallery: every figure gearjax draws, from the command line on the
built-in cases with small, fast settings, into docs/gallery/NAME.png, and docs/gallery.md
showing each with the command that made it.

    python3 docs/gallery.py              # every figure, then docs/gallery.md
    python3 docs/gallery.py sweep grid-1d   # only these figures (docs/gallery.md in full)

A figure is one line of ``ENTRIES``: (name, title, the gearjax arguments). ``{png}`` in the
arguments is the figure's file, ``{scratch}`` a temporary folder for other outputs (a grid's
``.npz``), shown in docs/gallery.md without its folder.
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
import textwrap
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
FOLDER = HERE / "gallery"
PAGE = HERE / "gallery.md"

ENTRIES: list[tuple[str, str, list[str]]] = [
    ("campbell", "Campbell diagram with and without the mesh",
     ["campbell", "kahraman1992", "--rpm", "0:20000:11", "--modes", "8", "--no-mesh", "--plot", "{png}"]),
    ("simulate", "One steady-state run: histories, zoomed mesh periods, the DTE spectrum",
     ["simulate", "yu2017", "--rpm", "600", "--set", "pair.profile_error_um=6", "--output",
      "{scratch}/rig.csv", "--plot", "{png}"]),
    ("sweep", "A sweep over speed with both couplings: DTE, gear centres and Γ in %",
     ["sweep", "yu2017", "--rpm", "300:900:4", "--coupling", "both", "--plot", "{png}"]),
    ("grid-1d", "A parameter grid over speed: one line per parameter value",
     ["sweep", "yu2017", "--rpm", "300:900:4", "--param", "pair.profile_error_um=0:20:3",
      "--output", "{scratch}/grid-1d.npz", "--plot", "{png}"]),
    ("grid-2d", "A grid of two parameters at one speed: a map",
     ["sweep", "yu2017", "--rpm", "600:600:1", "--param", "pair.profile_error_um=0:20:3",
      "--param", "gear.driving.eccentricity_um=0:100:3", "--output", "{scratch}/grid-2d.npz",
      "--plot", "{png}"]),
    ("stability", "Parametric stability: the largest Floquet multiplier over speed",
     ["stability", "yu2017", "--rpm", "300:3000:10", "--plot", "{png}"]),
    ("stability-map", "Parametric stability over speed and a parameter: a map with the |μ| = 1 contour",
     ["stability", "yu2017", "--rpm", "300:3000:10", "--param", "damping.ratio=0.002:0.03:4",
      "--plot", "{png}"]),
    ("response-curve", "A response curve of a mesh with backlash: the teeth part near resonance",
     ["response-curve", "yu2017", "--rpm", "730:800", "--harmonics", "16", "--step", "0.05",
      "--set", "pair.backlash_um=20", "--set", "pair.profile_error_um=3", "--set",
      "gear.driving.eccentricity_um=0", "--set", "system.torque_nm=20", "--set", "damping.ratio=0.005",
      "--set", "damping.mesh_ratio=0.01", "--plot", "{png}"]),
    ("ste", "Static transmission error and mesh stiffness over one mesh cycle, with their harmonics",
     ["ste", "yu2017", "--plot", "{png}"]),
    ("frf", "Frequency response at the mesh: DTE per unit transmission error, natural frequencies marked",
     ["frf", "yu2017", "--plot", "{png}"]),
    ("unbalance", "The 1× unbalance response of each gear over speed",
     ["unbalance", "yu2017", "--rpm", "500:20000:40", "--plot", "{png}"]),
    ("mode-shapes", "Mode shapes along each shaft: lateral, axial and torsional modal displacement",
     ["modal", "yu2017", "--modes", "6", "--shapes", "{png}"]),
    ("optimise", "A design optimisation: the objective per step, the response before and after",
     ["optimise", "yu2017", "--rpm", "400:500:2", "--params", "pair.helix_angle_deg", "--bounds",
      "pair.helix_angle_deg=15:30", "--steps", "8", "--plot", "{png}"]),
    ("fit", "An identification: the profile error fitted to the DTE of the run above (made with 6 µm)",
     ["fit", "yu2017", "--data", "{scratch}/rig.csv", "--rpm", "600", "--params", "pair.profile_error_um",
      "--starts", "1", "--steps", "20", "--plot", "{png}"]),
    # ---- more figures: one line each, (name, title, [gearjax arguments with --plot {png}]) ----
]


def shown(argv: list[str]) -> str:
    """The command as docs/gallery.md prints it: the figure in docs/gallery/, scratch files in
    the current folder."""
    words = [w.replace("{png}", "docs/gallery/NAME.png").replace("{scratch}/", "") for w in argv]
    return "gearjax " + " ".join(words)


def page(entries) -> str:
    """docs/gallery.md: how to regenerate it, then each figure under its title and command."""
    lines = [
        "# Figure gallery", "",
        fill("Every figure gearjax draws, each made by the command under it on a built-in case with "
             "small settings (few speeds, few parameter values), so that the whole gallery is made "
             "in minutes on a CPU. The options of each command are in [cli.md](cli.md); a grid's "
             "`.npz` goes to a temporary folder."), "",
        "**Regenerate** every figure and this page with one command, from the repository root:", "",
        "```", "python3 docs/gallery.py", "```", "",
        fill("or only some figures with `python3 docs/gallery.py NAME ...` (the page is rewritten in "
             "full). A new figure is one more line of `ENTRIES` in `docs/gallery.py`: its name, "
             "title and gearjax arguments, `{png}` where its `--plot` (or `--shapes`) file goes; entries run "
             "in order, so that a later one may read an earlier one's `{scratch}` output."), ""]
    for name, title, argv in entries:
        lines += [f"## {title}", "", "```", shown(argv).replace("NAME", name), "```", "",
                  f"![{title}](gallery/{name}.png)", ""]
    return "\n".join(lines)


def fill(text: str) -> str:
    return textwrap.fill(text, width=100, break_on_hyphens=False, break_long_words=False)


def make(name: str, argv: list[str], scratch: Path) -> float:
    """Run the gearjax command of one entry in this process; its run time [s]."""
    from gearjax._cli import main

    png = FOLDER / f"{name}.png"
    args = [w.replace("{png}", str(png)).replace("{scratch}", str(scratch)) for w in argv]
    start = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):  # the tables: the figure is what is kept
        status = main(args)
    if status != 0 or not png.is_file():
        raise SystemExit(f"gallery: {name}: `{shown(argv)}` exited with status {status}")
    shrink(png)
    return time.perf_counter() - start


def shrink(png: Path) -> None:
    """Store a figure as a 256-colour palette image: a third of the size, the same to the eye
    (a figure has few colours), so that the gallery stays small in the repository."""
    from PIL import Image  # matplotlib's own dependency

    with Image.open(png) as image:
        palette = image.convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE)
    palette.save(png, optimize=True)


def run(names: list[str]) -> None:
    known = [name for name, _, _ in ENTRIES]
    unknown = [name for name in names if name not in known]
    if unknown:
        raise SystemExit(f"gallery: no figure named {', '.join(unknown)}; known: {', '.join(known)}")
    FOLDER.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as scratch:
        for name, _, argv in ENTRIES:
            if not names or name in names:
                seconds = make(name, argv, Path(scratch))
                print(f"gallery: {name}.png in {seconds:.0f} s", file=sys.stderr)
    PAGE.write_text(page(ENTRIES), encoding="utf-8")
    print(f"gallery: wrote {PAGE}", file=sys.stderr)


if __name__ == "__main__":
    run(sys.argv[1:])
