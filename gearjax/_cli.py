"""The ``gearjax`` command line: modal, campbell, simulate, sweep, stability, response-curve,
sensitivity, optimise, fit, geometry, parameters, case, cache.

Every argument is checked before a model is loaded or anything is compiled, output
destinations (``--output``, ``--plot``) included: each is tried with a probe file in its
folder. A bad argument, an unreadable or invalid input file or model (``ModelError``)
prints one line ``gearjax: error: ...`` on stderr and exits with status 2; nothing
raises a traceback. ``--json`` prints exactly one JSON object on stdout, with ``null``
for a non-finite number. Exit statuses:

- 0: done;
- 2: invalid arguments, model, override or input file;
- 3: a failed steady-state solve (time integration or harmonic balance);
- 4: the results were computed but an output could not be written: an output file
  (written atomically, so never half-written; its content then goes to a rescue file in
  the temporary folder, named on stderr), a chunk of a ``--param`` grid (the finished
  ones stay, and a rerun resumes) or stdout itself (e.g. a full disk).

Stdout is collected while a command runs and written at the end, so that a failure to
write it is caught here like any other.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import re
import sys
from pathlib import Path

from ._files import OutputError, check_writable, write_or_rescue
from ._progress import status
from ._validation import IntegrationError, ModelError

MAX_SPEEDS = 10_000
DEFAULT_MODES = 20
MIN_STEP = 1e-6
"""The smallest first arclength step of ``response-curve --step``: the continuation's own
smallest step (``_continuation.trace``'s ``min_step``), below which it gives up."""
TABLE_ROWS = 40
"""The most points ``response-curve`` lists in its text table (every k-th: the JSON and the
CSV hold them all)."""
PLOT_SUFFIXES = (".png", ".pdf", ".svg")
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


class _UsageError(Exception):
    def __init__(self, prog: str, message: str):
        super().__init__(message)
        self.prog = prog


class _Exit(Exception):
    """``--help`` or ``--version`` is done: ``main`` returns ``status``."""

    def __init__(self, status: int):
        super().__init__(status)
        self.status = status


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so ``main`` returns the status itself, and
    reads a negative number in scientific notation as a value (``--torque -1e3``), not as an
    unknown option: argparse's own pattern knows only ``-12`` and ``-1.5``."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message):
        raise _UsageError(self.prog, message)

    def exit(self, status=0, message=None):
        if message:
            sys.stderr.write(message)
        raise _Exit(status)


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("gearjax")
    except metadata.PackageNotFoundError:  # run from a source tree
        from . import __version__

        return __version__


def _number(text: str, valid: str = "") -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number{valid}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number{valid}")
    return value


def _non_negative(text: str, unit: str) -> float:
    value = _number(text, f"; valid range: >= 0 {unit}")
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is out of range; valid range: >= 0 {unit}")
    return value


def _speed(text: str) -> float:
    return _non_negative(text, "rpm")


def _integer(text: str, least: int = 1) -> int:
    """An integer >= ``least`` (modes, periods, chunks, steps; ``--max-points``: 2, a curve's
    two ends)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not an integer; valid range: integer >= {least}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"{value} is out of range; valid range: integer >= {least}")
    return value


def _modes(text: str) -> int:
    return _integer(text)


def _speed_range(text: str, unit: str = "rpm", what: str = "speeds") -> tuple[float, float, int]:
    valid = (f"valid: START:STOP:COUNT with 0 <= START <= STOP [{unit}] and COUNT an integer in "
             f"[1, {MAX_SPEEDS}]")
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} is not START:STOP:COUNT; {valid}")
    try:
        start, stop = float(parts[0]), float(parts[1])
        count = int(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not three numbers; {valid}") from None
    if not (math.isfinite(start) and math.isfinite(stop)) or start < 0 or stop < start:
        raise argparse.ArgumentTypeError(f"{text} is out of range (START = {parts[0]}, STOP = "
                                         f"{parts[1]}); {valid}")
    if not 1 <= count <= MAX_SPEEDS:
        raise argparse.ArgumentTypeError(f"{text} is out of range (COUNT = {count}); {valid}")
    if count > 1 and stop == start:
        raise argparse.ArgumentTypeError(f"{text}: COUNT = {count} {what} need STOP > START; {valid}")
    return start, stop, count


def _frequency_range(text: str) -> tuple[float, float, int]:
    """``frf --hz START:STOP:COUNT``: frequencies [Hz] >= 0 by ``_speed_range``'s rules."""
    return _speed_range(text, "Hz", "frequencies")


def _eccentricity(text: str) -> float:
    """``unbalance --eccentricity``: a gear's eccentricity [m], as a disk's valid range."""
    from ._frf import MAX_ECCENTRICITY_M

    valid = f"; valid range: 0 to {MAX_ECCENTRICITY_M:g} m"
    value = _number(text, valid)
    if not 0 <= value <= MAX_ECCENTRICITY_M:
        raise argparse.ArgumentTypeError(f"{text} is out of range{valid}")
    return value


def _speed_span(text: str) -> tuple[float, float]:
    """``START:STOP`` [rpm] of ``response-curve --rpm``: two speeds > 0 (the harmonic balance
    needs a mesh frequency), START != STOP, either order (the curve is traced from START)."""
    valid = "valid: START:STOP with START > 0 and STOP > 0 [rpm] and START != STOP"
    parts = text.split(":")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"{text!r} is not START:STOP; {valid}")
    try:
        start, stop = float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not two numbers; {valid}") from None
    if not (math.isfinite(start) and math.isfinite(stop)) or start <= 0 or stop <= 0:
        raise argparse.ArgumentTypeError(f"{text} is out of range (START = {parts[0]}, STOP = "
                                         f"{parts[1]}); {valid}")
    if start == stop:
        raise argparse.ArgumentTypeError(f"{text}: START = STOP = {start:g} rpm is no range of "
                                         f"speeds; {valid}")
    return start, stop


def _arclength_step(text: str) -> float:
    """``response-curve --step``: the first arclength step, in the curve's scaled variables
    (the speed range being 1), from the continuation's smallest step to the whole range."""
    valid = f"; valid range: {MIN_STEP:g} to 1 (the speed range being 1)"
    value = _number(text, valid)
    if not MIN_STEP <= value <= 1:
        raise argparse.ArgumentTypeError(f"{text} is out of range{valid}")
    return value


def _max_points(text: str) -> int:
    return _integer(text, 2)


def _assignment(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(
            f"{text!r} is not NAME=VALUE (`gearjax parameters MODEL` lists the names)")
    return name.strip(), _number(value.strip(), f" (in {text!r}; VALUE must be a number)")


def _plot_path(text: str) -> Path:
    if Path(text).suffix.lower() not in PLOT_SUFFIXES:
        raise argparse.ArgumentTypeError(
            f"{text!r} has an unknown image type; valid suffixes: {', '.join(PLOT_SUFFIXES)}")
    return _output_path(text)


def _positive_range(text: str) -> tuple[float, float, int]:
    start, stop, count = _speed_range(text)
    if start <= 0:
        raise argparse.ArgumentTypeError(f"{text}: START = {start:g} rpm is out of range; the time "
                                         "integration needs speeds > 0 rpm")
    return start, stop, count


def _tolerance(text: str) -> float:
    value = _number(text, "; valid range: 0 < TOL < 1")
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"{text} is out of range; valid range: 0 < TOL < 1")
    return value


