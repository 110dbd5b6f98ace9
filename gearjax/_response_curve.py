"""The response curve of a nonlinear mesh over speed, round its folds (docs/theory.md §15.5).

With backlash the periodic steady state is a curve in (coefficients, speed) that bends over
near a resonance: between two folds three steady states coexist, the middle one unstable, and
a sweep jumps from one sheet to the other at the folds. ``response_curve`` follows the
harmonic-balance solution along that curve by pseudo-arclength continuation
(``_continuation.trace``) in the channel coefficients z of the Newton method
(``_harmonic.Problem.channel_residual``) and the input speed, and reports, at every point, the
statistics, the largest Floquet multiplier (stable or not) and, between points, the fold
(jump) speeds.

The residual's speed derivative is a central difference in the speed: the channel residual
reads the speed through the state-space eigenvectors of B(ω)⁻¹, which the engine does not
differentiate (``_harmonic._state_modes``). It feeds only the tangent and the bordered
Newton matrix, not the residual that each point solves, so it costs convergence speed at most.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, replace

import jax
import jax.numpy as jnp
import numpy as np

from . import _backlash as backlash
from . import _harmonic as harmonic
from ._continuation import at_fixed, scaled_newton_step, trace
from ._dynamics import reduce
from ._files import dataset
from ._simulate import Settings, plan
from ._steady import at_speed
from ._units import rad_per_s_to_rpm, rpm_to_rad_per_s
from ._validation import ModelError, check_positive

FD_STEP = 1e-6
"""The central difference's relative step in speed (``_residual``)."""


def _problem(system, speed, settings: Settings, run):
    reduced = reduce(at_speed(system, speed), run.n_rigid, run.n_keep, run.bearing_ritz)
    return harmonic.Problem(reduced, run.grid, settings.coupling)


def _residual(system, settings, run, shape, z, rpm):
    """Rc(z) at ``rpm`` (flat), its derivative in the speed by a central difference."""

    @jax.custom_jvp
    def channel(z, rpm):
        return _problem(system, rpm_to_rad_per_s(rpm), settings, run).channel_residual(
            z.reshape(shape))[0].reshape(-1)

    @channel.defjvp
    def _(primals, tangents):
        z, rpm = primals
        dz, drpm = tangents
        problem = _problem(system, rpm_to_rad_per_s(rpm), settings, run)
        r, along_z = jax.jvp(lambda y: problem.channel_residual(y.reshape(shape))[0].reshape(-1),
                             (z,), (dz,))
        h = FD_STEP * rpm
        along_rpm = (channel(z, rpm + h) - channel(z, rpm - h)) / (2 * h)
        return r, along_z + along_rpm * drpm

    return channel(z, rpm)


def _point(system, settings, run, shape, z, rpm):
    """The statistics of the steady state with channel coefficients z at ``rpm``: DTE RMS and
    peak-to-peak [m], mesh-force RMS and minimum [N], the contact fractions of the first pair
    over the grid's samples, the largest Floquet multiplier, and the largest step of the
    approach between two samples near a kink of the contact law (``_backlash.kink_step``)."""
    problem = _problem(system, rpm_to_rad_per_s(rpm), settings, run)
    r = problem.reduced
    _, loads = problem.channel_residual(z.reshape(shape))
    x = problem.recover(loads)
    z = problem.coefficients(z.reshape(shape))
    pair = r.system.pairs[0]
    delta = problem._synthesise(z[..., 0]).reshape(-1) + r.static_approach[0]
    rate = problem._synthesise(1j * problem.omega * z[..., 0]).reshape(-1)
    kg, kge = (f[0].reshape(-1) for f in (problem.kg, problem.kge))
    force = backlash.mesh_force(pair, kg, kge, delta, rate, r.mesh_damping[0])
    p = backlash.approach(kg, kge, delta)
    fractions = backlash.contact_fractions(pair, p, 1.0)
    step = (jnp.max(backlash.kink_step(p.reshape(problem.g.shape), pair.backlash, pair.contact_smoothing))
            if pair.contact != "linear" else jnp.zeros(()))
    return {"approach_step_m": step,
            "dte_rms_m": jnp.std(delta), "dte_pp_m": jnp.max(delta) - jnp.min(delta),
            "mesh_force_rms_n": jnp.std(force), "mesh_force_min_n": jnp.min(force),
            "separation_fraction": fractions["separation_fraction"],
            "back_contact_fraction": fractions["back_contact_fraction"],
            "floquet_max": harmonic.floquet_max(r, run.grid, problem, x)}


