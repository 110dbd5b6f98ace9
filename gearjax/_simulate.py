"""Steady-state simulation: integrate Eq. 22 with diffrax, discard the transient, and
reduce whole hunting periods to the outputs of docs/theory.md §10.

Outputs (all about the mean, over whole hunting periods of the driving gear):
- DTE(t) = V0ᵀ u(t), the dynamic transmission error along the contact normal
  (docs/theory.md §10); ``dte_transverse`` is the same divided by cos βb. With the sign
  conventions of Eq. 7 and 11, V0ᵀu is negative under a driving torque (on rigid
  supports the static value is −T1/(Rb1·kg)); RMS and peak-to-peak are of the
  dynamic part DTE − mean.
- mesh force F(t) = −[kg(t)(V0ᵀu − ē) + c V0ᵀu̇], positive in compression
  (T1/Rb1 static).
- gear-centre displacements along the line of action (U, "LOA") and off it
  (V, "OLOA"): rows of T applied to (x, y, z) of each gear.

Transient rule: integration starts at rest in the static deflection under F0 and
the mean mesh stiffness; the first max(``settle_revolutions`` revolutions,
``settle_time_constants``/σmin) — σmin = min ζk ωk of the retained modes — are
discarded, rounded up to whole revolutions, so that a free transient has decayed
by e^-6 (0.25 %) before the analysed window starts.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _backlash as backlash
from . import _harmonic as harmonic
from . import _traced as traced
from ._assembly import check_memory, dense_memory, pair_state
from ._dynamics import (
    COUPLINGS,
    check_supports,
    cross_coupled,
    has_backlash,
    load_direction_count,
    mesh_state,
    modal_damping,
    mode_count,
    reduce,
    undamped_spectrum,
)
from ._excitation import check_line_count
from ._files import dataset, write_csv
from ._mesh import local_frame
from ._train import hunting_revolutions, mesh_rates
from ._units import m_to_um, rad_per_s_to_rpm, rpm_to_rad_per_s
from ._validation import IntegrationError, ModelError, check_positive


@dataclass(frozen=True)
class Settings:
    """Integration settings (static: they fix the shape of the computation).

    ``cutoff_hz``: keep flexible modes below it (None: twice the highest mesh
    frequency of the run, at least 2 kHz) and more up to a multiple of eight (``retained``),
    plus residual-flexibility Ritz vectors for the mesh and gear-centre loads
    (``_dynamics._residual_modes``). ``rtol``/``atol``: diffrax PID
    tolerances on the scaled state (ωη, η̇). ``periods``: hunting periods analysed.
    ``samples_per_mesh``: output samples per mesh period. ``solver``: "tsit5"
    (explicit, default) or "kvaerno5" (implicit). ``adjoint``: how ``jax.grad``/``jacfwd``
    differentiate the solve: "stored" (reverse mode over the stored accepted steps, the
    default), "recursive" (diffrax's ``RecursiveCheckpointAdjoint``) or "forward"
    (``ForwardMode``, for ``jax.jvp``/``jacfwd`` only); ``gearjax._integrate`` describes
    them and ``gearjax.sensitivity`` explains the choice.

    ``method``: how the steady state is found — "harmonic" (the default: solve for the
    periodic response directly by harmonic balance, ``gearjax._harmonic``; docs/theory.md
    §13.2) or "time" (integrate the transient until it has decayed, with the settings above:
    the reference; ``rtol``, ``atol``, ``solver``, ``adjoint``, ``max_steps`` and the settling
    rule are its own). For "harmonic": ``harmonics`` the retained mesh harmonics H (None: the
    rule of ``harmonic_count``, per speed) and ``harmonic_tol`` the Newton residual, relative
    to the forcing.
    """

    coupling: str = "full"
    cutoff_hz: float | None = None
    rtol: float = 1e-5
    atol: float = 1e-11
    periods: int = 1
    samples_per_mesh: int = 32
    settle_revolutions: int = 1
    settle_time_constants: float = 6.0
    solver: str = "tsit5"
    max_steps: int | None = None
    adjoint: str = "stored"
    method: str = "harmonic"
    harmonics: int | None = None
    harmonic_tol: float = 1e-10

    def __post_init__(self):
        if self.method not in METHODS:
            raise ModelError(f"method = {self.method!r}; valid values: {', '.join(METHODS)}")
        if self.harmonics is not None and (not isinstance(self.harmonics, int)
                                           or not 1 <= self.harmonics <= MAX_HARMONICS):
            raise ModelError(f"harmonics = {self.harmonics!r}; valid range: integer 1–"
                             f"{MAX_HARMONICS} (or None for the automatic choice)")
        if not (isinstance(self.harmonic_tol, (int, float)) and 1e-14 <= self.harmonic_tol <= 1e-3):
            raise ModelError(f"harmonic_tol = {self.harmonic_tol!r}; valid range: 1e-14–1e-3")
        if self.coupling not in COUPLINGS:
            raise ModelError(f"coupling = {self.coupling!r}; valid values: {', '.join(COUPLINGS)}")
        if self.solver not in SOLVERS:
            raise ModelError(f"solver = {self.solver!r}; valid values: {', '.join(SOLVERS)}")
        if self.adjoint not in ADJOINTS:
            raise ModelError(f"adjoint = {self.adjoint!r}; valid values: {', '.join(ADJOINTS)}")
        check_positive("rtol", self.rtol)
        check_positive("atol", self.atol)
        for name in ("periods", "samples_per_mesh", "settle_revolutions"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ModelError(f"{name} = {value!r}; valid range: integer >= 1")


METHODS = ("time", "harmonic")
MAX_HARMONICS = 400
SOLVERS = ("tsit5", "kvaerno5")
ADJOINTS = ("stored", "recursive", "forward")

NON_FINITE = 99  # status of a run whose state became NaN or infinite
UNCONVERGED = 98  # harmonic balance: the Newton residual stayed above harmonic_tol
UNSTABLE = 97  # harmonic balance: a Floquet multiplier outside the unit circle
NO_ANGLE = 96  # harmonic balance of a train: an eccentric disk on a shaft without a torus angle
AT_FOLD = 95  # a gradient of a mesh with backlash at a fold of its response curve (``at_fold``)


def at_fold(stats):
    """The solver status of steady-state ``stats`` for a gradient: ``AT_FOLD`` where a mesh
    with backlash solved by harmonic balance sits at a fold (turning point) of its response
    curve — its ``fold_margin``, the distance of the real Floquet multiplier nearest +1 from
    +1, within ``_harmonic.FOLD`` (docs/theory.md §15.5) — and the run did not fail otherwise
    or failed only as unstable (next to a fold a real multiplier just above 1: the fold is
    the reason); else the status itself. There the harmonic-balance Jacobian is singular and
    the implicit gradient (``_harmonic._root``) meaningless. The value itself is a steady state
    (stable on one side of the fold), so ``simulate`` and ``sweep`` keep their status."""
    status = stats["status"]
    if "fold_margin" not in stats:
        return status
    near = (stats["fold_margin"] <= harmonic.FOLD) & ((status == 0) | (status == UNSTABLE))
    return jnp.where(near, AT_FOLD, status)


def _driving_speed(system):
    """|Ω| of the first pair's driving gear [rad/s]."""
    return jnp.abs(system.shaft_speeds()[system.disks[system.pairs[0].driving].shaft])


def _time_grid(system, reduced, settings: Settings, run: Plan):
    revolution = 2 * jnp.pi / _driving_speed(system)
    settle = jnp.maximum(settings.settle_revolutions * revolution,
                         settings.settle_time_constants / reduced.decay_rate)
    start = jnp.ceil(settle / revolution - 1e-9) * revolution
    window = run.revolutions * revolution
    return start, start + window * jnp.arange(run.samples) / run.samples


@dataclass(frozen=True)
class Plan:
    """The static shape of a run: retained modes, step budget, analysed window, and whether
    cross-coupled bearings add their residual vectors to the basis (``_dynamics.reduce``)."""

    n_rigid: int
    n_keep: int
    max_steps: int
    revolutions: int
    samples: int
    bearing_ritz: bool = False
    grid: harmonic.Grid | None = None
    # a train whose period exceeds the histories' window: statistics over the torus
    torus: bool = False


def output_rows(reduced):
    """The combinations of η that the outputs read — δ of each pair, θz of each disk, and the
    (LOA, OLOA) displacements of each pair's two gear centres in that pair's frame — as rows
    (…, n), and their static values."""
    system = reduced.system
    rows = [reduced.mesh_modal, reduced.gear_rows[:, 2]]
    static = [reduced.static_approach, reduced.gear_static[:, 2]]
    for pair in system.pairs:
        geometry, rotation, _ = pair_state(system, pair)
        frame = local_frame(geometry.plane_of_action_angle, rotation)[:2]
        for g in (pair.driving, pair.driven):
            disk = system.disks[g]
            i = system.dof(disk.shaft, disk.node)
            rows.append(frame @ reduced.modes[i:i + 3])
            static.append(frame @ reduced.static[i:i + 3])
    return jnp.concatenate(rows), jnp.concatenate(static)


def _outputs(reduced, ts, values, rate, centres, mesh=None):
    """DTE, mesh force and gear-centre LOA/OLOA histories at the saved times from the
    combinations of ``output_rows`` with their static values: ``values`` δ of each pair and θz
    of each disk (time, pairs + disks), ``centres`` the gear centres' (time, 4 · pairs), apart
    so that a sweep whose statistics do not read them drops them; ``rate`` δ̇ of each pair
    (time, pairs); ``mesh(ts, theta)`` gives kg and the mesh excitation there
    (default: ``mesh_state`` at each). The first pair's under today's keys (``dte``,
    ``mesh_force``, ``loa`` …), every pair's under ``pair_…`` (time, pairs, …)."""
    system = reduced.system
    pairs, disks = len(system.pairs), len(system.disks)
    delta, theta = values[:, :pairs], values[:, pairs:pairs + disks]
    if mesh is None:
        kg, excitation = jax.vmap(lambda t, th: mesh_state(reduced, t, th))(ts, theta)
    else:
        kg, excitation = mesh(ts, theta)
    contact = {}
    if has_backlash(system):
        force = jnp.stack([backlash.mesh_force(pair, kg[:, p], excitation[:, p], delta[:, p],
                                               rate[:, p], reduced.mesh_damping[p])
                           for p, pair in enumerate(system.pairs)], axis=1)
        contact["pair_approach"] = backlash.approach(kg, excitation, delta)
    else:
        force = -(kg * delta - excitation + reduced.mesh_damping * rate)
    centres = centres.reshape(-1, pairs, 2, 2)  # (time, pair, gear, [LOA, OLOA])
    cos_beta = jnp.stack([jnp.cos(g.base_helix_angle) for g in reduced.geometries])
    return {**contact,
        "dte": delta[:, 0],
        "dte_transverse": delta[:, 0] / cos_beta[0],
        "mesh_force": force[:, 0],
        "mesh_stiffness": kg[:, 0],
        "loa": centres[:, 0, :, 0],
        "oloa": centres[:, 0, :, 1],
        "pair_dte": delta,
        "pair_mesh_force": force,
        "pair_mesh_stiffness": kg,
        "pair_loa": centres[..., 0],
        "pair_oloa": centres[..., 1],
    }


def solve(system, settings: Settings, run: Plan, initial=None):
    """The pure core: one steady-state run → time histories and the solver's status.

    jit/vmap/grad-able in ``system`` (its speed, torque and every float leaf). The time
    engine starts at rest in the static deflection, or from the state ``initial`` (2n: ω η,
    η̇ in the retained modes, which do not depend on the speed) and then also returns the
    ``final`` state at the window's end, whole revolutions on: a sweep that continues each
    speed from the last (``_sweep.sweep``'s ``direction``).
    """
    if settings.method == "harmonic":
        return _solve_harmonic(system, settings, run)
    # diffrax is imported here, by the time engine alone: it adds ~0.5 s to every start
    from ._integrate import integrate

    reduced = reduce(system, run.n_rigid, run.n_keep, run.bearing_ritz)
    omega = reduced.frequencies
    start, ts = _time_grid(system, reduced, settings, run)
    if initial is None:
        ys, code, steps = integrate(reduced, ts, settings, run.max_steps)
    else:
        end = start + run.revolutions * 2 * jnp.pi / _driving_speed(system)
        ys, code, steps = integrate(reduced, ts, settings, run.max_steps, initial, end)
        final, ys = ys[-1], ys[:-1]
    n = omega.shape[0]
    rows, static = output_rows(reduced)
    values = (ys[:, :n] / omega) @ rows.T + static
    mesh = len(system.pairs) + len(system.disks)
    out = _outputs(reduced, ts, values[:, :mesh], ys[:, n:] @ reduced.mesh_modal.T, values[:, mesh:])
    out.update(contact_outputs(system, out, run.revolutions))
    out["time"] = ts - start
    out["status"] = jnp.where((code == 0) & ~jnp.all(jnp.isfinite(ys)), NON_FINITE, code)
    out["steps"] = steps
    if initial is not None:
        out["final"] = final
    return out


def _solve_harmonic(system, settings: Settings, run: Plan):
    """``solve`` by harmonic balance: the same histories, sampled as the time engine samples
    them, with the Newton ``residual``, the ``floquet_max`` multiplier, the DTE's
    ``tail_energy`` and the retained ``harmonics``."""
    reduced = reduce(system, run.n_rigid, run.n_keep, run.bearing_ritz)
    grid = run.grid
    problem, x, residual, steps = harmonic.solve(reduced, grid, settings.coupling,
                                                 settings.harmonic_tol)
    # the time engine's own sample times, so that both sample kg(t) at the same instants
    # (a spur pair's contact-length kg jumps on samples)
    start, ts = _time_grid(system, reduced, settings, run)
    # only the combinations the outputs read, whose cost grows with the hunting period: δ, θz
    # and δ̇ for the DTE and the mesh force; the gear centres apart, their histories for a
    # single run and their RMS exactly from the coefficients (which a sweep keeps alone)
    q = problem.coefficients(x)
    rows, static = output_rows(reduced)
    pairs = len(system.pairs)
    mesh = pairs + len(system.disks)
    per_mesh = settings.samples_per_mesh
    series = harmonic.trajectory(problem, jnp.concatenate(
        [q @ rows[:mesh].T, 1j * problem.omega[..., None] * (q @ reduced.mesh_modal.T)],
        axis=-1), run.samples, per_mesh, start)
    centres = q @ rows[mesh:].T
    out = _outputs(reduced, ts, series[:, :mesh] + static[:mesh], series[:, mesh:],
                   harmonic.trajectory(problem, centres, run.samples, per_mesh, start) + static[mesh:],
                   lambda ts, theta: harmonic.sampled_mesh_state(reduced, ts, theta, per_mesh))
    out.update(contact_outputs(system, out, run.revolutions))
    if run.torus:  # a train's period is too long to sample: the statistics from the torus
        out["torus"] = harmonic.torus_statistics(problem, x, rows, static, out)
    elif 2 * max(grid.shaft_orders) < run.samples // (per_mesh * run.revolutions):
        rms = harmonic.sampled_rms(problem, centres, per_mesh).reshape(pairs, 2, 2)
        out["pair_loa_rms_m"], out["pair_oloa_rms_m"] = rms[..., 0], rms[..., 1]
        out["loa_rms_m"], out["oloa_rms_m"] = rms[0, :, 0], rms[0, :, 1]
    out["time"] = ts - start
    if has_backlash(system):  # its multipliers once, for |μ|max and the distance from a fold
        multipliers = harmonic.contact_multipliers(problem, x)
        mu = jnp.max(jnp.abs(multipliers))
        out["fold_margin"] = harmonic.fold_margin(multipliers)
    else:
        mu = harmonic.floquet_max(reduced, grid, problem, x)
    finite = jnp.all(jnp.isfinite(x)) & jnp.isfinite(residual)
    # planned without a shaft's angle (its disks had no eccentricity then): no garbage instead
    still = jnp.asarray([system.disks[d].eccentricity != 0 for d in grid.still] or [False])
    out["status"] = jnp.where(~finite, NON_FINITE, jnp.where(
        residual > settings.harmonic_tol, UNCONVERGED,
        jnp.where(mu > 1 + harmonic.UNSTABLE, UNSTABLE, jnp.where(jnp.any(still), NO_ANGLE, 0))))
    out["steps"] = steps
    out.update(harmonics=jnp.asarray(grid.harmonics), residual=residual, floquet_max=mu,
               tail_energy=harmonic.tail_energy(problem, x))
    return out


CONTACT = ("separation_fraction", "back_contact_fraction", "impacts_per_revolution")
"""A mesh with backlash: the fractions of the period apart and on the back flanks, and the
impacts per revolution of the first pair's driving gear (``_backlash.contact_fractions``)."""


def contact_outputs(system, out: dict, revolutions: int) -> dict:
    """``CONTACT`` of every pair from the approach histories (``pair_`` + each, (pairs,); NaN
    for a linear pair) and the first pair's under the plain keys; {} without backlash."""
    if "pair_approach" not in out:
        return {}
    fractions = [backlash.contact_fractions(pair, out["pair_approach"][:, p], revolutions)
                 for p, pair in enumerate(system.pairs)]
    linear = np.array([pair.contact == "linear" for pair in system.pairs])
    per_pair = {"pair_" + k: jnp.where(linear, jnp.nan, jnp.stack([f[k] for f in fractions]))
                for k in CONTACT}
    return {**per_pair, **{k: per_pair["pair_" + k][0] for k in CONTACT}}


def torus_summary(torus: dict) -> dict:
    """The statistics keys of a train's torus statistics (``_harmonic.torus_statistics``):
    every pair's, and the first pair's under today's keys. JAX or NumPy values alike."""
    first = ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_mean_n", "mesh_force_min_n",
             "mesh_force_max_n", "tension_fraction", "loa_rms_m", "oloa_rms_m")
    out = {**torus, **{key: torus["pair_" + key][0] for key in first}}
    out["contact_loss"] = out["mesh_force_min_n"] < 0
    return out