def _positive(unit: str = ""):
    """An argparse type for a finite number > 0 (in ``unit``)."""
    valid = f"; valid range: > 0{' ' + unit if unit else ''}"

    def parse(text: str) -> float:
        value = _number(text, valid)
        if value <= 0:
            raise argparse.ArgumentTypeError(f"{text} is out of range{valid}")
        return value

    return parse


_positive_speed, _positive_hz, _positive_number = _positive("rpm"), _positive("Hz"), _positive()


def _speed_band(text: str) -> list[float]:
    """One speed R or a band START:STOP:COUNT [rpm], all > 0."""
    if ":" not in text:
        return [_positive_speed(text)]
    start, stop, count = _positive_range(text)
    return [start + (stop - start) * i / max(count - 1, 1) for i in range(count)]


def _name_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of parameter names "
                                         "(`gearjax parameters MODEL` lists them)")
    return names


def _bounds(text: str) -> tuple[str, tuple[float, float]]:
    from ._bounds import parse_bounds

    try:
        return parse_bounds(text)
    except ModelError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _output_path(text: str) -> Path:
    """An output file that can be written (tried now, before any computation)."""
    try:
        check_writable(text)
    except ModelError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return Path(text)


def _harmonics(text: str) -> int:
    from ._simulate import MAX_HARMONICS

    valid = f"valid range: integer 1 to {MAX_HARMONICS}"
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer; {valid}") from None
    if not 1 <= value <= MAX_HARMONICS:
        raise argparse.ArgumentTypeError(f"{value} is out of range; {valid}")
    return value


def _harmonics_option(p) -> None:
    p.add_argument("--harmonics", type=_harmonics, metavar="N",
                   help="harmonic balance: the mesh harmonics retained (default: enough to "
                        "cover the retained modes)")


def _cutoff_option(p, also: str = "") -> None:
    """``--cutoff-hz``, its default twice the highest mesh frequency (``also``: and more)."""
    p.add_argument("--cutoff-hz", type=_positive_hz, metavar="HZ",
                   help="keep the flexible modes below HZ, plus residual-flexibility vectors "
                        f"(default: twice the highest mesh frequency{also}, at least 2000 Hz)")


def _dynamics_options(p, couplings) -> None:
    from ._simulate import METHODS, Settings

    p.add_argument("--torque", type=_number, metavar="NM",
                   help="input torque T1 [N m] (default: the model's)")
    p.add_argument("--method", choices=sorted(METHODS), default=Settings().method,
                   help="how the steady state is found: harmonic (harmonic balance: the periodic "
                        "response directly, any gear train) or time (integrate until the transient "
                        f"has decayed: the reference); default {Settings().method}")
    _harmonics_option(p)
    p.add_argument("--coupling", choices=couplings, default="full",
                   help="eccentricity forces: full (Eq. 28, default) or simplified (Eq. 30)"
                        + ("; both runs the two and reports gamma (Eq. 31)" if "both" in couplings else ""))
    p.add_argument("--periods", type=_modes, default=1,
                   help="hunting periods analysed after the transient (default 1)")
    _cutoff_option(p)


def _response_options(p, flag: str = "--response") -> None:
    from ._study import REDUCTIONS, RESPONSES

    p.add_argument(flag, choices=list(RESPONSES), default="dte_rms",
                   help="per-speed response (default dte_rms: DTE RMS [m]; LOA/OLOA of the driving "
                        "gear; gamma_* by Eq. 31)")
    p.add_argument("--reduce", choices=REDUCTIONS, default="mean",
                   help="over the speeds: mean (default), max or rms")


def _design_options(p, what: str, bounds: bool = False) -> None:
    """--params (and --bounds), the dynamics options and --rtol of sensitivity, optimise, fit."""
    p.add_argument("--params", type=_name_list, required=True, metavar="A,B,...",
                   help=f"{what}, as for --set (`gearjax parameters MODEL`)")
    if bounds:
        p.add_argument("--bounds", type=_bounds, action="append", default=[], metavar="NAME=LO:HI",
                       help="bounds of a parameter in the unit of its name, either side may be empty "
                            "(repeatable; default: >= 0 for sizes, signed angles, 0:1 damping ratios)")
    _dynamics_options(p, ("full", "simplified"))
    p.add_argument("--rtol", type=_tolerance, default=1e-5, metavar="TOL",
                   help="relative tolerance of the integration (default 1e-5; the absolute one is "
                        "1e-6 of it); tighter for comparisons with finite differences")


