"""Independent reference: the single-degree-of-freedom gear mesh with backlash (numpy/scipy only).

The oscillator of Kahraman & Singh, "Non-linear dynamics of a spur gear pair", J. Sound Vib. 142
(1990) 49–75, with the time-varying mesh stiffness of Kahraman & Singh, "Interactions between
time-varying mesh stiffness and clearance non-linearities in a geared system", J. Sound Vib. 146
(1991) 135–156, written here in dimensional form as the test truth for gearjax's nonlinear mesh.
Nothing in this file imports gearjax.

Equation of motion
------------------
::

    m_e ẍ + c ẋ χ(p) + k(t) f(p) = F̄,        p = x − e(t)

x [m] the mesh approach along the line of action, positive in compression; e(t) [m] the static
transmission error, e(t) = A sin(ωm t + φ); F̄ [N] the static mesh force; m_e [kg] the torsional
equivalent mass 1/(Rb1²/Ip1 + Rb2²/Ip2) (``equivalent_mass``); c [N s/m] the mesh damper; b [m]
the total backlash along the normal (``np.inf``: no back flank); and the backlash law

    f(p) = p          p > 0          drive-side contact   (regime DRIVE)
    f(p) = 0          −b < p ≤ 0     separation           (regime SEPARATION)
    f(p) = p + b      p ≤ −b         back-side contact    (regime BACK)

χ(p) = f′(p) ∈ {1, 0, 1} is the contact indicator: with ``damping_in_contact_only=True`` (the
default) the damper acts only in contact; with ``False`` it always acts (the 1990 paper's form,
m_e ẍ + c ẋ + k f(p) = F̄). The damper acts on ẋ, not on ṗ, as gearjax's mesh damper does
(its mesh force is −[kg(V0ᵀu − ē) + c V0ᵀu̇], docs/theory.md §10.3).

Mesh stiffness (``Params``): constant, k(t) = k̄; harmonic, k(t) = k̄(1 + Σ αr cos(r ωm t + ψr))
(``stiffness_harmonics = ((r, αr, ψr), ...)``); or the rectangular wave of a spur pair of contact
ratio εα ≥ 1 (``contact_ratio``): k = k̄⌈εα⌉/εα while ⌈εα⌉ tooth pairs are in contact, the
fraction εα − ⌊εα⌋ of the mesh period from the phase origin, and k̄⌊εα⌋/εα for the rest (mean k̄),
i.e. k(t) = k̄ w((ωm t + ψ)/2π mod 1), ψ = ``stiffness_phase``. With ψ = 0 this is gearjax's
contact-line count for a spur pair with ξ = Rb1 Ω1 t (docs/theory.md §7.2: a new line enters at
ξ = 0), and e(t) is gearjax's "transmission" HarmonicProfile of order 1 with the same time origin.

Sign mapping to gearjax (docs/theory.md §10.2–10.3): gearjax's DTE V0ᵀu is negative under load,
so x = −DTE; its mesh force kg(ē − V0ᵀu) equals k(x − e) with e = −ē.

Two integrators
---------------
``method="exact"`` (the default wherever it applies: constant k and the rectangular wave). In each
regime, and between the switching instants of a rectangular k, the equation is linear with
constant coefficients and a sinusoidal (or constant) right-hand side, so the motion is known in
closed form: a particular solution plus the free response e^{−σt}[cos ωd t, sin ωd t] (overdamped
and critically damped forms included; in separation a parabola, or an exponential approach to
the drift speed F̄/c when the damper always acts). The integrator is event-driven: on a grid of
``scan`` points per mesh period (or per natural period, whichever is shorter) it evaluates the
contact guards p and p + b in closed form, finds the first sign change, also the first pair of
crossings hidden inside one grid cell (an extremum of the guard inside the cell that crosses
zero), and locates the crossing by Brent's method on the closed form to ~1e-14 of a cell; it then
restarts the closed form of the new regime from the state there. The state is re-anchored at every
period boundary and every stiffness switch, so no closed form is used over more than one period.
The only approximations are the root tolerance and rounding: in the tests the linear limit is
met to 1e-15, a conservative free vibration keeps its energy to 3e-15, and doubling ``scan``
changes the RMS by < 1e-14 (tests/test_kahraman_singh_reference.py). Just after a crossing, and
at a grazing touch, the guard is within rounding of zero and its slope, not its sign, decides
(``_first_crossing``), so that no spurious crossing is taken from the rounding noise. The scan
grid could miss two crossings in one cell only if the guard had two extrema inside it (content
at 1/``scan`` of the shortest period); a single short excursion inside one cell is found (the
test runs scan = 4 against 64 just past grazing).

``method="ivp"`` (any k(t), and the only one for harmonic k): scipy's ``solve_ivp`` (DOP853,
rtol 1e-10, atol rtol × the scale of x and of ẋ), one regime at a time with terminal events at
the guards (located on the 7th-order dense output to 4 eps), restarted in the new regime at each
crossing and at each stiffness switch, so the integrator never steps across a kink. It takes
~5 ms per mesh period, 30–50 times the exact one, and is the check of the exact one where both
apply: they agree to 1e-10–1e-9 in the RMS inside the hysteresis loop, and halving rtol changes
its RMS by ~3e-10. Its accuracy elsewhere (harmonic k) rests on that and on a harmonic balance
of the linear limit (agreement 1e-8, the test's bound).

Statistics (``Run``) are continuous-time quantities over the recorded whole periods, independent
of the output sampling: mean and RMS about the mean by 4-point Gauss–Legendre quadrature on every
grid cell cut at the crossings (the motion is analytic inside each), min and max of x at the
zeros of ẋ (Brent on the closed form or the dense output) and the piece ends, the fractions of
time in separation and back contact from the crossing times, and impacts per period counted from
the crossings (entries into drive or back contact from separation).

Default parameters (``default_params``)
---------------------------------------
A 30/30-tooth, 3 mm module, 20° spur pair: Rb = 0.045 cos 20° = 42.29 mm, disks of polar inertia
6e-3 kg m², so m_e = 6e-3/(2·0.04229²) = 1.6777 kg; k̄ = 1e8 N/m, so ωn = √(k̄/m_e) = 7720.4 rad/s
(1228.7 Hz; 2457 rpm of either gear); ζ = c/(2√(k̄ m_e)) = 0.05 (c = 1295.3 N s/m); a torque of
5 N m on the driving gear, F̄ = T/Rb1 = 118.24 N, static deflection x_s = F̄/k̄ = 1.1824 µm;
error amplitude A = 0.3 x_s; backlash b = 3 x_s; constant k, damping in contact only, φ = 0.

The response is the classical softening one of a loaded impact oscillator: single-sided impacts
(drive flank → separation → drive flank, once per period; the back flank is never reached) on a
branch that leans to low frequency, and a hysteresis loop between two jumps. With 41 frequencies
ωm/ωn = 0.5, 0.525, …, 1.5, 150 settle + 20 record periods each:

  * sweeping up (from rest at x = F̄/k̄ at 0.5 ωn) the response stays on the linear branch
    (no separation) up to the grazing frequency ωm/ωn = 0.88391, where the closed-form amplitude
    of p = x − e, A|H − 1|, reaches x_s; it separates a little beyond it and its RMS jumps UP
    to the impacting branch at ωm/ωn = 0.88821 (``refine_jump`` to 1e-5 relative:
    0.888211 with 150 and 300 settle periods, 0.888205 with 600; grid bracket [0.875, 0.9]);
  * sweeping down (from rest at x = F̄/k̄ at 1.5 ωn) the response stays on the impacting
    branch down to ωm/ωn = 0.7208, where its RMS jumps DOWN to the linear branch (0.720822,
    0.720840, 0.720847 with 150, 300, 600 settle periods; grid bracket [0.7, 0.725]).

Outside [0.7208, 0.8882] the two sweeps agree to 1e-13; the impacting branch rejoins the linear
one at ωm/ωn ≈ 1.19. The up-sweep's jump is at the higher frequency, as it must be for a
softening system (a hardening one jumps down on the way up). With b = x_s instead (the same
A), the impacting branch reaches the back flank over most of the band (double-sided impacts) and
falls steeply between 0.9 and 0.925 ωn; ``default_params(backlash=x_s)`` is that case.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

__all__ = [
    "BACK", "DRIVE", "SEPARATION", "Curve", "Jump", "Params", "RefinedJump", "Run",
    "default_params", "equivalent_mass", "integrate", "jumps", "linear_rms", "refine_jump",
    "response_curve",
]

DRIVE, SEPARATION, BACK = 1, 0, -1
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(4)


def equivalent_mass(rb1, ip1, rb2, ip2):
    """m_e = 1/(Rb1²/Ip1 + Rb2²/Ip2) [kg], base radii [m], polar inertias [kg m²]."""
    return 1.0 / (rb1**2 / ip1 + rb2**2 / ip2)


@dataclasses.dataclass(frozen=True)
class Params:
    """The oscillator's parameters, SI. ``backlash = np.inf``: no back flank (the gap never
    closes). At most one of ``stiffness_harmonics`` ((r, αr, ψr), ...) and ``contact_ratio``
    (rectangular wave, εα ≥ 1) may be given; neither: constant k̄."""

    mass: float
    stiffness: float
    damping: float
    force: float
    backlash: float
    error_amplitude: float = 0.0
    error_phase: float = 0.0
    stiffness_harmonics: tuple = ()
    contact_ratio: float | None = None
    stiffness_phase: float = 0.0
    damping_in_contact_only: bool = True

    def __post_init__(self):
        if self.mass <= 0 or self.stiffness <= 0 or self.damping < 0 or self.backlash < 0:
            raise ValueError("need mass > 0, stiffness > 0, damping >= 0, backlash >= 0")
        if self.stiffness_harmonics and self.contact_ratio is not None:
            raise ValueError("give stiffness_harmonics or contact_ratio, not both")
        if self.contact_ratio is not None and self.contact_ratio < 1:
            raise ValueError("contact_ratio must be >= 1 (the wave's low level is k̄·⌊εα⌋/εα)")
        for term in self.stiffness_harmonics:
            if len(term) != 3 or int(term[0]) != term[0] or term[0] < 1:
                raise ValueError("stiffness_harmonics entries are (order r >= 1, alpha_r, psi_r)")

    @property
    def omega_n(self):
        """√(k̄/m_e) [rad/s]."""
        return math.sqrt(self.stiffness / self.mass)

    @property
    def zeta(self):
        """c/(2√(k̄ m_e)) [–]."""
        return self.damping / (2.0 * math.sqrt(self.stiffness * self.mass))

    @property
    def static_deflection(self):
        """F̄/k̄ [m], the static equilibrium x under constant k̄ (and e = 0)."""
        return self.force / self.stiffness

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    def stiffness_at(self, t, omega_m):
        """k(t) [N/m] at times t [s] for mesh frequency omega_m [rad/s]."""
        t = np.asarray(t, dtype=float)
        if self.contact_ratio is not None:
            lo, hi, d = self._wave_levels()
            u = np.mod((omega_m * t + self.stiffness_phase) / (2 * np.pi), 1.0)
            return np.where(u < d, hi, lo)
        k = np.ones_like(t)
        for r, alpha, psi in self.stiffness_harmonics:
            k = k + alpha * np.cos(r * omega_m * t + psi)
        return self.stiffness * k

    def _wave_levels(self):
        eps = float(self.contact_ratio)
        n = math.floor(eps)
        d = eps - n
        return self.stiffness * n / eps, self.stiffness * (n + (1 if d > 0 else 0)) / eps, d

    def _scale(self):
        """A length scale of x [m] for tolerances."""
        s = max(abs(self.force) / self.stiffness, abs(self.error_amplitude))
        if math.isfinite(self.backlash):
            s = max(s, self.backlash)
        return s if s > 0 else 1e-6


def default_params(**changes):
    """The default softening case (module docstring), with ``changes`` applied."""
    rb = 0.045 * math.cos(math.radians(20.0))
    me = equivalent_mass(rb, 6e-3, rb, 6e-3)
    k = 1e8
    force = 5.0 / rb
    xs = force / k
    base = Params(mass=me, stiffness=k, damping=2 * 0.05 * math.sqrt(k * me), force=force,
                  backlash=3 * xs, error_amplitude=0.3 * xs)
    return base.replace(**changes)


def linear_rms(params, omega_m):
    """The closed-form RMS of the linear mesh (constant k̄, always in contact):
    |k̄ A| / |k̄ − m_e ω² + i c ω| / √2."""
    k, m, c = params.stiffness, params.mass, params.damping
    return abs(k * params.error_amplitude) / abs(k - m * omega_m**2 + 1j * c * omega_m) / math.sqrt(2)


# ---------------------------------------------------------------------------------------------
# Guards: every guard g is ±(x − e(t) + offset), valid (inside the regime) while g > 0.


def _guards(regime, backlash):
    """[(sign, offset, next regime)] for the regime's exits: g = sign·(p + offset)."""
    if regime == DRIVE:
        return [(1.0, 0.0, SEPARATION)]
    if regime == BACK:
        return [(-1.0, backlash, SEPARATION)]
    out = [(-1.0, 0.0, DRIVE)]
    if math.isfinite(backlash):
        out.append((1.0, backlash, BACK))
    return out


