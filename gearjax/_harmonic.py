"""The periodic steady state by harmonic balance (docs/theory.md §13.2).

The reduced equations of ``_dynamics`` are solved for their periodic response directly:
η is a truncated Fourier series, the state's time-varying loads are evaluated on a grid of
samples (alternating frequency–time), and Newton's method drives the residual of the
retained harmonics to zero. Each Newton system is solved matrix-free by GMRES,
preconditioned by the exact inverse of the time-invariant part at every retained
frequency, B(ω) = Λ + PᵀSP − ω² + iωD.

The torus (``Grid``): the response of a pair holds the mesh harmonics m·ωm and, around
each, low shaft orders from the eccentricities, j1|Ω1| + j2|Ω2|. The unknowns are the
coefficients Q(j2, j1, m), m ≤ H, |j| ≤ ``SHAFT_ORDERS`` or ``TORUS_ORDERS``, on independent
angles — the mesh phase φm (kg and the profile errors are periodic in it) and the shaft angles
(each disk's eccentricity turns with its shaft) — so that neither the many shaft orders
between mesh harmonics nor the hunting period enter the cost of the solve. Along the physical trajectory
φm = ωm t, α = |Ω| t the torus solution is the periodic steady state; the retained
(j2, j1, m) have distinct physical frequencies while |j| is small against the teeth.
- one shaft angle β = |Ω1| t / r when the tooth pairing repeats after r ≤ ``ONE_BASE_MAX``
  driving-gear revolutions (r = 1 for equal teeth: both gears turn at |Ω1|); the gears
  turn at orders r and Z1/g of it;
- else the two shaft angles α1 = |Ω1| t and α2 = |Ω2| t.

Aliasing: kg(ξ) has kinks (a rectangular kg for a spur pair with contact-length
stiffness: jumps) that no affordable grid resolves. The mesh stiffness and the
state-independent mesh excitation kg·ē enter as their exact Fourier series up to twice
the retained band (``mesh_series``: coefficients from ``FINE`` samples of one mesh
period, once per design), and the grid holds four samples per retained harmonic, so
the products kg·δ are Galerkin-exact in the retained band.

Gradients: ``jax.lax.custom_root`` — implicit differentiation, one linear solve with
the transposed Newton matrix, not through the iterations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import jax.scipy.sparse.linalg as jsl
import numpy as np

from ._dynamics import contact_state, eccentricity_mesh_error, hunting_revolutions
from ._excitation import eccentricity_force, eccentricity_mass_row

ONE_BASE_MAX = 4
"""Hunting periods up to this many driving-gear revolutions use one shaft angle."""

SHAFT_ORDERS = 2
"""Retained orders |j| of one shaft angle about each mesh harmonic: the eccentricities give
the first, their coupling through θz the second (with one shaft angle both gears' products)."""

TORUS_ORDERS = 1
"""Retained orders |j1|, |j2| of each of two shaft angles: the first, and the products of
both gears' eccentricities (j1, j2) = (±1, ±1); the orders ±2 of one gear, second order in
its own eccentricity, are left out (49/51 teeth at 6000 rpm: within 1e-6 of the time engine)."""

FINE = 4096
"""Samples of one mesh period for kg's and kg·ē's Fourier coefficients."""

NEWTON_STEPS = 8
"""Newton iterations at most (the equations are linear but for the eccentricity terms:
two suffice unless an eccentricity is large)."""

HARMONICS_MIN = 16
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


@dataclass(frozen=True)
class Grid:
    """The static shape of a harmonic-balance solve.

    ``harmonics`` H mesh harmonics on ``mesh_samples`` samples of the mesh phase;
    ``shaft_samples`` (n2, n1) and ``shaft_orders`` (J2, J1) of the shaft angles (n2 = 1,
    J2 = 0 with one shaft angle); ``revolutions`` r: driving-gear revolutions per turn of
    the first shaft angle; ``orders`` per disk: (shaft axis 1 or 2, 0 when still; the
    disk's order of that angle); ``mesh_band`` the mesh harmonics of kg and kg·ē kept.
    """

    harmonics: int
    mesh_samples: int
    shaft_samples: tuple[int, int]
    shaft_orders: tuple[int, int]
    revolutions: int
    orders: tuple[tuple[int, int], ...]
    mesh_band: int

    @property
    def shape(self) -> tuple[int, int, int]:
        """Samples (n2, n1, nm)."""
        return (*self.shaft_samples, self.mesh_samples)

    @property
    def coefficients(self) -> tuple[int, int, int]:
        """Retained coefficients (2 J2 + 1, 2 J1 + 1, H + 1)."""
        j2, j1 = self.shaft_orders
        return (2 * j2 + 1, 2 * j1 + 1, self.harmonics + 1)


def grid(system, harmonics: int) -> Grid:
    """The ``Grid`` of a concrete one-pair ``system`` with ``harmonics`` mesh harmonics."""
    pair = system.pairs[0]
    z1 = int(round(float(pair.teeth[0])))
    r = hunting_revolutions(system)
    shafts = (system.disks[pair.driving].shaft, system.disks[pair.driven].shaft)
    if r <= ONE_BASE_MAX:  # one shaft angle β = |Ω1| t / r; the gears at orders r, Z1/g
        driven_order = z1 // math.gcd(z1, int(round(float(pair.teeth[1]))))
        shaft_orders = (0, SHAFT_ORDERS * max(r, driven_order))
        orders = tuple((1, r) if d.shaft == shafts[0] else (1, driven_order)
                       if d.shaft == shafts[1] else (0, 0) for d in system.disks)
    else:
        shaft_orders = (TORUS_ORDERS, TORUS_ORDERS)
        orders = tuple((1, 1) if d.shaft == shafts[0] else (2, 1) if d.shaft == shafts[1]
                       else (0, 0) for d in system.disks)
        r = 1
    # four samples per retained order: the eccentricity terms' products with θz stay
    # inside; kg's series to twice the band and four samples per harmonic: kg·δ exact
    shaft_samples = tuple(1 if j == 0 else _fft_size(4 * j) for j in shaft_orders)
    return Grid(harmonics, _fft_size(4 * harmonics + 2), shaft_samples, shaft_orders, r,
                orders, 2 * harmonics + 1)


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


def _rows(orders: int) -> np.ndarray:
    """Retained orders 0, 1 … J, −J … −1."""
    return np.r_[0:orders + 1, -orders:0].astype(int)


def _speeds(reduced, g: Grid):
    """(ωm, w1, w2) [rad/s]: ∂t = ωm ∂φm + w1 ∂α1 + w2 ∂α2 along the trajectory."""
    pair = reduced.system.pairs[0]
    w1 = jnp.abs(reduced.spins[pair.driving])
    w2 = jnp.abs(reduced.spins[pair.driven]) if g.shaft_samples[0] > 1 else 0.0 * w1
    return w1 * pair.teeth[0], w1 / g.revolutions, w2


def angular_frequencies(reduced, g: Grid):
    """ω = m ωm + j1 w1 + j2 w2 [rad/s] of the retained coefficients (2J2+1, 2J1+1, H+1)."""
    wm, w1, w2 = _speeds(reduced, g)
    j2, j1 = (_rows(j) for j in g.shaft_orders)
    return (j2[:, None, None] * w2 + j1[None, :, None] * w1
            + np.arange(g.harmonics + 1)[None, None, :] * wm)


def _sample_angles(reduced, g: Grid):
    """The mesh phase φm (nm,) and the disks' rotation angles on the grid (n2, n1, nm, disks)."""
    n2, n1, nm = g.shape
    phase = 2 * np.pi * np.arange(nm) / nm
    alpha = (2 * np.pi * np.arange(n1) / n1, 2 * np.pi * np.arange(n2) / n2)
    sign = jnp.sign(reduced.spins)
    columns = []
    for d, (axis, order) in enumerate(g.orders):
        if axis == 1:
            angle = jnp.broadcast_to(alpha[0][None, :, None] * order, g.shape)
        elif axis == 2:
            angle = jnp.broadcast_to(alpha[1][:, None, None] * order, g.shape)
        else:
            angle = jnp.zeros(g.shape)
        columns.append(sign[d] * angle)
    return phase, jnp.stack(columns, axis=-1)


def mesh_series(reduced, g: Grid, p: int = 0):
    """Complex Fourier coefficients c_m, m = 0 … ``mesh_band``, of kg(ξ) and of the mesh
    excitation kg·ē(ξ) over one mesh period (Eq. 21-e, 25, 27): f(ξ) = Re Σ (2 − δm0) c_m
    e^{2πi m ξ/pbt}. From ``FINE`` midpoint samples, once per design."""
    u = (np.arange(FINE) + 0.5) / FINE
    kg, error = jax.vmap(lambda xi: contact_state(reduced, p, xi))(reduced.geometries[p].base_pitch * u)
    basis = jnp.asarray(np.exp(-2j * np.pi * np.outer(np.arange(g.mesh_band + 1), u)) / FINE)
    return basis @ kg, basis @ (kg * error)


def sampled_mesh_state(reduced, ts, theta, per_mesh: int):
    """``_dynamics.mesh_state`` at samples t_k = start + k Tm/``per_mesh`` (start whole
    revolutions): kg and the profile and misalignment error at the ``per_mesh`` mesh phases
    the samples repeat, the eccentricity's ē_e at every sample; so the cost of a hunting
    period's outputs does not grow with its length."""
    phase = np.arange(ts.shape[0]) % per_mesh
    angles = reduced.spins[None, :] * ts[:, None]
    kgs, excitations = [], []
    for p in range(len(reduced.system.pairs)):
        xi = reduced.geometries[p].base_pitch * np.arange(per_mesh) / per_mesh
        kg, error = jax.vmap(lambda x, p=p: contact_state(reduced, p, x))(xi)
        ecc = jax.vmap(lambda a, th, p=p: eccentricity_mesh_error(reduced, p, a, th))(angles, theta)
        kgs.append(kg[phase])
        excitations.append(kg[phase] * (error[phase] + ecc))
    return jnp.stack(kgs, axis=1), jnp.stack(excitations, axis=1)


def _series_at(coeff, phase):
    """Re Σ (2 − δm0) c_m e^{i m phase} at ``phase`` [rad]."""
    m = np.arange(coeff.shape[0])
    return jnp.real(jnp.exp(1j * phase[:, None] * m[None, :]) @ (np.where(m == 0, 1.0, 2.0) * coeff))


def _stiffness(reduced):
    """K = Λ + PᵀSP: the modal stiffness at k̄g with the bearings' skew part."""
    return (jnp.diag(reduced.frequencies**2)
            + reduced.cross_rows.T @ reduced.cross_skew @ reduced.cross_rows)


def _hermitian(q):
    """The part of coefficients q (2J2+1, 2J1+1, H+1, …) that a real signal has: on m = 0
    the mean of q(j) and conj q(−j) (real at j = 0); elsewhere q itself."""
    f2, f1 = ((-np.arange(k)) % k for k in q.shape[:2])  # the row of −j (``_rows`` order)
    column = 0.5 * (q[:, :, 0] + jnp.conj(q[f2][:, f1, 0]))
    return q.at[:, :, 0].set(column)


class Problem:
    """R(Q) = 0 for one design at one speed on a ``Grid``: Q the retained complex Fourier
    coefficients of η (2J2+1, 2J1+1, H+1, n), carried as a real array (2, …).

    R = B(ω) Q − F̂: B(ω) per retained frequency exactly, F̂ the coefficients of the state's
    time-varying loads, evaluated on the grid (alternating frequency–time). They act along a
    few load directions only — the mesh normal of each pair, each disk's x and y — so the
    grid holds a few scalar series, not the n modal ones."""

    def __init__(self, reduced, g: Grid, coupling: str):
        self.reduced, self.g, self.coupling = reduced, g, coupling
        n = reduced.frequencies.shape[0]
        self.shape = (2, *g.coefficients, n)
        self.omega = angular_frequencies(reduced, g)
        phase, self.angles = _sample_angles(reduced, g)
        self.series = [mesh_series(reduced, g, p) for p in range(len(reduced.system.pairs))]
        # every pair's mesh phase is the first pair's (one-pair systems)
        self.kg = jnp.stack([_series_at(k, phase) for k, _ in self.series])  # (pairs, nm)
        self.kge = jnp.stack([_series_at(e, phase) for _, e in self.series])
        # kg and kg·ē at every sample (pairs, samples), and the loads' modal directions
        # (V0 per pair, each disk's x and y): fixed for the solve, used by every residual
        pairs = len(reduced.system.pairs)
        self.mesh_samples = [jnp.broadcast_to(f[:, None, None, :], (pairs, *g.shape)).reshape(pairs, -1)
                             for f in (self.kg, self.kge)]
        rows = reduced.gear_rows
        self.directions = jnp.concatenate([reduced.mesh_modal, rows[:, 0], rows[:, 1]])
        self.stiffness = _stiffness(reduced)
        self.modes = _state_modes(self.stiffness, reduced.damping)
        # ∂(kg ē_e)/∂θz of each pair and disk at the static twist (Eq. 17–18: θz inside Φ),
        # the one eccentricity term of J̃ (``mesh_jacobian``): e/Rb of the mesh stiffness
        pairs = range(len(reduced.system.pairs))

        def errors(angles, theta):
            return jnp.stack([eccentricity_mesh_error(reduced, p, angles, theta) for p in pairs])

        slope = jax.vmap(jax.jacobian(errors, argnums=1), (0, None))(
            self.angles.reshape(-1, self.angles.shape[-1]), reduced.gear_static[:, 2])
        self.eccentricity_slope = (jnp.moveaxis(slope, 0, -1).reshape(slope.shape[1:] + g.shape)
                                   * self.kg[:, None, None, None, :])  # (pairs, disks, n2, n1, nm)
        # and the θ̈z terms' coefficients m e (−sin Φ, cos Φ) (Eq. 28), (2, disks, n2, n1, nm)
        disks = reduced.system.disks
        phase = (self.angles + reduced.gear_static[:, 2]
                 + jnp.stack([d.eccentricity_phase for d in disks]))
        self.mass_rows = jnp.moveaxis(eccentricity_mass_row(
            jnp.stack([d.mass for d in disks]), jnp.stack([d.eccentricity for d in disks]),
            phase), -1, 1) if coupling == "full" else None

    @staticmethod
    def complex(x):
        return x[0] + 1j * x[1]

    @staticmethod
    def real(q):
        return jnp.stack([jnp.real(q), jnp.imag(q)])

    def _index(self):
        g = self.g
        (n2, n1, _), (j2, j1) = g.shape, g.shaft_orders
        return (_rows(j2)[:, None, None] % n2, _rows(j1)[None, :, None] % n1,
                np.arange(g.harmonics + 1)[None, None, :])

    def _synthesise(self, q):
        """Samples (…, n2, n1, nm) of the series with coefficients q (…, 2J2+1, 2J1+1, H+1)."""
        g = self.g
        size = np.prod(g.shape)
        full = jnp.zeros(q.shape[:-3] + g.shape[:2] + (g.mesh_samples // 2 + 1,), complex)
        full = full.at[(..., *self._index())].set(q * size, unique_indices=True)
        return jnp.fft.irfftn(full, s=g.shape, axes=(-3, -2, -1))

    def _analyse(self, samples):
        full = jnp.fft.rfftn(samples, axes=(-3, -2, -1)) / np.prod(self.g.shape)
        return full[(..., *self._index())]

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
        s = s.reshape(-1, s.shape[-1])  # (samples, scalars)
        pairs, disks = len(system.pairs), len(system.disks)
        delta = s[:, :pairs] + r.static_approach
        theta = s[:, pairs:pairs + disks] + r.gear_static[:, 2]
        rate = s[:, pairs + disks:pairs + 2 * disks]
        accel = s[:, pairs + 2 * disks:]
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

        grid_loads = jax.vmap(point, in_axes=(0, 0, 0, 0, 0, 1, 1), out_axes=-1)(
            self.angles.reshape(-1, disks), delta, theta, rate, accel, *self.mesh_samples)
        hat = jnp.moveaxis(self._analyse(grid_loads.reshape(-1, *self.g.shape)), 0, -1)
        return hat @ self.directions

    def residual(self, x):
        """R(Q), with the imaginary part of a real signal's m = 0 coefficients (which no
        load sees) set by the identity, so that the Newton matrix is regular."""
        q = self.complex(x)
        h = _hermitian(q)
        r = self.time_invariant(h) - self.loads(h)
        return self.real(_hermitian(r) + (q - h))

    def mesh_jacobian(self, x):
        """J̃ x: the Newton matrix at the static twist without the eccentricity forces'
        derivatives in θz and θ̇z — the time-invariant part, the parametric mesh stiffness
        (kg − k̄g) VpVpᵀ, the mesh excitation's θz slope (e/Rb of the mesh stiffness) and the
        θ̈z terms (e √(m/Ip) of the inertia). The dropped terms are of order e Ω² m / k̄g
        (below 1e-6 of the mesh term), so Newton's method on J̃ converges in as many steps as
        on the full matrix, at a fraction of a matvec."""
        r = self.reduced
        q = self.complex(x)
        h = _hermitian(q)
        pairs, disks = len(r.system.pairs), len(r.system.disks)
        w = self.omega[..., None]
        scalars = [h @ r.mesh_modal.T, h @ r.gear_rows[:, 2].T]
        if self.mass_rows is not None:
            scalars.append((-(w**2) * h) @ r.gear_rows[:, 2].T)
        s = self._synthesise(jnp.moveaxis(jnp.concatenate(scalars, axis=-1), -1, 0))
        delta, theta = s[:pairs], s[pairs:pairs + disks]  # (pairs | disks, n2, n1, nm)
        loads = [(self.kg - r.mean_kg[:, None])[:, None, None, :] * delta
                 - jnp.einsum("pd...,d...->p...", self.eccentricity_slope, theta)]
        directions = [r.mesh_modal]
        if self.mass_rows is not None:
            loads.append((self.mass_rows * s[pairs + disks:]).reshape(-1, *self.g.shape))
            directions += [r.gear_rows[:, 0], r.gear_rows[:, 1]]
        hat = jnp.moveaxis(self._analyse(jnp.concatenate(loads)), 0, -1)
        return self.real(_hermitian(self.time_invariant(h) + hat @ jnp.concatenate(directions))
                         + (q - h))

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


def trajectory(problem: Problem, x, count: int, per_mesh: int, start=0.0):
    """η and η̇ at ``count`` samples t_k = start + k Tm/``per_mesh`` along the trajectory
    φm = ωm t, α = |Ω| t (``start`` a whole number of driving-gear revolutions, ``count``
    of whole mesh periods). Mesh harmonics beyond per_mesh/2 fold onto the samples, as
    sampling aliases them."""
    g = problem.g
    wm, w1, w2 = _speeds(problem.reduced, g)
    j2, j1 = (_rows(j) for j in g.shaft_orders)
    # each row's shaft frequency, in radians per sample
    turn = (j2[:, None] * w2 + j1[None, :] * w1).reshape(-1) * (2 * jnp.pi / (wm * per_mesh))
    weight = np.where(np.arange(g.harmonics + 1) == 0, 1.0, 2.0)[:, None]
    sample = np.arange(per_mesh)
    periods = np.arange(count // per_mesh)

    def along(q):
        q = (weight * q).reshape(-1, g.harmonics + 1, q.shape[-1])  # (rows, H + 1, n)
        folded = jnp.zeros((q.shape[0], per_mesh, q.shape[-1]), complex)
        folded = folded.at[:, np.arange(g.harmonics + 1) % per_mesh].add(q)
        within = per_mesh * jnp.fft.ifft(folded, axis=1)  # the mesh series at each sample
        within = within * jnp.exp(1j * turn[:, None, None] * sample[None, :, None])
        # (rows, periods); the shaft angles at ``start`` (the mesh phase there is 0)
        offset = (j2[:, None] * w2 + j1[None, :] * w1).reshape(-1) * start
        across = jnp.exp(1j * (turn[:, None] * per_mesh * periods[None, :] + offset[:, None]))
        return jnp.real(jnp.einsum("ra,rln->aln", across, within)).reshape(count, -1)

    q = problem.coefficients(x)
    return along(q), along(1j * problem.omega[..., None] * q)


FLOQUET_STEPS = 128
"""Split steps of the monodromy over one mesh period."""

UNSTABLE = 1e-6
"""A steady state is unstable when a Floquet multiplier exceeds 1 + 1e-6 in modulus
(an undamped mode that no load reaches has |μ| = 1 to round-off)."""


def floquet_max(reduced, g: Grid, problem: Problem | None = None):
    """The largest Floquet multiplier modulus |μ| of the variational equations over one
    mesh period Tm (docs/theory.md §13.4): ξ̇ = (A0 + ΔA(t)) ξ, ξ = (η, η̇),
    A0 = [[0, I], [−K, −D]], ΔA = −Σp (kg,p(t) − k̄g,p) [0; Vp][Vp; 0]ᵀ with the grid's
    band-limited kg. The monodromy is the product of Strang steps
    exp(A0 h/2) exp(ΔA h) exp(A0 h/2) in A0's eigenvectors (``_state_modes``; a
    ``problem`` of the same design and speed lends its own, and its kg series), where
    exp(A0 h/2) is diagonal and exp(ΔA h) = I + ΔA h exactly (ΔA² = 0): a step costs O(n²).
    The eccentricity terms (of order e Ω² m, periodic over the hunting period, not Tm) are
    left out: the test is the parametric stability of
    the mesh, which decides it."""
    r = reduced
    pair = r.system.pairs[0]
    n = r.frequencies.shape[0]
    left, s, right = problem.modes if problem else _state_modes(_stiffness(r), r.damping)
    wm = jnp.abs(r.spins[pair.driving]) * pair.teeth[0]  # mesh angular frequency
    h = 2 * jnp.pi / wm / FLOQUET_STEPS
    phases = 2 * np.pi * (np.arange(FLOQUET_STEPS) + 0.5) / FLOQUET_STEPS
    series = problem.series if problem else [mesh_series(r, g, p) for p in range(len(r.system.pairs))]
    kg = jnp.stack([_series_at(k, phases) for k, _ in series]) - r.mean_kg[:, None]
    # ΔA = −Σ Δkg b cᵀ, b = [0; Vp], c = [Vp; 0]: in eigen-coordinates u = V⁻¹ b, w = Vᵀ c
    u = right @ r.mesh_modal.T  # (2n, pairs): V⁻¹'s force columns on Vp
    w = (r.mesh_modal @ left).T  # (2n, pairs): Vp on V's displacement rows
    half = jnp.exp(s * h / 2)

    def step(m, dk):
        m = half[:, None] * m
        m = m - h * (u * dk) @ (w.T @ m)
        return half[:, None] * m, None

    monodromy, _ = jax.lax.scan(step, jnp.eye(2 * n, dtype=complex), kg.T)
    return jnp.max(jnp.abs(jnp.linalg.eigvals(jax.lax.stop_gradient(monodromy))))


def tail_energy(problem: Problem, x):
    """The DTE's energy in its highest retained mesh harmonic, as a fraction of its whole
    dynamic energy: the truncation's measure."""
    q = problem.coefficients(x) @ problem.reduced.mesh_modal[0]  # (2J2+1, 2J1+1, H+1)
    energy = np.where(np.arange(q.shape[-1]) == 0, 1.0, 2.0) * jnp.abs(q) ** 2
    energy = energy.at[0, 0, 0].set(0.0)
    return jnp.sum(energy[..., -1]) / jnp.maximum(jnp.sum(energy), 1e-300)