def _parser() -> _Parser:
    parser = _Parser(prog="gearjax", description="Finite-element dynamics of spur/helical geared "
                     "rotor systems (Yu, Mechefske & Timusk 2017). Units in the output are named.")
    parser.add_argument("--version", action="version", version=f"gearjax {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def model_command(name, help_text):
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("model", metavar="CASE|FILE", help="a built-in case name (gearjax case list) "
                       "or a .toml model file")
        p.add_argument("--set", dest="overrides", metavar="NAME=VALUE", type=_assignment,
                       action="append", default=[],
                       help="override a parameter, in the unit of its name (repeatable; "
                            "gearjax parameters MODEL lists the names)")
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        return p

    p = model_command("modal", "natural frequencies and mode labels at one speed")
    p.add_argument("--rpm", type=_speed, help="input-shaft speed [rpm] (default: the model's)")
    p.add_argument("--modes", type=_modes, help=f"flexible modes to list (default {DEFAULT_MODES}; "
                   "more than the model has is an error)")
    p.add_argument("--output", type=_output_path, metavar="FILE.csv",
                   help="write the modes as CSV: mode, frequency_hz, label, whirl (and with "
                        "--damped damping_ratio, log_decrement, stable)")
    p.add_argument("--damped", action="store_true",
                   help="solve the damped gyroscopic system with the model's damping (Rayleigh or "
                        "mesh dampers, and the bearings): damped frequencies, damping ratios and "
                        "logarithmic decrements, a mode with negative damping flagged unstable")
    p.add_argument("--shapes", type=_plot_path, metavar="FILE.png",
                   help="plot the mode shapes along the shafts, one panel per mode (the first "
                        "six listed)")

    p = model_command("campbell", "Campbell diagram: natural frequencies over input-shaft speed")
    p.add_argument("--rpm", type=_speed_range, required=True, metavar="START:STOP:COUNT",
                   help="input-shaft speeds [rpm], COUNT of them evenly spaced")
    p.add_argument("--modes", type=_modes, help=f"flexible modes (default {DEFAULT_MODES}; more than "
                   "the model has is an error)")
    p.add_argument("--plot", type=_plot_path, metavar="FILE.png", help="write the diagram to FILE")
    p.add_argument("--output", type=_output_path, metavar="FILE.csv",
                   help="write the diagram's data as CSV: rpm, then mode_<k>_hz per mode")
    p.add_argument("--criticals", type=_output_path, metavar="FILE.csv",
                   help="write the critical speeds (the branches' crossings with every 1x shaft "
                        "and 1x, 2x mesh line) as CSV: excitation, branch, label, whirl, rpm, "
                        "frequency_hz")
    p.add_argument("--no-mesh", action="store_true",
                   help="also compute the system without mesh coupling (kg = k0 = 0) and show "
                        "it side by side")

    p = model_command("simulate", "one steady-state time history (DTE, mesh force, gear centres)")
    p.add_argument("--rpm", type=_positive_speed, help="input-shaft speed [rpm] (default: the model's)")
    _dynamics_options(p, ("full", "simplified"))
    p.add_argument("--output", type=_output_path, metavar="FILE.csv",
                   help="write the time histories as CSV (units in the header)")
    p.add_argument("--plot", type=_plot_path, metavar="FILE.png", help="plot the histories")

    p = model_command("sweep", "steady-state RMS and peak-to-peak over a range of speeds")
    p.add_argument("--rpm", type=_positive_range, required=True, metavar="START:STOP:COUNT",
                   help="input-shaft speeds [rpm] > 0, COUNT of them evenly spaced")
    _dynamics_options(p, ("full", "simplified", "both"))
    p.add_argument("--direction", choices=("up", "down"),
                   help="with --method time: run the speeds one after another in increasing (up) "
                        "or decreasing (down) order, each from the state the last ended in, so "
                        "that a mesh with backlash stays on one branch and jumps at its folds "
                        "(default: every speed from rest)")
    p.add_argument("--param", dest="params", type=_grid_param, action="append", default=[],
                   metavar="NAME=START:STOP:COUNT",
                   help="sweep a parameter too, COUNT values evenly spaced in the unit of its name "
                        "(repeatable: a cartesian grid; needs --output FILE.npz|.nc|.zarr, resumable)")
    p.add_argument("--chunk", type=_modes,
                   help="speeds (with --param: design-speed runs on each device) per compiled batch "
                        "(default 16; with --param: 16 on a CPU, from the memory of a GPU)")
    p.add_argument("--devices", type=_modes, metavar="N",
                   help="with --param: shard the grid over N of this process's devices, one chunk "
                        "on each (default: all; docs/scale.md)")
    p.add_argument("--distributed", action="store_true",
                   help="with --param: join a distributed run (jax.distributed: Slurm, Open MPI, or "
                        "JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES, JAX_PROCESS_ID) whose processes "
                        "share the grid's chunks through the --output folder (docs/scale.md)")
    p.add_argument("--output", type=_output_path, metavar="FILE.csv|FILE.npz",
                   help="write the per-speed statistics as CSV (units in the header); with --param "
                        "the grid as .npz, .nc (netCDF) or .zarr (README: Parameter grids)")
    p.add_argument("--plot", type=_plot_path, metavar="FILE.png",
                   help="plot the sweep; with --param the grid: lines over speed, one per value of "
                        "the parameter, or a map (many values, or two parameters)")
    p.add_argument("--plot-key", metavar="STAT",
                   help="with --param: the statistic --plot draws, a key of the grid (default "
                        "dte_rms_m, in µm; gamma_* in %%; the gear-centre ones of the driving gear)")

    p = model_command("stability", "parametric stability of the mesh over speed: the largest "
                      "Floquet multiplier |mu| of the time-varying mesh stiffness (unstable > 1)")
    p.add_argument("--rpm", type=_positive_range, required=True, metavar="START:STOP:COUNT",
                   help="input-shaft speeds [rpm] > 0, COUNT of them evenly spaced")
    p.add_argument("--param", type=_grid_param, metavar="NAME=START:STOP:COUNT",
                   help="a parameter axis too, COUNT values evenly spaced in the unit of its name: "
                        "a map over (speed, parameter)")
    _harmonics_option(p)
    _cutoff_option(p)
    p.add_argument("--chunk", type=_modes, default=16, help="points per compiled batch (default 16)")
    p.add_argument("--plot", type=_plot_path, metavar="FILE.png",
                   help="plot |mu| over speed (with --param: a map with the |mu| = 1 contour)")

    p = model_command("response-curve", "the harmonic-balance steady state of one gear pair over "
                      "speed, followed round the folds of a mesh with backlash (pseudo-arclength "
                      "continuation): stable and unstable branches and the jump speeds")
    p.add_argument("--rpm", type=_speed_span, required=True, metavar="START:STOP",
                   help="input-shaft speeds [rpm] > 0: the curve is traced from START to STOP")
    _harmonics_option(p)
    p.add_argument("--coupling", choices=("full", "simplified"), default="full",
                   help="eccentricity forces: full (Eq. 28, default) or simplified (Eq. 30)")
    p.add_argument("--step", type=_arclength_step, default=0.02, metavar="S",
                   help="the first arclength step, the speed range being 1 (default 0.02; "
                        "smaller when the continuation fails to turn a fold)")
    p.add_argument("--max-points", type=_max_points, default=2000, metavar="N",
                   help="the most points traced (default 2000)")
    p.add_argument("--output", type=_output_path, metavar="FILE.csv",
                   help="write one CSV row per point (units in the header)")
    p.add_argument("--plot", type=_plot_path, metavar="FILE.png",
                   help="plot the DTE RMS over speed, unstable points dashed, the folds marked")

    p = model_command("sensitivity", "gradient of a steady-state response with respect to parameters "
                      "(reverse-mode autodiff through the steady-state solve)")
    p.add_argument("--rpm", type=_speed_band, required=True, metavar="R|START:STOP:COUNT",
                   help="input-shaft speed [rpm], or a band of COUNT speeds")
    _design_options(p, "parameter names")
    _response_options(p)

    p = model_command("optimise", "minimise a steady-state response over a speed band by changing "
                      "parameters within bounds (adam on gradients through the steady-state solve)")
    p.add_argument("--rpm", type=_speed_band, required=True, metavar="START:STOP:COUNT",
                   help="input-shaft speeds [rpm] > 0, COUNT of them evenly spaced (or one speed R)")
    _design_options(p, "the design parameters", bounds=True)
    _response_options(p, "--objective")
    p.add_argument("--steps", type=_modes, default=25, help="optimiser steps at most (default 25)")
    p.add_argument("--learning-rate", type=_positive_number, default=0.2, metavar="LR",
                   help="adam's step in the unconstrained parameters (default 0.2)")
    p.add_argument("--tol", type=_tolerance, default=1e-4, metavar="TOL",
                   help="stop once a step changes the objective by less than TOL of its start "
                        "(default 1e-4)")
    p.add_argument("--plot", type=_plot_path, metavar="FILE.png",
                   help="plot the objective per step and the response over speed before and after")

    p = model_command("fit", "identify parameters (profile error, k0, damping, eccentricity, ...) "
                      "from a measured DTE by least squares through the steady-state solve")
    p.add_argument("--data", type=Path, required=True, metavar="FILE.csv",
                   help="measured DTE: time_s,dte_m (a history at --rpm) or rpm,dte_rms_m | "
                        "rpm,dte_pp_m (per speed); README: Identification from measured DTE")
    _design_options(p, "the parameters to fit", bounds=True)
    p.add_argument("--rpm", type=_positive_speed,
                   help="input-shaft speed of a time history [rpm] (default: the model's)")
    p.add_argument("--starts", type=_modes, default=4,
                   help="starting points, spread around the model's values (default 4)")
    p.add_argument("--steps", type=_modes, default=50,
                   help="L-BFGS iterations per start at most (default 50)")
    p.add_argument("--pair", metavar="NAME",
                   help="the gear pair whose mesh the data measure, by name (a gear train; "
                        "default: the first pair)")
    p.add_argument("--plot", type=_plot_path, metavar="FILE.png", help="plot measured vs fitted")

    p = model_command("ste", "mesh stiffness and static transmission error, unloaded and loaded, "
                      "over one mesh cycle of the driving gear's roll angle, with their mesh-order "
                      "harmonics")
    p.add_argument("--pair", metavar="NAME",
                   help="the gear pair, by name (a gear train; default: the first pair)")
    p.add_argument("--samples", type=_ste_samples, default=256, metavar="N",
                   help="mesh phases over the cycle (default 256)")
    p.add_argument("--torque", type=_number, metavar="NM",
                   help="input torque T1 [N m] of the loaded STE (default: the model's)")
    p.add_argument("--harmonics", type=_modes, default=10, metavar="N",
                   help="mesh orders 1..N listed (default 10; at most (samples - 1)/2)")
    p.add_argument("--output", type=_output_path, metavar="FILE.csv",
                   help="write one row per phase: roll_angle_deg, mesh_stiffness_n_per_m, "
                        "unloaded_ste_m, loaded_ste_m")
    p.add_argument("--plot", type=_plot_path, metavar="FILE.png",
                   help="plot kg and the STEs over the roll angle and the harmonics by order")

    p = model_command("frf", "frequency response of the DTE to a harmonic unit static "
                      "transmission error at a mesh, the mesh at its mean stiffness: amplitude "
                      "and phase over frequency, natural frequencies marked")
    p.add_argument("--hz", type=_frequency_range, metavar="START:STOP:COUNT",
                   help="frequencies [Hz] >= 0, COUNT of them evenly spaced (default: 0 to 1.5 "
                        "times the highest retained mode)")
    p.add_argument("--rpm", type=_speed, help="input-shaft speed [rpm] of the gyroscopic terms "
                   "(default: the model's)")
    p.add_argument("--pair", metavar="NAME",
                   help="the excited and observed gear pair, by name (default: the first pair)")
    _cutoff_option(p, " and STOP")
    p.add_argument("--output", type=_output_path, metavar="FILE.csv",
                   help="write one row per frequency (amplitudes, phases; units in the header)")
    p.add_argument("--plot", type=_plot_path, metavar="FILE.png",
                   help="Bode plot: |DTE/e| and phase over frequency")

    p = model_command("unbalance", "1x response of each gear centre (LOA, OLOA) and of the DTE "
                      "to the gear's mass eccentricity over input-shaft speed")
    p.add_argument("--rpm", type=_speed_range, required=True, metavar="START:STOP:COUNT",
                   help="input-shaft speeds [rpm] >= 0, COUNT of them evenly spaced")
    p.add_argument("--eccentricity", type=_eccentricity, metavar="M",
                   help="every gear's eccentricity [m] (default: the model's; 1 um on every "
                        "gear when it has none)")
    _cutoff_option(p)
    p.add_argument("--output", type=_output_path, metavar="FILE.csv",
                   help="write one row per speed, per gear its 1x frequency, force and "
                        "amplitudes (units in the header)")
    p.add_argument("--plot", type=_plot_path, metavar="FILE.png",
                   help="plot the gear-centre and DTE amplitudes over speed")

    model_command("geometry", "gear-pair geometry and mean mesh stiffness of every pair")
    model_command("parameters", "the parameter names that --set accepts, with their values")

    case = sub.add_parser("case", help="the built-in cases", description="the built-in cases")
    case_sub = case.add_subparsers(dest="case_command", required=True, parser_class=_Parser)
    p = case_sub.add_parser("list", help="list the built-in cases")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p = case_sub.add_parser("show", help="print a case's model file (it loads unchanged)")
    p.add_argument("name", metavar="NAME")

    p = sub.add_parser("cache", help="the compilation cache's folder and size; --clear empties it",
                       description="the compilation cache's folder and size (docs/workflows.md)")
    p.add_argument("--clear", action="store_true",
                   help="remove the compiled and traced programs (the next runs compile again)")
    p.add_argument("--older-than", type=_age, metavar="DAYS",
                   help="with --clear: only those last used more than DAYS days ago")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    return parser


def _age(text: str) -> float:
    return _non_negative(text, "days")


def _load(args):
    from ._cases import load_model
    from ._overrides import apply_overrides

    system = load_model(args.model)
    return apply_overrides(system, dict(args.overrides)) if args.overrides else system


def _json_safe(obj):
    """``obj`` with every non-finite float as None: JSON has no NaN or Infinity (a failed
    run's statistics are NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {key: _json_safe(value) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(value) for value in obj]
    return obj


def _emit(obj) -> None:
    sys.stdout.write(json.dumps(_json_safe(obj), allow_nan=False) + "\n")


def _write(args, flag: str, write) -> None:
    """Write the file of ``flag`` (--output, --plot) by ``write(binary_file)``. If that fails
    after all (a full disk), the results go to a rescue file and ``main`` says where, after
    the other results, and exits with status 4."""
    path = getattr(args, flag[2:])
    try:
        write_or_rescue(path, write, flag)
    except OutputError as err:
        args.unwritten.append(str(err))
    else:
        args.written.append(path)


def _write_figure(args, figure, flag: str = "--plot") -> None:
    """``figure`` as the file of ``flag`` (--plot, --shapes), in the format of its suffix."""
    suffix = getattr(args, flag[2:]).suffix[1:].lower()
    _write(args, flag, lambda f: figure.savefig(f, format=suffix, dpi=150))


def _write_csv(args, columns: dict) -> None:
    """``--output`` as CSV: one column per entry, the header naming each with its unit."""
    from ._files import write_csv

    _write(args, "--output", lambda f: write_csv(f, columns))


def _check_modes(args, available: int, rigid: int) -> None:
    """More ``--modes`` than the model has is an error, not a silently shorter list."""
    if args.modes is not None and args.modes > available:
        raise ModelError(f"--modes {args.modes} is out of range: {args.model} has {available} flexible "
                         f"modes (and {rigid} rigid-body modes); valid range: 1 to {available}")


def _modal(args) -> None:
    from ._modal import modal

    system = _load(args)
    result = modal(system, rpm=args.rpm, n_modes=args.modes or DEFAULT_MODES, damping=args.damped)
    _check_modes(args, len(result.frequencies_hz), result.rigid_body_modes)
    damped = result.damping_ratios is not None
    if args.output is not None:
        columns = {"mode": range(1, len(result.frequencies_hz) + 1),
                   "frequency_hz": result.frequencies_hz, "label": list(result.labels),
                   "whirl": list(result.whirl)}
        if damped:
            columns |= {"damping_ratio": result.damping_ratios,
                        "log_decrement": result.log_decrements,
                        "stable": ["no" if u else "yes" for u in result.unstable]}
        _write_csv(args, columns)
    if args.shapes is not None:
        from ._plot import mode_shape_figure

        _write_figure(args, mode_shape_figure(result, title=args.model), "--shapes")
    if args.json:
        out = {"model": args.model, "rpm": result.rpm, "rigid_body_modes": result.rigid_body_modes,
               "frequencies_hz": [float(f) for f in result.frequencies_hz],
               "labels": list(result.labels), "whirl": list(result.whirl),
               "shapes": {shape.name: shape.to_json() for shape in result.shapes}}
        if damped:
            out |= {"damping": result.damping,
                    "damping_ratios": [float(z) for z in result.damping_ratios],
                    "log_decrements": [float(d) for d in result.log_decrements],
                    "unstable": [bool(u) for u in result.unstable]}
        if args.shapes in args.written:
            out["shapes_plot"] = str(args.shapes)
        _emit(out)
    else:
        print(f"model: {args.model}")
        print(result.table())


def _campbell_table(result, title: str) -> str:
    freqs = result.frequencies_hz
    lines = [f"{title}: flexible natural frequencies [Hz] ({result.rigid_body_modes} rigid-body "
             "modes not listed)",
             f"{'speed [rpm]':>12}" + "".join(f"{f'mode {m + 1}':>11}" for m in range(freqs.shape[1]))]
    for rpm, row in zip(result.rpm, freqs):
        lines.append(f"{rpm:>12.1f}" + "".join(f"{f:>11.2f}" for f in row))
    if result.mesh_frequency_per_rpm is not None:
        lines.append(f"mesh frequency = {result.mesh_frequency_per_rpm:.6g} Hz per rpm of the input shaft")
    if _is_train(result):
        width = max(len(line.name) for line in result.excitations)
        lines.append("excitation lines [Hz per rpm of the input shaft]:")
        lines += [f"  {line.name:<{width}}  {line.hz_per_rpm:.6g}" for line in result.excitations]
    critical = result.critical_speeds()
    lines.append(f"critical speeds (branches tracked by mode shape, crossing the excitation lines): "
                 f"{len(critical) or 'none in the range'}")
    if critical:
        width = max(len(c.excitation) for c in critical)
        lines.append(f"  {'excitation':<{width}}  {'branch':>6}  {'speed [rpm]':>12}  "
                     f"{'frequency [Hz]':>14}  {'whirl':<8}  label")
        lines += [f"  {c.excitation:<{width}}  {c.branch:>6}  {c.rpm:>12.1f}  {c.frequency_hz:>14.2f}  "
                  f"{c.whirl:<8}  {c.label}" for c in critical]
    return "\n".join(lines)


def _campbell_columns(rpm, result, uncoupled) -> dict:
    """``campbell --output``: the speed, then each flexible mode's frequency (``_no_mesh`` ones
    after them with ``--no-mesh``)."""
    import numpy as np

    columns = {"rpm": rpm}
    for suffix, r in (("", result), ("_no_mesh", uncoupled)):
        if r is not None:
            freqs = np.asarray(r.frequencies_hz, float)
            columns.update({f"mode_{k + 1}{suffix}_hz": freqs[:, k] for k in range(freqs.shape[1])})
    return columns


def _is_train(result) -> bool:
    """A Campbell result of several gear pairs (more than one 1x mesh line)."""
    return sum(line.kind == "mesh" and line.order == 1 for line in result.excitations) > 1


def _campbell(args) -> None:
    import numpy as np

    from ._modal import campbell
    from ._overrides import without_mesh

    system = _load(args)
    start, stop, count = args.rpm
    rpm = np.linspace(start, stop, count)
    result = campbell(system, rpm, n_modes=args.modes or DEFAULT_MODES)
    _check_modes(args, result.frequencies_hz.shape[1], result.rigid_body_modes)
    uncoupled = (campbell(without_mesh(system), rpm, n_modes=args.modes or DEFAULT_MODES)
                 if args.no_mesh else None)
    if args.output is not None:
        _write_csv(args, _campbell_columns(rpm, result, uncoupled))
    critical = result.critical_speeds()
    if args.criticals is not None:
        from ._files import write_csv

        rows = {key: [c.to_json()[key] for c in critical] for key in
                ("excitation", "branch", "label", "whirl", "rpm", "frequency_hz")}
        _write(args, "--criticals", lambda f: write_csv(f, rows))
    if args.plot is not None:
        from ._plot import campbell_figure

        _write_figure(args, campbell_figure(result, uncoupled, title=args.model))
    if args.json:
        out = {"model": args.model, "rpm": [float(r) for r in rpm],
               "frequencies_hz": np.asarray(result.frequencies_hz, float).tolist(),
               "rigid_body_modes": result.rigid_body_modes,
               "mesh_frequency_per_rpm": result.mesh_frequency_per_rpm,
               "excitations": [line.to_json() for line in result.excitations],
               "branches_hz": np.asarray(result.branches_hz, float).tolist(),
               "branch_labels": list(result.branch_labels), "branch_whirl": list(result.branch_whirl),
               "critical_speeds": [c.to_json() for c in critical]}
        if uncoupled is not None:
            out["frequencies_hz_no_mesh"] = np.asarray(uncoupled.frequencies_hz, float).tolist()
            out["rigid_body_modes_no_mesh"] = uncoupled.rigid_body_modes
            out["critical_speeds_no_mesh"] = [c.to_json() for c in uncoupled.critical_speeds()]
        if args.plot in args.written:
            out["plot"] = str(args.plot)
        if args.criticals in args.written:
            out["criticals"] = str(args.criticals)
        _emit(out)
        return
    print(f"model: {args.model}")
    print(_campbell_table(result, "with mesh"))
    if uncoupled is not None:
        print()
        print(_campbell_table(uncoupled, "without mesh (kg = k0 = 0)"))


_GEOMETRY_ROWS = (
    ("teeth", "Z1, Z2", ""), ("contact_ratio_transverse", "transverse contact ratio εα", ""),
    ("contact_ratio_overlap", "overlap ratio εβ", ""), ("contact_ratio_total", "total contact ratio ε", ""),
    ("transverse_module_mm", "transverse module mt", "mm"), ("normal_module_mm", "normal module mn", "mm"),
    ("face_width_mm", "face width b", "mm"), ("helix_angle_deg", "helix angle β", "deg"),
    ("transverse_pressure_angle_deg", "transverse pressure angle φ", "deg"),
    ("pitch_radii_mm", "pitch radii r1, r2", "mm"), ("base_radii_mm", "base radii Rb1, Rb2", "mm"),
    ("tip_radii_mm", "tip radii ra1, ra2", "mm"), ("centre_distance_mm", "centre distance a", "mm"),
    ("base_pitch_mm", "transverse base pitch pbt", "mm"),
    ("line_of_action_mm", "line of action ug (tangent to tangent)", "mm"),
    ("active_path_mm", "active path of contact (start, end) on U", "mm"),
    ("base_helix_angle_deg", "base helix angle βb", "deg"),
    ("plane_of_action_angle_deg", "plane-of-action angle ψ", "deg"),
    ("rotation", "driving gear spins about", ""),
    ("mean_mesh_stiffness_n_per_m", "mean mesh stiffness", "N/m"),
    ("mesh_frequency_hz", "mesh frequency at the model's speed", "Hz"),
)


def _geometry(args) -> None:
    from ._assembly import geometry_summary

    info = geometry_summary(_load(args))
    if args.json:
        _emit({"model": args.model, **info})
        return
    for k, pair in enumerate(info.get("pairs", {info["pair"]: info}).values()):
        print(("" if k == 0 else "\n") + f"model: {args.model}, pair '{pair['pair']}'")
        for key, label, unit in _GEOMETRY_ROWS:
            value = pair[key]
            shown = ", ".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in value) if isinstance(
                value, list) else (f"{value:.6g}" if isinstance(value, float) else str(value))
            print(f"{label:<42} {shown:>26} {unit}")


def _parameters(args) -> None:
    from ._overrides import parameter, valid_parameter_names

    system = _load(args)
    values = {name: parameter(system, name).get(system) for name in valid_parameter_names(system)}
    if args.json:
        _emit({"model": args.model, "parameters": values})
        return
    print(f"model: {args.model}: parameters for --set NAME=VALUE (unit in the name)")
    width = max(map(len, values))
    for name, value in values.items():
        print(f"{name:<{width}}  {value:.6g}")


def _case(args) -> None:
    from ._cases import case_description, case_text, list_cases

    if args.case_command == "list":
        cases = {name: case_description(name) for name in list_cases()}
        if args.json:
            _emit({"cases": cases})
        else:
            width = max(map(len, cases))
            for name, text in cases.items():
                print(f"{name:<{width}}  {text}")
    else:
        sys.stdout.write(case_text(args.name))


def _cache_command(args) -> None:
    from . import _cache

    if args.older_than is not None and not args.clear:
        raise ModelError("--older-than selects what --clear removes; give --clear with it")
    folder = _cache.FOLDER
    removed = _cache.clear(older_than_days=args.older_than) if args.clear else None
    found = _cache.usage()
    if args.json:
        _emit({**found, **({"removed": removed} if removed else {}),
               **({} if folder else {"note": "no gearjax cache: " + _cache.why_none()})})
        return
    if folder is None:
        print(f"no gearjax cache: {_cache.why_none()}")
        return
    if removed:
        print(f"removed {removed['files']} files, {_megabytes(removed['bytes'])}")
    print(f"cache folder: {folder} ({_cache.ENV} moves it, {_cache.ENV}=off turns it off)")
    for kind in _cache.KINDS:
        print(f"{kind} programs: {found[kind]['files']} files, {_megabytes(found[kind]['bytes'])}")


def _megabytes(size: int) -> str:
    return f"{size / 1e6:.1f} MB"


def _dynamic_system(args):
    import equinox as eqx
    import jax.numpy as jnp

    system = _load(args)
    if args.torque is not None:
        system = eqx.tree_at(lambda s: s.torque, system, jnp.asarray(args.torque, dtype=float))
    return system


def _warn_contact(result) -> None:
    """Say on stderr where the linear mesh would pull the teeth together (its own limit)."""
    from ._simulate import contact_warning

    warning = contact_warning(result)
    if warning:
        sys.stderr.write(f"gearjax: {warning}\n")


def _rest_note(system) -> dict:
    """Say on stderr, and as ``"note"`` in JSON, when the steady state is trivially rest."""
    from ._excitation import rest_reason

    note = rest_reason(system)
    if note is None:
        return {}
    sys.stderr.write(f"gearjax: note: {note}\n")
    return {"note": note}


def _settings(args) -> dict:
    """The ``Settings`` options of ``_dynamics_options`` (``--coupling`` aside)."""
    return {"periods": args.periods, "cutoff_hz": args.cutoff_hz, "method": args.method,
            "harmonics": args.harmonics}


def _simulate(args) -> None:
    from ._simulate import Response, simulate

    system = _dynamic_system(args)
    note = _rest_note(system)
    response = simulate(system, rpm=args.rpm, coupling=args.coupling, **_settings(args))
    # Through the class: anything with a Response's histories and summary() renders.
    _warn_contact(response.summary())
    if args.output is not None:
        _write_csv(args, {**Response.csv_columns(response), **_pair_columns(response)})
    if args.plot is not None:
        from ._plot import response_figure

        _write_figure(args, response_figure(response, title=args.model))
    if args.json:
        # summary()["pairs"] holds every pair's statistics, the first's also under today's keys
        _emit({"model": args.model, "coupling": args.coupling, **Response.to_json(response), **note})
        return
    print(Response.table(response, args.model, args.coupling))
    pairs = response.summary().get("pairs", {})
    if len(pairs) > 1:
        print("\n".join(_pair_lines(pairs)))


def _pair_lines(pairs: dict) -> list[str]:
    """The per-pair statistics of a train's run (``Response.pair_summary``), one line per
    pair: DTE RMS and peak-to-peak [µm], mesh-force mean and RMS [N], mesh frequency [Hz]."""
    from ._units import m_to_um

    width = max(4, *map(len, pairs))
    lines = [f"  {'pair':<{width}} {'DTE RMS [µm]':>13} {'DTE p-p [µm]':>13} "
             f"{'force mean [N]':>15} {'force RMS [N]':>14} {'mesh [Hz]':>10}"]
    for name, p in pairs.items():
        lines.append(f"  {name:<{width}} {m_to_um(p['dte_rms_m']):>13.4f} {m_to_um(p['dte_pp_m']):>13.4f} "
                     f"{p['mesh_force_mean_n']:>15.2f} {p['mesh_force_rms_n']:>14.3f} "
                     f"{p['mesh_frequency_hz']:>10.2f}")
    return lines


def _pair_columns(response) -> dict:
    """A train's per-pair histories as CSV columns, ``dte_<name>_m`` and ``mesh_force_<name>_n``
    (names made header-safe by ``_sweep.column_names``); none for one pair, whose histories
    are the plain columns."""
    from ._sweep import column_names

    names = tuple(getattr(response, "pair_names", ()))
    if len(names) < 2 or getattr(response, "pair_dte", None) is None:
        return {}
    columns = {}
    for p, stem in enumerate(column_names(names)):
        columns[f"dte_{stem}_m"] = response.pair_dte[:, p]
        columns[f"mesh_force_{stem}_n"] = response.pair_mesh_force[:, p]
    return columns


def _grid_param(text: str) -> tuple[str, tuple[float, float, int]]:
    valid = f"valid: NAME=START:STOP:COUNT with COUNT an integer in [1, {MAX_SPEEDS}]"
    name, sep, spec = text.partition("=")
    parts = spec.split(":")
    if not sep or not name.strip() or len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=START:STOP:COUNT; {valid} "
                                         "(`gearjax parameters MODEL` lists the names)")
    start, stop = (_number(v.strip(), f" (in {text!r}); {valid}") for v in parts[:2])
    try:
        count = int(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: COUNT = {parts[2]!r} is not an integer; "
                                         f"{valid}") from None
    if not 1 <= count <= MAX_SPEEDS:
        raise argparse.ArgumentTypeError(f"{text!r}: COUNT = {count} is out of range; {valid}")
    if count > 1 and stop == start:
        raise argparse.ArgumentTypeError(f"{text!r}: COUNT = {count} values need STOP != START; {valid}")
    return name.strip(), (start, stop, count)


def _check_grid_plot(args) -> None:
    """``--plot`` of a grid, checked before anything is computed: ``--plot-key`` one of the
    grid's statistics, and two varying axes at most (``_plot.grid_figure``)."""
    if args.plot is None:
        if args.plot_key is not None:
            raise ModelError(f"--plot-key {args.plot_key} chooses what --plot FILE.png draws; "
                             "give --plot too")
        return
    from ._grid import statistic_keys

    keys = statistic_keys(args.coupling, args.method)
    if (args.plot_key or "dte_rms_m") not in keys:
        raise ModelError(f"--plot-key {args.plot_key!r} is not a statistic of this grid "
                         f"(--coupling {args.coupling}, --method {args.method}); valid: {', '.join(keys)}")
    varying = [name for name, (_, _, count) in [*args.params, ("--rpm", args.rpm)] if count > 1]
    if len(varying) > 2:
        raise ModelError(f"--plot draws two varying grid axes at most; this grid varies {len(varying)} "
                         f"({', '.join(varying)}): give one of them COUNT 1, or plot a slice of the "
                         ".npz (gearjax.load_grid)")