DYNAMICS_COPIES = 10
"""Dense q×q arrays at the peak of a run's plan and solve (measured 7.1 and 5.4)."""

SPEED_COPIES = 2
"""More per speed of a vmapped batch of one design (measured 1.8: G and ΦᵀGΦ per speed)."""

TRAIN_WINDOW_SAMPLES = 1 << 16
"""A train's histories by harmonic balance cover its whole period up to this many samples;
beyond (a period of thousands of revolutions), a window of whole revolutions of the first
pair's driving gear (at least one), and the statistics come from the torus
(``_harmonic.torus_statistics``)."""

MAX_STEPS = 4_000_000
"""The most integration steps a planned run gets."""

STEPS_PER_CUTOFF_PERIOD = 20
"""Accepted steps per period of the cut-off frequency (measured 21: ``yu2017`` at 420 rpm,
11 988 steps over 0.286 s with a 2 kHz cut-off), for the settling budget."""

UNDAMPED = 1e-9
"""A retained mode with ζ ≤ 1e-9 does not decay (``Reduced.decay_rate`` leaves it out)."""

REACHED = 1e-12
"""A mode is reached by a load direction p when (φᵀp)² exceeds 1e-12 of the best-reached
mode's: below, it stays at rest (the run starts at rest in the static deflection)."""


