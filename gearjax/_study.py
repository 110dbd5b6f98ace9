"""A design study: a scalar response of the steady-state dynamics as a pure function of
named parameters (the dotted ``--set`` names), for sensitivities, fits and optimisation.

The response maps the per-sample ``_steady.steady_state`` over the study's
speeds in sequence (``lax.map``: reverse mode through a ``vmap`` of diffrax solves whose
save times differ per speed trips diffrax's save-time check); the static plan (retained
modes, step budget, analysed window) is fixed once at the nominal design, so the response
is a smooth function of every continuous parameter (docs/theory.md §7–10). Teeth change the
hunting period and so the plan: they are discrete and sweep by batching (``_grid``), not
by gradients.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from . import _traced as traced
from ._bounds import Box
from ._overrides import apply_overrides, parameter
from ._simulate import Plan, Settings, at_fold, pair_names, plan
from ._steady import steady_state
from ._units import rad_per_s_to_rpm, rpm_to_rad_per_s
from ._validation import ModelError

RESPONSES = {
    # name: (statistic, gear index or None, needs both couplings)
    "dte_rms": ("dte_rms_m", None, False),
    "dte_pp": ("dte_pp_m", None, False),
    "mesh_force_rms": ("mesh_force_rms_n", None, False),
    "loa_rms": ("loa_rms_m", 0, False),
    "oloa_rms": ("oloa_rms_m", 0, False),
    "loa_rms_driven": ("loa_rms_m", 1, False),
    "oloa_rms_driven": ("oloa_rms_m", 1, False),
    "gamma_loa": ("loa_rms_m", 0, True),
    "gamma_oloa": ("oloa_rms_m", 0, True),
}
"""Per-speed responses [SI]: RMS about the mean or peak-to-peak over whole hunting periods
(docs/theory.md §10); LOA/OLOA of the driving gear unless ``_driven``; Γ of Eq. 31."""

PAIR_STATISTICS = {"dte": "pair_dte", "dte_rms_m": "pair_dte_rms_m", "dte_pp_m": "pair_dte_pp_m",
                   "mesh_force_rms_n": "pair_mesh_force_rms_n"}
"""The first pair's outputs with every pair's counterpart (``_steady.statistics``, the
histories of ``_simulate.solve``): the responses a train's other pairs have. Gear-centre
responses (LOA, OLOA, Γ) are the first pair's only."""


def pair_index(system, pair: str | None, response: str | None = None) -> int:
    """The index of the pair named ``pair`` (``_simulate.pair_names``; None: the first), and
    a check that ``response`` (a ``RESPONSES`` name, or a ``PAIR_STATISTICS`` key) exists for
    that pair. Unknown names raise ``ModelError`` listing the valid ones."""
    names = pair_names(system)
    if pair is None:
        return 0
    if pair not in names:
        raise ModelError(f"pair = {pair!r}; valid names: {', '.join(names)}")
    index = names.index(pair)
    key, gear, _ = RESPONSES.get(response, (response, None, False))
    if index > 0 and response is not None and (gear is not None or key not in PAIR_STATISTICS):
        valid = [r for r, (k, g, _) in RESPONSES.items() if g is None and k in PAIR_STATISTICS]
        raise ModelError(f"response = {response!r} is the first pair's ({names[0]!r}) only; for "
                         f"pair = {pair!r} the responses are {', '.join(valid)}")
    return index


def pair_statistic(stats, key: str, index: int):
    """``stats[key]`` of pair ``index``: the first pair's own key (exactly today's numbers),
    another pair's column of its ``PAIR_STATISTICS`` counterpart (pairs on the last axis)."""
    return stats[key] if index == 0 else stats[PAIR_STATISTICS[key]][..., index]


REDUCTIONS = ("mean", "max", "rms")
"""How a band of speeds becomes one number. ``max`` is not differentiable where the
maximising speed changes: its gradient is that of the response at the maximising speed."""


def _reduce(values, how):
    if how == "mean":
        return jnp.mean(values)
    if how == "max":
        return jnp.max(values)
    return jnp.sqrt(jnp.mean(values**2))


def _unit_to_si(system, name) -> float:
    """SI per unit of ``name`` (e.g. 1e-6 for ``…_um``), from its first target leaf."""
    return parameter(system, name).targets[0][2]


def check_names(system, names, what="parameter") -> tuple[str, ...]:
    """Validated, de-duplicated continuous parameter names (teeth are discrete)."""
    names = tuple(names)
    if not names:
        raise ModelError(f"no {what}s given; gearjax parameters MODEL lists the names")
    for name in names:
        if parameter(system, name).integer:
            raise ModelError(f"{name} is a whole number of teeth, not a continuous parameter; "
                             "sweep it with --param (batched over discrete values) instead")
        if names.count(name) > 1:
            raise ModelError(f"{what} {name!r} given twice")
    return names


def check_speeds(rpm) -> np.ndarray:
    rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
    if rpm.ndim != 1 or len(rpm) == 0 or np.any(~np.isfinite(rpm)) or np.any(rpm <= 0):
        raise ModelError(f"rpm = {rpm.tolist()}; valid: one or more finite speeds > 0 rpm")
    return rpm


