"""Speed sweeps: ``_steady.steady_state`` vmapped over speeds, in
chunks to bound memory, reduced to RMS and peak-to-peak per speed (docs/theory.md §10, Eq. 31).
"""

from __future__ import annotations

import functools
import re
import sys
from dataclasses import dataclass, field, replace

import jax
import jax.numpy as jnp
import numpy as np

from . import _harmonic as harmonic
from . import _traced as traced
from ._dynamics import reduce
from ._files import dataset, write_csv
from ._progress import Progress
from ._simulate import (
    CONTACT,
    Settings,
    batch_size,
    check_dynamics_memory,
    check_status,
    harmonic_groups,
    mesh_frequencies,
    pair_names,
    plan,
    solve,
)
from ._steady import at_speed, steady_state
from ._steady import statistics as statistics
from ._units import m_to_um, rpm_to_rad_per_s
from ._validation import ModelError

SOLVER = ("floquet_max", "residual")
"""The harmonic engine's measures that a sweep's CSV and a grid keep per point."""

PAIR_STATISTICS = ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_mean_n", "mesh_force_max_n")
"""Every pair's statistics (``_steady.statistics``: ``pair_`` + each, (speeds, pairs)); the
first pair's also sit under the plain keys. Each pair's ``dynamic_factor`` (a ratio, no unit)
joins them in JSON and, as ``dynamic_factor_<name>``, in CSV."""

PER_PAIR = "pair_"
"""The prefix of the per-pair arrays of the statistics; JSON regroups them under "pairs"."""

CONTACT_COLUMNS = {"separation_fraction": ("separation", "fraction"),
                   "back_contact_fraction": ("back_contact", "fraction"),
                   "impacts_per_revolution": ("impacts", "per_revolution")}
"""A pair with backlash's CSV columns (``_simulate.CONTACT``), each as (quantity, unit): plain
numbers, the fractions of the period apart and on the back flanks and the impacts per
revolution of the first pair's driving gear; a train's pair ``name`` as
``<quantity>_<name>_<unit>``, as its other columns."""


def column_names(names) -> list[str]:
    """``names`` as CSV header stems: every character but letters, digits, ``_``, ``.`` and
    ``-`` replaced by ``_`` (a comma or newline would break the header), made unique by
    their index where two come out equal."""
    stems = [re.sub(r"[^A-Za-z0-9_.-]", "_", n) or "pair" for n in names]
    return [s if stems.count(s) == 1 else f"{s}{k}" for k, s in enumerate(stems)]


def pair_lists(stats: dict, names, mesh_hz) -> dict:
    """Per pair (by name) the statistics of ``PAIR_STATISTICS`` over speed, and the
    ``mesh_frequency_hz`` [Hz] over speed: JSON lists. ``mesh_hz`` (speeds, pairs) or None."""
    if not names or PER_PAIR + PAIR_STATISTICS[0] not in stats:
        return {}
    out = {}
    for p, name in enumerate(names):
        entry = {key: np.asarray(stats[PER_PAIR + key])[:, p].tolist() for key in
                 (*PAIR_STATISTICS, "dynamic_factor", *CONTACT) if PER_PAIR + key in stats}
        if mesh_hz is not None:
            entry["mesh_frequency_hz"] = np.asarray(mesh_hz)[:, p].tolist()
        out[name] = entry
    return out


def _span(values) -> str:
    """``values`` over speed as text: one value, or the first to the last."""
    return f"{values[0]:.6g}" if len(values) == 1 else f"{values[0]:.6g} to {values[-1]:.6g}"


def _plain(stats: dict) -> dict:
    """The statistics JSON keeps at its top level: not the solver's ``status`` and ``steps``,
    nor the per-pair arrays (regrouped by ``pair_lists``)."""
    return {k: np.asarray(v).tolist() for k, v in stats.items()
            if k not in ("status", "steps") and not k.startswith(PER_PAIR)}


def _batched(system, speeds, settings, run):
    """``steady_state`` of one design over its batch of speeds [rad/s]."""
    return jax.vmap(functools.partial(steady_state, system, settings, run))(speeds)


_batched_jit = traced.jit(_batched, static_argnums=(2, 3))


def stack(systems):
    """One batched ``System`` from designs that share their structure (static fields)."""
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *systems)


def _designs(batch, settings, run):
    """``steady_state`` of a batch of designs (a stacked ``System``), each at its own speed."""
    return jax.vmap(lambda system: steady_state(system, settings, run))(batch)