def check_dynamics_memory(system, runs: int = 1, designs: int = 1):
    """``check_memory`` for a compiled batch of ``runs`` runs of ``designs`` designs: each
    design its own eigen solve, each speed of one design its own gyroscopic matrices."""
    copies = DYNAMICS_COPIES * designs + SPEED_COPIES * max(runs - designs, 0)
    check_memory(system, copies, "the time integration" if runs == 1 else
                 f"a batch of {runs} runs")


def plan(system, settings: Settings, speeds=None, *, batch: int = 1, varied=()) -> Plan:
    """Static choices for a run or a batch of speeds [rad/s]: mode counts, max_steps, window.
    ``varied``: the names of parameters a workflow will change or differentiate (a train's
    harmonic balance gives the shaft of a varied eccentricity its angle even where it is zero
    now).

    Checks, before anything is compiled, that the design has a steady state to compute:
    every load on a supported direction (``_dynamics.check_supports``), a mesh stiffness
    where torque is carried, every retained mode the loads reach damped, a settling time
    within the step budget, and memory for ``batch`` speeds compiled together.
    """
    if not system.pairs:
        raise ModelError("simulate needs at least one gear pair")
    speeds = np.atleast_1d(np.asarray(system.speed if speeds is None else speeds, float))
    if np.any(~np.isfinite(speeds)) or np.any(speeds <= 0):
        shown = ", ".join(f"{rad_per_s_to_rpm(w):g}" for w in speeds)
        raise ModelError(f"input speed = {shown} rpm; valid range: > 0 rpm (give rpm=/--rpm or "
                         "set system.speed_rpm)")
    check_dynamics_memory(system, runs=batch)
    ratio = float(_driving_speed(eqx.tree_at(lambda s: s.speed, system, jnp.asarray(1.0))))
    z1 = int(round(float(system.pairs[0].teeth[0])))
    mesh_hz = _mesh_hz(system, speeds)
    cutoff = settings.cutoff_hz or max(2.0 * mesh_frequencies(system, speeds).max(), 2000.0)
    for pair in system.pairs:
        check_line_count(pair_state(system, pair)[0], f"pair '{pair.name}'")
    survey = undamped_spectrum(system)
    check_supports(system, survey)
    n_rigid, below_cutoff = mode_count(system, cutoff, survey)
    n_keep = retained(system, survey, n_rigid, below_cutoff)
    damping = modal_damping(system, n_rigid, n_keep)
    if n_keep > below_cutoff and _undamped(*damping[1:3]).size:
        # a mode above the cut-off that the loads reach and no damping does
        n_keep = below_cutoff
        damping = modal_damping(system, n_rigid, n_keep)
    revolutions = hunting_revolutions(system) * settings.periods
    revolution = 2 * np.pi / (ratio * speeds.min())
    samples = revolutions * z1 * settings.samples_per_mesh
    decay, top = _check_damping(system, settings, damping, cutoff, revolution)
    if settings.method == "harmonic":
        later = [pair.name for pair in system.pairs[1:] if pair.contact == "backlash"]
        if later:
            raise ModelError(
                f"pair {later[0]!r}: backlash on a later stage of a train is not solved by "
                "harmonic balance (only the first pair's mesh period carries the contact's Floquet "
                "test); give that pair contact = \"linear\" or use method='time'")
        count = settings.harmonics or harmonic.harmonic_count(top / (2 * np.pi), mesh_hz.min())
        # a train's period beyond the window: histories over the window, statistics over the
        # torus (along a short period the stages' coinciding frequencies interfere, and only
        # the trajectory's samples hold that)
        window = max(1, TRAIN_WINDOW_SAMPLES // (z1 * settings.samples_per_mesh))
        torus = len(system.pairs) > 1 and revolutions > window
        if torus:
            revolutions, samples = window, window * z1 * settings.samples_per_mesh
        eccentric = harmonic.eccentric_shafts(system) | _eccentric_parameters(system, varied)
        return Plan(n_rigid, n_keep, 0, revolutions, samples, cross_coupled(system),
                    harmonic.grid(system, count, eccentric), torus)
    max_steps = settings.max_steps
    if max_steps is None:
        # Steps scale with the duration in periods of the highest retained mode; the
        # settling time is the longer of the two rules of ``_time_grid``.
        settle = max(settings.settle_revolutions * revolution, settings.settle_time_constants / decay)
        span = settle + (3 + revolutions) * revolution
        needed = STEPS_PER_CUTOFF_PERIOD * cutoff * span
        if needed > MAX_STEPS:
            what = "the train's period (all its stages' tooth pairings and shaft turns)" if len(
                system.pairs) > 1 else "the hunting period"
            raise ModelError(
                f"{what} is {revolutions} revolutions of the driving gear "
                f"({revolution * revolutions:.3g} s at {rad_per_s_to_rpm(speeds.min() * ratio):g} "
                f"rpm): the time engine would need about {needed:.2g} integration steps, more "
                f"than the {MAX_STEPS:,} a run is given; use method='harmonic' (its cost does not "
                "depend on the hunting period), or set max_steps")
        max_steps = int(min(MAX_STEPS, 200 * cutoff * span + 20_000))
    return Plan(n_rigid, n_keep, max_steps, revolutions, samples, cross_coupled(system))


MODE_BUCKET = 8
"""The retained flexible modes end at or below a multiple of this many (``retained``)."""

CLUSTER = 1e-2
"""Natural frequencies closer than this, relative, are one cluster (``retained`` never splits
one): repeated modes, and close ones, between which a cut leaves the Newton systems
ill-conditioned (reducer2 split between 2965 and 2986 Hz: its implicit gradient and central
differences of separate solves 3e-5 apart, 3e-6 without the split)."""


def retained(system, survey, n_rigid: int, below_cutoff: int) -> int:
    """The flexible modes a run retains: beyond the ``below_cutoff`` below the cut-off, up to
    the last end of a cluster of repeated or close modes (``CLUSTER``) at or below the next multiple of
    ``MODE_BUCKET``, so that the speeds and designs whose cut-off takes in a mode or two more
    share one compiled program (yu2017 keeps 10–15 modes below the cut-off from 400 to 3000
    rpm, and 15 at all of them). A cluster is never split: the basis of a repeated mode's part
    is arbitrary, and the rest of it would fall to the residual vectors, so the response would
    depend on round-off. The modes added only sharpen the reduction. At most as many as leave
    each residual vector a dropped mode (``_dynamics._residual_modes``)."""
    f = survey.flexible_hz(n_rigid)
    top = min(-(-below_cutoff // MODE_BUCKET) * MODE_BUCKET,
              len(f) - load_direction_count(system, cross_coupled(system)))
    ends = [k for k in range(below_cutoff + 1, top + 1) if f[k] > f[k - 1] * (1 + CLUSTER)]
    return ends[-1] if ends else below_cutoff


def _undamped(zeta, reach) -> np.ndarray:
    """The modes that a load reaches and no damping does, from ``modal_damping``'s ζ and reach."""
    zeta, reach = np.asarray(zeta), np.asarray(reach)
    return np.flatnonzero((reach > REACHED) & (zeta <= UNDAMPED))


def batch_size(system, run: Plan, chunk: int) -> int:
    """``chunk``, or fewer runs where a harmonic-balance batch would exceed
    ``_harmonic.BATCH_BYTES`` (a train's large torus); from the model alone, so that a
    chunked grid's identity does not depend on the machine."""
    if run.grid is None:
        return chunk
    return min(chunk, harmonic.batch_limit(run.grid, *_harmonic_size(system, run)))


def _harmonic_size(system, run: Plan) -> tuple[int, int]:
    """(modes, channels) of a harmonic-balance run: the retained modes with the residual
    vectors of the mesh and disk loads, and the channels (a mesh and the disks' angles)."""
    pairs, disks = len(system.pairs), len(system.disks)
    return run.n_keep + pairs + 2 * disks, pairs + disks


def run_bytes(system, run: Plan) -> float:
    """An estimate of one run's memory in a compiled batch [bytes]: its own eigen solve and
    dynamics matrices (a grid run is a design of its own), and harmonic balance's samples and
    Krylov basis (``_harmonic.run_bytes``)."""
    dense = dense_memory(system.n_dof, DYNAMICS_COPIES)
    return dense if run.grid is None else dense + harmonic.run_bytes(run.grid, *_harmonic_size(system, run))


def _eccentric_parameters(system, names) -> frozenset[int]:
    """The shafts of the disks whose eccentricity one of the parameter ``names`` sets."""
    from ._overrides import parameter

    return frozenset(system.disks[path[1]].shaft for name in names
                     for path, _, _ in parameter(system, name).targets
                     if path[0] == "disks" and path[-1] == "eccentricity")


def pair_names(system) -> tuple[str, ...]:
    """The pairs' names, made unique by their index where two share one (JSON keys)."""
    names = [p.name for p in system.pairs]
    return tuple(n if names.count(n) == 1 else f"{n}{k}" for k, n in enumerate(names))


def mesh_frequencies(system, speeds):
    """Every pair's mesh frequency [Hz] at input speeds [rad/s]: (speeds, pairs)."""
    return np.outer(np.atleast_1d(np.asarray(speeds, float)), mesh_rates(system)) / (2 * np.pi)


def _mesh_hz(system, speeds):
    """The first pair's mesh frequency [Hz] at input speeds [rad/s]."""
    return mesh_frequencies(system, speeds)[:, 0]


def harmonic_groups(system, settings: Settings, speeds, run: Plan) -> list[tuple[np.ndarray, Plan]]:
    """The indices of ``speeds`` [rad/s] that share a harmonic count (``harmonic_count``),
    each with ``run`` on its own grid: a speed's count, and so its result, does not depend on
    the other speeds of a batch, and the many harmonics that the lowest speeds need are not
    spent on the rest. One group for the time engine or a fixed ``settings.harmonics``."""
    speeds = np.atleast_1d(np.asarray(speeds, float))
    if run.grid is None or settings.harmonics is not None:
        return [(np.arange(len(speeds)), run)]
    omega = np.asarray(modal_damping(system, run.n_rigid, run.n_keep, run.bearing_ritz)[0])
    counts = np.array([harmonic.harmonic_count(omega.max() / (2 * np.pi), f)
                       for f in _mesh_hz(system, speeds)])
    return [(np.flatnonzero(counts == c), replace(run, grid=harmonic.regrid(system, run.grid, int(c))))
            for c in np.unique(counts)]


def _check_damping(system, settings, damping, cutoff, revolution) -> tuple[float, float]:
    """The decay rate σmin [1/s] of the settling rule, once the transient is known to die out,
    and the highest retained natural frequency [rad/s]; ``damping``: ``modal_damping`` of the
    retained modes.

    The run starts at rest in the static deflection and discards max(revolutions,
    6/σmin) as transient; an undamped (or negatively damped) mode that a load reaches
    never settles, and its start transient would be reported as steady state.
    """
    omega, zeta, reach, decay = (np.asarray(x) for x in damping)
    rayleigh = system.damping.model == "rayleigh"
    source = "damping.ratios" if rayleigh else "damping.mesh_ratio or bearing damping"
    stuck = _undamped(zeta, reach)
    if stuck.size:
        growing = stuck[zeta[stuck] < -UNDAMPED]
        # the most negatively damped mode, else the lowest undamped one
        k = growing[np.argmin(zeta[growing])] if growing.size else stuck[0]
        ratio, fate = (f"{zeta[k]:.3g}", "grows") if growing.size else ("0", "never decays")
        hint = (f"give {source} > 0" + (" with ζ2·ω2 > ζ1·ω1 (else the modes above the second "
                                        "are negatively damped)" if rayleigh else ""))
        raise ModelError(
            f"the slowest retained mode ({omega[k] / (2 * np.pi):.4g} Hz) has damping ratio "
            f"{ratio}: a transient {fate}, so no steady state can be computed by time "
            f"integration; {hint}")
    settle = settings.settle_time_constants / float(decay)
    steps = STEPS_PER_CUTOFF_PERIOD * cutoff * settle
    if settings.method == "time" and settings.max_steps is None and (
            settle > settings.settle_revolutions * revolution) and steps > MAX_STEPS:
        k = int(np.argmin(np.where(zeta > UNDAMPED, zeta * omega, np.inf)))
        raise ModelError(
            f"the slowest retained mode ({omega[k] / (2 * np.pi):.4g} Hz) has damping ratio "
            f"{zeta[k]:.3g}: its transient needs {settle:.3g} s ({settle / revolution:.0f} "
            f"revolutions) to decay to e^-{settings.settle_time_constants:g}, about {steps:.2g} "
            f"integration steps, more than the {MAX_STEPS:,} a run is given; give larger "
            f"{source}, or set max_steps")
    return float(decay), float(np.max(omega))


_solve_jit = traced.jit(solve, static_argnums=(1, 2))


def check_status(status, what: str):
    """Raise ``IntegrationError`` for any failed run; ``what`` names the runs."""
    status = np.atleast_1d(np.asarray(status))
    if np.any(status != 0):
        bad = np.flatnonzero(status != 0)
        raise IntegrationError(f"{what} (run index {bad.tolist()}): {failure_reason(status[bad])}")


def failure_reason(codes) -> str:
    """What the status codes of failed runs say, and what to try: one clause per kind."""
    codes = sorted({int(c) for c in np.ravel(codes) if c != 0})
    reasons = []
    if UNSTABLE in codes:
        reasons.append("the periodic steady state is unstable (a Floquet multiplier |μ| > 1: a "
                       "parametric resonance of the mesh, where the response grows or settles "
                       "elsewhere); no steady state is reported there; try more damping or "
                       "method='time' to see the motion")
    if NO_ANGLE in codes:
        reasons.append("a gear of the train has an eccentricity but its shaft had none when the "
                       "run was planned, so the harmonic balance has no angle for it to turn with; "
                       "plan the run with that eccentricity nonzero (a grid or study over it: "
                       "include a nonzero value) or use method='time'")
    if AT_FOLD in codes:
        reasons.append(f"the steady state is at a fold (turning point) of the response curve of a "
                       f"mesh with backlash (a real Floquet multiplier within {harmonic.FOLD:g} of "
                       "+1), where the branch turns back and a jump starts: not differentiable "
                       "there (the gradient is singular); take a speed off the fold (gearjax "
                       "response-curve reports the folds) or a design whose fold lies elsewhere")
    if UNCONVERGED in codes:
        reasons.append("harmonic balance did not converge (the Newton residual stayed above "
                       "harmonic_tol); try more harmonics, a looser harmonic_tol or "
                       "method='time'")
    time_codes = [c for c in codes if c not in (UNSTABLE, UNCONVERGED, NO_ANGLE, AT_FOLD)]
    if time_codes:
        reasons.append(f"time integration failed: diffrax result codes {time_codes} (max_steps "
                       "reached, step size collapsed or non-finite state); try a larger "
                       "max_steps, a lower cutoff_hz or looser tolerances")
    return "; ".join(reasons)


def contact_statistics(force) -> dict:
    """The linear mesh's own limit: it holds while the teeth press, F > 0.

    ``mesh_force_min_n`` min F(t) [N]; ``tension_fraction`` the fraction of the samples
    (of whole periods, uniformly spaced: the fraction of the period) with F < 0; and
    ``contact_loss`` = F_min < 0: the teeth would separate, which the linear model
    cannot represent. ``force`` is a NumPy or JAX array (time first); JAX in, JAX out.
    """
    xp = jnp if isinstance(force, jax.Array) else np
    low = xp.min(force, axis=0)
    tension = xp.mean(force < 0, axis=0)
    if xp is np:
        return {"mesh_force_min_n": float(low), "tension_fraction": float(tension),
                "contact_loss": bool(low < 0)}
    return {"mesh_force_min_n": low, "tension_fraction": tension, "contact_loss": low < 0}


def dynamic_factor(peak, mean):
    """The dynamic factor Kv = max F(t) / F_static of a mesh (docs/theory.md §10.3): the static
    mesh force is the period's mean force, which in a periodic steady state carries the input
    torque exactly (the accelerations and damping rates average to zero). NaN without load
    (mean ≤ 0). NumPy or JAX values alike."""
    xp = jnp if isinstance(peak, jax.Array) or isinstance(mean, jax.Array) else np
    loaded = mean > 0
    return xp.where(loaded, peak / xp.where(loaded, mean, 1.0), xp.nan)


def _force_text(newton: float) -> str:
    return f"{newton / 1e3:.3g} kN" if abs(newton) >= 1e3 else f"{newton:.3g} N"


def contact_warning(result) -> str | None:
    """One line for stderr when a run's mesh force goes negative, else None.

    ``result``: a ``Response``, its ``summary()``, a ``SweepResult``, or any mapping
    with ``rpm`` and the ``contact_statistics`` keys (scalars or one value per speed).
    """
    if isinstance(result, Response):
        result = result.summary()
    if hasattr(result, "stats"):  # a SweepResult: both couplings' runs, if it has two
        stats = [s for s in (result.stats, result.simplified) if s is not None]
        rpm = result.rpm
    else:
        stats, rpm = [result], result["rpm"]
    rpm = np.atleast_1d(np.asarray(rpm, float))
    if all(CONTACT[0] in s and np.all(np.isfinite(_every_pair(s, CONTACT[0], len(rpm), np.sum)))
           for s in stats):
        return None  # every mesh has backlash: a negative force is back-side contact
    low = np.min([_every_pair(s, "mesh_force_min_n", len(rpm), np.min) for s in stats], axis=0)
    tension = np.max([_every_pair(s, "tension_fraction", len(rpm), np.max) for s in stats], axis=0)
    bad = np.flatnonzero(low < 0)
    if not bad.size:
        return None
    worst = bad[np.argmin(low[bad])]
    where = (f"at {rpm[worst]:g} rpm" if len(rpm) == 1 else
             f"at {bad.size} of {len(rpm)} speeds ({', '.join(f'{r:g}' for r in rpm[bad][:8])}"
             f"{', ...' if bad.size > 8 else ''} rpm; worst {rpm[worst]:g} rpm)")
    return (f"warning: the mesh force is negative (min {_force_text(low[worst])}) for "
            f"{100 * tension[worst]:.3g} % of the period {where}: the teeth would separate; "
            "the linear mesh model does not hold there")


def _every_pair(stats, key: str, speeds: int, worst) -> np.ndarray:
    """``key`` per speed, the ``worst`` over a train's pairs: from a sweep's per-pair arrays
    (``pair_`` + key, (speeds, pairs)) or a run summary's ``pairs``; the first pair's alone
    where neither is there."""
    first = np.atleast_1d(np.asarray(stats[key], float))
    if "pair_" + key in stats:
        return worst(np.asarray(stats["pair_" + key], float).reshape(speeds, -1), axis=1)
    pairs = stats.get("pairs") or {}
    if pairs and all(key in p for p in pairs.values()):
        return worst(np.stack([first] + [np.atleast_1d(p[key]) for p in pairs.values()]), axis=0)
    return first


@dataclass(frozen=True)
class Response:
    """One steady-state run: histories over whole hunting periods and their statistics (SI)."""

    rpm: float
    time: np.ndarray
    dte: np.ndarray
    dte_transverse: np.ndarray
    mesh_force: np.ndarray
    mesh_stiffness: np.ndarray
    loa: np.ndarray
    oloa: np.ndarray
    steps: int
    modes: int
    method: str = "harmonic"
    # every pair's: names, histories (time, pairs) and (time, pairs, 2 gears), mesh frequencies
    pair_names: tuple[str, ...] = ()
    pair_dte: np.ndarray | None = None
    pair_mesh_force: np.ndarray | None = None
    pair_mesh_stiffness: np.ndarray | None = None
    pair_loa: np.ndarray | None = None
    pair_oloa: np.ndarray | None = None
    mesh_frequency_hz: tuple[float, ...] = ()
    teeth: tuple[float, ...] = ()  # the first pair's (Z_driving, Z_driven): the spectrum's sidebands
    # a train's statistics from the torus (``torus_summary``), which the histories of a window
    # shorter than its period cannot give; None: from the histories
    statistics: dict | None = None
    harmonics: int | None = None
    residual: float | None = None
    floquet_max: float | None = None
    tail_energy: float | None = None
    # a mesh with backlash: ``CONTACT`` per pair (``contact_outputs``), else None
    contact: dict | None = None

    @staticmethod
    def rms(x):
        x = np.asarray(x)
        return np.sqrt(np.mean((x - x.mean(axis=0)) ** 2, axis=0))

    @staticmethod
    def peak_to_peak(x):
        return np.ptp(np.asarray(x), axis=0)

    def summary(self) -> dict:
        summary = self._torus_summary() if self.statistics is not None else self._window_summary()
        for entry in (summary, *summary["pairs"].values()):
            entry["dynamic_factor"] = float(dynamic_factor(entry["mesh_force_max_n"],
                                                           entry["mesh_force_mean_n"]))
        if self.contact is not None:
            summary.update({k: float(self.contact[k][0]) for k in CONTACT})
            for p, entry in enumerate(summary["pairs"].values()):
                entry.update({k: float(self.contact[k][p]) for k in CONTACT})
        return summary

    def _window_summary(self) -> dict:
        return {
            "rpm": self.rpm,
            "dte_rms_m": float(self.rms(self.dte)),
            "dte_pp_m": float(self.peak_to_peak(self.dte)),
            "loa_rms_m": self.rms(self.loa).tolist(),
            "oloa_rms_m": self.rms(self.oloa).tolist(),
            "mesh_force_rms_n": float(self.rms(self.mesh_force)),
            "mesh_force_mean_n": float(np.mean(self.mesh_force)),
            "mesh_force_max_n": float(np.max(self.mesh_force)),
            **contact_statistics(self.mesh_force),
            "pairs": self.pair_summary(),
        }

    def _torus_summary(self) -> dict:
        t = self.statistics
        keys = ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_mean_n",
                "mesh_force_min_n", "mesh_force_max_n", "tension_fraction")
        pairs = {name: {**{k: float(t["pair_" + k][p]) for k in keys},
                        **{k: np.asarray(t["pair_" + k][p]).tolist() for k in ("loa_rms_m", "oloa_rms_m")},
                        "mesh_frequency_hz": float(self.mesh_frequency_hz[p])}
                 for p, name in enumerate(self.pair_names)}
        return {"rpm": self.rpm, **{k: float(t[k]) for k in keys},
                "loa_rms_m": np.asarray(t["loa_rms_m"]).tolist(),
                "oloa_rms_m": np.asarray(t["oloa_rms_m"]).tolist(),
                "mesh_force_min_n": float(t["mesh_force_min_n"]),
                "tension_fraction": float(t["tension_fraction"]),
                "contact_loss": bool(t["contact_loss"]), "pairs": pairs}

    def pair_summary(self) -> dict:
        """Per pair (by name): DTE RMS and peak-to-peak [m], mesh-force RMS, mean and minimum
        [N] and the fraction of the period in tension, its two gear centres' LOA and OLOA RMS
        [m] in that pair's frame, and the mesh frequency [Hz]."""
        if self.pair_dte is None:
            return {}
        rms, pp = self.rms(self.pair_dte), self.peak_to_peak(self.pair_dte)
        force_rms, force_mean = self.rms(self.pair_mesh_force), np.mean(self.pair_mesh_force, axis=0)
        contact = [contact_statistics(f) for f in self.pair_mesh_force.T]
        return {name: {"dte_rms_m": float(rms[p]), "dte_pp_m": float(pp[p]),
                       "mesh_force_rms_n": float(force_rms[p]),
                       "mesh_force_mean_n": float(force_mean[p]),
                       "mesh_force_min_n": contact[p]["mesh_force_min_n"],
                       "mesh_force_max_n": float(np.max(self.pair_mesh_force[:, p])),
                       "tension_fraction": contact[p]["tension_fraction"],
                       "loa_rms_m": self.rms(self.pair_loa[:, p]).tolist(),
                       "oloa_rms_m": self.rms(self.pair_oloa[:, p]).tolist(),
                       "mesh_frequency_hz": float(self.mesh_frequency_hz[p])}
                for p, name in enumerate(self.pair_names)}

    def solver(self) -> dict:
        """How the steady state was found: ``method`` and, for "harmonic", the retained
        ``harmonics``, the Newton ``residual``, ``floquet_max`` and the DTE's ``tail_energy``."""
        return {"method": self.method, "harmonics": self.harmonics, "residual": self.residual,
                "floquet_max": self.floquet_max, "tail_energy": self.tail_energy}

    def to_json(self) -> dict:
        """The statistics of ``summary`` and the ``solver`` measures, JSON values."""
        return {**self.summary(), **self.solver()}

    def table(self, model: str, coupling: str) -> str:
        """The text ``gearjax simulate`` prints: the run and its statistics in µm and N."""
        summary = self.summary()
        solved = (f"{self.steps} steps" if self.method == "time" else
                  f"harmonic balance, {self.harmonics} mesh harmonics, residual "
                  f"{self.residual:.1e}, Floquet |μ|max {self.floquet_max:.4f}")
        lines = [f"model: {model}, {summary['rpm']:g} rpm, {coupling} coupling, "
                 f"{self.modes} retained modes, {solved}",
                 f"  DTE (normal, about mean)  RMS {m_to_um(summary['dte_rms_m']):.4f} µm, "
                 f"peak-to-peak {m_to_um(summary['dte_pp_m']):.4f} µm",
                 f"  mesh force                mean {summary['mesh_force_mean_n']:.2f} N, "
                 f"RMS {summary['mesh_force_rms_n']:.3f} N, min {summary['mesh_force_min_n']:.2f} N "
                 f"({100 * summary['tension_fraction']:.1f} % of the period in tension), "
                 f"max {summary['mesh_force_max_n']:.2f} N",
                 f"  dynamic factor            Kv {summary['dynamic_factor']:.4f} (max / static mesh force)"]
        if "separation_fraction" in summary:  # a mesh with backlash
            lines.append(f"  contact (backlash)        {100 * summary['separation_fraction']:.1f} % of the "
                         f"period apart, {100 * summary['back_contact_fraction']:.1f} % on the back "
                         f"flanks, {summary['impacts_per_revolution']:.3g} impacts per revolution")
        for g, name in enumerate(("driving", "driven")):
            lines.append(f"  {name:<7} gear centre RMS  LOA {m_to_um(summary['loa_rms_m'][g]):.5f} µm, "
                         f"OLOA {m_to_um(summary['oloa_rms_m'][g]):.5f} µm")
        return "\n".join(lines)

    def csv_columns(self) -> dict:
        """The histories, one CSV column each, named with their SI unit."""
        return {"time_s": self.time, "dte_m": self.dte, "dte_transverse_m": self.dte_transverse,
                "mesh_force_n": self.mesh_force, "mesh_stiffness_n_per_m": self.mesh_stiffness,
                "loa_driving_m": self.loa[:, 0], "loa_driven_m": self.loa[:, 1],
                "oloa_driving_m": self.oloa[:, 0], "oloa_driven_m": self.oloa[:, 1]}

    def to_csv(self, path):
        """Write ``csv_columns`` to ``path``."""
        with open(path, "wb") as f:
            write_csv(f, self.csv_columns())

    def to_xarray(self):
        """The histories as an ``xarray.Dataset`` over ``time_s`` (and ``gear``, ``pair``), named
        as ``csv_columns`` names them, each with its ``units``; the summary's numbers and the
        solver's measures are its attributes (xarray is an optional dependency)."""
        histories = {"dte_m": self.dte, "dte_transverse_m": self.dte_transverse,
                     "mesh_force_n": self.mesh_force, "mesh_stiffness_n_per_m": self.mesh_stiffness,
                     "loa_m": self.loa, "oloa_m": self.oloa, "pair_dte_m": self.pair_dte,
                     "pair_mesh_force_n": self.pair_mesh_force,
                     "pair_mesh_stiffness_n_per_m": self.pair_mesh_stiffness,
                     "pair_loa_m": self.pair_loa, "pair_oloa_m": self.pair_oloa}
        # netCDF keeps numbers and text as attributes, not booleans
        attrs = {k: int(v) if isinstance(v, bool) else v for k, v in self.to_json().items()
                 if isinstance(v, (int, float, str))}
        return dataset(histories, lambda k, ndim: ("time_s", "pair", "gear")[:ndim] if k.startswith("pair_")
                       else ("time_s", "gear")[:ndim],
                       {"time_s": self.time, "gear": ["driving", "driven"], "pair": list(self.pair_names)},
                       attrs)

    def figure(self, title: str | None = None):
        """DTE, mesh force and gear-centre histories, a matplotlib Figure."""
        from ._plot import response_figure

        return response_figure(self, title=title)

    def spectrum(self, signal: str = "dte"):
        """One-sided amplitude spectrum (frequency [Hz], amplitude) of a history's dynamic part."""
        x = np.asarray(getattr(self, signal))
        x = x - x.mean(axis=0)
        n = x.shape[0]
        dt = self.time[1] - self.time[0]
        amp = np.abs(np.fft.rfft(x, axis=0)) * 2 / n
        return np.fft.rfftfreq(n, dt), amp


def simulate(system, *, rpm=None, torque=None, settings: Settings | None = None, **options) -> Response:
    """One steady-state time history at the system's speed (or ``rpm``) and torque.

    **Arguments**
    - ``system``: a ``System`` with at least one gear pair.
    - ``rpm``: input-shaft speed [rpm] (overrides ``system.speed``); ``torque`` [N m].
    - ``settings`` or keyword options of ``Settings`` (``coupling="full"|"simplified"``,
      ``cutoff_hz``, ``rtol``, ``periods``, …).

    Raises ``IntegrationError`` if the solve fails.
    """
    settings = settings or Settings(**options)
    if rpm is not None:
        check_positive("rpm", rpm, "rpm")
        system = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(rpm_to_rad_per_s(rpm), dtype=float))
    if torque is not None:
        system = eqx.tree_at(lambda s: s.torque, system, jnp.asarray(torque, dtype=float))
    run = plan(system, settings)
    out = jax.device_get(_solve_jit(system, settings, run))
    check_status(out["status"], f"{rad_per_s_to_rpm(float(system.speed)):g} rpm")
    return Response(
        rpm=rad_per_s_to_rpm(float(system.speed)),
        time=out["time"], dte=out["dte"], dte_transverse=out["dte_transverse"],
        mesh_force=out["mesh_force"], mesh_stiffness=out["mesh_stiffness"],
        loa=out["loa"], oloa=out["oloa"], steps=int(out["steps"]), modes=run.n_keep,
        method=settings.method, pair_names=pair_names(system), pair_dte=out["pair_dte"],
        pair_mesh_force=out["pair_mesh_force"], pair_mesh_stiffness=out["pair_mesh_stiffness"],
        pair_loa=out["pair_loa"], pair_oloa=out["pair_oloa"],
        mesh_frequency_hz=tuple(mesh_frequencies(system, float(system.speed))[0].tolist()),
        teeth=tuple(float(z) for z in system.pairs[0].teeth),
        statistics=torus_summary(out["torus"]) if "torus" in out else None,
        contact={k: out["pair_" + k] for k in CONTACT} if "pair_" + CONTACT[0] in out else None,
        **({"harmonics": int(out["harmonics"]), "residual": float(out["residual"]),
            "floquet_max": float(out["floquet_max"]), "tail_energy": float(out["tail_energy"])}
           if settings.method == "harmonic" else {}),
    )