@dataclass(frozen=True)
class ResponseCurve:
    """A traced response curve: per point the input speed ``rpm`` and the statistics (SI), the
    largest Floquet multiplier and whether the steady state is ``stable``; the fold (jump)
    speeds ``folds_rpm``; the retained ``harmonics``. A mesh with backlash: its smoothing
    length ``contact_smoothing_m``, the largest step of the approach between two samples of the
    harmonic engine's time grid near a kink of the law over all points, ``approach_step_m``, and
    whether that step resolves the kinks, ``resolved`` (at most ``_backlash.RESOLUTION`` times
    the smoothing; docs/theory.md §15.5); None, None and True for a linear mesh."""

    rpm: np.ndarray
    dte_rms_m: np.ndarray
    dte_pp_m: np.ndarray
    mesh_force_rms_n: np.ndarray
    mesh_force_min_n: np.ndarray
    separation_fraction: np.ndarray
    back_contact_fraction: np.ndarray
    floquet_max: np.ndarray
    stable: np.ndarray
    folds_rpm: np.ndarray
    harmonics: int
    contact_smoothing_m: float | None = None
    approach_step_m: float | None = None
    resolved: bool = True

    def at(self, rpm: float) -> list[dict]:
        """The curve's points at exactly ``rpm`` [rpm] — those that ``response_curve(...,
        at=...)`` solved there, one per sheet crossing that speed, and any traced point on it —
        in the curve's order: each point's statistics, ``floquet_max`` and ``stable``."""
        keys = ("dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_min_n",
                "separation_fraction", "back_contact_fraction", "floquet_max")
        return [{"rpm": float(self.rpm[i]), **{k: float(getattr(self, k)[i]) for k in keys},
                 "stable": bool(self.stable[i])} for i in np.flatnonzero(self.rpm == rpm)]

    def branches(self) -> list[dict]:
        """The curve cut where its stability changes: each piece's ``stable`` and its points'
        ``rpm`` and ``dte_rms_m`` (neighbouring pieces share their end point)."""
        cuts = np.flatnonzero(self.stable[1:] != self.stable[:-1]) + 1
        pieces = []
        for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, len(self.rpm)]):
            end = min(hi + 1, len(self.rpm))
            pieces.append({"stable": bool(self.stable[lo]), "rpm": self.rpm[lo:end].tolist(),
                           "dte_rms_m": self.dte_rms_m[lo:end].tolist()})
        return pieces

    def to_json(self) -> dict:
        keys = ("rpm", "dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_min_n",
                "separation_fraction", "back_contact_fraction", "floquet_max", "stable")
        return {**{k: np.asarray(getattr(self, k)).tolist() for k in keys},
                "folds_rpm": self.folds_rpm.tolist(), "branches": self.branches(),
                "method": "harmonic", "harmonics": self.harmonics,
                **({} if self.contact_smoothing_m is None else {
                    "contact_smoothing_m": self.contact_smoothing_m,
                    "approach_step_m": self.approach_step_m, "resolved": bool(self.resolved)})}

    def to_xarray(self):
        """The curve as an ``xarray.Dataset`` over ``point`` (0, 1, … in the curve's order;
        xarray is an optional dependency), each variable with its ``units``: ``rpm`` is a
        variable, not the axis, since the curve turns back in speed at its folds; the
        statistics, ``floquet_max`` and ``stable`` (1 or 0: netCDF stores no booleans);
        ``folds_rpm`` over ``fold``. ``harmonics`` and, for a mesh with backlash,
        ``contact_smoothing_m``, ``approach_step_m`` and ``resolved`` (1 or 0) are attributes."""
        keys = ("rpm", "dte_rms_m", "dte_pp_m", "mesh_force_rms_n", "mesh_force_min_n",
                "separation_fraction", "back_contact_fraction", "floquet_max")
        variables = {**{k: getattr(self, k) for k in keys}, "stable": np.asarray(self.stable, np.int8),
                     "folds_rpm": self.folds_rpm}
        attrs = {"method": "harmonic", "harmonics": self.harmonics}
        if self.contact_smoothing_m is not None:
            attrs |= {"contact_smoothing_m": self.contact_smoothing_m,
                      "approach_step_m": self.approach_step_m, "resolved": int(self.resolved)}
        return dataset(variables, lambda k, _: ("fold",) if k == "folds_rpm" else ("point",),
                       {"point": np.arange(len(self.rpm))}, attrs)

    def resolution_warning(self, pair: str = "the pair") -> str | None:
        """What to do when the harmonic engine's time grid does not resolve the kinks of the
        contact law (``resolved`` false), naming ``pair``; None when it does."""
        if self.resolved or self.contact_smoothing_m is None:
            return None
        s, step = self.contact_smoothing_m, self.approach_step_m
        smoothing = _round_up(step / backlash.RESOLUTION * 1e6)
        harmonics = int(np.ceil(self.harmonics * step / (backlash.RESOLUTION * s)))
        return (f"{pair}: the contact law's kinks are not resolved with {self.harmonics} harmonics: "
                f"the approach steps by up to {step * 1e6:.3g} µm between two time samples near a "
                f"kink, {step / s:.0f} times the smoothing of {s * 1e6:.3g} µm (resolved up to "
                f"{backlash.RESOLUTION:g} times): the folds and statistics may be spurious; raise "
                f"pair.contact_smoothing_um to at least {smoothing:g} µm, or --harmonics to about "
                f"{harmonics} (docs/theory.md §15.5)")

    def figure(self, title: str | None = None):
        """The DTE RMS over speed, stable points solid and unstable dashed, the folds marked."""
        from ._plot import response_curve_figure

        return response_curve_figure(self, title=title)


