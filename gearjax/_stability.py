"""Parametric stability of the mesh over speed: the largest Floquet multiplier |μ|max of the
variational equations of the time-varying mesh stiffness, the map of parametric instability.

The test needs only the monodromy matrix over one mesh period (``_harmonic.floquet_max``;
docs/theory.md §13.4), not the steady state: each point is one modal reduction
(``_dynamics.reduce``) and one monodromy over a mesh period, vmapped over the speeds and,
with a parameter axis, over its values (set by ``apply_overrides`` inside the vmapped
function, as ``_grid`` sets a grid's parameters). The plan (retained modes, the harmonic
grid whose band-limited kg enters the test) is fixed once, by ``_simulate.plan`` with
``method="harmonic"`` on the concrete system at all the speeds: at the ends of a continuous
parameter's range too. A whole number of teeth changes the plan, so each of its values gets
its own. A point is stable where |μ|max ≤ 1 + ``_harmonic.UNSTABLE``: there the periodic
steady state that ``method="harmonic"`` computes is the one the gears settle to; where it is
not, a parametric resonance of the mesh makes the response grow or settle elsewhere.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from . import _traced as traced
from ._dynamics import reduce
from ._files import dataset
from ._grid import _group_plan, axes
from ._harmonic import UNSTABLE, floquet_max
from ._overrides import apply_overrides
from ._progress import Progress
from ._simulate import Plan, Settings, check_dynamics_memory
from ._steady import at_speed
from ._study import check_speeds
from ._units import rpm_to_rad_per_s, unit
from ._validation import ModelError


def _multipliers(system, names, values, speeds, run: Plan):
    """|μ|max of each (parameter values, speed [rad/s]) point; ``names`` are traced here."""

    def one(v, speed):
        design = apply_overrides(system, dict(zip(names, v))) if names else system
        reduced = reduce(at_speed(design, speed), run.n_rigid, run.n_keep, run.bearing_ritz)
        return floquet_max(reduced, run.grid)

    return jax.vmap(one)(values, speeds)


_multipliers_jit = traced.jit(_multipliers, static_argnums=(1, 4))


@dataclass(frozen=True)
class StabilityResult:
    """|μ|max over speeds ``rpm`` [rpm], and over the values of ``param`` if one was given.

    ``floquet_max``: shaped (n_rpm,), or (n_values, n_rpm) with a parameter axis (``values``,
    in the unit of the name); ``stable`` is ``floquet_max`` ≤ 1 + ``_harmonic.UNSTABLE``
    (False where it is NaN). ``harmonics``: the retained mesh harmonics, ``modes`` the
    retained modes (one per plan: per value of a teeth parameter).
    """

    rpm: np.ndarray
    floquet_max: np.ndarray
    harmonics: tuple[int, ...]
    modes: tuple[int, ...]
    param: str | None = None
    values: np.ndarray | None = None

    @property
    def stable(self) -> np.ndarray:
        return np.asarray(self.floquet_max) <= 1 + UNSTABLE

    def to_json(self) -> dict:
        out = {"rpm": np.asarray(self.rpm, float).tolist(),
               "floquet_max": np.asarray(self.floquet_max, float).tolist(),
               "stable": self.stable.tolist(), "limit": 1 + UNSTABLE,
               "harmonics": list(self.harmonics), "modes": list(self.modes)}
        if self.param is not None:
            out["param"] = self.param
            out["param_values"] = np.asarray(self.values, float).tolist()
        return out

    def to_xarray(self):
        """``floquet_max`` and ``stable`` (1 or 0: netCDF stores no booleans) as an
        ``xarray.Dataset`` over ``rpm``, and first over ``param`` (its values in the unit of its
        name) with a parameter axis (xarray is an optional dependency), each with its
        ``units``; ``limit`` (|μ|max of a stable point, at most), ``harmonics`` and ``modes``
        (per plan) are attributes, and ``param`` the parameter's name."""
        axes = ("rpm",) if self.param is None else (self.param, "rpm")
        coords = {"rpm": self.rpm} if self.param is None else {self.param: self.values, "rpm": self.rpm}
        attrs = {"limit": 1 + UNSTABLE, "harmonics": list(self.harmonics), "modes": list(self.modes),
                 **({} if self.param is None else {"param": self.param})}
        return dataset({"floquet_max": self.floquet_max, "stable": self.stable.astype(np.int8)},
                       lambda k, _: axes, coords, attrs,
                       units={} if self.param is None else {self.param: unit(self.param)})

    def table(self, model: str) -> str:
        """The text ``gearjax stability`` prints: a row per point, |μ|max and its verdict."""
        mu = np.asarray(self.floquet_max, float)
        unstable = int(np.sum(~self.stable))
        lines = [f"model: {model}, Floquet multipliers of the mesh, {_listed(self.harmonics)} mesh "
                 f"harmonics, {_listed(self.modes)} retained modes: unstable at {unstable} of "
                 f"{mu.size} points (|μ|max > 1)"]
        if self.param is None:
            lines.append(f"{'speed [rpm]':>11} {'|μ|max':>10}  verdict")
            rows = [((), r, m, s) for r, m, s in zip(self.rpm, mu, self.stable)]
        else:
            width = max(len(self.param), 10)
            lines.append(f"{self.param:>{width}} {'speed [rpm]':>11} {'|μ|max':>10}  verdict")
            rows = [((f"{v:>{width}.6g}",), r, m, s) for v, mu_row, s_row in
                    zip(self.values, mu, self.stable) for r, m, s in zip(self.rpm, mu_row, s_row)]
        for head, r, m, s in rows:
            lines.append(" ".join([*head, f"{r:>11.1f} {m:>10.6f}  {'stable' if s else 'UNSTABLE'}"]))
        return "\n".join(lines)

    def figure(self, title: str | None = None):
        """|μ|max over speed with the |μ| = 1 line and the unstable speeds shaded; with a
        parameter axis a map over (speed, parameter) with the |μ| = 1 contour. A Figure."""
        from ._plot import finish, legend_outside, new_figure

        fig = new_figure(7.0, 4.8)
        ax = fig.subplots()
        rpm, mu = np.asarray(self.rpm, float), np.asarray(self.floquet_max, float)
        if self.param is None or len(self.values) == 1:
            mu = mu if self.param is None else mu[0]
            stable = mu <= 1 + UNSTABLE
            ax.plot(rpm, mu, marker=".", label="$|\\mu|_{max}$")
            ax.axhline(1.0, color="k", ls="--", lw=1.0, label="$|\\mu| = 1$")
            if np.any(~stable):
                ax.fill_between(rpm, 0, 1, where=~stable, step="mid", color="tab:red", alpha=0.2,
                                transform=ax.get_xaxis_transform(), label="unstable")
            ax.set(xlabel="input speed [rpm]", ylabel="largest Floquet multiplier $|\\mu|_{max}$")
            legend_outside(ax)
            where = f" ({self.param} = {self.values[0]:g})" if self.param is not None else ""
            ax.set_title(f"parametric stability of the mesh{where}")
            return finish(fig, (ax,), title)
        mesh = ax.pcolormesh(rpm, np.asarray(self.values, float), mu, shading="nearest",
                             cmap="viridis")
        fig.colorbar(mesh, ax=ax, label="$|\\mu|_{max}$")
        finite = mu[np.isfinite(mu)]
        crossed = min(mu.shape) >= 2 and finite.size and finite.min() < 1 < finite.max()
        if crossed:
            ax.contour(rpm, np.asarray(self.values, float), mu, levels=[1.0], colors="tab:red",
                       linewidths=1.5)
        ax.set(xlabel="input speed [rpm]", ylabel=self.param,
               title="parametric stability of the mesh" + (" ($|\\mu| = 1$ in red)" if crossed
                                                           else " (stable throughout)"
                                                           if np.all(self.stable) else ""))
        return finish(fig, (), title)


