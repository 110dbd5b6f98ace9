"""The periodic steady state by harmonic balance (docs/theory.md §16).

The reduced equations of ``_dynamics`` (η̈ = ``forced_acceleration``) are solved for
their periodic response directly: η is a truncated Fourier series on a grid of samples
of one period, the right-hand side is evaluated on the grid (alternating frequency–time),
and Newton's method drives the band-limited residual to zero. Each Newton system is
solved matrix-free by GMRES (lineax), preconditioned by the exact inverse of the
time-invariant part at every retained frequency, Λ + PᵀSP − ω² + iωD.

The form (``Grid``):
- one base frequency |Ω1|/r when the tooth pairing repeats after r ≤ ``ONE_BASE_MAX``
  driving-gear revolutions (r = 1 for equal teeth);
- else the torus of the two shaft angles α1 = |Ω1| t, α2 = |Ω2| t, so that the cost
  does not grow with the hunting period: the mesh is periodic in α1 (its phase is
  Z1·α1), the eccentricities of each shaft's disks in their own angle, and the
  response holds the frequencies k1|Ω1| + k2|Ω2| with |k2| ≤ ``TORUS_BAND`` (distinct
  physical frequencies while |k2| < Z2/(2g)).

Aliasing: kg(ξ) has kinks (a rectangular kg for a spur pair with contact-length
stiffness: jumps) that no affordable grid resolves. The mesh stiffness and the
state-independent mesh excitation kg·ē enter as their exact Fourier series up to twice
the retained band (``mesh_series``: coefficients from ``FINE`` samples of one mesh
period, once per design), and the grid holds four samples per retained harmonic, so
the products kg·δ are Galerkin-exact in the retained band.

Gradients: ``jax.lax.custom_root`` — implicit differentiation, one linear solve with
the transposed Newton matrix (lineax transposes GMRES and its preconditioner), not
through the iterations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import jax.scipy.sparse.linalg as jsl
import numpy as np

from ._dynamics import eccentricity_mesh_error, hunting_revolutions
from ._excitation import contact_integrals, eccentricity_force, eccentricity_mass_row

ONE_BASE_MAX = 4
"""Hunting periods up to this many driving-gear revolutions use one base frequency."""

TORUS_BAND = 1
"""Retained orders |k2| of the driven shaft on the torus: first-order sidebands of the
driven shaft's eccentricities (higher ones are of second order in the eccentricity)."""

FINE = 4096
"""Samples of one mesh period for kg's and kg·ē's Fourier coefficients."""

NEWTON_STEPS = 8
"""Newton iterations at most (the equations are linear but for the eccentricity terms:
two suffice unless an eccentricity is large)."""


@dataclass(frozen=True)
class Grid:
    """The static shape of a harmonic-balance solve.

    ``revolutions`` r: driving-gear revolutions the first axis spans (one base frequency
    |Ω1|/r; 1 on the torus). ``n1`` × ``n2`` samples on the (α1, α2) grid (``n2`` = 1 for
    one base frequency); ``band1``, ``band2`` the retained orders |k1|, |k2|; ``mesh_band``
    the mesh harmonics of kg and kg·ē kept; ``axes`` per disk: 1 turning with the driving
    shaft, 2 with the driven one, 0 still; ``harmonics`` H, the retained mesh harmonics;
    ``mesh_order`` r·Z1, the order k1 of the mesh frequency.
    """

    revolutions: int
    n1: int
    n2: int
    band1: int
    band2: int
    mesh_band: int
    axes: tuple[int, ...]
    harmonics: int
    mesh_order: int

    @property
    def torus(self) -> bool:
        return self.n2 > 1


HARMONICS_MIN = 4
"""The fewest mesh harmonics ``harmonic_count`` retains."""

BAND_MARGIN = 2.0
"""Retained band over the highest retained natural frequency (``harmonic_count``)."""


def harmonic_count(top_mode_hz: float, mesh_hz: float) -> int:
    """H: mesh harmonics reaching ``BAND_MARGIN`` × the highest retained natural frequency
    at the lowest mesh frequency, at least ``HARMONICS_MIN``. Below its highest mode the
    structure passes each harmonic of kg(t)·δ at full strength, and near it amplifies them
    (yu2017 at 420 rpm, highest mode 4.5 kHz: the OLOA RMS is 14 % off the converged value
    with 8 harmonics, 1.5e-4 with 16, 4e-5 with 24); above, inertia filters them."""
    return max(HARMONICS_MIN, math.ceil(BAND_MARGIN * top_mode_hz / mesh_hz))


