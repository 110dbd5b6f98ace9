"""Gradient-based design optimisation: minimise a ``Study`` response (by default the DTE
RMS averaged over a band of speeds) over chosen continuous parameters within bounds.

optax's adam moves the unconstrained z of ``_bounds.box`` (each parameter stays inside
its interval by construction), on the objective divided by its starting value, so that
one learning rate suits DTE in metres and mesh forces in newtons alike. Each step is one
reverse-mode gradient of the real solve (``_study``); every step's solver status is
checked. The best design seen is kept, not the last: adam does not descend monotonically.

The result is then confirmed by an independent re-simulation: ``gearjax.sweep`` of the
starting and the best design over the same speeds, the ordinary sweep path with its own
plan, not the ``Study`` that was differentiated.
"""

from __future__ import annotations

import itertools
import math
import sys
from dataclasses import dataclass, field, replace

import jax
import jax.numpy as jnp
import numpy as np

from ._bounds import box
from ._files import dataset, parameter_units
from ._minimise import minimise
from ._overrides import apply_overrides, parameter
from ._progress import Progress
from ._simulate import check_status
from ._study import (
    RESPONSES,
    _reduce,
    check_names,
    check_speeds,
    pair_index,
    pair_statistic,
    study,
    value_and_grad,
)
from ._sweep import SweepResult, sweep
from ._units import rad_per_s_to_rpm
from ._validation import IntegrationError, ModelError


def response_unit(response: str) -> str:
    """SI unit of a ``RESPONSES`` entry ("m", "N", or "" for Γ)."""
    key, _, both = RESPONSES[response]
    return "" if both else {"m": "m", "n": "N"}[key.rsplit("_", 1)[1]]


def per_speed(result: SweepResult, response: str, pair: int = 0) -> np.ndarray:
    """``response`` of pair ``pair`` (an index) at each speed of a sweep [SI]: the sweep's
    counterpart of ``Study.per_speed`` (Γ from a ``coupling="both"`` sweep)."""
    key, gear, both = RESPONSES[response]
    if both:
        return np.asarray(getattr(result, "gamma_" + key.removesuffix("_rms_m")))[:, gear]
    if gear is None:
        return np.asarray(pair_statistic(result.stats, key, pair))
    return np.asarray(result.stats[key])[:, gear]