def response_curve(system, rpm_start: float, rpm_stop: float, *, coupling: str = "full",
                   step: float = 0.02, max_points: int = 2000, at=(), **options) -> ResponseCurve:
    """The harmonic-balance steady state of ``system`` from ``rpm_start`` to ``rpm_stop``
    [rpm], followed round the folds of a mesh with backlash (docs/theory.md §15.5).

    ``coupling``: "full" or "simplified"; ``step``: the first arclength step (in the curve's
    scaled variables, the speed range being 1); ``max_points``: the most points traced; further
    keywords go to ``Settings`` (``harmonics``, ``harmonic_tol``). The harmonic count is the
    engine's rule at the lower speed unless ``harmonics`` is given. A linear mesh's curve has
    no folds; it is traced all the same.

    ``at``: speeds [rpm] at which every sheet of the curve is also solved exactly: wherever
    the traced curve crosses one of them, the point there (the corrector at that fixed speed
    from the interpolation of the two points either side) is inserted into the curve in its
    order, so that all coexisting steady states at that speed, stable or not, are points of
    the curve (``ResponseCurve.at``). A crossing whose corrector fails (next to a fold) is
    left out.

    Raises ``ModelError`` for bad input before anything is compiled, and
    ``_continuation.ContinuationError`` (an ``IntegrationError``) when the continuation
    cannot go on, e.g. fails to turn a fold — with more harmonics or a smaller ``step`` it
    may.
    """
    for name, value in (("rpm_start", rpm_start), ("rpm_stop", rpm_stop)):
        check_positive(name, value, "rpm")
    if rpm_start == rpm_stop:
        raise ModelError(f"rpm_start = rpm_stop = {rpm_start:g} rpm; give a range of speeds")
    if coupling not in ("full", "simplified"):
        raise ModelError(f"coupling = {coupling!r}; valid values: full, simplified")
    if len(system.pairs) != 1:
        raise ModelError(f"response_curve follows a single gear pair; this system has "
                         f"{len(system.pairs)} pairs")
    at = _check_at(at, rpm_start, rpm_stop) if np.size(at) else ()
    settings = Settings(method="harmonic", coupling=coupling, **options)
    speeds = rpm_to_rad_per_s(np.array([rpm_start, rpm_stop], float))
    run = plan(system, settings, speeds)
    if not harmonic.eccentric_shafts(system):  # nothing turns with the shafts: the mesh phase alone
        g = run.grid
        run = replace(run, grid=replace(g, shaft_orders=(0,) * g.leading, shaft_samples=(1,) * g.leading,
                                        orders=((-1, 0),) * len(g.orders)))
    problem = jax.eval_shape(lambda s: _problem(system, s, settings, run), speeds[0])
    shape = (*problem.shape[:-1], problem.inputs.shape[0])
    residual = functools.partial(_residual, system, settings, run, shape)
    # the start: Newton's method on the channels, from the linear mesh's static state
    start = _solve_channels(system, settings, run, float(speeds[0]))
    size = np.maximum(np.sqrt(np.mean(np.abs(start.reshape(-1, shape[-1])) ** 2, axis=0)), 1e-30)
    x_scale = np.broadcast_to(size * np.sqrt(start.size), shape).reshape(-1)
    lam_scale = abs(rpm_stop - rpm_start)
    branch = trace(residual, start.reshape(-1), float(rpm_start), float(rpm_stop), x_scale=x_scale,
                   lam_scale=lam_scale, step=step, max_step=max(0.1, step), max_points=max_points)
    xs, lams = np.asarray(branch.x), np.asarray(branch.lam)
    if len(at):
        xs, lams = _insert_crossings(residual, xs, lams, at, np.append(x_scale, lam_scale))
    point = jax.jit(jax.vmap(functools.partial(_point, system, settings, run, shape)))
    stats = jax.device_get(point(jnp.asarray(xs), jnp.asarray(lams)))
    mu = np.asarray(stats["floquet_max"])
    steps = np.asarray(stats.pop("approach_step_m"))
    pair = system.pairs[0]
    contact = {}
    if pair.contact != "linear":
        s = float(pair.contact_smoothing)
        contact = dict(contact_smoothing_m=s, approach_step_m=float(np.max(steps)),
                       resolved=bool(np.max(steps) <= backlash.RESOLUTION * s))
    curve = ResponseCurve(rpm=lams, **{k: np.asarray(v) for k, v in stats.items()},
                          stable=mu <= 1 + harmonic.UNSTABLE, folds_rpm=np.asarray(branch.folds),
                          harmonics=run.grid.harmonics, **contact)
    message = curve.resolution_warning(f"pair '{pair.name}'")
    if message:
        warnings.warn(f"gearjax: {message}", UnresolvedContactWarning, stacklevel=2)
    return curve