def _sweep_grid(args, rpm) -> None:
    import numpy as np

    from ._grid import grid_sweep

    if args.output is None or args.output.suffix.lower() not in (".npz", ".nc", ".zarr"):
        raise ModelError(f"--param needs --output FILE.npz, FILE.nc or FILE.zarr (got {str(args.output)!r}): "
                         "the grid's labelled arrays, written chunk by chunk so that a rerun resumes")
    _check_grid_plot(args)
    if args.direction is not None:
        raise ModelError(f"--direction {args.direction} is not available with --param: a grid "
                         "runs every point from rest; sweep one design at a time instead")
    system = _dynamic_system(args)
    params = {name: np.linspace(*spec) for name, spec in args.params}
    if len(params) < len(args.params):
        raise ModelError(f"--param given twice for one name: {[n for n, _ in args.params]}")
    result = grid_sweep(system, params, rpm, coupling=args.coupling, chunk=args.chunk,
                        output=args.output, devices=args.devices, **_settings(args))
    if result.meta["process"] != 0:  # process 0 reports the grid of a distributed run
        return
    if args.plot is not None:
        from ._plot import grid_figure

        _write_figure(args, grid_figure(result, key=args.plot_key or "dte_rms_m", title=args.model))
    if args.json:
        _emit({"model": args.model, **result.to_json(), "output": str(args.output)})
        return
    print(result.table(args.model))
    print(f"wrote {args.output}")