@dataclass(frozen=True, eq=False)
class Study:
    """``response`` of pair ``pair`` (an index of ``system.pairs``) of ``system`` over speeds
    ``rpm``, as a function of ``names``.

    ``values`` are in the unit of each name (µm, deg, N/m, …). Build with ``study``.
    """

    system: object
    names: tuple[str, ...]
    rpm: np.ndarray
    response: str
    reduce: str
    settings: Settings
    run: Plan
    pair: int = 0

    def nominal(self) -> np.ndarray:
        """The parameters' values in ``system`` [unit of each name]."""
        return np.array([parameter(self.system, n).get(self.system) for n in self.names])

    def to_si(self) -> np.ndarray:
        """SI per unit of each name: d/d(SI) = d/d(name unit) / to_si."""
        return np.array([_unit_to_si(self.system, n) for n in self.names])

    def design(self, values):
        """The system with the parameters set to ``values`` (tracers allowed)."""
        return apply_overrides(self.system, dict(zip(self.names, values)))

    def _stats(self, system, coupling):
        settings = dataclasses.replace(self.settings, coupling=coupling)
        one = functools.partial(steady_state, system, settings, self.run)
        return jax.lax.map(one, jnp.asarray(rpm_to_rad_per_s(self.rpm)))

    def per_speed(self, values):
        """(response per speed, solver status per speed): pure JAX in ``values``."""
        key, gear, both = RESPONSES[self.response]
        system = self.design(values)
        full = self._stats(system, "full" if both else self.settings.coupling)
        value = pair_statistic(full, key, self.pair) if gear is None else full[key][:, gear]
        # a gradient at a fold of a mesh with backlash is singular: a failure of its own
        status = at_fold(full)
        if both:
            simple = self._stats(system, "simplified")
            reference = simple[key][:, gear]
            value = (value - reference) / value
            status = jnp.maximum(status, at_fold(simple))
        return value, status

    def __call__(self, values):
        """(scalar response, worst solver status): pure JAX, differentiable in ``values``."""
        value, status = self.per_speed(values)
        return _reduce(value, self.reduce), jnp.max(status)

    def static(self) -> tuple:
        """Every field but the system, hashable: what a traced program of the study is keyed by."""
        return (self.names, tuple(self.rpm.tolist()), self.response, self.reduce, self.settings,
                self.run, self.pair)


def _value_and_grad(z, system, box, static):
    """((response, status), d response/dz) of the ``Study`` of ``system`` and ``static``
    (``Study.static``) at z: the parameters themselves, or their unconstrained coordinates
    in the bounds ``box`` (``Box``'s fields) where given."""
    names, rpm, *rest = static
    subject = Study(system, names, np.asarray(rpm), *rest)
    to_x = (lambda z: z) if box is None else Box(*box).to_x
    return jax.value_and_grad(lambda z: subject(to_x(z)), has_aux=True)(z)


# kept traced (``_traced``): the reverse-mode program of a harmonic-balance study takes seconds
# to trace, which every sensitivity and optimisation run paid again
_value_and_grad_jit = traced.jit(_value_and_grad, static_argnums=(3,))


def value_and_grad(subject: Study, box: Box | None = None):
    """The jitted z ↦ ((response, status), d response/dz) of ``subject`` [per name unit]: z the
    parameters, or with ``box`` their unconstrained coordinates (``Box.to_x``)."""
    fields = None if box is None else (box.lo, box.hi, box.start, box.scale)
    return lambda z: _value_and_grad_jit(z, subject.system, fields, subject.static())


def study(system, names, rpm=None, *, response: str = "dte_rms", reduce: str = "mean",
          coupling: str = "full", pair: str | None = None, **options) -> Study:
    """A ``Study`` of ``response`` reduced over speeds ``rpm`` (default: the model's speed).

    **Arguments**
    - ``names``: parameter names (``gearjax parameters MODEL``), continuous ones only.
    - ``response``: one of ``RESPONSES``; ``reduce``: one of ``REDUCTIONS``.
    - ``pair``: the mesh whose response it is, by name (``_simulate.pair_names``; None: the
      first pair). A train's other pairs have the DTE and mesh-force responses.
    - ``coupling``: "full" or "simplified" (Γ responses run both); further keywords
      go to ``Settings`` (``cutoff_hz``, ``rtol``, ``adjoint``, …).
    """
    if response not in RESPONSES:
        raise ModelError(f"response = {response!r}; valid values: {', '.join(RESPONSES)}")
    if reduce not in REDUCTIONS:
        raise ModelError(f"reduce = {reduce!r}; valid values: {', '.join(REDUCTIONS)}")
    if coupling not in ("full", "simplified"):
        raise ModelError(f"coupling = {coupling!r}; valid values: full, simplified")
    index = pair_index(system, pair, response)
    names = check_names(system, names)
    rpm = check_speeds(rad_per_s_to_rpm(float(system.speed)) if rpm is None else rpm)
    settings = Settings(coupling=coupling, **options)
    run = plan(system, settings, rpm_to_rad_per_s(rpm), varied=names)
    return Study(system, names, rpm, response, reduce, settings, run, index)