def grid(system, harmonics: int) -> Grid:
    """The ``Grid`` of a concrete one-pair ``system`` with ``harmonics`` mesh harmonics."""
    pair = system.pairs[0]
    z1 = int(round(float(pair.teeth[0])))
    r = hunting_revolutions(system)
    shafts = (system.disks[pair.driving].shaft, system.disks[pair.driven].shaft)
    axes = tuple(1 if d.shaft == shafts[0] else 2 if d.shaft == shafts[1] else 0 for d in system.disks)
    torus = r > ONE_BASE_MAX
    revolutions = 1 if torus else r
    # every order of the base frequency up to H + ½ mesh orders: mesh harmonics and the
    # shaft-order sidebands between them
    band1 = revolutions * (harmonics * z1 + z1 // 2)
    # kg's series to twice the band and four samples per retained order: kg·δ exact
    n1 = _fft_size(4 * band1 + 2)
    band2 = TORUS_BAND if torus else 0
    n2 = 4 * band2 if torus else 1
    return Grid(revolutions, n1, n2, band1, band2, 2 * harmonics + 1, axes, harmonics,
                revolutions * z1)


def _fft_size(n: int) -> int:
    """The least even 2^a 3^b 5^c ≥ n: the FFT's fast sizes."""
    while True:
        m = n
        for p in (2, 3, 5):
            while m % p == 0:
                m //= p
        if m == 1 and n % 2 == 0:
            return n
        n += 1


def _rows(g: Grid) -> np.ndarray:
    """The retained k2: 0, 1 … band2, −band2 … −1 (one row, 0, for one base frequency)."""
    return np.r_[0:g.band2 + 1, -g.band2:0].astype(int)


def _base_speeds(reduced, g: Grid):
    """w1 = |Ω1|/r and w2 = |Ω2| [rad/s]: the time derivative is w1 ∂α1 + w2 ∂α2."""
    pair = reduced.system.pairs[0]
    w1 = jnp.abs(reduced.spins[pair.driving])
    return w1 / g.revolutions, jnp.abs(reduced.spins[pair.driven])


def angular_frequencies(reduced, g: Grid):
    """ω = k1 w1 + k2 w2 [rad/s] of the retained coefficients, (rows, band1 + 1)."""
    w1, w2 = _base_speeds(reduced, g)
    return _rows(g)[:, None] * w2 + np.arange(g.band1 + 1)[None, :] * w1


def _sample_angles(reduced, g: Grid):
    """The mesh phase Z1·α1 (n1,) and the disks' rotation angles Ω t (n2, n1, disks)."""
    alpha1 = 2 * np.pi * g.revolutions * np.arange(g.n1) / g.n1
    alpha2 = 2 * np.pi * np.arange(g.n2) / g.n2
    spins = reduced.spins
    pair = reduced.system.pairs[0]
    phase = pair.teeth[0] * alpha1  # 2πξ/pbt with ξ = Rb1·α1
    if not g.torus:  # one base frequency: the true times t = α1/|Ω1|
        w1 = jnp.abs(spins[pair.driving])
        return phase, (spins[None, :] * (alpha1 / w1)[:, None])[None]
    axis = np.asarray(g.axes)
    sign = jnp.sign(spins)
    angles = (jnp.asarray(axis == 1) * sign * alpha1[None, :, None]
              + jnp.asarray(axis == 2) * sign * alpha2[:, None, None])
    return phase, angles


def mesh_series(reduced, g: Grid, p: int = 0):
    """Complex Fourier coefficients c_m, m = 0 … ``mesh_band``, of kg(ξ) and of the mesh
    excitation kg·ē(ξ) over one mesh period (Eq. 21-e, 25, 27): f(ξ) = Re Σ (2 − δm0) c_m
    e^{2πi m ξ/pbt}. From ``FINE`` midpoint samples, once per design."""
    pair = reduced.system.pairs[p]
    geometry = reduced.geometries[p]
    u = (np.arange(FINE) + 0.5) / FINE
    length, integral = jax.vmap(lambda xi: contact_integrals(
        xi, pair, geometry, reduced.misalignment[p]))(geometry.base_pitch * u)
    kg = (reduced.mean_kg[p] + 0.0 * length if pair.stiffness_model == "constant"
          else reduced.contact_stiffness[p] * length)
    basis = jnp.asarray(np.exp(-2j * np.pi * np.outer(np.arange(g.mesh_band + 1), u)) / FINE)
    return basis @ kg, basis @ (kg * integral / length)


def _series_at(coeff, phase):
    """Re Σ (2 − δm0) c_m e^{i m phase} at ``phase`` [rad]."""
    m = np.arange(coeff.shape[0])
    return jnp.real(jnp.exp(1j * phase[:, None] * m[None, :]) @ (np.where(m == 0, 1.0, 2.0) * coeff))


def _stiffness(reduced):
    """K = Λ + PᵀSP: the modal stiffness at k̄g with the bearings' skew part."""
    return (jnp.diag(reduced.frequencies**2)
            + reduced.cross_rows.T @ reduced.cross_skew @ reduced.cross_rows)


def _hermitian(q):
    """The part of coefficients q (rows, band1 + 1, …) that a real signal has: on k1 = 0
    the mean of q(k2) and conj q(−k2) (real at k2 = 0); elsewhere q itself."""
    g = q.shape[0]
    flip = (-np.arange(g)) % g  # the row of −k2 (``_rows`` order)
    column = 0.5 * (q[:, 0] + jnp.conj(q[flip, 0]))
    return q.at[:, 0].set(column)


class Problem:
    """R(Q) = 0 for one design at one speed on a ``Grid``: Q the retained complex Fourier
    coefficients of η (rows, band1 + 1, n), carried as a real array (2, rows, band1 + 1, n).

    R = B(ω) Q − F̂: B(ω) = Λ + PᵀSP − ω² + iωD exactly per frequency, F̂ the coefficients of
    the state's time-varying loads, evaluated on the grid (alternating frequency–time). They
    act along a few load directions only — the mesh normal of each pair, each disk's x and
    y — so the grid holds a few scalar series, not the n modal ones."""

    def __init__(self, reduced, g: Grid, coupling: str):
        self.reduced, self.g, self.coupling = reduced, g, coupling
        n = reduced.frequencies.shape[0]
        self.shape = (2, len(_rows(g)), g.band1 + 1, n)
        self.omega = angular_frequencies(reduced, g)
        phase, self.angles = _sample_angles(reduced, g)
        series = [mesh_series(reduced, g, p) for p in range(len(reduced.system.pairs))]
        # the mesh phase on the grid is the first pair's (one-pair systems)
        self.kg = jnp.stack([_series_at(k, phase) for k, _ in series])  # (pairs, n1)
        self.kge = jnp.stack([_series_at(e, phase) for _, e in series])
        self.stiffness = _stiffness(reduced)
        # ∂(kg ē_e)/∂θz of each pair and disk at the static twist (Eq. 17–18: θz inside Φ),
        # the one eccentricity term of J̃ (``mesh_jacobian``): e/Rb of the mesh stiffness
        pairs = range(len(reduced.system.pairs))

        def errors(angles, theta):
            return jnp.stack([eccentricity_mesh_error(reduced, p, angles, theta) for p in pairs])

        slope = jax.vmap(jax.vmap(jax.jacobian(errors, argnums=1), (0, None)), (0, None))(
            self.angles, reduced.gear_static[:, 2])  # (n2, n1, pairs, disks)
        self.eccentricity_slope = jnp.moveaxis(slope, (2, 3), (0, 1)) * self.kg[:, None, None, :]
        self.modes = _state_modes(self.stiffness, reduced.damping)

    @staticmethod
    def complex(x):
        return x[0] + 1j * x[1]

    @staticmethod
    def real(q):
        return jnp.stack([jnp.real(q), jnp.imag(q)])

    def _synthesise(self, q):
        """Samples (…, n2, n1) of the series with coefficients q (…, rows, band1 + 1)."""
        g = self.g
        full = jnp.zeros(q.shape[:-2] + (g.n2, g.n1 // 2 + 1), complex)
        full = full.at[..., _rows(g) % g.n2, :g.band1 + 1].set(q * (g.n1 * g.n2), unique_indices=True)
        return jnp.fft.irfft2(full, s=(g.n2, g.n1))

    def _analyse(self, samples):
        g = self.g
        return (jnp.fft.rfft2(samples) / (g.n1 * g.n2))[..., _rows(g) % g.n2, :g.band1 + 1]

    def time_invariant(self, q):
        """B(ω) Q = (K − ω²) Q + iω D Q, per retained frequency."""
        w = self.omega[..., None]
        return q @ self.stiffness.T - w**2 * q + 1j * w * (q @ self.reduced.damping.T)

    def loads(self, q):
        """F̂: the coefficients of the time-varying loads in modal coordinates at η = Σ Q e^{iωt}."""
        r = self.reduced
        system = r.system
        w = self.omega[..., None]
        rows = r.gear_rows
        # the scalar series the loads depend on: δ per pair, θz, θ̇z, θ̈z per disk
        scalars = jnp.concatenate([
            q @ r.mesh_modal.T, q @ rows[:, 2].T, (1j * w * q) @ rows[:, 2].T,
            (-(w**2) * q) @ rows[:, 2].T], axis=-1)
        s = jnp.moveaxis(self._synthesise(jnp.moveaxis(scalars, -1, 0)), 0, -1)
        pairs, disks = len(system.pairs), len(system.disks)
        delta = s[..., :pairs] + r.static_approach
        theta = s[..., pairs:pairs + disks] + r.gear_static[:, 2]
        rate = s[..., pairs + disks:pairs + 2 * disks]
        accel = s[..., pairs + 2 * disks:]
        mass = jnp.stack([d.mass for d in system.disks])
        ecc = jnp.stack([d.eccentricity for d in system.disks])
        ecc_phase = jnp.stack([d.eccentricity_phase for d in system.disks])

        def point(angles, delta, theta, rate, accel, kg, kge):
            error = jnp.stack([eccentricity_mesh_error(r, p, angles, theta) for p in range(pairs)])
            mesh = kge + kg * error - (kg - r.mean_kg) * delta
            phase = angles + theta + ecc_phase
            fx, fy = eccentricity_force(mass, ecc, phase, r.spins, rate, 0.0, self.coupling)
            if self.coupling == "full":  # the θ̈z terms of Eq. 28, as loads
                mx, my = eccentricity_mass_row(mass, ecc, phase)
                fx, fy = fx - mx * accel, fy - my * accel
            return jnp.concatenate([mesh, fx, fy])

        over1 = jax.vmap(point, in_axes=(0, 0, 0, 0, 0, 1, 1), out_axes=-1)
        grid_loads = jax.vmap(over1, in_axes=(0, 0, 0, 0, 0, None, None), out_axes=-2)(
            self.angles, delta, theta, rate, accel, self.kg, self.kge)  # (loads, n2, n1)
        hat = jnp.moveaxis(self._analyse(grid_loads), 0, -1)
        directions = jnp.concatenate([r.mesh_modal, rows[:, 0], rows[:, 1]])  # (loads, n)
        return hat @ directions

    def residual(self, x):
        """R(Q), with the imaginary part of a real signal's k1 = 0 coefficients (which no
        load sees) set by the identity, so that the Newton matrix is regular."""
        q = self.complex(x)
        h = _hermitian(q)
        r = self.time_invariant(h) - self.loads(h)
        return self.real(_hermitian(r) + (q - h))

    def mesh_jacobian(self, x):
        """J̃ x: the Newton matrix without the eccentricity terms' derivatives — the
        time-invariant part and the parametric mesh stiffness (kg − k̄g) VpVpᵀ. The dropped
        terms are of order e Ω² m / k̄g (below 1e-6 of the mesh term), so Newton's method
        on J̃ converges in as many steps as on the full matrix, at a fraction of a matvec."""
        r = self.reduced
        q = self.complex(x)
        h = _hermitian(q)
        pairs = len(r.system.pairs)
        s = self._synthesise(jnp.moveaxis(
            jnp.concatenate([h @ r.mesh_modal.T, h @ r.gear_rows[:, 2].T], axis=-1), -1, 0))
        delta, theta = s[:pairs], s[pairs:]  # (pairs | disks, n2, n1)
        stiffness = (self.kg - r.mean_kg[:, None])[:, None] * delta
        mesh = stiffness - jnp.einsum("pdab,dab->pab", self.eccentricity_slope, theta)
        mesh = jnp.moveaxis(self._analyse(mesh), 0, -1)
        return self.real(_hermitian(self.time_invariant(h) + mesh @ r.mesh_modal) + (q - h))

    def precondition(self, x):
        """B(ω)⁻¹ on the real coefficients (``_state_modes``); the identity on the non-real part."""
        q = self.complex(x)
        h = _hermitian(q)
        left, s, right = self.modes
        inverse = ((h @ right.T) / (1j * self.omega[..., None] - s)) @ left.T
        return self.real(inverse + (q - h))

    def coefficients(self, x):
        return _hermitian(self.complex(x))


def _state_modes(stiffness, damping):
    """B(ω)⁻¹ = L diag(1/(iω − s)) R for every ω: the eigenvalues s and vectors V of the
    first-order A = [[0, I], [−K, −D]], L = V's displacement rows, R = V⁻¹'s force columns.
    One 2n × 2n eigen solve instead of an n × n inverse per frequency; a preconditioner
    only, so it is not differentiated."""
    n = stiffness.shape[0]
    a = jnp.block([[jnp.zeros((n, n)), jnp.eye(n)], [-stiffness, -damping]])
    s, v = jnp.linalg.eig(jax.lax.stop_gradient(a))
    return v[:n], s, jnp.linalg.inv(v)[:, n:]


RESTART = 30
"""GMRES restart length (Krylov vectors kept)."""


def _gmres(matvec, b, preconditioner, tol):
    """matvec⁻¹ b by restarted GMRES to relative ``tol``, on the problem scaled to O(1)
    (jax.scipy's GMRES treats tiny Krylov vectors as a breakdown, and modal amplitudes are
    ~1e-9)."""
    rho = jnp.maximum(jnp.linalg.norm(b), 1e-300)
    sigma = jnp.maximum(jnp.linalg.norm(preconditioner(b)), 1e-300)
    y, _ = jsl.gmres(lambda y: matvec(sigma * y) / rho, b / rho,
                     M=lambda v: preconditioner(rho * v) / sigma, tol=tol, atol=0.0,
                     restart=RESTART, maxiter=3, solve_method="incremental")
    return sigma * y


def solve(reduced, g: Grid, coupling: str, tol: float = 1e-10):
    """The periodic steady state's ``Problem`` and real coefficients x, the relative
    residual reached (max-norm, relative to the forcing R(0)), and the Newton steps taken."""
    problem = Problem(reduced, g, coupling)
    structure = jax.ShapeDtypeStruct(problem.shape, jnp.float64)
    transposed = jax.linear_transpose(problem.precondition, structure)

    def linear(matvec, b):
        # the transposed solve (reverse mode) is preconditioned by the transposed blocks
        return jax.lax.custom_linear_solve(
            matvec, b, solve=lambda mv, b: _gmres(mv, b, problem.precondition, 1e-2 * tol),
            transpose_solve=lambda vm, b: _gmres(vm, b, lambda v: transposed(v)[0], 1e-2 * tol))

    def newton(f, x0):
        r0 = f(x0)
        scale = jnp.maximum(jnp.max(jnp.abs(r0)), 1e-300)
        # each step solves to a fraction of the final tolerance, not of its own residual
        target = 1e-2 * tol * jnp.linalg.norm(r0)

        def step(state):
            x, r, _, k = state
            x = x - _gmres(problem.mesh_jacobian, r, problem.precondition,
                           jnp.minimum(0.1, target / jnp.linalg.norm(r)))
            r = f(x)
            return x, r, jnp.max(jnp.abs(r)) / scale, k + 1

        def going(state):
            return (state[2] > tol) & (state[3] < NEWTON_STEPS)

        x, _, residual, steps = jax.lax.while_loop(going, step, (x0, r0, jnp.asarray(jnp.inf), 0))
        # float: custom_root gives its auxiliary outputs float tangents
        return x, (residual, steps.astype(float))

    x, (residual, steps) = jax.lax.custom_root(problem.residual, jnp.zeros(problem.shape), newton,
                                               linear, has_aux=True)
    return problem, x, residual, steps.astype(int)


def trajectory(problem: Problem, x, count: int, cycles: int):
    """η and η̇ at ``count`` uniform samples of ``cycles`` periods of the grid's first axis
    (one hunting period: ``cycles`` = 1 for one base frequency, r on the torus): the series
    evaluated along α2 = (|Ω2|/|Ω1|)·α1. Orders beyond the samples' Nyquist fold onto
    them, as sampling aliases them."""
    g = problem.g
    q = problem.coefficients(x)
    per_cycle = count // cycles
    weight = np.where(np.arange(g.band1 + 1) == 0, 1.0, 2.0)[None, :, None]
    k2 = _rows(g)
    j = np.arange(count)
    w1, w2 = _base_speeds(problem.reduced, g)
    ratio = w2 / w1 if g.torus else 0.0

    def along(q):
        folded = jnp.zeros((len(k2), per_cycle, q.shape[-1]), complex)
        folded = folded.at[:, np.arange(g.band1 + 1) % per_cycle].add(weight * q)
        per = per_cycle * jnp.fft.ifft(folded, axis=1)[:, j % per_cycle]  # (k2, count, n)
        turn = jnp.exp(1j * k2[:, None] * ratio * (2 * np.pi * j / per_cycle)[None, :])
        # k1 = 0 counted once with both signs of k2; k1 > 0 twice, the real part
        return jnp.real(jnp.einsum("kt,ktn->tn", turn, per))

    return along(q), along(1j * problem.omega[..., None] * q)


FLOQUET_STEPS = 64
"""Exponential (midpoint) steps of the monodromy over one mesh period."""

UNSTABLE = 1e-6
"""A steady state is unstable when a Floquet multiplier exceeds 1 + 1e-6 in modulus
(an undamped mode that no load reaches has |μ| = 1 to round-off)."""


def floquet_max(reduced, g: Grid):
    """The largest Floquet multiplier modulus |μ| of the variational equations over one
    mesh period Tm (docs/theory.md §16.4): ξ̇ = A(t) ξ, ξ = (η, η̇),
    A = [[0, I], [−K − Σp Vp (kg,p(t) − k̄g,p) Vpᵀ, −D]], with the grid's band-limited kg;
    the monodromy Φ(Tm) is the product of exp(A(t_mid) h) over ``FLOQUET_STEPS`` steps.
    The eccentricity terms (of order e Ω² m, periodic over the hunting period, not Tm) are
    left out: the test is the parametric stability of the mesh, which decides it."""
    r = reduced
    pair = r.system.pairs[0]
    n = r.frequencies.shape[0]
    wm = jnp.abs(r.spins[pair.driving]) * pair.teeth[0]  # mesh angular frequency
    h = 2 * jnp.pi / wm / FLOQUET_STEPS
    phases = 2 * np.pi * (np.arange(FLOQUET_STEPS) + 0.5) / FLOQUET_STEPS
    series = [mesh_series(r, g, p) for p in range(len(r.system.pairs))]
    kg = jnp.stack([_series_at(k, phases) for k, _ in series])  # (pairs, steps)
    mean_stiffness = _stiffness(r)

    def step(phi, kg_t):
        stiffness = mean_stiffness + jnp.einsum(
            "p,pi,pj->ij", kg_t - r.mean_kg, r.mesh_modal, r.mesh_modal)
        a = jnp.block([[jnp.zeros((n, n)), jnp.eye(n)], [-stiffness, -r.damping]])
        return jax.scipy.linalg.expm(a * h) @ phi, None

    monodromy, _ = jax.lax.scan(step, jnp.eye(2 * n), kg.T)
    return jnp.max(jnp.abs(jnp.linalg.eigvals(jax.lax.stop_gradient(monodromy))))


def tail_energy(problem: Problem, x):
    """The DTE's energy in its highest retained mesh-harmonic band, (H − ½, H + ½] mesh
    orders, as a fraction of its whole dynamic energy: the truncation's measure."""
    g = problem.g
    q = problem.coefficients(x) @ problem.reduced.mesh_modal[0]  # (rows, band1 + 1)
    weight = np.where(np.arange(g.band1 + 1) == 0, 1.0, 2.0)
    energy = weight * jnp.abs(q) ** 2
    energy = energy.at[0, 0].set(0.0)
    top = np.arange(g.band1 + 1) > g.band1 - g.mesh_order
    return jnp.sum(energy * top) / jnp.maximum(jnp.sum(energy), 1e-300)