class UnresolvedContactWarning(UserWarning):
    """The harmonic engine's time grid does not resolve the kinks of a contact law with
    backlash (``ResponseCurve.resolved``)."""


def _round_up(value: float) -> float:
    """``value`` rounded up to two significant digits."""
    scale = 10.0 ** (np.floor(np.log10(value)) - 1)
    return float(np.ceil(value / scale - 1e-9) * scale)


def _check_at(at, rpm_start, rpm_stop) -> np.ndarray:
    """``response_curve``'s ``at`` speeds [rpm], each finite and inside the traced range."""
    speeds = np.atleast_1d(np.asarray(at, float))
    low, high = sorted((rpm_start, rpm_stop))
    bad = speeds[~np.isfinite(speeds) | (speeds < low) | (speeds > high)]
    if speeds.ndim != 1 or bad.size:
        raise ModelError(f"at = {np.asarray(at).tolist()}; valid: speeds within the traced range "
                         f"{low:g}–{high:g} rpm")
    return speeds


def _insert_crossings(residual, xs, lams, at, scale):
    """The traced points (x (points, n), rpm (points,)) with, between each two consecutive
    points on either side of a speed of ``at``, the point of the curve at that speed: the
    continuation's corrector at fixed speed (``_continuation.at_fixed``) from the linear
    interpolation, in the continuation's scaled variables ``scale``. A corrector that fails
    (a crossing next to a fold, where the interpolation leaves the basin) adds nothing."""
    step = scaled_newton_step(residual, scale)
    out_x, out_lam = [xs[0]], [lams[0]]
    for k in range(1, len(lams)):
        a, b = lams[k - 1], lams[k]
        for speed in sorted((s for s in at if min(a, b) < s < max(a, b)), reverse=bool(b < a)):
            theta = (speed - a) / (b - a)
            y = np.append((1 - theta) * xs[k - 1] + theta * xs[k], speed) / scale
            solved, _, _ = at_fixed(step, y, speed / scale[-1], tol=1e-10, newton_steps=8)
            if solved is not None:
                out_x.append(solved[:-1] * scale[:-1])
                out_lam.append(float(speed))
        out_x.append(xs[k])
        out_lam.append(lams[k])
    return np.array(out_x), np.array(out_lam)


def _solve_channels(system, settings, run, speed):
    """The channel coefficients of the steady state at ``speed`` [rad/s] (``_harmonic._root``'s
    Newton method, with the damped steps of a nonlinear mesh), real (2, …)."""

    def solve(speed):
        problem = _problem(system, speed, settings, run)
        z = harmonic.channel_root(problem, settings.harmonic_tol)[0]
        return z, jnp.max(jnp.abs(problem.channel_residual(z)[0]))

    z, size = jax.device_get(jax.jit(solve)(speed))
    if not np.isfinite(size):
        raise ModelError(f"the steady state at {rad_per_s_to_rpm(speed):g} rpm did not converge; "
                         "start the curve at another speed")
    return np.asarray(z)