_designs_jit = traced.jit(_designs, static_argnums=(1, 2))


def run_designs(systems, *, coupling: str = "full", **options) -> dict:
    """Steady-state statistics of several designs (each at its own speed), in one vmapped call.

    ``systems`` is a list of ``System`` sharing their structure; returns the
    ``statistics`` arrays with a leading design axis. Raises on a failed solve.
    """
    settings = Settings(coupling=coupling, **options)
    check_dynamics_memory(systems[0], runs=len(systems), designs=len(systems))
    run = plan_common(systems, settings)
    stats = jax.device_get(_designs_jit(stack(systems), settings, run))
    check_status(stats["status"], f"{coupling} coupling designs")
    return stats


def plan_common(systems, settings, speeds=None, *, batch: int = 1):
    """A plan covering all designs (at ``speeds`` [rad/s], default each its own): the most
    retained modes and steps of them. They must share rigid-body modes and hunting period.
    ``batch``: the runs compiled together (``plan``'s memory check)."""
    runs = [plan(s, settings, speeds, batch=batch) for s in systems]
    if len({(r.n_rigid, r.revolutions, r.samples) for r in runs}) > 1:
        raise ModelError("the designs differ in rigid-body modes, teeth or hunting period; "
                         "batch them in groups that share these")
    # harmonic balance: the most retained harmonics (the designs share the teeth and hunting
    # period, which fix the rest of its shape) and, for a train, every design's shaft angles
    grid = None
    if runs[0].grid is not None:
        eccentric = frozenset().union(*(harmonic.eccentric_of(s, r.grid) for s, r in zip(systems, runs)))
        grid = harmonic.grid(systems[0], max(r.grid.harmonics for r in runs), eccentric)
    return replace(runs[0], n_keep=max(r.n_keep for r in runs),
                   max_steps=max(r.max_steps for r in runs),
                   bearing_ritz=any(r.bearing_ritz for r in runs), grid=grid)