def _initial_regime(params, p, pdot):
    b = params.backlash
    if p > 0 or (p == 0 and pdot > 0):
        return DRIVE
    if math.isfinite(b) and (p < -b or (p == -b and pdot < 0)):
        return BACK
    return SEPARATION


# ---------------------------------------------------------------------------------------------
# Closed-form pieces (method "exact").


class _Closed:
    """The motion in one regime with constant stiffness from (x0, v0) at time t0, in closed form;
    ``eval(tau)`` gives (x, v) at t0 + tau (tau scalar or array, 0 <= tau <= one period)."""

    __slots__ = ("t0", "regime", "omega", "A", "phi", "sigma", "q", "w", "wn2", "zx0", "zv0",
                 "xs", "amp", "ph", "drift", "accel")

    def __init__(self, params, regime, k, omega, t0, x0, v0):
        m, F = params.mass, params.force
        self.t0, self.regime, self.omega = t0, regime, omega
        self.A, self.phi = params.error_amplitude, params.error_phase
        self.drift = self.accel = 0.0
        if regime == SEPARATION:
            c = 0.0 if params.damping_in_contact_only else params.damping
            self.wn2 = 0.0
            self.xs = self.amp = self.ph = 0.0
            if c > 0:
                self.drift = F / c
                xp0, vp0 = 0.0, self.drift
            else:
                self.accel = F / m
                xp0, vp0 = 0.0, 0.0
        else:
            c = params.damping
            self.wn2 = k / m
            h = k / (k - m * omega**2 + 1j * c * omega)
            self.amp = self.A * abs(h)
            self.ph = self.phi + math.atan2(h.imag, h.real)
            self.xs = F / k - (params.backlash if regime == BACK else 0.0)
            arg = omega * t0 + self.ph
            xp0 = self.xs + self.amp * math.sin(arg)
            vp0 = self.amp * omega * math.cos(arg)
        self.sigma = c / (2 * m)
        self.q = self.wn2 - self.sigma**2
        self.w = math.sqrt(abs(self.q))
        self.zx0, self.zv0 = x0 - xp0, v0 - vp0

    def eval(self, tau):
        """(x, v) at t0 + tau, tau an array (or a float: ``scalar``)."""
        s, w = self.sigma, self.w
        if self.q > 0:
            C, S = np.cos(w * tau), np.sin(w * tau) / w
        elif self.q < 0:
            C, S = np.cosh(w * tau), np.sinh(w * tau) / w
        else:
            C, S = 1.0 + 0.0 * tau, tau
        E = np.exp(-s * tau)
        zx = E * (C * self.zx0 + S * (s * self.zx0 + self.zv0))
        zv = E * (C * self.zv0 - S * (self.wn2 * self.zx0 + s * self.zv0))
        if self.regime == SEPARATION:
            return zx + self.drift * tau + 0.5 * self.accel * tau * tau, zv + self.drift + self.accel * tau
        arg = self.omega * (self.t0 + tau) + self.ph
        return zx + self.xs + self.amp * np.sin(arg), zv + self.amp * self.omega * np.cos(arg)

    def scalar(self, tau):
        """``eval`` for one float tau, with the math module (the root finders' path)."""
        s, w = self.sigma, self.w
        if self.q > 0:
            C, S = math.cos(w * tau), math.sin(w * tau) / w
        elif self.q < 0:
            C, S = math.cosh(w * tau), math.sinh(w * tau) / w
        else:
            C, S = 1.0, tau
        E = math.exp(-s * tau)
        zx = E * (C * self.zx0 + S * (s * self.zx0 + self.zv0))
        zv = E * (C * self.zv0 - S * (self.wn2 * self.zx0 + s * self.zv0))
        if self.regime == SEPARATION:
            return zx + self.drift * tau + 0.5 * self.accel * tau * tau, zv + self.drift + self.accel * tau
        arg = self.omega * (self.t0 + tau) + self.ph
        return zx + self.xs + self.amp * math.sin(arg), zv + self.amp * self.omega * math.cos(arg)


