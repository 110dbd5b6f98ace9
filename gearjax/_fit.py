"""Identification from a measured dynamic transmission error: fit named parameters (the
profile error's amplitude and phase, and optionally k0, damping, eccentricity, …) so that
the steady-state DTE of the real engine (``_simulate.solve``, the same run as
``gearjax simulate``) matches the data in the least-squares sense.

Data are either a DTE time history at one speed or a DTE RMS / peak-to-peak per speed
(``read_measurement`` documents the CSV). The residual of a history is taken about its
mean: the mean DTE (static deflection, and the arbitrary zero of a measurement) is the
least-squares offset, not fitted. The loss is the mean squared residual divided by the
data's variance (history) or mean square (speeds), so 0 is a perfect fit and 1 is no
better than a constant.

The optimiser is L-BFGS in the unconstrained coordinates z of ``_bounds.box`` (each
parameter stays inside its bounds by construction), from several deterministic starts,
the best kept. Each evaluation gives the residuals r and their Jacobian J = ∂r/∂x, from
one compiled ``jax.jacfwd`` of the solve (diffrax ``ForwardMode``,
``Settings(adjoint="forward")``), reused for every start: the loss and its gradient
2·J_zᵀr/(N·scale) (J_z = J·dx/dz) come together. The direction is optax's
``scale_by_lbfgs``; the step length is a backtracking Armijo line search run on the host,
in Python, around that compiled model (``_minimise.minimise``), not optax's ``lbfgs`` with its
zoom line search, for two reasons: that search puts the whole diffrax solve inside a
``lax.while_loop`` of the update (~55 s to compile), and its curvature test fails on the
slightly noisy loss of an adaptive solver (up to ~30 evaluations per iteration). At the
optimum the same J gives the uncertainty from the curvature of the loss: the
Gauss–Newton covariance cov = σ²(JᵀJ)⁻¹ with σ² = SSE/(N − p − c), c = 1 for the offset of
a history.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
import sys
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from . import _traced as traced
from ._bounds import box
from ._files import dataset, parameter_units, read_text
from ._minimise import minimise
from ._overrides import apply_overrides
from ._progress import Progress
from ._simulate import _driving_speed, check_status, solve
from ._steady import at_speed, steady_state
from ._study import check_speeds, pair_index, pair_statistic, study
from ._units import rad_per_s_to_rpm, rpm_to_rad_per_s, unit
from ._validation import ModelError, check_range

_SCALES = {"m": 1.0, "um": 1e-6}
_STATISTICS = ("dte", "dte_rms", "dte_pp")
# Plausible ranges of the measured quantities (SI, lo open?): a value beyond them comes from a
# wrong unit or a corrupt file, and would otherwise surface later as a failed integration.
_PLAUSIBLE = {"time": (0.0, 1e6, False), "rpm": (0.0, 1e6, True), "dte": (-1e-2, 1e-2, False),
              "dte_rms": (0.0, 1e-2, False), "dte_pp": (0.0, 1e-2, False)}


@dataclass(frozen=True)
class Measurement:
    """Measured data in SI: a DTE history (``kind`` "dte": ``points`` times [s]) or a DTE
    statistic per speed (``kind`` "dte_rms" or "dte_pp": ``points`` speeds [rpm]);
    ``values`` [m]."""

    kind: str
    points: np.ndarray
    values: np.ndarray
    source: str = "<data>"
    column: str = "dte"  # the CSV column of the values, for messages


def _fail(source, line, message):
    raise ModelError(f"{source}: line {line}: {message}")


def _column(name: str) -> tuple[str, float] | None:
    """(quantity, SI per unit) of a recognised column name, else None."""
    if name == "time_s":
        return "time", 1.0
    if name == "rpm":
        return "rpm", 1.0
    stem, _, suffix = name.rpartition("_")
    if stem in _STATISTICS and suffix in _SCALES:
        return stem, _SCALES[suffix]
    return None


def _column_unit(name: str) -> str:
    return "rpm" if name == "rpm" else name.rpartition("_")[2]


def read_measurement(path, min_points: int = 4) -> Measurement:
    """Measured DTE from a CSV file.

    Format: optional leading comment lines starting with ``#`` (and blank lines), then a
    header row naming each column with its unit, then one row of numbers per point:

    - a time history at one speed: ``time_s,dte_m`` (or ``dte_um``): time [s] from an
      instant at which the driving gear is at its reference angle (the engine's phase
      convention: profile-error and eccentricity phases are measured from there), strictly
      increasing; the DTE along the contact normal (any constant offset is ignored);
    - a statistic per speed: ``rpm,dte_rms_m`` or ``rpm,dte_pp_m`` (or ``_um``): input-shaft
      speed [rpm] > 0, strictly increasing; DTE RMS about the mean or peak-to-peak.

    Columns may come in any order; other columns are ignored. At least ``min_points``
    rows (and 4) are needed. Values must be plausible for a gear rig (``_PLAUSIBLE``):
    0 <= time <= 1e6 s, 0 < speed <= 1e6 rpm, |DTE| <= 10 mm (a statistic >= 0). The file
    is UTF-8 (a byte-order mark and CRLF line endings are fine). Every problem raises
    ``ModelError`` naming the file, the line and the column.
    """
    source = str(path)
    text = read_text(path, "data file")
    rows = [(n, row) for n, row in enumerate(csv.reader(text.splitlines()), start=1)
            if row and any(cell.strip() for cell in row)]
    while rows and rows[0][1][0].lstrip().startswith("#"):
        rows.pop(0)
    if not rows:
        raise ModelError(f"{source}: no header row; expected e.g. time_s,dte_m or rpm,dte_rms_m")
    line, header = rows[0]
    header = [cell.strip() for cell in header]
    expected = "expected a header naming each column with its unit, e.g. time_s,dte_m or rpm,dte_rms_m"
    if all(_is_number(cell) for cell in header):
        _fail(source, line, f"the units header is absent (the first row is numbers); {expected}")
    columns = {}
    for c, name in enumerate(header, start=1):
        known = _column(name)
        bare = name.rpartition("_")[0] if "_" in name else name
        if known is None and (name in ("time", "speed") or name in _STATISTICS or bare in _STATISTICS
                              or name.startswith("time_") or name.startswith("rpm")):
            _fail(source, line, f"column {c} {name!r} has no recognised unit; valid names: time_s, "
                                "rpm, dte_m, dte_um, dte_rms_m, dte_rms_um, dte_pp_m, dte_pp_um")
        if known is not None:
            if known[0] in (q for q, _, _ in columns.values()):
                _fail(source, line, f"column {c} {name!r}: {known[0]} given twice")
            columns[name] = (known[0], known[1], c - 1)
    axis = [n for n, (q, _, _) in columns.items() if q in ("time", "rpm")]
    dte = [n for n, (q, _, _) in columns.items() if q in _STATISTICS]
    if len(axis) != 1:
        _fail(source, line, "missing column time_s (a time history) or rpm (per speed)" if not axis
              else "give either time_s (a time history) or rpm (per speed), not both")
    quantity = columns[axis[0]][0]
    wanted = (("dte_m", "dte_um") if quantity == "time"
              else ("dte_rms_m", "dte_pp_m", "dte_rms_um", "dte_pp_um"))
    if len(dte) != 1 or (columns[dte[0]][0] == "dte") != (quantity == "time"):
        _fail(source, line, f"missing column: with {axis[0]} give exactly one of {', '.join(wanted)}"
              f" (found {', '.join(dte) or 'none'})")
    (xi, yi), y_scale = (columns[axis[0]][2], columns[dte[0]][2]), columns[dte[0]][1]
    points, values = [], []
    for n, row in rows[1:]:
        if len(row) != len(header):
            _fail(source, n, f"{len(row)} values, the header has {len(header)} columns")
        pair = []
        for c in (xi, yi):
            cell = row[c].strip()
            if not _is_number(cell):
                _fail(source, n, f"column {c + 1} ({header[c]}): {cell!r} is not a number")
            if not math.isfinite(float(cell)):
                _fail(source, n, f"column {c + 1} ({header[c]}): {cell} is not finite")
            kind, scale, _ = columns[header[c]]
            lo, hi, lo_open = _PLAUSIBLE[kind]
            check_range(f"{source}: line {n}: column {c + 1} ({header[c]})", float(cell), lo / scale,
                        hi / scale, lo_open=lo_open, unit=_column_unit(header[c]))
            pair.append(float(cell))
        if points and pair[0] <= points[-1]:
            _fail(source, n, f"column {xi + 1} ({header[xi]}): {pair[0]:g} does not exceed the previous "
                             f"{points[-1]:g}; {'times' if quantity == 'time' else 'speeds'} must "
                             "increase strictly (sorted, no duplicates)")
        points.append(pair[0])
        values.append(pair[1] * y_scale)
    need = max(4, min_points)
    if len(points) < need:
        raise ModelError(f"{source}: {len(points)} data points; at least {need} are needed "
                         "(max(4, 2·parameters + 1))")
    return Measurement(columns[dte[0]][0], np.array(points), np.array(values), source, dte[0])


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# --------------------------------------------------------------------------- the model at the data


def periodic_weights(times, period: float, samples: int):
    """Indices (N, 4) and weights (N, 4) of 4-point (cubic) Lagrange interpolation of a
    periodic history sampled at j·period/samples, at ``times`` taken modulo ``period``.

    Exact at the sample times; for a harmonic with 32 samples per period the error is
    ~3e-5 of its amplitude (h⁴ f⁗ · 9/384)."""
    h = period / samples
    u = np.mod(np.asarray(times, float), period) / h
    base = np.floor(u)
    u -= base
    index = (base.astype(int)[:, None] + np.arange(-1, 3)[None, :]) % samples
    weights = np.stack([-u * (u - 1) * (u - 2) / 6, (u + 1) * (u - 1) * (u - 2) / 2,
                        -(u + 1) * u * (u - 2) / 2, (u + 1) * u * (u - 1) / 6], axis=1)
    return index, weights


def _model(x, system, speeds, index, weights, names, settings, kind, run, pair=0):
    """The DTE of pair ``pair`` (an index) at the data points [m] and the worst solver status."""
    design = apply_overrides(system, dict(zip(names, x)))

    if kind == "dte":  # the history itself, not its statistics
        out = solve(at_speed(design, speeds[0]), settings, run)
        return jnp.sum(pair_statistic(out, "dte", pair)[index] * weights, axis=1), out["status"]
    stats = jax.vmap(functools.partial(steady_state, design, settings, run))(speeds)
    return pair_statistic(stats, f"{kind}_m", pair), jnp.max(stats["status"])


def _model_and_jacobian(x, system, speeds, index, weights, names, settings, kind, run, pair):
    """(model at the data [m], ∂model/∂x [m per unit of each name], status): forward mode."""
    def f(x):
        y, status = _model(x, system, speeds, index, weights, names, settings, kind, run, pair)
        return y, (y, status)

    jacobian, (y, status) = jax.jacfwd(f, has_aux=True)(x)
    return y, jacobian, status


# kept traced (``_traced``): every fit traced its forward-mode program again
_model_and_jacobian_jit = traced.jit(_model_and_jacobian, static_argnums=(5, 6, 7, 8, 9))


# --------------------------------------------------------------------------- the fit


@dataclass(frozen=True)
class FitResult:
    """Estimates and their 1σ uncertainty [unit of each name], the final normalised loss,
    every start's outcome, the data and the fitted model at the data points [m]."""

    names: tuple[str, ...]
    estimates: np.ndarray
    uncertainty: np.ndarray
    covariance: np.ndarray
    loss: float
    starts: list
    measurement: Measurement
    fitted: np.ndarray
    rpm: np.ndarray
    pair: str | None = None  # the mesh whose DTE was measured, where one was named

    def to_json(self) -> dict:
        return {
            "estimates": dict(zip(self.names, map(float, self.estimates))),
            "uncertainty": dict(zip(self.names, map(float, self.uncertainty))),
            "loss": self.loss,
            "starts": self.starts,
            "units": {name: unit(name) for name in self.names},
            "data": {"file": self.measurement.source, "kind": self.measurement.kind,
                     "points": len(self.measurement.points), "rpm": self.rpm.tolist(),
                     **({"pair": self.pair} if self.pair is not None else {})},
        }

    def to_xarray(self):
        """The fit as an ``xarray.Dataset`` (xarray is an optional dependency), each variable
        with its ``units``: ``measured_<kind>_m`` and ``fitted_<kind>_m`` over the data's
        ``time_s`` (a history) or ``rpm`` (a statistic per speed); ``estimates`` and
        ``uncertainty`` (1σ) over ``parameter``, ``covariance`` over (parameter, parameter_2),
        in the unit of each name (the ``unit`` coordinate; a variable over parameters of
        different units has no ``units``: ``_files.parameter_units``); every start's
        ``start_values`` and ``start_estimates`` (start, parameter), ``start_loss``,
        ``start_iterations`` and ``start_evaluations``. ``loss``, ``kind``, ``source`` (the
        data file), ``pair`` where named and, for a history, its speed ``rpm`` are attributes."""
        data, names = self.measurement, list(self.names)
        axis = "time_s" if data.kind == "dte" else "rpm"

        def per_start(key):
            return np.array([[s[key][n] for n in names] for s in self.starts], float).reshape(-1, len(names))

        variables = {f"measured_{data.kind}_m": data.values, f"fitted_{data.kind}_m": self.fitted,
                     "estimates": self.estimates, "uncertainty": self.uncertainty,
                     "covariance": self.covariance, "start_values": per_start("start"),
                     "start_estimates": per_start("estimate"),
                     **{f"start_{k}": np.array([s[k] for s in self.starts]) for k in
                        ("loss", "iterations", "evaluations")}}
        dims = {"estimates": ("parameter",), "uncertainty": ("parameter",),
                "covariance": ("parameter", "parameter_2"), "start_values": ("start", "parameter"),
                "start_estimates": ("start", "parameter"),
                **dict.fromkeys(("start_loss", "start_iterations", "start_evaluations"), ("start",))}
        attrs = {"loss": self.loss, "kind": data.kind, "source": data.source,
                 **({"pair": self.pair} if self.pair is not None else {}),
                 **({"rpm": float(self.rpm[0])} if data.kind == "dte" else {})}
        ds = dataset(variables, lambda k, _: dims.get(k, (axis,)),
                     {axis: data.points, "parameter": names, "parameter_2": names,
                      "start": np.arange(len(self.starts))}, attrs)
        return parameter_units(ds, names, {"estimates": lambda u: u, "uncertainty": lambda u: u,
                                           "start_values": lambda u: u, "start_estimates": lambda u: u,
                                           "covariance": lambda u: u if u == "1" else f"({u})^2"})

    def table(self, model: str, coupling: str, data: str) -> str:
        """The text ``gearjax fit`` prints: the estimates with their 1σ, the loss and the
        starts; ``data`` names the measurement file as given."""
        kind = self.measurement.kind
        speeds = ", ".join(f"{r:g}" for r in self.rpm)
        width = max(9, *map(len, self.names))
        of = f" of pair {self.pair}" if self.pair is not None else ""
        lines = [f"model: {model}, {len(self.measurement.points)} points of {kind}{of} from {data} at "
                 f"{speeds} rpm, {coupling} coupling",
                 f"{'parameter':<{width}} {'estimate':>13} {'1 sigma':>11}  unit"]
        lines += [f"{name:<{width}} {value:>13.6g} {sigma:>11.3g}  {unit(name)}"
                  for name, value, sigma in zip(self.names, self.estimates, self.uncertainty)]
        starts = ", ".join(f"{s['loss']:.3g} ({s['iterations']} iterations, {s['evaluations']} evaluations)"
                           for s in self.starts)
        lines.append(f"loss (mean squared residual / data {'variance' if kind == 'dte' else 'mean square'}) "
                     f"{self.loss:.4g}; starts: " + starts)
        return "\n".join(lines)

    def figure(self, title: str | None = None):
        """Measured vs fitted DTE (and the residual), a matplotlib Figure."""
        from ._plot import finish, legend_outside, new_figure

        data = self.measurement
        fig = new_figure(10.0, 6.5)
        top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
        history = data.kind == "dte"
        x = 1e3 * data.points if history else data.points
        measured, fitted = 1e6 * data.values, 1e6 * self.fitted
        if history:  # the offset is not fitted: show both about their means
            measured, fitted = measured - measured.mean(), fitted - fitted.mean()
        top.plot(x, measured, ".", ms=3, color="0.4", label="measured")
        top.plot(x, fitted, "-", lw=1.2, color="tab:red", label="fitted")
        label = {"dte": "DTE about its mean", "dte_rms": "DTE RMS", "dte_pp": "DTE peak-to-peak"}[data.kind]
        top.set(ylabel=f"{label} [µm]", title="measured vs fitted")
        legend_outside(top)
        bottom.plot(x, measured - fitted, ".", ms=3, color="tab:blue")
        bottom.set(xlabel="time [ms]" if history else "input speed [rpm]", ylabel="residual [µm]")
        text = ", ".join(f"{n} = {v:.4g} ± {s:.2g} {unit(n)}"
                         for n, v, s in zip(self.names, self.estimates, self.uncertainty))
        fig.suptitle((f"{title}: " if title else "") + text, fontsize="small")
        return finish(fig, (top, bottom))