@dataclass(frozen=True)
class SweepResult:
    """Per-speed statistics [SI]; ``gamma_*`` (Eq. 31) only for ``coupling="both"``.

    Arrays: ``dte_rms_m`` (speeds,), ``loa_rms_m`` (speeds, 2 gears), …, and per speed
    ``mesh_force_min_n``, ``tension_fraction`` and ``contact_loss`` (the teeth would
    separate where F < 0: ``_simulate.contact_warning`` words it). For
    ``coupling="both"`` each statistic holds the full-coupling values and the
    simplified ones sit in ``simplified``. ``method``: how the steady states were found
    (``Settings.method``); for "harmonic" the statistics also hold, per speed, the retained
    ``harmonics``, the Newton ``residual``, ``floquet_max`` and ``tail_energy``.

    Every pair's statistics (a gear train, docs/theory.md §14) are in ``stats`` as
    ``pair_dte_rms_m`` … (speeds, pairs); ``pair_names`` names the pairs and
    ``mesh_frequency_hz`` (speeds, pairs) gives each pair's mesh frequency [Hz].
    """

    rpm: np.ndarray
    coupling: str
    stats: dict
    simplified: dict | None = None
    gamma_loa: np.ndarray | None = None
    gamma_oloa: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    method: str = "time"
    pair_names: tuple[str, ...] = ()
    mesh_frequency_hz: np.ndarray | None = None

    def to_json(self) -> dict:
        """The statistics as JSON lists per speed; the per-pair ones under ``"pairs"``:
        {name: {"dte_rms_m": [...], …, "mesh_frequency_hz": [...]}} (``pair_lists``)."""
        out = {"rpm": self.rpm.tolist(), "method": self.method, **_plain(self.stats)}
        pairs = self.pairs(self.stats)
        if pairs:
            out["pairs"] = pairs
        if self.simplified is not None:
            out["simplified"] = _plain(self.simplified)
            pairs = self.pairs(self.simplified)
            if pairs:
                out["simplified"]["pairs"] = pairs
            out["gamma_loa"] = self.gamma_loa.tolist()
            out["gamma_oloa"] = self.gamma_oloa.tolist()
        return out

    def pairs(self, stats: dict | None = None) -> dict:
        """``pair_lists`` of ``stats`` (default: the full-coupling ones)."""
        return pair_lists(self.stats if stats is None else stats, self.pair_names,
                          self.mesh_frequency_hz)

    @property
    def is_train(self) -> bool:
        """More than one gear pair, each with its statistics."""
        return len(self.pair_names) > 1 and PER_PAIR + PAIR_STATISTICS[0] in self.stats

    def table(self, model: str) -> str:
        """The text ``gearjax sweep`` prints: a row per speed, the DTE and the driving gear's
        OLOA in µm, and Γ of Eq. 31 in % for ``coupling="both"``."""
        out = self.to_json()
        head = f"{'speed [rpm]':>11} {'DTE RMS [µm]':>13} {'DTE p-p [µm]':>13} {'OLOA1 RMS [µm]':>15}"
        if self.gamma_loa is not None:
            head += f" {'Γ LOA 1 [%]':>12} {'Γ OLOA 1 [%]':>12}"
        pairs = out.get("pairs", {}) if self.is_train else {}
        width = {name: max(13, len(name) + 13) for name in pairs}
        for name in pairs:
            head += f" {f'DTE RMS {name} [µm]':>{width[name]}}"
        solved = ""
        if self.method == "harmonic":
            worst = np.max(np.asarray(self.stats["floquet_max"], float))
            low, high = (int(f(self.stats["harmonics"])) for f in (np.min, np.max))
            solved = (f", harmonic balance, {low if low == high else f'{low}–{high}'} mesh harmonics, "
                      f"Floquet |μ|max {worst:.4f}")
        lines = [f"model: {model}, {self.coupling} coupling, {self.meta['modes']} retained modes"
                 f"{solved}", head]
        for i, r in enumerate(self.rpm):
            line = (f"{r:>11.1f} {m_to_um(out['dte_rms_m'][i]):>13.4f} {m_to_um(out['dte_pp_m'][i]):>13.4f} "
                    f"{m_to_um(out['oloa_rms_m'][i][0]):>15.6f}")
            if self.gamma_loa is not None:
                line += f" {100 * self.gamma_loa[i, 0]:>12.3g} {100 * self.gamma_oloa[i, 0]:>12.3g}"
            for name, entry in pairs.items():
                line += f" {m_to_um(entry['dte_rms_m'][i]):>{width[name]}.4f}"
            lines.append(line)
        if pairs:
            lines.append("mesh frequency [Hz]: " + ", ".join(
                f"{name} {_span(entry['mesh_frequency_hz'])}" for name, entry in pairs.items()))
        return "\n".join(lines)

    def csv_columns(self) -> dict:
        """A CSV column per statistic (per gear for LOA/OLOA and Γ), named with its SI unit."""
        out = self.to_json()
        columns = {"rpm": self.rpm}
        for key in ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_min_n", "mesh_force_max_n",
                    "dynamic_factor", "tension_fraction"):
            columns[key] = out[key]
        columns.update(self.contact_columns())
        for key in SOLVER:
            if key in out:
                columns[key] = out[key]
        for key in ("loa_rms_m", "oloa_rms_m") + (("gamma_loa", "gamma_oloa") if self.gamma_loa
                                                  is not None else ()):
            values = np.asarray(out[key])
            stem, unit = (key[:-2], "_m") if key.endswith("_m") else (key, "")
            columns[f"{stem}_driving{unit}"], columns[f"{stem}_driven{unit}"] = values[:, 0], values[:, 1]
        if self.is_train:
            columns.update(self.pair_columns())
        return columns

    def contact_columns(self) -> dict:
        """The first pair's ``CONTACT_COLUMNS`` where it has backlash (``separation_fraction``,
        ``back_contact_fraction``, ``impacts_per_revolution``), else none."""
        return {key: values[:, 0] for key, values in self._contact().items()
                if np.all(np.isfinite(values[:, 0]))}

    def _contact(self) -> dict:
        """``CONTACT_COLUMNS``' per-pair arrays (speeds, pairs), NaN for a linear pair
        (``_simulate.contact_outputs``); {} when no pair has backlash."""
        return {key: np.asarray(self.stats[PER_PAIR + key], float).reshape(len(self.rpm), -1)
                for key in CONTACT_COLUMNS if PER_PAIR + key in self.stats}

    def pair_columns(self) -> dict:
        """Per pair of a train, a CSV column per statistic: ``dte_rms_<name>_m``,
        ``dte_pp_<name>_m``, ``mesh_force_rms_<name>_n``, ``mesh_force_mean_<name>_n``,
        ``mesh_force_max_<name>_n``, ``dynamic_factor_<name>`` and ``mesh_frequency_<name>_hz``
        (names as ``column_names`` makes them), and for a pair with backlash
        ``separation_<name>_fraction``, ``back_contact_<name>_fraction`` and
        ``impacts_<name>_per_revolution`` (``CONTACT_COLUMNS``)."""
        columns = {}
        contact = self._contact()
        for p, stem in enumerate(column_names(self.pair_names)):
            for key in PAIR_STATISTICS:
                quantity, unit = key.rsplit("_", 1)
                columns[f"{quantity}_{stem}_{unit}"] = np.asarray(self.stats[PER_PAIR + key])[:, p]
            columns[f"dynamic_factor_{stem}"] = np.asarray(self.stats[PER_PAIR + "dynamic_factor"])[:, p]
            if self.mesh_frequency_hz is not None:
                columns[f"mesh_frequency_{stem}_hz"] = np.asarray(self.mesh_frequency_hz)[:, p]
            for key, values in contact.items():
                if np.all(np.isfinite(values[:, p])):  # a linear pair's are NaN: no columns
                    quantity, unit = CONTACT_COLUMNS[key]
                    columns[f"{quantity}_{stem}_{unit}"] = values[:, p]
        return columns

    def to_csv(self, path):
        """Write ``csv_columns`` to ``path``."""
        with open(path, "wb") as f:
            write_csv(f, self.csv_columns())

    def to_xarray(self):
        """The statistics as an ``xarray.Dataset`` over ``rpm`` (and ``gear``, ``pair``), each
        with its ``units``; the simplified model's as ``simplified_<key>`` and Γ as ``gamma_loa``
        and ``gamma_oloa`` for ``coupling="both"`` (xarray is an optional dependency)."""
        variables = {**self.stats, **{"simplified_" + k: v for k, v in (self.simplified or {}).items()},
                     "gamma_loa": self.gamma_loa, "gamma_oloa": self.gamma_oloa,
                     "mesh_frequency_hz": self.mesh_frequency_hz}

        def dims(key, ndim):
            pair = key.startswith((PER_PAIR, "simplified_" + PER_PAIR)) or key == "mesh_frequency_hz"
            return (("rpm", "pair", "gear") if pair else ("rpm", "gear"))[:ndim]

        return dataset(variables, dims, {"rpm": self.rpm, "gear": ["driving", "driven"],
                                         "pair": list(self.pair_names)},
                       {"coupling": self.coupling, "method": self.method})

    def figure(self, title: str | None = None):
        """The statistics over speed, a matplotlib Figure."""
        from ._plot import sweep_figure

        return sweep_figure(self, title=title)