def _sweep(args) -> None:
    import numpy as np

    from ._sweep import sweep

    start, stop, count = args.rpm
    rpm = np.linspace(start, stop, count)
    if args.params:
        return _sweep_grid(args, rpm)
    if args.plot_key is not None:
        raise ModelError(f"--plot-key {args.plot_key} is for a --param grid's --plot; a sweep's "
                         "--plot draws its statistics over speed")
    for flag, given in (("--devices", args.devices is not None), ("--distributed", args.distributed)):
        if given:
            raise ModelError(f"{flag} is for a --param grid, whose chunks it spreads; a sweep of one "
                             "design runs as one compiled batch on one device")
    system = _dynamic_system(args)
    note = _rest_note(system)
    # the library refuses a direction with the harmonic engine, saying why (exit 2)
    chunk = {} if args.chunk is None else {"chunk": args.chunk}  # or the sweep's own default
    result = sweep(system, rpm, coupling=args.coupling, direction=args.direction, **chunk,
                   **_settings(args))
    _warn_contact(result)
    if args.output is not None:
        _write_csv(args, result.csv_columns())
    if args.plot is not None:
        _write_figure(args, result.figure(title=args.model))
    if args.json:
        _emit({"model": args.model, "coupling": args.coupling, **result.to_json(), **note})
        return
    print(result.table(args.model))