class _Dense:
    """A solve_ivp dense output seen as a piece: ``eval(tau)`` at t0 + tau."""

    __slots__ = ("t0", "regime", "sol")

    def __init__(self, sol, regime, t0):
        self.sol, self.regime, self.t0 = sol, regime, t0

    def eval(self, tau):
        y = self.sol(self.t0 + np.asarray(tau, dtype=float))
        return y[0], y[1]

    def scalar(self, tau):
        y = self.sol(self.t0 + float(tau))
        return float(y[0]), float(y[1])


def _error(params, omega, t):
    """e(t), ė(t) for an array t."""
    arg = omega * t + params.error_phase
    return params.error_amplitude * np.sin(arg), params.error_amplitude * omega * np.cos(arg)


def _first_crossing(params, omega, piece, taus, sign, offset, xtol):
    """The first tau in (0, taus[-1]] where the guard sign·(p + offset) falls to 0, or None;
    0.0 if the piece starts outside its regime, or on its boundary moving out (a switch now)."""
    x, v = piece.eval(taus)
    e, edot = _error(params, omega, piece.t0 + taus)
    g, dg = sign * (x - e + offset), sign * (v - edot)
    A, phi, t0 = params.error_amplitude, params.error_phase, piece.t0

    def gfun(t):
        return sign * (piece.scalar(t)[0] - A * math.sin(omega * (t0 + t) + phi) + offset)

    def dgfun(t):
        return sign * (piece.scalar(t)[1] - A * omega * math.cos(omega * (t0 + t) + phi))

    # On the boundary: g(0) within rounding of zero (as just after a crossing). Then the
    # guard's sign there means nothing, its slope decides, and the first cell is searched from
    # the guard's maximum on, so that no root is taken from the rounding noise near tau = 0.
    tol = 1e3 * np.finfo(float).eps * (abs(x[0]) + abs(e[0]) + abs(offset))
    first = 0
    if g[0] <= tol:
        if dg[0] <= 0:
            return 0.0
        if g[1] <= 0:  # rose, peaked and fell back out within the first cell
            if dg[1] >= 0:
                return 0.0
            tm = brentq(dgfun, taus[0], taus[1], xtol=xtol)
            if gfun(tm) <= tol:
                return 0.0
            return brentq(gfun, tm, taus[1], xtol=xtol)
        first = 1
    inside = g > 0
    # Cells j = (taus[j], taus[j+1]): a sign change, or a minimum inside that may cross zero.
    change = inside[:-1] & ~inside[1:]
    hidden = inside[:-1] & inside[1:] & (dg[:-1] < 0) & (dg[1:] > 0)
    for j in np.flatnonzero(change | hidden):
        if j < first:
            continue
        a, b = taus[j], taus[j + 1]
        if change[j]:
            return brentq(gfun, a, b, xtol=xtol)
        tm = brentq(dgfun, a, b, xtol=xtol)
        if gfun(tm) <= 0:
            return brentq(gfun, a, tm, xtol=xtol)
    return None