@dataclass(frozen=True)
class OptimisationResult:
    """An optimisation run: objective values [SI] and parameters [unit of each name].

    ``final`` and ``parameters`` are the best iterate; ``history`` holds every step
    ({"step", "objective", "parameters"}); ``check`` the re-simulation by
    ``gearjax.sweep`` of the start and the best design ({"initial", "final",
    "improved", "initial_per_speed", "final_per_speed"}), whose sweeps are ``before``
    and ``after``.
    """

    response: str
    reduce: str
    rpm: np.ndarray
    names: tuple[str, ...]
    initial: float
    final: float
    initial_parameters: dict
    parameters: dict
    history: list
    best_step: int
    check: dict | None = None
    before: SweepResult | None = field(default=None, repr=False)
    after: SweepResult | None = field(default=None, repr=False)
    pair: str | None = None  # the mesh of the response, where one was named

    @property
    def unit(self) -> str:
        return response_unit(self.response)

    def _index(self) -> int:
        """The index of ``pair`` among the re-simulated pairs (0: the first)."""
        return 0 if self.pair is None else self.before.pair_names.index(self.pair)

    def to_json(self) -> dict:
        out = {"objective": self.response, "reduce": self.reduce, "unit": self.unit,
               "rpm": self.rpm.tolist(), "initial": self.initial, "final": self.final,
               "best_step": self.best_step, "parameters": self.parameters,
               "initial_parameters": self.initial_parameters, "history": self.history}
        if self.pair is not None:
            out["pair"] = self.pair
        if self.check is not None:
            out["check"] = self.check
        return out

    def to_xarray(self):
        """The run as an ``xarray.Dataset`` (xarray is an optional dependency), each variable
        with its ``units``: ``objective`` [the response's unit] and ``parameter_value`` over
        ``step`` (× ``parameter``); ``initial_parameters`` and ``parameters`` (the best
        iterate's) over ``parameter``, in the unit of each name (the ``unit`` coordinate; a
        variable over parameters of different units has no ``units``:
        ``_files.parameter_units``); with the re-simulation, ``initial_per_speed`` and
        ``final_per_speed`` over ``rpm``. ``response``, ``reduce``, ``unit``, ``initial``,
        ``final``, ``best_step``, ``pair`` where named and the re-simulation's ``check_initial``,
        ``check_final`` and ``check_improved`` (1 or 0) are attributes."""
        names = list(self.names)
        variables = {"objective": [h["objective"] for h in self.history],
                     "parameter_value": np.array([[h["parameters"][n] for n in names] for h in self.history],
                                                 float).reshape(-1, len(names)),
                     "initial_parameters": [self.initial_parameters[n] for n in names],
                     "parameters": [self.parameters[n] for n in names]}
        attrs = {"response": self.response, "reduce": self.reduce, "unit": self.unit,
                 "initial": self.initial, "final": self.final, "best_step": self.best_step,
                 **({"pair": self.pair} if self.pair is not None else {})}
        if self.check is not None:
            variables |= {k: self.check[k] for k in ("initial_per_speed", "final_per_speed")}
            attrs |= {"check_initial": self.check["initial"], "check_final": self.check["final"],
                      "check_improved": int(self.check["improved"])}
        dims = {"objective": ("step",), "parameter_value": ("step", "parameter"),
                "initial_per_speed": ("rpm",), "final_per_speed": ("rpm",)}
        ds = dataset(variables, lambda k, _: dims.get(k, ("parameter",)),
                     {"step": [h["step"] for h in self.history], "parameter": names, "rpm": self.rpm},
                     attrs, units=dict.fromkeys(("objective", "initial_per_speed", "final_per_speed"),
                                                self.unit or "1"))
        return parameter_units(ds, names, dict.fromkeys(("parameter_value", "initial_parameters",
                                                         "parameters"), lambda u: u))

    def table(self, model: str, coupling: str) -> str:
        """The text ``gearjax optimise`` prints: every step, the change and the re-simulation."""
        scale, unit = display_scale(self.unit)
        speeds = ", ".join(f"{r:g}" for r in self.rpm)
        width = max(12, *map(len, self.names))
        of = f" of pair {self.pair}" if self.pair is not None else ""
        lines = [f"model: {model}, {self.reduce} {self.response}{of} over {speeds} rpm, {coupling} "
                 f"coupling ({unit or 'dimensionless'})",
                 f"{'step':>4} {'objective':>12}" + "".join(f" {n:>{width}}" for n in self.names)]
        lines += [f"{h['step']:>4} {scale * h['objective']:>12.6g}"
                  + "".join(f" {h['parameters'][n]:>{width}.6g}" for n in self.names) for h in self.history]
        change = (self.final - self.initial) / abs(self.initial) if self.initial else 0.0
        lines.append(f"initial {scale * self.initial:.6g} {unit}, final {scale * self.final:.6g} {unit} "
                     f"({100 * change:+.2f} %) at step {self.best_step}")
        check = self.check
        lines.append(f"re-simulated with gearjax sweep: initial {scale * check['initial']:.6g} {unit}, final "
                     f"{scale * check['final']:.6g} {unit}: "
                     f"{'improved' if check['improved'] else 'NOT improved'}")
        return "\n".join(lines)

    def figure(self, title: str | None = None):
        """The objective per step, and the response over speed before and after
        (from the re-simulation). Returns a matplotlib ``Figure``."""
        from ._plot import finish, legend_outside, new_figure

        scale, unit = display_scale(self.unit)
        panels = 2 if self.before is not None else 1
        fig = new_figure(5.5 * panels, 4.5)
        axes = fig.subplots(1, panels, squeeze=False)[0]
        steps = [h["step"] for h in self.history]
        axes[0].plot(steps, [scale * h["objective"] for h in self.history], marker=".")
        axes[0].plot([self.best_step], [scale * self.final], "*", ms=12, color="tab:red", label="best")
        label = f"{self.reduce} {self.response}" + (f" [{unit}]" if unit else "")
        axes[0].set(xlabel="optimisation step", ylabel=label, title="objective")
        axes[0].xaxis.get_major_locator().set_params(integer=True)
        legend_outside(axes[0])
        if self.before is not None:
            for result, name in ((self.before, "initial design"), (self.after, "optimised design")):
                axes[1].plot(self.rpm, scale * per_speed(result, self.response, self._index()),
                             marker=".", label=name)
            axes[1].set(xlabel="input speed [rpm]", title="re-simulated (gearjax.sweep)",
                        ylabel=self.response + (f" [{unit}]" if unit else ""))
            legend_outside(axes[1])
        return finish(fig, axes, title)


def display_scale(unit: str) -> tuple[float, str]:
    """Metres are shown in µm, other units as they are."""
    return (1e6, "µm") if unit == "m" else (1.0, unit)