def _sensitivity(args) -> None:
    from ._sensitivity import sensitivity

    system = _dynamic_system(args)
    result = sensitivity(system, args.params, args.rpm, response=args.response, reduce=args.reduce,
                         coupling=args.coupling, rtol=args.rtol, atol=args.rtol * 1e-6,
                         **_settings(args))
    if args.json:
        _emit({"model": args.model, **result.to_json(), "method": args.method})
        return
    print(result.table(args.model, args.coupling))


def _figure_and_json(args, result, **extra) -> bool:
    """Write ``--plot`` and print ``--json`` (the model, ``result.to_json()``, ``extra`` and
    the plot written) of a result with ``figure`` and ``to_json``; True if JSON was printed."""
    if args.plot is not None:
        _write_figure(args, result.figure(title=args.model))
    if args.json:
        written = {"plot": str(args.plot)} if args.plot in args.written else {}
        _emit({"model": args.model, **result.to_json(), **extra, **written})
    return args.json


def _bounds_given(args) -> dict:
    bounds = dict(args.bounds)
    if len(bounds) < len(args.bounds):
        raise ModelError(f"--bounds given twice for one name: {[n for n, _ in args.bounds]}")
    return bounds


def _optimise(args) -> None:
    from ._optimise import optimise

    system = _dynamic_system(args)
    bounds = _bounds_given(args)
    result = optimise(system, args.params, args.rpm, bounds=bounds, response=args.objective,
                      reduce=args.reduce, steps=args.steps, learning_rate=args.learning_rate,
                      tol=args.tol, coupling=args.coupling, rtol=args.rtol, atol=args.rtol * 1e-6,
                      **_settings(args))
    if _figure_and_json(args, result, method=args.method):
        return
    print(result.table(args.model, args.coupling))