# ---------------------------------------------------------------------------------------------
# Runs.


@dataclasses.dataclass
class Run:
    """One run of ``integrate``: the end state, the uniform samples over the recorded periods,
    and the continuous-time statistics over them (module docstring)."""

    omega_m: float
    x_end: float
    v_end: float
    t: np.ndarray                # sample times from the start of the run [s]
    x: np.ndarray                # x at t [m]
    v: np.ndarray                # ẋ at t [m/s]
    mean: float
    rms: float                   # RMS of x about its mean [m]
    min: float
    max: float
    separation: float            # fraction of the recorded time in separation [–]
    back_contact: float          # fraction of the recorded time in back-side contact [–]
    impacts: float               # entries into contact (drive or back) from separation per period
    back_impacts: float          # entries into back contact per period
    crossings: int               # regime changes over the whole run

    @property
    def ptp(self):
        return self.max - self.min


def _period_grid(params, omega, scan):
    """The scan grid over one period as fractions of it, the stiffness switches (0 and 1 always)
    among them, and the stiffness on each cell (rectangular wave only, else None)."""
    T = 2 * np.pi / omega
    switches = np.array([0.0, 1.0])
    if params.contact_ratio is not None:
        lo, hi, d = params._wave_levels()
        kmax = hi
        if d > 0:
            s0 = np.mod(-params.stiffness_phase / (2 * np.pi), 1.0)
            s1 = np.mod(d - params.stiffness_phase / (2 * np.pi), 1.0)
            switches = np.unique(np.concatenate([switches, [s0, s1]]))
            switches = switches[np.concatenate([[True], np.diff(switches) > 1e-12])]
            switches[-1] = 1.0
    else:
        kmax = params.stiffness * (1 + sum(abs(a) for _, a, _ in params.stiffness_harmonics))
    Tn = 2 * np.pi / math.sqrt(kmax / params.mass)
    n = int(scan * max(1, math.ceil(T / Tn)))
    uniform = np.linspace(0.0, 1.0, n + 1)
    far = np.min(np.abs(uniform[:, None] - switches[None, :]), axis=1) > 1e-9
    frac = np.sort(np.concatenate([uniform[far], switches]))
    kcell = None
    if params.contact_ratio is not None:
        kcell = params.stiffness_at(0.5 * (frac[:-1] + frac[1:]) * T, omega)
    return frac, switches, kcell