def _listed(counts) -> str:
    distinct = sorted(set(counts))
    return ", ".join(str(c) for c in distinct)


def stability(system, rpm, *, param=None, harmonics: int | None = None,
              cutoff_hz: float | None = None, chunk: int = 16,
              progress: bool | None = None) -> StabilityResult:
    """The largest Floquet multiplier |μ|max of the mesh's variational equations at each
    speed of ``rpm`` [rpm] (and each value of ``param``): the parametric-instability map.

    **Arguments**
    - ``system``: a ``System`` (a train: each mesh's monodromy over its own mesh period, the
      largest, docs/theory.md §14.8); ``rpm``: input-shaft speeds [rpm] > 0.
    - ``param``: None, or one parameter axis as ``(name, values)`` or ``{name: values}``
      (the ``--set`` names, values in the unit of the name), as a ``grid_sweep`` axis.
    - ``harmonics``, ``cutoff_hz``: as ``Settings`` (the mesh harmonics of kg that the test
      keeps, None: the automatic rule; the modal cut-off).
    - ``chunk``: points per compiled batch; ``progress``: a progress bar on stderr.
    """
    rpm = check_speeds(rpm)
    if not isinstance(chunk, int) or chunk < 1:
        raise ModelError(f"chunk = {chunk!r}; valid range: integer >= 1")
    settings = Settings(method="harmonic", harmonics=harmonics, cutoff_hz=cutoff_hz)
    speeds = rpm_to_rad_per_s(rpm)
    if param is None:
        axis = None
        groups = [(system, (), [0], _group_plan(system, [], settings, speeds))]
    else:
        items = list(param.items()) if isinstance(param, dict) else [tuple(param)]
        if len(items) != 1:
            raise ModelError(f"param: one parameter axis, got {len(items)}; sweep more with "
                             "grid_sweep")
        (axis,) = axes(system, items)
        if axis.discrete:  # teeth: each value its own plan
            groups = []
            for i, v in enumerate(axis.values):
                fixed = apply_overrides(system, {axis.name: v})
                groups.append((fixed, (), [i], _group_plan(fixed, [], settings, speeds)))
        else:
            groups = [(system, (axis.name,), list(range(len(axis.values))),
                       _group_plan(system, [axis], settings, speeds))]
    n_values = 1 if axis is None else len(axis.values)
    total = n_values * len(rpm)
    chunk = min(chunk, max(len(members) for _, _, members, _ in groups) * len(rpm))
    check_dynamics_memory(system, runs=chunk, designs=chunk)  # each point its own eigen solve
    if progress is None:
        progress = sys.stderr.isatty() and total > chunk
    mu = np.full((n_values, len(rpm)), np.nan)
    with Progress(total, progress, "points") as bar:
        for design, names, members, run in groups:
            points = np.array([(i, s) for i in members for s in range(len(rpm))], dtype=np.int64)
            for start in range(0, len(points), chunk):
                part = points[start:start + chunk]
                padded = np.concatenate([part, np.repeat(part[-1:], chunk - len(part), axis=0)])
                values = (axis.values[padded[:, :1]] if names else np.zeros((chunk, 0)))
                out = jax.device_get(_multipliers_jit(design, names, jnp.asarray(values, float),
                                                      jnp.asarray(speeds[padded[:, 1]]), run))
                mu[part[:, 0], part[:, 1]] = np.asarray(out)[: len(part)]
                bar.advance(len(part))
    runs = [run for *_, run in groups]
    return StabilityResult(rpm=rpm, floquet_max=mu[0] if axis is None else mu,
                           harmonics=tuple(r.grid.harmonics for r in runs),
                           modes=tuple(r.n_keep for r in runs),
                           param=None if axis is None else axis.name,
                           values=None if axis is None else axis.values)