def _fit(args) -> None:
    from ._fit import fit, read_measurement

    bounds = _bounds_given(args)
    data = read_measurement(args.data, min_points=2 * len(args.params) + 1)
    system = _dynamic_system(args)
    # only when given, so that a one-pair fit calls gj.fit exactly as before
    pair = {} if args.pair is None else {"pair": _pair_name(system, args.pair)}
    result = fit(system, data, args.params, rpm=args.rpm, bounds=bounds, starts=args.starts,
                 steps=args.steps, coupling=args.coupling, rtol=args.rtol, atol=args.rtol * 1e-6,
                 **pair, **_settings(args))
    if _figure_and_json(args, result, method=args.method):
        return
    print(result.table(args.model, args.coupling, args.data))


def _pair_name(system, name: str) -> str:
    """``--pair NAME``, checked against the model's pairs before anything is compiled."""
    from ._simulate import pair_names

    names = pair_names(system)
    if name not in names:
        raise ModelError(f"--pair {name!r}: the model has no gear pair of that name; its pairs: "
                         f"{', '.join(names) or 'none'}")
    return name


def _stability(args) -> None:
    import numpy as np

    from ._stability import stability

    start, stop, count = args.rpm
    param = None if args.param is None else (args.param[0], np.linspace(*args.param[1]))
    result = stability(_load(args), np.linspace(start, stop, count), param=param,
                       harmonics=args.harmonics, cutoff_hz=args.cutoff_hz, chunk=args.chunk)
    if not _figure_and_json(args, result):
        print(result.table(args.model))


def _thinned(count: int, rows: int = TABLE_ROWS) -> list[int]:
    """The indices of at most ``rows`` of ``count`` points: every k-th, and the last."""
    every = max(1, math.ceil((count - 1) / max(rows - 1, 1)))
    return sorted({*range(0, count, every), count - 1}) if count else []