def integrate(params, omega_m, x0, v0, periods, samples_per_period=64, record=None, *,
              method="auto", scan=64, rtol=1e-10):
    """Integrate ``periods`` mesh periods at mesh frequency ``omega_m`` [rad/s] from x0 [m], v0 [m/s]
    at t = 0 (the excitation phase ωm t + φ = φ there), and return a ``Run`` over the last
    ``record`` periods (default: min(periods, 20)) with ``samples_per_period`` samples each.

    ``method``: "exact" (piecewise closed form with event location; constant or rectangular-wave
    k), "ivp" (solve_ivp DOP853, restarted at events; any k), "auto" (exact where it applies);
    both handle the kinks exactly, by events, never by stepping across them (module docstring,
    with the accuracy of each). ``scan``: grid points per period for the crossing search (both
    methods use it for the statistics); ``rtol``: solve_ivp's tolerance ("ivp" only).
    The regime at the start follows from p = x0 − e(0) (and its rate, on a boundary).
    """
    if record is None:
        record = min(periods, 20)
    if not 1 <= record <= periods or int(periods) != periods:
        raise ValueError("need whole periods >= record >= 1")
    if method == "auto":
        method = "ivp" if params.stiffness_harmonics else "exact"
    if method == "exact" and params.stiffness_harmonics:
        raise ValueError('harmonic stiffness needs method="ivp"')
    if method not in ("exact", "ivp"):
        raise ValueError(f"unknown method {method!r}")
    omega = float(omega_m)
    T = 2 * np.pi / omega
    frac, switches, kcell = _period_grid(params, omega, scan)
    xtol = 1e-14 * T / len(frac)
    e0, edot0 = _error(params, omega, 0.0)
    regime = _initial_regime(params, x0 - e0, v0 - edot0)
    x, v = float(x0), float(v0)
    first_record = periods - record
    pieces = []          # (piece, tau_end, t_start) over the recorded periods
    transitions = []     # (time, old, new) over the recorded periods
    crossings = 0
    ivp = _IvpStepper(params, omega, rtol) if method == "ivp" else None

    for n in range(periods):
        keep = n >= first_record
        # stiffness segments of this period (between switches)
        for s_lo, s_hi in zip(switches[:-1], switches[1:]):
            lo_i = int(np.searchsorted(frac, s_lo))
            hi_i = int(np.searchsorted(frac, s_hi))
            grid = (n + frac[lo_i:hi_i + 1]) * T
            kk = params.stiffness if kcell is None else float(kcell[lo_i])
            t, t_end = grid[0], grid[-1]
            tiny = 1e-15 * T
            immediate = events = 0
            while t_end - t > tiny:
                events += 1
                if events > 100000:
                    raise RuntimeError(f"over 100 000 crossings in one stiffness segment at t = {t:.6e} s")
                rest = grid[grid > t + tiny]
                taus = np.concatenate([[0.0], rest - t])
                if method == "exact":
                    piece = _Closed(params, regime, kk, omega, t, x, v)
                    hit = None
                    for sign, offset, new in _guards(regime, params.backlash):
                        tau = _first_crossing(params, omega, piece, taus, sign, offset, xtol)
                        if tau is not None and (hit is None or tau < hit[0]):
                            hit = (tau, new)
                else:
                    piece, hit = ivp.run(regime, kk, t, x, v, t_end)
                if hit is None:
                    if keep:
                        pieces.append((piece, t_end - t, t))
                    x, v = piece.scalar(t_end - t)
                    break
                tau_end, new = hit
                if tau_end > 0:
                    immediate = 0
                    if keep:
                        pieces.append((piece, tau_end, t))
                    x, v = piece.scalar(tau_end)
                else:
                    immediate += 1
                    if immediate > 4:
                        raise RuntimeError(f"grazing contact at t = {t:.6e} s: regimes chatter")
                t = t + tau_end
                crossings += 1
                if keep:
                    transitions.append((t, regime, new))
                regime = new
    return _statistics(params, omega, pieces, transitions, x, v, periods, record,
                       samples_per_period, frac, crossings)