def _free_angle_scale(names, b):
    """Unbounded angles move one radian per unit of z (the default scale, |start| or 1°,
    would make z of a phase depend on where it starts)."""
    scale = np.array([math.degrees(1.0) if n.endswith("_deg") and not np.isfinite(lo) and not np.isfinite(hi)
                      else s for n, lo, hi, s in zip(names, b.lo, b.hi, b.scale)])
    return dataclasses.replace(b, scale=scale)


def starting_points(names, nominal, bounds, count: int) -> np.ndarray:
    """``count`` deterministic starts [name units]: the first is the model's value; the
    others step ±0.7, ±1.4, … in z around it (a factor of 2 for a parameter bounded on one
    side), alternating in sign from parameter to parameter; phases without bounds are
    spread evenly over 0–360° instead."""
    b = _free_angle_scale(names, box(names, nominal, bounds))
    z0 = b.to_z(b.start)
    starts = []
    for k in range(count):
        step = 0.7 * ((k + 1) // 2) * (1 if k % 2 else -1)
        z = np.array([z0[j] + step * (-1) ** j for j in range(len(names))])
        x = np.array(b.to_x(z))
        for j, name in enumerate(names):
            if name.endswith("phase_deg") and name not in (bounds or {}):
                x[j] = (b.start[j] + 360.0 * k / count) % 360.0
        starts.append(x)
    return np.array(starts)


def _wrap_phases(names, x, bounds):
    """Unbounded phases reported in [0°, 360°)."""
    bounds = bounds or {}
    return np.array([v % 360.0 if n.endswith("phase_deg") and n not in bounds else v
                     for n, v in zip(names, x)])


def _residuals(y, measurement):
    r = y - measurement.values
    return r - r.mean() if measurement.kind == "dte" else r


def _normalised_loss(evaluate, b, norm: float):
    """``evaluate(x)`` → (r, ∂r/∂x, model) or None, as a loss of the box's z for
    ``minimise``: (SSE/norm, 2·J_zᵀr/norm, (x, evaluate(x))) with J_z = ∂r/∂x · dx/dz,
    or None when the solve fails or the gradient is not finite."""
    to_x, slope = jax.jit(b.to_x), jax.jit(jax.jacfwd(b.to_x))

    def loss(z):
        x = np.asarray(to_x(jnp.asarray(z)))
        result = evaluate(x)
        if result is None:
            return None
        r, jac = result[:2]
        grad = 2 * (jac @ np.asarray(slope(jnp.asarray(z)))).T @ r / norm
        value = float(r @ r) / norm
        return (value, grad, (x, result)) if np.isfinite(value) and np.all(np.isfinite(grad)) else None

    return loss


def fit(system, measurement: Measurement, names, *, rpm=None, bounds: dict | None = None,
        starts: int = 4, steps: int = 50, coupling: str = "full", pair: str | None = None,
        progress: bool | None = None, **options) -> FitResult:
    """Fit ``names`` (continuous parameters, in the unit of each name) to ``measurement``.

    **Arguments**
    - ``measurement``: from ``read_measurement`` (or a ``Measurement``).
    - ``rpm``: the speed of a time history (default: the model's); per-speed data carry
      their own speeds.
    - ``bounds``: {name: (lo, hi)} replacing ``_bounds.default_bounds``.
    - ``starts``: deterministic starting points (``starting_points``); the best is kept.
    - ``steps``: L-BFGS iterations (accepted steps) per start, at most; 50, more than the
      5–15 that a 2-parameter fit takes, leaves room for fits of more parameters.
    - ``pair``: the mesh whose DTE was measured, by name (None: the first pair): a history
      is fitted by that pair's ``pair_dte``, per-speed data by its statistic.
    - ``progress``: a bar on stderr over the starts with the best loss (default: when stderr
      is a terminal).
    - ``coupling`` and further keywords go to ``Settings`` (``cutoff_hz``, ``rtol``, …).

    Raises ``ModelError`` for bad input before anything is compiled and
    ``IntegrationError`` if the solve fails at a start or at the optimum.
    """
    names = tuple(names)
    if any(n.startswith("system.speed") for n in names):
        raise ModelError("system.speed_rpm cannot be fitted: the speed is the data's (--rpm for a history)")
    if not isinstance(starts, int) or starts < 1:
        raise ModelError(f"starts = {starts!r}; valid range: integer >= 1")
    if not isinstance(steps, int) or steps < 1:
        raise ModelError(f"steps = {steps!r}; valid range: integer >= 1")
    mesh = pair_index(system, pair, measurement.kind)
    history = measurement.kind == "dte"
    if history:
        speeds = check_speeds(rad_per_s_to_rpm(float(system.speed)) if rpm is None else rpm)
        if len(speeds) != 1:
            raise ModelError(f"rpm = {speeds.tolist()}; a time history is at one speed")
    elif rpm is not None:
        raise ModelError(f"{measurement.source}: rpm applies to a time history; per-speed data "
                         "carry their own speeds")
    else:
        speeds = check_speeds(measurement.points)
    p = len(names)
    offset = 1 if history else 0
    need = max(4, 2 * p + 1)
    if len(measurement.points) < need:
        raise ModelError(f"{measurement.source}: {len(measurement.points)} data points for {p} "
                         f"parameters; at least max(4, 2·{p} + 1) = {need} are needed")
    # The loss is normalised by the data's variance (history) or mean square (per speed):
    # without either, any model would be a "perfect" fit after 0 iterations.
    scale = float(np.mean(_residuals(np.zeros_like(measurement.values), measurement) ** 2))
    if not scale > (1e-12 * np.max(np.abs(measurement.values))) ** 2:
        what, norm = ((f"constant ({measurement.values[0]:g} m at all {len(measurement.values)} points)",
                       "variance") if history else ("0 at every speed", "mean square"))
        raise ModelError(f"{measurement.source}: column {measurement.column}: the measured DTE is {what}: "
                         f"nothing to fit (the loss is normalised by its {norm})")
    s = study(system, names, speeds, coupling=coupling, adjoint="forward", **options)
    nominal = s.nominal()
    # Checks the bounds' names and values before compiling.
    box(names, nominal, bounds)
    if history:
        first = at_speed(s.system, jnp.asarray(rpm_to_rad_per_s(speeds[0])))
        window = s.run.revolutions * 2 * np.pi / float(_driving_speed(first))
        index, weights = periodic_weights(measurement.points, window, s.run.samples)
    else:
        index, weights = np.zeros((1, 4), int), np.zeros((1, 4))
    arguments = (s.system, jnp.asarray(rpm_to_rad_per_s(speeds)), jnp.asarray(index), jnp.asarray(weights),
                 names, s.settings, measurement.kind, s.run, mesh)

    def evaluate(x):
        y, jac, status = jax.device_get(_model_and_jacobian_jit(jnp.asarray(x, float), *arguments))
        if int(status) != 0:
            return None
        return _residuals(y, measurement), (jac - jac.mean(axis=0)) if history else jac, y

    n = len(measurement.points)
    outcomes, best = [], None
    with Progress(starts, sys.stderr.isatty() if progress is None else progress, "starts") as bar:
        for x0 in starting_points(names, nominal, bounds, starts):
            b = _free_angle_scale(names, box(names, x0, bounds))
            # The adaptive solve scatters the loss by ~1e-4 of it at rtol = 1e-5 (yu2017, 800
            # points) and by ~rtol² near 0: differences below that are noise, not progress.
            minimum = minimise(_normalised_loss(evaluate, b, n * scale), b.to_z(b.start), steps=steps,
                               method="lbfgs", noise=10 * s.settings.rtol, floor=s.settings.rtol ** 2)
            if minimum is None:
                check_status(1, f"the start {dict(zip(names, x0.tolist()))}")
            x = _wrap_phases(names, minimum.aux[0], bounds)
            outcomes.append({"start": dict(zip(names, map(float, x0))),
                             "estimate": dict(zip(names, map(float, x))), "loss": minimum.loss,
                             "iterations": minimum.iterations, "evaluations": minimum.evaluations})
            if best is None or minimum.loss < best.loss:
                best = minimum
            bar.advance(loss=f"{best.loss:.4g}")
    x, (_, jac, fitted) = _wrap_phases(names, best.aux[0], bounds), best.aux[1]
    sse = best.loss * n * scale
    dof = n - p - offset
    sigma2 = sse / dof
    try:
        covariance = sigma2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        raise ModelError(f"the parameters {list(names)} are not identifiable from {measurement.source}: "
                         "the Jacobian of the residuals is singular at the optimum") from None
    return FitResult(names, x, np.sqrt(np.diag(covariance)), covariance, best.loss, outcomes,
                     measurement, fitted, speeds, pair)