def _response_curve_table(curve, model: str, coupling: str) -> str:
    """The text ``gearjax response-curve`` prints: a row per listed point (at most
    ``TABLE_ROWS``, every k-th) with the speed, the DTE RMS [µm], the separation [%], |μ|max and
    its verdict, then the fold (jump) speeds."""
    import numpy as np

    from ._units import m_to_um

    rpm = np.asarray(curve.rpm, float)
    shown = _thinned(len(rpm))
    unstable = int(np.sum(~np.asarray(curve.stable, bool)))
    lines = [f"model: {model}, response curve by harmonic balance, {curve.harmonics} mesh harmonics, "
             f"{coupling} coupling: {len(rpm)} points, {unstable} unstable (|μ|max > 1)",
             f"{'speed [rpm]':>11} {'DTE RMS [µm]':>13} {'separation [%]':>15} {'|μ|max':>10}  verdict"]
    for i in shown:
        dte, separation, mu = (float(v[i]) for v in (curve.dte_rms_m, curve.separation_fraction,
                                                     curve.floquet_max))
        lines.append(f"{rpm[i]:>11.2f} {m_to_um(dte):>13.4f} {100 * separation:>15.1f} {mu:>10.6f}  "
                     f"{'stable' if curve.stable[i] else 'UNSTABLE'}")
    if len(shown) < len(rpm):
        lines.append(f"(one point in {shown[1] - shown[0]} of {len(rpm)}, and the last; --json "
                     "or --output lists them all)")
    folds = ", ".join(f"{f:.2f}" for f in np.asarray(curve.folds_rpm, float))
    lines.append(f"folds (jumps) [rpm]: {folds}" if folds else "folds (jumps): none in this range")
    return "\n".join(lines)


def _response_curve_columns(curve) -> dict:
    """The CSV columns of ``response-curve --output``: one row per point, the unit in each
    name (the fractions and |μ|max are plain numbers, ``stable`` 1 or 0)."""
    import numpy as np

    keys = ("rpm", "dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_min_n",
            "separation_fraction", "back_contact_fraction", "floquet_max")
    return {**{key: getattr(curve, key) for key in keys}, "stable": np.asarray(curve.stable, float)}


def _response_curve(args) -> None:
    import warnings

    from ._response_curve import UnresolvedContactWarning, response_curve

    start, stop = args.rpm
    system = _load(args)
    with warnings.catch_warnings():  # said below as one line, not as a Python warning
        warnings.simplefilter("ignore", UnresolvedContactWarning)
        curve = response_curve(system, start, stop, coupling=args.coupling, step=args.step,
                               max_points=args.max_points, harmonics=args.harmonics)
    message = curve.resolution_warning(f"pair '{system.pairs[0].name}'")
    if message:
        sys.stderr.write(f"gearjax: warning: {message}\n")
    if args.output is not None:
        _write_csv(args, _response_curve_columns(curve))
    if args.plot is not None:
        _write_figure(args, curve.figure(title=args.model))
    if args.json:
        written = {"plot": str(args.plot)} if args.plot in args.written else {}
        _emit({"model": args.model, "coupling": args.coupling, **curve.to_json(), **written})
        return
    print(_response_curve_table(curve, args.model, args.coupling))


def _ste_samples(text: str) -> int:
    from ._ste import MIN_SAMPLES

    return _integer(text, MIN_SAMPLES)


def _ste(args) -> None:
    from ._ste import static_transmission_error

    system = _load(args)
    pair = None if args.pair is None else _pair_name(system, args.pair)
    result = static_transmission_error(system, pair=pair, samples=args.samples, torque=args.torque,
                                       harmonics=args.harmonics)
    if args.output is not None:
        _write_csv(args, result.csv_columns())
    if not _figure_and_json(args, result):
        print(result.table(args.model))


def _frf(args) -> None:
    import numpy as np

    from ._frf import frf

    system = _load(args)
    pair = None if args.pair is None else _pair_name(system, args.pair)
    hz = None if args.hz is None else np.linspace(*args.hz)
    result = frf(system, hz=hz, rpm=args.rpm, pair=pair, cutoff_hz=args.cutoff_hz)
    _analysis_outputs(args, result)


def _unbalance(args) -> None:
    import numpy as np

    from ._frf import unbalance_response

    result = unbalance_response(_load(args), np.linspace(*args.rpm), args.eccentricity,
                                cutoff_hz=args.cutoff_hz)
    if result.note:
        sys.stderr.write(f"gearjax: note: {result.note}\n")
    _analysis_outputs(args, result)


def _analysis_outputs(args, result) -> None:
    """--output, --plot and --json or the table of a result with ``csv_columns``, ``figure``,
    ``to_json`` and ``table``."""
    if args.output is not None:
        _write_csv(args, result.csv_columns())
    if not _figure_and_json(args, result):
        print(f"model: {args.model}")
        print(result.table())


_COMMANDS = {"modal": _modal, "campbell": _campbell, "geometry": _geometry,
             "frf": _frf, "unbalance": _unbalance,
             "ste": _ste,
             "simulate": _simulate, "sweep": _sweep, "stability": _stability,
             "response-curve": _response_curve,
             "sensitivity": _sensitivity, "optimise": _optimise,
             "fit": _fit, "parameters": _parameters, "case": _case, "cache": _cache_command}
QUICK = frozenset({"geometry", "parameters", "case", "cache"})
"""The commands that answer at once (no solve): no status line."""


def main(argv: list[str] | None = None) -> int:
    """Run the CLI on ``argv`` (default ``sys.argv[1:]``); returns the exit status (0, 2, 3 or
    4: see the module docstring)."""
    stdout = io.StringIO()
    status = 1  # should _run raise (a bug), what it printed is still written
    try:
        with contextlib.redirect_stdout(stdout):
            status = _run(argv)
    finally:
        status = _write_stdout(stdout.getvalue(), status)
    return status


def _error(message, status: int) -> int:
    sys.stderr.write(f"gearjax: error: {message}\n")
    return status


def _run(argv) -> int:
    try:
        args = _parser().parse_args(argv)
    except _Exit as done:
        return done.status
    except _UsageError as err:
        return _error(f"{err} (`{err.prog} --help` shows the usage)", 2)
    args.written, args.unwritten = [], []
    try:
        if getattr(args, "distributed", False):  # before anything computes (jax's rule)
            from ._distributed import initialize

            initialize()
        with status(args.command, args.command not in QUICK and sys.stderr.isatty()):
            _COMMANDS[args.command](args)
    except ModelError as err:
        # One raised from an OSError is a file that the library writes itself and could not
        # (the chunks of a --param grid, which stay for a rerun): computed, not a bad input.
        return _error(err, 4 if isinstance(err.__cause__, OSError) else 2)
    except IntegrationError as err:
        return _error(err, 3)
    except OSError as err:
        return _error(f"cannot write {err.filename or 'an output file'} ({err.strerror or err})", 4)
    if not getattr(args, "json", False):
        for path in args.written:
            print(f"wrote {path}")
    for message in args.unwritten:
        _error(message, 4)
    return 4 if args.unwritten else 0


def _write_stdout(text: str, status: int) -> int:
    """Write the collected stdout. A reader that left (``gearjax … | head``) ends quietly; any
    other failure (a full disk) is an error (status 4 unless there was one already)."""
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        _stdout_to_devnull()
        return status
    except OSError as err:
        _stdout_to_devnull()
        sys.stderr.write(f"gearjax: error: cannot write the results to stdout ({err.strerror or err})\n")
        return status or 4
    return status


def _stdout_to_devnull() -> None:
    """Python flushes stdout again at exit: what is left in its buffer goes to the null
    device, not to a second failure ("Exception ignored ...")."""
    try:
        fd = sys.stdout.fileno()
    except (OSError, ValueError):  # not a file descriptor (stdout captured in-process)
        return
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, fd)
    os.close(null)