class _IvpStepper:
    """solve_ivp over one regime at a time, with terminal events at the regime's guards."""

    def __init__(self, params, omega, rtol):
        self.p, self.omega, self.rtol = params, omega, rtol
        scale = params._scale()
        self.atol = np.array([rtol * scale, rtol * scale * params.omega_n])
        self.first_step = None

    def run(self, regime, kk, t0, x0, v0, t1):
        p, omega = self.p, self.omega
        m, F, A, phi, b = p.mass, p.force, p.error_amplitude, p.error_phase, p.backlash
        harmonic = bool(p.stiffness_harmonics)
        kbar, terms = p.stiffness, p.stiffness_harmonics
        if regime == SEPARATION:
            cs = 0.0 if p.damping_in_contact_only else p.damping

            def rhs(t, y):
                return np.array([y[1], (F - cs * y[1]) / m])
        else:
            c = p.damping
            off = b if regime == BACK else 0.0

            def rhs(t, y):
                if harmonic:
                    k = kbar * (1 + sum(a * math.cos(r * omega * t + s) for r, a, s in terms))
                else:
                    k = kk
                pen = y[0] - A * math.sin(omega * t + phi) + off
                return np.array([y[1], (F - c * y[1] - k * pen) / m])

        events, targets = [], []
        for sign, offset, new in _guards(regime, b):
            def ev(t, y, sign=sign, offset=offset):
                return sign * (y[0] - A * math.sin(omega * t + phi) + offset)
            ev.terminal, ev.direction = True, -1
            events.append(ev)
            targets.append(new)
        # a switch now: on or outside the boundary and moving out (as in _first_crossing)
        for ev, new, (sign, off, _) in zip(events, targets, _guards(regime, b)):
            gdot = sign * (v0 - A * omega * math.cos(omega * t0 + phi))
            tol = 1e3 * np.finfo(float).eps * (abs(x0) + abs(A) + abs(off))
            if ev(t0, (x0, v0)) <= tol and gdot <= 0:
                return None, (0.0, new)
        step = self.first_step if self.first_step and self.first_step < t1 - t0 else None
        sol = solve_ivp(rhs, (t0, t1), [x0, v0], method="DOP853", rtol=self.rtol, atol=self.atol,
                        events=events, dense_output=True, first_step=step)
        if sol.status < 0:
            raise RuntimeError(sol.message)
        if len(sol.t) > 2:
            self.first_step = sol.t[-2] - sol.t[-3] if len(sol.t) > 3 else sol.t[-1] - sol.t[-2]
        piece = _Dense(sol.sol, regime, t0)
        if sol.status == 1:
            hits = [(float(te[0]), i) for i, te in enumerate(sol.t_events) if len(te)]
            te, i = min(hits)
            return piece, (te - t0, targets[i])
        return piece, None


