"""Design sensitivities: exact d(response)/d(parameter) of the steady-state dynamics by
reverse-mode autodiff through the steady-state solve: implicit, through the harmonic
balance's solution R(Q) = 0 (the default engine, docs/theory.md §13.5), or through the time
integration.

**The time engine's adjoint.** ``jax.grad`` differentiates the discretised solve: the gradient is exact
for the computed response, which is what finite differences of ``gearjax simulate`` see.
The default, ``Settings(adjoint="stored")``, is a discrete adjoint over the solve's
accepted steps (``gearjax._integrate``); it gives diffrax's ``RecursiveCheckpointAdjoint``
gradient (``adjoint="recursive"``) to round-off in less time. Its cost does not grow
with the number of parameters — on ``yu2017`` at 420 rpm ~4 forward solves for any count
(``benchmarks/gradients.py``), where forward mode (``Settings(adjoint="forward")``)
costs about one solve per parameter and wins only below ~4 of them. The continuous
adjoint (``BacksolveAdjoint``) is ruled out: it re-integrates the damped state backwards
in time, where the damped modes grow, over a settling time of many decay constants.

**Smoothness.** kg(t) has kinks in t (contact lines entering and leaving), but the
kinks move continuously with the parameters and the RMS over whole periods integrates
over them, so the responses are smooth in every continuous parameter. Three things are
not: (1) ``reduce="max"`` over speeds, whose gradient is that of the maximising speed
and jumps where that speed changes; (2) parameters that change the static plan (teeth:
the hunting period), rejected here; (3) a response near the solver's tolerance: the
adaptive step sequence is frozen in the gradient but moves under finite differences,
so FD comparisons need tolerances well below the sensitivity being checked
(``rtol=1e-8`` resolves relative sensitivities of 1e-4 on ``yu2017``).

**Folds.** A mesh with backlash has no derivative at a fold (turning point) of its response
curve: there the harmonic-balance Jacobian that the implicit gradient solves with is singular.
The harmonic engine's steady state reports how near a fold it is (``fold_margin``, a real
Floquet multiplier's distance from +1) and the study fails such a speed with status
``_simulate.AT_FOLD`` (docs/theory.md §15.5) rather than return a number.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ._files import dataset, parameter_units
from ._simulate import check_status
from ._study import study, value_and_grad
from ._units import si_unit


@dataclass(frozen=True)
class Sensitivity:
    """A response [SI] and its gradient: ``gradient`` per SI unit of each parameter
    (per m for ``…_um``, per rad for ``…_deg``), ``gradient_per_unit`` per unit of its name."""

    names: tuple[str, ...]
    values: dict
    value: float
    gradient: dict
    gradient_per_unit: dict
    response: str
    reduce: str
    rpm: np.ndarray
    pair: str | None = None  # the mesh of the response, where one was named

    def to_json(self) -> dict:
        return {"value": self.value, "gradient": self.gradient,
                "gradient_per_unit": self.gradient_per_unit, "parameters": self.values,
                "response": self.response, "reduce": self.reduce, "rpm": self.rpm.tolist(),
                **({"pair": self.pair} if self.pair is not None else {})}

    def to_xarray(self):
        """The sensitivities as an ``xarray.Dataset`` over ``parameter`` (xarray is an optional
        dependency): ``values`` (the parameters', in the unit of each name: the ``unit``
        coordinate), ``gradient`` (per SI unit) and ``gradient_per_unit`` (per unit of the
        name), each with its ``units`` where the parameters share one (``_files.parameter_units``);
        the speeds as the coordinate ``rpm``; ``value`` (the response [SI]), ``response``,
        ``reduce``, ``unit`` (the response's) and ``pair`` where named are attributes."""
        from ._optimise import response_unit  # _optimise builds on the studies this module does

        names = list(self.names)
        response = response_unit(self.response) or "1"

        def per(u):  # the response's unit per the parameter's
            return response if u in ("1", "") else f"{response}/{u}"

        per_parameter = ("values", "gradient", "gradient_per_unit")
        ds = dataset({k: [getattr(self, k)[n] for n in names] for k in per_parameter},
                     lambda k, _: ("parameter",), {"parameter": names, "rpm": self.rpm},
                     {"value": self.value, "response": self.response, "reduce": self.reduce, "unit": response,
                      **({"pair": self.pair} if self.pair is not None else {})})
        return parameter_units(ds, names, {"values": lambda u: u, "gradient": lambda u: per(si_unit(u)),
                                           "gradient_per_unit": per})

    def table(self, model: str, coupling: str) -> str:
        """The text ``gearjax sensitivity`` prints: the response, then a row per parameter."""
        speeds = ", ".join(f"{r:g}" for r in self.rpm)
        width = max(map(len, self.names))
        of = f" of pair {self.pair}" if self.pair is not None else ""
        lines = [f"model: {model}, {self.response}{of} ({self.reduce} over {speeds} rpm), "
                 f"{coupling} coupling: {self.value:.6e} [SI]",
                 f"{'parameter':<{width}} {'value':>13} {'d/d(SI unit)':>14} {'d/d(name unit)':>15}"]
        lines += [f"{name:<{width}} {self.values[name]:>13.6g} {self.gradient[name]:>14.6e} "
                  f"{self.gradient_per_unit[name]:>15.6e}" for name in self.names]
        return "\n".join(lines)


def sensitivity(system, names, rpm=None, *, response: str = "dte_rms", reduce: str = "mean",
                coupling: str = "full", pair: str | None = None, **options) -> Sensitivity:
    """d(response)/d(parameter) of ``system`` at speeds ``rpm`` [rpm] (default: its own).

    **Arguments**
    - ``names``: continuous parameter names (``gearjax parameters MODEL``).
    - ``response``: ``_study.RESPONSES`` (``dte_rms`` [m], ``mesh_force_rms`` [N],
      ``gamma_oloa`` […]); ``reduce``: ``mean``, ``max`` or ``rms`` over the speeds.
    - ``pair``: the mesh of the response by name (None: the first pair); in a train, the
      gradient of one stage's response with respect to any stage's parameters.
    - ``coupling`` and further keywords go to ``Settings``.

    Raises ``IntegrationError`` if the solve fails, or, for a mesh with backlash by harmonic
    balance, at a fold of its response curve, where the response is not differentiable
    (``_simulate.at_fold``).
    """
    subject = study(system, names, rpm, response=response, reduce=reduce, coupling=coupling, pair=pair,
                    **options)
    x0 = subject.nominal()
    (value, status), grad = jax.device_get(value_and_grad(subject)(jnp.asarray(x0)))
    check_status(status, f"the {response} response" + (f" of pair {pair}" if pair is not None else ""))
    per_unit = np.asarray(grad, float)
    per_si = per_unit / subject.to_si()
    return Sensitivity(
        names=subject.names, values=dict(zip(subject.names, x0.tolist())), value=float(value),
        gradient=dict(zip(subject.names, per_si.tolist())),
        gradient_per_unit=dict(zip(subject.names, per_unit.tolist())),
        response=response, reduce=reduce, rpm=subject.rpm, pair=pair,
    )