def balanced(count: int, chunk: int) -> int:
    """The chunk size for ``count`` runs in chunks of at most ``chunk``, as even as possible,
    so that the last chunk is not mostly padding (17 runs: 9 + 8, not 16 + 1)."""
    chunks = -(-count // chunk)
    return -(-count // chunks)


def _run(system, speeds, settings, chunk, progress):
    run = plan(system, settings, speeds, batch=chunk)
    stats = {}
    with Progress(len(speeds), progress) as bar:
        for picked, group in harmonic_groups(system, settings, speeds, run):
            # each group compiles its own shape anyway; a train's torus may hold fewer runs
            size = balanced(len(picked), batch_size(system, group, chunk))
            for start in range(0, len(picked), size):
                part = speeds[picked[start:start + size]]
                pad = size - len(part)  # keep one compiled shape for every chunk of the group
                padded = np.concatenate([part, np.repeat(part[-1:], pad)])
                out = jax.device_get(_batched_jit(system, jnp.asarray(padded), settings, group))
                for k, v in out.items():
                    stats.setdefault(k, np.zeros((len(speeds), *np.shape(v)[1:]), np.asarray(v).dtype))
                    stats[k][picked[start:start + size]] = np.asarray(v)[:len(part)]
                bar.advance(len(part))
    check_status(stats["status"], f"{settings.coupling} coupling")
    return stats, run


def _continued(system, speed, initial, settings, run):
    """``steady_state`` at ``speed`` from the state ``initial``, and the state at its end."""
    out = solve(at_speed(system, speed), settings, run, initial)
    return statistics(out), out["final"]


_continued_jit = traced.jit(_continued, static_argnums=(3, 4))


def _run_continued(system, speeds, settings, direction, progress):
    """``_run`` one speed after another in ``direction`` ("up": increasing), each from the
    state the last one ended in, the first from rest in the static deflection: with a
    nonlinear mesh the branch a sweep stays on, so that an up- and a down-sweep find both
    sides of a hysteresis loop (docs/theory.md §15.3)."""
    if settings.method != "time":
        raise ModelError(f"direction = {direction!r} continues the time engine's state from speed "
                         "to speed; give method='time' (--method time), or follow the harmonic "
                         "engine's response curve round its folds with gearjax.response_curve "
                         "(gearjax response-curve)")
    run = plan(system, settings, speeds)
    modes = jax.eval_shape(lambda s: reduce(s, run.n_rigid, run.n_keep, run.bearing_ritz).frequencies,
                           system).shape[0]
    state = jnp.zeros(2 * modes)
    order = np.argsort(speeds, kind="stable")
    stats = {}
    with Progress(len(speeds), progress) as bar:
        for i in order if direction == "up" else order[::-1]:
            out, state = jax.device_get(_continued_jit(system, jnp.asarray(speeds[i]), state, settings,
                                                       run))
            for k, v in out.items():
                stats.setdefault(k, np.zeros((len(speeds), *np.shape(v)), np.asarray(v).dtype))[i] = v
            bar.advance()
    check_status(stats["status"], f"{settings.coupling} coupling, {direction}-sweep")
    return stats, run


DIRECTIONS = ("up", "down")


def sweep(system, rpm, *, coupling: str = "full", chunk: int = 16, progress: bool | None = None,
          direction: str | None = None, **options) -> SweepResult:
    """Steady-state statistics over input speeds ``rpm`` (vmapped, chunked).

    **Arguments**
    - ``system``: a ``System``; ``rpm``: the input-shaft speeds [rpm], all > 0.
    - ``coupling``: "full", "simplified" or "both" (both models, and Γ of Eq. 31:
      Γ = (R′ − R)/R′ with R′ the RMS with coupling terms, R without).
    - ``chunk``: speeds per compiled batch; ``progress``: a progress bar on stderr
      (default: when stderr is a terminal and there is more than one chunk).
    - ``direction``: None (every speed from rest, in parallel), or "up"/"down": the time
      engine one speed after another in increasing/decreasing speed, each from the state
      the last ended in — a nonlinear mesh's branch (docs/theory.md §15.3). Results are in
      the order of ``rpm`` either way.
    - further keywords go to ``Settings`` (``method="harmonic"``, ``harmonics``, …).
    """
    rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
    if rpm.ndim != 1 or len(rpm) == 0 or np.any(~np.isfinite(rpm)) or np.any(rpm <= 0):
        raise ModelError(f"rpm = {rpm.tolist()}; valid: one or more finite speeds > 0 rpm")
    if coupling not in ("full", "simplified", "both"):
        raise ModelError(f"coupling = {coupling!r}; valid values: full, simplified, both")
    if not isinstance(chunk, int) or chunk < 1:
        raise ModelError(f"chunk = {chunk!r}; valid range: integer >= 1")
    if direction not in (None, *DIRECTIONS):
        raise ModelError(f"direction = {direction!r}; valid values: up, down (or None)")
    chunk = min(chunk, len(rpm))
    if progress is None:
        progress = sys.stderr.isatty() and len(rpm) > chunk
    speeds = rpm_to_rad_per_s(rpm)
    first = "simplified" if coupling == "simplified" else "full"
    settings = Settings(coupling=first, **options)

    def run_all(settings):
        if direction is None:
            return _run(system, speeds, settings, chunk, progress)
        return _run_continued(system, speeds, settings, direction, progress)

    stats, run = run_all(settings)
    meta = {"modes": run.n_keep, "max_steps": run.max_steps, "samples": run.samples}
    # every pair's name and mesh frequency, for the per-pair outputs of a train
    common = dict(meta=meta, method=settings.method, pair_names=pair_names(system),
                  mesh_frequency_hz=mesh_frequencies(system, speeds))
    if coupling != "both":
        return SweepResult(rpm=rpm, coupling=coupling, stats=stats, **common)
    simple, _ = run_all(Settings(coupling="simplified", **options))
    gamma = {d: (stats[f"{d}_rms_m"] - simple[f"{d}_rms_m"]) / stats[f"{d}_rms_m"] for d in ("loa", "oloa")}
    return SweepResult(rpm=rpm, coupling=coupling, stats=stats, simplified=simple,
                       gamma_loa=gamma["loa"], gamma_oloa=gamma["oloa"], **common)