def _statistics(params, omega, pieces, transitions, x_end, v_end, periods, record, spp, frac,
                crossings):
    T = 2 * np.pi / omega
    t_rec = (periods - record) * T
    duration = record * T
    sample_t = t_rec + np.arange(record * spp) * (T / spp)
    xs = np.empty_like(sample_t)
    vs = np.empty_like(sample_t)
    qx, qw = [], []
    extrema = []
    time_in = {DRIVE: 0.0, SEPARATION: 0.0, BACK: 0.0}
    grid_all = (np.arange(periods - record, periods)[:, None] + frac[None, :-1]).ravel() * T
    grid_all = np.append(grid_all, periods * T)
    for piece, tau_end, t0 in pieces:
        t1 = t0 + tau_end
        time_in[piece.regime] += tau_end
        inner = grid_all[(grid_all > t0 + 1e-15 * T) & (grid_all < t1 - 1e-15 * T)]
        edges = np.concatenate([[0.0], inner - t0, [tau_end]])
        half = 0.5 * np.diff(edges)
        mid = 0.5 * (edges[:-1] + edges[1:])
        nodes = (mid[:, None] + half[:, None] * _GAUSS_NODES[None, :]).ravel()
        xq, _ = piece.eval(nodes)
        qx.append(xq)
        qw.append((half[:, None] * _GAUSS_WEIGHTS[None, :]).ravel())
        xe, ve = piece.eval(edges)
        extrema.extend([float(xe[0]), float(xe[-1])])
        for j in np.flatnonzero(np.sign(ve[:-1]) * np.sign(ve[1:]) < 0):
            tm = brentq(lambda s, piece=piece: piece.scalar(s)[1], edges[j], edges[j + 1],
                        xtol=1e-15 * T)
            extrema.append(piece.scalar(tm)[0])
        sel = (sample_t >= t0 - 1e-15 * T) & (sample_t < t1 - 1e-15 * T)
        if np.any(sel):
            xs[sel], vs[sel] = piece.eval(sample_t[sel] - t0)
    qx = np.concatenate(qx)
    qw = np.concatenate(qw)
    mean = float(np.sum(qw * qx) / np.sum(qw))
    rms = float(np.sqrt(np.sum(qw * (qx - mean) ** 2) / np.sum(qw)))
    impacts = sum(1 for _, old, _ in transitions if old == SEPARATION)
    back = sum(1 for _, old, new in transitions if old == SEPARATION and new == BACK)
    return Run(omega_m=omega, x_end=float(x_end), v_end=float(v_end), t=sample_t, x=xs, v=vs,
               mean=mean, rms=rms, min=min(extrema), max=max(extrema),
               separation=time_in[SEPARATION] / duration, back_contact=time_in[BACK] / duration,
               impacts=impacts / record, back_impacts=back / record, crossings=crossings)


# ---------------------------------------------------------------------------------------------
# Frequency sweeps and jumps.