def descend(value_and_grad, z0, *, steps: int, learning_rate: float, tol: float, progress=False):
    """adam (``_minimise.minimise``) on ``value_and_grad(z) → ((value, status), dvalue/dz)``
    from ``z0``.

    Runs at most ``steps`` updates and stops early once the objective changes by less
    than ``tol`` relative to the start. Returns the (z, value) of every step; raises
    ``IntegrationError`` at the first failed solve or non-finite gradient.
    """
    step = itertools.count()

    def evaluate(z):
        k = next(step)
        (value, status), grad = jax.device_get(value_and_grad(z))
        check_status(status, f"optimisation step {k}")
        if not np.all(np.isfinite(grad)):
            raise IntegrationError(f"optimisation step {k}: the gradient is not finite ({grad.tolist()})")
        return float(value), grad, None

    with Progress(steps + 1, progress, "steps") as bar:
        minimum = minimise(evaluate, z0, steps=steps, method="adam", learning_rate=learning_rate,
                           tol=tol, on_step=lambda k, value: bar.advance(objective=f"{value:.6g}"))
    return minimum.path


def optimise(system, names, rpm=None, *, bounds: dict | None = None, response: str = "dte_rms",
             reduce: str = "mean", steps: int = 25, learning_rate: float = 0.2, tol: float = 1e-4,
             coupling: str = "full", check: bool = True, progress: bool | None = None,
             pair: str | None = None, **options) -> OptimisationResult:
    """Minimise ``response`` reduced over speeds ``rpm`` [rpm] by changing ``names``.

    **Arguments**
    - ``names``: continuous parameter names (``gearjax parameters MODEL``); the search
      starts at their values in ``system``.
    - ``bounds``: {name: (lo, hi)} in the unit of each name (default
      ``_bounds.default_bounds``: ≥ 0 for sizes, signed angles, (0, 1) damping ratios);
      a start on or outside its bounds is moved inside (``_bounds.box``).
    - ``response``: a ``_study.RESPONSES`` name (default the DTE RMS);
      ``reduce``: "mean", "max" or "rms" over the speeds; ``pair``: the mesh of the
      response by name (None: the first pair).
    - ``steps``: adam updates at most; ``learning_rate``: adam's step in z (a bounded
      parameter's logit, a one-sided one's log, a free one in units of its start), i.e.
      about how far each parameter moves per step; ``tol``: stop once a step changes the
      objective by less than this fraction of its start.
    - ``check``: re-simulate the start and the best design with ``gearjax.sweep``.
    - ``coupling`` and further keywords go to ``Settings`` (``cutoff_hz``, ``rtol``, …).

    Raises ``ModelError`` for bad input (before anything is compiled) and
    ``IntegrationError`` if any solve fails.
    """
    for name, value, valid, allowed in (
            ("steps", steps, isinstance(steps, int) and steps >= 1, "integer >= 1"),
            ("learning_rate", learning_rate, math.isfinite(learning_rate) and learning_rate > 0, "> 0"),
            ("tol", tol, math.isfinite(tol) and tol >= 0, ">= 0")):
        if not valid:
            raise ModelError(f"{name} = {value!r}; valid range: {allowed}")
    pair_index(system, pair, response)
    names = check_names(system, names)
    rpm = check_speeds(rad_per_s_to_rpm(float(system.speed)) if rpm is None else rpm)
    # the bounds are checked before the study's plan (a modal analysis) is made
    space = box(names, [parameter(system, n).get(system) for n in names], bounds)
    subject = study(system, names, rpm, response=response, reduce=reduce, coupling=coupling, pair=pair,
                    **options)
    loss = value_and_grad(subject, space)
    if progress is None:
        progress = sys.stderr.isatty()
    visited = descend(loss, space.to_z(space.start), steps=steps, learning_rate=learning_rate,
                       tol=tol, progress=progress)
    history = [{"step": k, "objective": value,
                "parameters": dict(zip(names, np.asarray(space.to_x(z), float).tolist()))}
               for k, (z, value) in enumerate(visited)]
    best = min(range(len(history)), key=lambda k: history[k]["objective"])
    result = OptimisationResult(
        response=response, reduce=reduce, rpm=rpm, names=names,
        initial=history[0]["objective"], final=history[best]["objective"],
        initial_parameters=history[0]["parameters"], parameters=history[best]["parameters"],
        history=history, best_step=best, pair=pair)
    return resimulate(system, result, coupling=coupling, **options) if check else result


def resimulate(system, result: OptimisationResult, *, coupling: str = "full", **options):
    """``result`` with ``check`` filled in: the start and the best design swept with
    ``gearjax.sweep`` over the same speeds, reduced as the objective was."""
    both = RESPONSES[result.response][2]
    index = pair_index(system, result.pair, result.response)
    values = []
    runs = []
    for parameters in (result.initial_parameters, result.parameters):
        run = sweep(apply_overrides(system, parameters), result.rpm, coupling="both" if both else coupling,
                    progress=False, **options)
        runs.append(run)
        values.append(per_speed(run, result.response, index))
    initial, final = (float(_reduce(jnp.asarray(v), result.reduce)) for v in values)
    check = {"initial": initial, "final": final, "improved": final < initial,
             "initial_per_speed": values[0].tolist(), "final_per_speed": values[1].tolist()}
    return replace(result, check=check, before=runs[0], after=runs[1])