@dataclasses.dataclass
class Curve:
    """A frequency sweep: arrays in the order of ``omega`` (ascending), whichever ``direction``
    it was swept in; ``x_end``, ``v_end`` the state each frequency's run ended in."""

    omega: np.ndarray
    direction: str
    rms: np.ndarray
    ptp: np.ndarray
    min: np.ndarray
    max: np.ndarray
    mean: np.ndarray
    separation: np.ndarray
    back_contact: np.ndarray
    impacts: np.ndarray
    x_end: np.ndarray
    v_end: np.ndarray
    settle_periods: int
    record_periods: int
    options: dict


def response_curve(params, omegas, direction="up", settle_periods=150, record_periods=20, *,
                   x0=None, v0=0.0, **options):
    """Sweep the mesh frequencies ``omegas`` [rad/s] (ascending) upward or downward, each run
    ``settle_periods`` + ``record_periods`` periods long and started from the previous one's end
    state; the first starts from the static equilibrium x = F̄/k̄ at rest (or ``x0``, ``v0``).
    ``options`` go to ``integrate`` (method, scan, rtol)."""
    omegas = np.asarray(omegas, dtype=float)
    if omegas.ndim != 1 or np.any(np.diff(omegas) <= 0):
        raise ValueError("omegas must be a strictly ascending 1-D array")
    if direction not in ("up", "down"):
        raise ValueError('direction is "up" or "down"')
    order = range(len(omegas)) if direction == "up" else range(len(omegas) - 1, -1, -1)
    x = params.static_deflection if x0 is None else float(x0)
    v = float(v0)
    out = {key: np.empty(len(omegas)) for key in
           ("rms", "ptp", "min", "max", "mean", "separation", "back_contact", "impacts",
            "x_end", "v_end")}
    for i in order:
        run = integrate(params, omegas[i], x, v, settle_periods + record_periods,
                        samples_per_period=8, record=record_periods, **options)
        for key in out:
            out[key][i] = getattr(run, key)
        x, v = run.x_end, run.v_end
    return Curve(omega=omegas, direction=direction, settle_periods=settle_periods,
                 record_periods=record_periods, options=dict(options), **out)


class Jump(NamedTuple):
    omega: float     # midpoint of the two neighbours across the jump [rad/s]
    index: int       # the jump lies between omegas[index] and omegas[index + 1]
    ratio: float     # |Δrms| / min(rms) across it [–]


def jumps(omegas, rms):
    """The largest relative discontinuity of the RMS between neighbouring frequencies."""
    rms = np.asarray(rms, dtype=float)
    omegas = np.asarray(omegas, dtype=float)
    small = np.minimum(rms[:-1], rms[1:])
    ratio = np.abs(np.diff(rms)) / np.maximum(small, np.finfo(float).tiny)
    i = int(np.argmax(ratio))
    return Jump(0.5 * (omegas[i] + omegas[i + 1]), i, float(ratio[i]))


class RefinedJump(NamedTuple):
    omega: float         # midpoint of the final bracket [rad/s]
    before: float        # the last frequency still on the swept branch [rad/s]
    after: float         # the first frequency past the jump [rad/s]
    rms_before: float
    rms_after: float


def refine_jump(params, curve, rtol=1e-4, settle_periods=None, record_periods=None, **options):
    """Bisect the jump of ``curve`` (``jumps``) to a bracket of relative width ``rtol``: each
    trial frequency is run from the state of the last frequency still on the swept branch (the
    state that the sweep, or the bisection, reached there), and counts as on the branch when its
    RMS is nearer (in ratio) to that frequency's RMS than to the RMS past the jump. Near a fold the
    transients slow down, so the located jump depends on ``settle_periods`` (default: the curve's)
    once the bracket gets very narrow."""
    settle = curve.settle_periods if settle_periods is None else settle_periods
    record = curve.record_periods if record_periods is None else record_periods
    opts = {**curve.options, **options}
    i = jumps(curve.omega, curve.rms).index
    b_i, a_i = (i, i + 1) if curve.direction == "up" else (i + 1, i)
    before, after = curve.omega[b_i], curve.omega[a_i]
    rms_b, rms_a = curve.rms[b_i], curve.rms[a_i]
    x, v = curve.x_end[b_i], curve.v_end[b_i]
    while abs(after - before) > rtol * 0.5 * (after + before):
        mid = 0.5 * (before + after)
        run = integrate(params, mid, x, v, settle + record, samples_per_period=8, record=record,
                        **opts)
        if abs(math.log(run.rms / rms_b)) < abs(math.log(run.rms / rms_a)):
            before, rms_b, x, v = mid, run.rms, run.x_end, run.v_end
        else:
            after, rms_a = mid, run.rms
    return RefinedJump(0.5 * (before + after), before, after, rms_b, rms_a)
