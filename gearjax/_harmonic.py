"""The periodic steady state by harmonic balance (docs/theory.md §13.2).

The reduced equations of ``_dynamics`` are solved for their periodic response directly:
η is a truncated Fourier series, the state's time-varying loads are evaluated on a grid of
samples (alternating frequency–time), and Newton's method drives the residual of the
retained harmonics to zero. The loads read the state through a few channels (δ of each pair,
θz of each disk) and act along a few directions, so the unknowns of Newton's method are the
channels' coefficients z, η̂ = B(ω)⁻¹ Dₒᵤₜᵀ F̂(z) with B(ω) = Λ + PᵀSP − ω² + iωD exact at every
retained frequency (``Problem.channel_residual``); each Newton system is solved matrix-free by
GMRES.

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
A train (docs/theory.md §14.6): the first pair's mesh phase, a shaft angle per shaft carrying an
eccentric disk and the mesh phase of every later pair, each with its own harmonics
(``stage_harmonics``), so that the train's period — the LCM of its stages', thousands of
revolutions — does not enter the cost either.

Aliasing: kg(ξ) has kinks (a rectangular kg for a spur pair with contact-length
stiffness: jumps) that no affordable grid resolves. The mesh stiffness and the
state-independent mesh excitation kg·ē enter as their exact Fourier series up to twice
the retained band (``mesh_series``: coefficients from ``FINE`` samples of one mesh
period, once per design), and the grid holds four samples per retained harmonic, so
the products kg·δ are Galerkin-exact in the retained band.

Gradients: implicit differentiation (``_root``), one linear solve with the transposed
Newton matrix, not through the iterations.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _backlash as backlash
from . import _linalg as linalg
from ._dynamics import contact_state, eccentricity_mesh_error, has_backlash
from ._excitation import eccentricity_force, eccentricity_mass_row, mesh_position
from ._train import hunting_revolutions, mesh_rates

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

NONLINEAR_STEPS = 60
"""Newton iterations at most with the nonlinear contact (``_damped_step``)."""

HALVINGS = 8
"""Step halvings at most in one damped Newton step."""

HARMONICS_MIN = 16
"""The fewest mesh harmonics ``harmonic_count`` retains."""

BAND_MARGIN = 2.0
"""Retained band over the highest retained natural frequency (``harmonic_count``)."""


def harmonic_count(top_mode_hz: float, mesh_hz: float) -> int:
    """H: mesh harmonics reaching ``BAND_MARGIN`` × the highest retained natural frequency
    at the mesh frequency, at least ``HARMONICS_MIN``, rounded up to a power of two — so that
    a speed range shares a few compiled shapes. Below its highest mode the structure passes
    each harmonic of kg(t)·δ at full strength, and near it amplifies them (yu2017 at 420 rpm,
    highest mode 4.5 kHz: the OLOA RMS is 14 % off the converged value with 8 harmonics,
    1.5e-4 with 16, 4e-5 with 24); above, inertia filters them."""
    need = max(HARMONICS_MIN, math.ceil(BAND_MARGIN * top_mode_hz / mesh_hz))
    return 1 << (need - 1).bit_length()


@dataclass(frozen=True)
class Grid:
    """The static shape of a harmonic-balance solve.

    The torus angles are a few leading ones and, last, the first pair's mesh phase with
    ``harmonics`` H mesh harmonics on ``mesh_samples`` samples (the real FFT's axis). Per
    leading angle: ``shaft_samples`` and ``shaft_orders`` J (retained orders −J … J), and its
    ``sources``: ("disk", d, r) turns at |Ω| of disk d's shaft / r, ("mesh", p) is pair p's
    mesh phase (a train's later stages). ``orders`` per disk: (its shaft angle's leading axis
    or −1 when it has none; the disk's order of that angle); ``mesh_axes`` per pair: −1 for
    the first (the last axis), else its leading axis; ``mesh_bands`` per pair the mesh
    harmonics of kg and kg·ē kept. One pair: two leading angles α2, α1 (J2 = 0 and one sample
    on α2 with one shaft angle).
    """

    harmonics: int
    mesh_samples: int
    shaft_samples: tuple[int, ...]
    shaft_orders: tuple[int, ...]
    sources: tuple[tuple, ...]
    orders: tuple[tuple[int, int], ...]
    mesh_axes: tuple[int, ...]
    mesh_bands: tuple[int, ...]

    @property
    def shape(self) -> tuple[int, ...]:
        """Samples (leading …, nm)."""
        return (*self.shaft_samples, self.mesh_samples)

    @property
    def coefficients(self) -> tuple[int, ...]:
        """Retained coefficients (2 J + 1 per leading angle …, H + 1)."""
        return (*(2 * j + 1 for j in self.shaft_orders), self.harmonics + 1)

    @property
    def leading(self) -> int:
        return len(self.shaft_orders)

    @property
    def still(self) -> tuple[int, ...]:
        """The disks without a shaft angle: their eccentricity must be zero."""
        return tuple(d for d, (axis, _) in enumerate(self.orders) if axis < 0)


def stage_harmonics(system, harmonics: int) -> tuple[int, ...]:
    """Per pair, the mesh harmonics that reach the band of the first pair's ``harmonics``:
    H·f_m1/f_mp, rounded up to a power of two (the later stages of a reducer mesh slower and
    need more)."""
    mesh = mesh_rates(system)
    return tuple(harmonics if p == 0 else 1 << (math.ceil(harmonics * mesh[0] / m - 1e-9) - 1).bit_length()
                 for p, m in enumerate(mesh))


def eccentric_shafts(system) -> frozenset[int]:
    """The shafts that carry a disk of nonzero (concrete) eccentricity."""
    return frozenset(d.shaft for d in system.disks if float(d.eccentricity) != 0.0)


def grid(system, harmonics: int, eccentric: frozenset[int] | None = None) -> Grid:
    """The ``Grid`` of a concrete ``system`` with ``harmonics`` harmonics of the first mesh;
    for a train, a shaft angle for each shaft of ``eccentric`` (default: ``eccentric_shafts``;
    a batch of designs passes the union of its designs')."""
    if len(system.pairs) > 1:
        return _train_grid(system, harmonics,
                           eccentric_shafts(system) if eccentric is None else eccentric)
    pair = system.pairs[0]
    z1 = int(round(float(pair.teeth[0])))
    r = hunting_revolutions(system)
    shafts = (system.disks[pair.driving].shaft, system.disks[pair.driven].shaft)
    if r <= ONE_BASE_MAX:  # one shaft angle β = |Ω1| t / r; the gears at orders r, Z1/g
        driven_order = z1 // math.gcd(z1, int(round(float(pair.teeth[1]))))
        shaft_orders = (0, SHAFT_ORDERS * max(r, driven_order))
        orders = tuple((1, r) if d.shaft == shafts[0] else (1, driven_order)
                       if d.shaft == shafts[1] else (-1, 0) for d in system.disks)
    else:
        shaft_orders = (TORUS_ORDERS, TORUS_ORDERS)
        orders = tuple((1, 1) if d.shaft == shafts[0] else (0, 1) if d.shaft == shafts[1]
                       else (-1, 0) for d in system.disks)
        r = 1
    # four samples per retained order: the eccentricity terms' products with θz stay
    # inside (23/67 teeth with 3 per shaft angle: the OLOA RMS 1.2e-4 off the time engine,
    # with 4: 4e-7); kg's series to twice the band and four samples per harmonic: kg·δ exact
    shaft_samples = tuple(1 if j == 0 else _fft_size(4 * j) for j in shaft_orders)
    return Grid(harmonics, _fft_size(4 * harmonics + 2), shaft_samples, shaft_orders,
                (("disk", pair.driven, 1), ("disk", pair.driving, r)), orders, (-1,),
                (2 * harmonics + 1,))


def regrid(system, g: Grid, harmonics: int) -> Grid:
    """``g``'s torus (its shaft angles) with another harmonic count."""
    return grid(system, harmonics, eccentric_of(system, g))


def eccentric_of(system, g: Grid) -> frozenset[int]:
    """The shafts that have an angle on ``g``."""
    return frozenset(system.disks[src[1]].shaft for src in g.sources if src[0] == "disk")


def _train_grid(system, harmonics: int, eccentric: frozenset[int]) -> Grid:
    """A train's torus (docs/theory.md §14): the first pair's mesh phase last; before it one
    angle per ``eccentric`` shaft (orders ±``TORUS_ORDERS``; a shaft without eccentricity
    turns nothing that the loads see, and each angle multiplies the grid by four) and the mesh
    phase of every later pair, with ``stage_harmonics`` of its own."""
    counts = stage_harmonics(system, harmonics)
    sources, samples, orders_kept = [], [], []
    disk_axes = [-1] * len(system.disks)
    for j in sorted(eccentric):
        on = [d for d, disk in enumerate(system.disks) if disk.shaft == j]
        if on:
            for d in on:
                disk_axes[d] = len(sources)
            sources.append(("disk", on[0], 1))
            samples.append(_fft_size(4 * TORUS_ORDERS))
            orders_kept.append(TORUS_ORDERS)
    mesh_axes = [-1]
    for p in range(1, len(system.pairs)):
        mesh_axes.append(len(sources))
        sources.append(("mesh", p))
        samples.append(_fft_size(4 * counts[p] + 2))
        orders_kept.append(counts[p])
    orders = tuple((a, 1 if a >= 0 else 0) for a in disk_axes)
    return Grid(harmonics, _fft_size(4 * harmonics + 2), tuple(samples), tuple(orders_kept),
                tuple(sources), orders, tuple(mesh_axes), tuple(2 * h + 1 for h in counts))


BATCH_BYTES = 2e9
"""The most memory a compiled batch of harmonic-balance runs may take: a train's torus is
large (reducer2 at H = 16: 311 040 samples, 1.1 GB for one run with its compilation), and a
batch of runs holds one torus each."""


def run_bytes(g: Grid, modes: int, channels: int) -> float:
    """An estimate of one run's memory [bytes]: the loads' intermediates at every sample
    (about 1 kB a sample, measured on reducer2), the GMRES basis on the channel coefficients,
    and the poles and receptances per coefficient for ``modes`` retained modes."""
    samples, coefficients = math.prod(g.shape), math.prod(g.coefficients)
    return (1000.0 * samples + 16.0 * (RESTART + 1) * coefficients * channels
            + 32.0 * coefficients * (modes + channels ** 2))


def batch_limit(g: Grid, modes: int, channels: int) -> int:
    """The most runs of ``g`` a compiled batch holds within ``BATCH_BYTES`` (at least one)."""
    return max(1, int(BATCH_BYTES // run_bytes(g, modes, channels)))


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
    """(ωm, (w per leading angle)) [rad/s]: ∂t = ωm ∂φm + Σ w ∂α along the trajectory."""
    system = reduced.system

    def mesh(p):
        pair = system.pairs[p]
        return jnp.abs(reduced.spins[pair.driving]) * pair.teeth[0]

    speeds = []
    for source, j in zip(g.sources, g.shaft_orders):
        if source[0] == "mesh":
            speeds.append(mesh(source[1]))
        else:
            w = jnp.abs(reduced.spins[source[1]]) / source[2]
            speeds.append(w if j > 0 else 0.0 * w)
    return mesh(0), tuple(speeds)


def _row_frequencies(reduced, g: Grid):
    """Σ j w [rad/s] of the leading angles' retained orders (2J+1 …): each row's frequency."""
    _, speeds = _speeds(reduced, g)
    total = 0.0
    for a, (j, w) in enumerate(zip(g.shaft_orders, speeds)):
        shape = [1] * g.leading
        shape[a] = 2 * j + 1
        total = total + _rows(j).reshape(shape) * w
    return total


def angular_frequencies(reduced, g: Grid):
    """ω = m ωm + Σ j w [rad/s] of the retained coefficients (2J+1 …, H+1)."""
    return _row_frequencies(reduced, g)[..., None] + np.arange(g.harmonics + 1) * _speeds(reduced, g)[0]


def _sample_angles(reduced, g: Grid):
    """Each pair's mesh phase on its own axis (pairs of (samples,)) and the disks' rotation
    angles on the grid (…, nm, disks)."""
    phases = [2 * np.pi * np.arange(n) / n for n in g.shape]
    sign = jnp.sign(reduced.spins)
    columns = []
    for d, (axis, order) in enumerate(g.orders):
        if axis >= 0:
            shape = [1] * (g.leading + 1)
            shape[axis] = g.shape[axis]
            angle = jnp.broadcast_to(phases[axis].reshape(shape) * order, g.shape)
        else:
            angle = jnp.zeros(g.shape)
        columns.append(sign[d] * angle)
    return [phases[a] for a in g.mesh_axes], jnp.stack(columns, axis=-1)


def _along(values, g: Grid, axis: int):
    """(…, samples of ``axis``) broadcast onto the grid (…, *shape)."""
    shape = [1] * (g.leading + 1)
    shape[axis] = g.shape[axis]
    return jnp.broadcast_to(values.reshape(values.shape[:-1] + tuple(shape)),
                            values.shape[:-1] + g.shape)


def mesh_series(reduced, g: Grid, p: int = 0):
    """Complex Fourier coefficients c_m, m = 0 … ``mesh_bands[p]``, of kg(ξ) and of the mesh
    excitation kg·ē(ξ) over one mesh period (Eq. 21-e, 25, 27): f(ξ) = Re Σ (2 − δm0) c_m
    e^{2πi m ξ/pbt}. From ``FINE`` midpoint samples, once per design."""
    u = (np.arange(FINE) + 0.5) / FINE
    kg, error = jax.vmap(lambda xi: contact_state(reduced, p, xi))(reduced.geometries[p].base_pitch * u)
    basis = jnp.asarray(np.exp(-2j * np.pi * np.outer(np.arange(g.mesh_bands[p] + 1), u)) / FINE)
    return basis @ kg, basis @ (kg * error)


def sampled_mesh_state(reduced, ts, theta, per_mesh: int):
    """``_dynamics.mesh_state`` at samples t_k = start + k Tm/``per_mesh`` (start whole
    revolutions, whole mesh periods of the first pair): the first pair's kg and profile and
    misalignment error at the ``per_mesh`` mesh phases the samples repeat, a later stage's at
    every sample (its mesh period is another), the eccentricity's ē_e at every sample."""
    periods = ts.shape[0] // per_mesh
    angles = reduced.spins[None, :] * ts[:, None]
    kgs, excitations = [], []
    for p, pair in enumerate(reduced.system.pairs):
        geometry = reduced.geometries[p]
        if p == 0:
            xi = geometry.base_pitch * np.arange(per_mesh) / per_mesh
            kg, error = (jnp.tile(f, periods) for f in
                         jax.vmap(lambda x, p=p: contact_state(reduced, p, x))(xi))
        else:
            xi = mesh_position(ts, pair, geometry, reduced.spins[pair.driving])
            kg, error = jax.vmap(lambda x, p=p: contact_state(reduced, p, x))(xi)
        ecc = jax.vmap(lambda a, th, p=p: eccentricity_mesh_error(reduced, p, a, th))(angles, theta)
        kgs.append(kg)
        excitations.append(kg * (error + ecc))
    return jnp.stack(kgs, axis=1), jnp.stack(excitations, axis=1)


def _series_at(coeff, phase):
    """Re Σ (2 − δm0) c_m e^{i m phase} at ``phase`` [rad]."""
    m = np.arange(coeff.shape[0])
    return jnp.real(jnp.exp(1j * phase[:, None] * m[None, :]) @ (np.where(m == 0, 1.0, 2.0) * coeff))


def _stiffness(reduced):
    """K = Λ + PᵀSP: the modal stiffness at k̄g with the bearings' skew part."""
    return (jnp.diag(reduced.frequencies**2)
            + reduced.cross_rows.T @ reduced.cross_skew @ reduced.cross_rows)


def _negated(a, axis):
    """The row of −j in place of each row j along ``axis`` (``_rows`` order 0, 1 … J, −J … −1)."""
    a = jnp.moveaxis(a, axis, 0)
    return jnp.moveaxis(jnp.concatenate([a[:1], a[:0:-1]]), 0, axis)


def _opposite(a, leading: int):
    """The coefficient of −j in place of each j on the first ``leading`` axes."""
    for axis in range(leading):
        a = _negated(a, axis)
    return a


def _hermitian(q, leading: int):
    """The part of coefficients q (2J+1 per ``leading`` angle …, H+1, …) that a real signal
    has: on m = 0 the mean of q(j) and conj q(−j) (real at j = 0); elsewhere q itself."""
    head = q[(slice(None),) * leading + (slice(0, 1),)]
    column = 0.5 * (head + jnp.conj(_opposite(head, leading)))
    return jnp.concatenate([column, q[(slice(None),) * leading + (slice(1, None),)]], axis=leading)


def _bins(a, axis, orders, size, inverse=False):
    """Orders 0 … J, −J … −1 along ``axis`` into (``inverse``: out of) the ``size`` bins
    of an FFT, slices and zeros rather than a scatter (or gather), which XLA runs slowly."""
    if inverse:
        head, tail = jnp.split(a, [orders + 1, size - orders], axis=axis)[::2]
        return jnp.concatenate([head, tail], axis=axis)
    head, tail = jnp.split(a, [orders + 1], axis=axis)
    zeros = list(a.shape)
    zeros[axis] = size - 2 * orders - 1
    return jnp.concatenate([head, jnp.zeros(zeros, a.dtype), tail], axis=axis)


class Problem(eqx.Module):
    """R(Q) = 0 for one design at one speed on a ``Grid``: Q the retained complex Fourier
    coefficients of η (2J2+1, 2J1+1, H+1, n), carried as a real array (2, …).

    R = B(ω) Q − F̂: B(ω) per retained frequency exactly, F̂ the coefficients of the state's
    time-varying loads, evaluated on the grid (alternating frequency–time). They act along a
    few load directions only — the mesh normal of each pair, each disk's x and y — so the
    grid holds a few scalar series, not the n modal ones. A pytree: its arrays, built once
    per solve, carry the design's tangents into the implicit gradient (``solve``)."""

    reduced: object
    g: Grid = eqx.field(static=True)
    coupling: str = eqx.field(static=True)
    omega: jax.Array
    angles: jax.Array
    series: list
    kg: jax.Array
    kge: jax.Array
    mesh_samples: list
    directions: jax.Array
    inputs: jax.Array
    stiffness: jax.Array
    modes: tuple
    poles: jax.Array
    forced: jax.Array
    receptance: jax.Array
    eccentricity_slope: jax.Array
    mass_rows: jax.Array | None

    def __init__(self, reduced, g: Grid, coupling: str):
        self.reduced, self.g, self.coupling = reduced, g, coupling
        self.omega = angular_frequencies(reduced, g)
        phases, self.angles = _sample_angles(reduced, g)
        self.series = [mesh_series(reduced, g, p) for p in range(len(reduced.system.pairs))]
        # each pair's kg and kg·ē on its own mesh phase, over the grid (pairs, *shape)
        self.kg, self.kge = (jnp.stack([_along(_series_at(c[k], phase), g, axis) for c, phase, axis
                                        in zip(self.series, phases, g.mesh_axes)]) for k in (0, 1))
        # at every sample (pairs, samples), and the loads' modal directions (V0 per pair, each
        # disk's x and y): fixed for the solve, used by every residual
        pairs = len(reduced.system.pairs)
        self.mesh_samples = [f.reshape(pairs, -1) for f in (self.kg, self.kge)]
        rows = reduced.gear_rows
        self.directions = jnp.concatenate([reduced.mesh_modal, rows[:, 0], rows[:, 1]])
        self.inputs = jnp.concatenate([reduced.mesh_modal, rows[:, 2]])  # δ, θz
        self.stiffness = _stiffness(reduced)
        self.modes = _state_modes(self.stiffness, reduced.damping)
        # B(ω)⁻¹ on the load directions, through the state modes: the poles 1/(iω − s) and
        # the receptances G(ω) = Dᵢₙ B(ω)⁻¹ Dₒᵤₜᵀ of the channels (δ, θz) to the loads
        left, s, right = self.modes
        self.poles = 1.0 / (1j * self.omega[..., None] - s)  # (2J+1 …, H+1, 2n)
        self.forced = right @ self.directions.T  # (2n, loads)
        self.receptance = jnp.einsum("ck,...k,ko->...co", self.inputs @ left, self.poles,
                                     self.forced)
        # ∂(kg ē_e)/∂θz of each pair and disk at the static twist (Eq. 17–18: θz inside Φ),
        # the one eccentricity term of J̃ (``channel_jacobian``): e/Rb of the mesh stiffness
        def errors(angles, theta):
            return jnp.stack([eccentricity_mesh_error(reduced, p, angles, theta)
                              for p in range(pairs)])

        slope = jax.vmap(jax.jacobian(errors, argnums=1), (0, None))(
            self.angles.reshape(-1, self.angles.shape[-1]), reduced.gear_static[:, 2])
        self.eccentricity_slope = (jnp.moveaxis(slope, 0, -1).reshape(slope.shape[1:] + g.shape)
                                   * self.kg[:, None])  # (pairs, disks, *shape)
        # and the θ̈z terms' coefficients m e (−sin Φ, cos Φ) (Eq. 28), (2, disks, *shape)
        disks = reduced.system.disks
        phase = (self.angles + reduced.gear_static[:, 2]
                 + jnp.stack([d.eccentricity_phase for d in disks]))
        self.mass_rows = jnp.moveaxis(eccentricity_mass_row(
            jnp.stack([d.mass for d in disks]), jnp.stack([d.eccentricity for d in disks]),
            phase), -1, 1) if coupling == "full" else None

    @property
    def shape(self):
        """The real unknowns (2, 2J+1 …, H+1, n)."""
        return (2, *self.g.coefficients, self.reduced.frequencies.shape[0])

    @staticmethod
    def complex(x):
        return jax.lax.complex(x[0], x[1])

    @staticmethod
    def real(q):
        return jnp.stack([jnp.real(q), jnp.imag(q)])

    def _synthesise(self, q):
        """Samples (…, *shape) of the series with coefficients q (…, 2J+1 …, H+1)."""
        g = self.g
        axes = tuple(range(-g.leading - 1, 0))
        full = q * np.prod(g.shape)
        for axis, j, n in zip(axes, g.shaft_orders, g.shaft_samples):
            full = _bins(full, axis, j, n)
        full = jnp.concatenate([full, jnp.zeros((*full.shape[:-1], g.mesh_samples // 2 - g.harmonics),
                                                full.dtype)], axis=-1)
        return jnp.fft.irfftn(full, s=g.shape, axes=axes)

    def _analyse(self, samples):
        g = self.g
        axes = tuple(range(-g.leading - 1, 0))
        full = jnp.fft.rfftn(samples, axes=axes)[..., :g.harmonics + 1] / np.prod(g.shape)
        for axis, j, n in zip(axes, g.shaft_orders, g.shaft_samples):
            full = _bins(full, axis, j, n, inverse=True)
        return full

    def time_invariant(self, q):
        """B(ω) Q = (K − ω²) Q + iω D Q, per retained frequency."""
        w = self.omega[..., None]
        return q @ self.stiffness.T - w**2 * q + 1j * w * (q @ self.reduced.damping.T)

    def channel_loads(self, z):
        """The coefficients (…, pairs + 2 disks) of the time-varying loads along the load
        directions (the mesh normal of each pair, each disk's x and y) at the coefficients
        z (…, pairs + disks) of δ per pair and θz per disk."""
        r = self.reduced
        system = r.system
        pairs, disks = len(system.pairs), len(system.disks)
        w = self.omega[..., None]
        theta = z[..., pairs:]  # with θ̇z and θ̈z, the scalar series the loads depend on
        nonlinear = has_backlash(system)
        scalars = jnp.concatenate([z, 1j * w * theta, -(w**2) * theta]
                                  + [1j * w * z[..., :pairs]] * nonlinear, axis=-1)
        s = jnp.moveaxis(self._synthesise(jnp.moveaxis(scalars, -1, 0)), 0, -1)
        s = s.reshape(-1, s.shape[-1])  # (samples, scalars)
        delta = s[:, :pairs] + r.static_approach
        theta = s[:, pairs:pairs + disks] + r.gear_static[:, 2]
        rate = s[:, pairs + disks:pairs + 2 * disks]
        accel = s[:, pairs + 2 * disks:pairs + 3 * disks]
        delta_rate = s[:, pairs + 3 * disks:] if nonlinear else jnp.zeros_like(delta)
        mass = jnp.stack([d.mass for d in system.disks])
        ecc = jnp.stack([d.eccentricity for d in system.disks])
        ecc_phase = jnp.stack([d.eccentricity_phase for d in system.disks])

        def point(angles, delta, theta, rate, accel, delta_rate, kg, kge):
            error = jnp.stack([eccentricity_mesh_error(r, p, angles, theta) for p in range(pairs)])
            mesh = kge + kg * error - (kg - r.mean_kg) * delta
            if nonlinear:  # separation and back-side contact (docs/theory.md §15)
                excitation = kge + kg * error
                mesh = mesh + jnp.stack([backlash.correction(
                    pair, kg[p], excitation[p], delta[p], delta_rate[p], r.mesh_damping[p])
                    for p, pair in enumerate(system.pairs)])
            phase = angles + theta + ecc_phase
            fx, fy = eccentricity_force(mass, ecc, phase, r.spins, rate, 0.0, self.coupling)
            if self.coupling == "full":  # the θ̈z terms of Eq. 28, as loads
                mx, my = eccentricity_mass_row(mass, ecc, phase)
                fx, fy = fx - mx * accel, fy - my * accel
            return jnp.concatenate([mesh, fx, fy])

        grid_loads = jax.vmap(point, in_axes=(0, 0, 0, 0, 0, 0, 1, 1), out_axes=-1)(
            self.angles.reshape(-1, disks), delta, theta, rate, accel, delta_rate, *self.mesh_samples)
        return jnp.moveaxis(self._analyse(grid_loads.reshape(-1, *self.g.shape)), 0, -1)

    def loads(self, q):
        """F̂: the coefficients of the time-varying loads in modal coordinates at η = Σ Q e^{iωt}."""
        return self.channel_loads(q @ self.inputs.T) @ self.directions

    def _on_real(self, x, f):
        """``f`` on the part of the real-carried coefficients x that a real signal has, and the
        identity on the rest (the imaginary part of its m = 0 coefficients, which no load
        sees), so that the Newton matrices are regular."""
        c = self.complex(x)
        h = _hermitian(c, self.g.leading)
        return self.real(_hermitian(f(h), self.g.leading) + (c - h))

    def residual(self, x):
        """R(Q) (``_on_real``)."""
        return self._on_real(x, lambda h: self.time_invariant(h) - self.loads(h))

    def channel_jacobian(self, z):
        """J̃'s time-varying part on the load channels: the load coefficients (…, pairs +
        2 disks) of the linearised loads at channel coefficients z (…, pairs + disks) — the
        parametric mesh stiffness (kg − k̄g) on δ, the mesh excitation's θz slope (e/Rb of
        the mesh stiffness) and the θ̈z terms (e √(m/Ip) of the inertia). Left out: the
        eccentricity forces' derivatives in θz and θ̇z, of order e Ω² m / k̄g (below 1e-6 of
        the mesh term), so that Newton's method on J̃ converges in as many steps as on the
        full matrix, at a fraction of a matvec."""
        r = self.reduced
        pairs, disks = len(r.system.pairs), len(r.system.disks)
        if self.mass_rows is not None:  # and θ̈z
            z = jnp.concatenate([z, -(self.omega[..., None] ** 2) * z[..., pairs:]], axis=-1)
        s = self._synthesise(jnp.moveaxis(z, -1, 0))
        delta, theta = s[:pairs], s[pairs:pairs + disks]  # (pairs | disks, *shape)
        loads = [(self.kg - r.mean_kg.reshape(-1, *[1] * len(self.g.shape))) * delta
                 - jnp.einsum("pd...,d...->p...", self.eccentricity_slope, theta)]
        if self.mass_rows is not None:
            loads.append((self.mass_rows * s[pairs + disks:]).reshape(-1, *self.g.shape))
        hat = jnp.moveaxis(self._analyse(jnp.concatenate(loads)), 0, -1)
        return jnp.concatenate([hat, jnp.zeros((*hat.shape[:-1], 2 * disks * (self.mass_rows is None)),
                                               hat.dtype)], axis=-1)

    def channel_residual(self, z):
        """Rc(z) = z − G(ω) F̂(z) on the channel coefficients z (real, (2, …, pairs + disks)),
        and F̂(z): the periodic steady state in the channels alone (docs/theory.md §13.2),
        η = B(ω)⁻¹ Dₒᵤₜᵀ F̂ (``recover``) wherever Rc = 0. The identity on the non-real part."""
        loads = self.channel_loads(self.coefficients(z))
        return self._on_real(z, lambda h: h - jnp.einsum("...co,...o->...c", self.receptance,
                                                         loads)), loads

    def channel_matrix(self, z):
        """Rc's Newton matrix I + G(ω) J̃c (``channel_jacobian``) on real channel coefficients."""
        return self._on_real(z, lambda h: h + jnp.einsum("...co,...o->...c", self.receptance,
                                                         self.channel_jacobian(h)))

    def recover(self, loads):
        """The real modal coefficients η̂ = B(ω)⁻¹ Dₒᵤₜᵀ F̂ of the load coefficients F̂."""
        left = self.modes[0]
        return self.real(_hermitian(((loads @ self.forced.T) * self.poles) @ left.T, self.g.leading))

    @property
    def channel_shape(self):
        return (*self.shape[:-1], self.inputs.shape[0])

    def precondition(self, x):
        """B(ω)⁻¹ on the real coefficients (``_state_modes``); the identity on the non-real part."""
        q = self.complex(x)
        h = _hermitian(q, self.g.leading)
        left, _, right = self.modes
        return self.real(((h @ right.T) * self.poles) @ left.T + (q - h))

    def coefficients(self, x):
        return _hermitian(self.complex(x), self.g.leading)


def _state_modes(stiffness, damping):
    """B(ω)⁻¹ = L diag(1/(iω − s)) R for every ω: the eigenvalues s and vectors V of the
    first-order A = [[0, I], [−K, −D]], L = V's displacement rows, R = V⁻¹'s force columns.
    One 2n × 2n eigen solve instead of an n × n inverse per frequency. Newton's method and
    the preconditioner use it, not the residual that the implicit gradient differentiates, so
    it is not differentiated."""
    n = stiffness.shape[0]
    a = jnp.block([[jnp.zeros((n, n)), jnp.eye(n)], [-stiffness, -damping]])
    s, v = linalg.eig(a)
    return v[:n], s, linalg.inv(v)[:, n:]


RESTART = 30
"""GMRES restart length (Krylov vectors kept)."""

CYCLES = 3
"""GMRES restarts at most."""

CONTACT_CYCLES = 100
"""GMRES restarts at most in the implicit gradient of a mesh with backlash (``_root_tangent``)."""


def _gmres(matvec, b, preconditioner, tol, cycles=CYCLES):
    """x = A⁻¹ b by right-preconditioned restarted GMRES (Arnoldi with classical Gram–Schmidt
    twice, Givens rotations), to ‖b − A x‖ ≤ ``tol`` ‖b‖: at most ``CYCLES`` cycles of
    ``RESTART`` steps. Written out rather than jax.scipy's, whose breakdown test mistakes the
    ~1e-9 modal amplitudes for zero and which takes twice as long to compile."""
    shape, m = b.shape, RESTART
    bound = tol * jnp.linalg.norm(b)

    def safe(x):
        return jnp.where(x > 0, x, 1.0)

    def cycle(state):
        x, _, count = state
        r = (b - matvec(x)).reshape(-1)
        beta = jnp.linalg.norm(r)
        basis = jnp.zeros((m + 1, r.size)).at[0].set(r / safe(beta))
        start = (basis, jnp.zeros((m + 1, m)), jnp.zeros(m + 1).at[0].set(beta), jnp.zeros((m, 2)), 0)

        def arnoldi(inner):
            basis, hessenberg, g, rotations, j = inner
            w = matvec(preconditioner(basis[j].reshape(shape))).reshape(-1)
            known = jnp.arange(m + 1) <= j
            h = (basis @ w) * known
            w = w - h @ basis
            again = (basis @ w) * known
            w, h = w - again @ basis, h + again
            norm = jnp.linalg.norm(w)
            basis = basis.at[j + 1].set(w / safe(norm))
            h = h.at[j + 1].set(norm)

            def rotate(i, h):  # the rotations of the earlier columns, i < j
                c, s = rotations[i]
                a, d = h[i], h[i + 1]
                keep = i >= j
                return h.at[i].set(jnp.where(keep, a, c * a + s * d)).at[i + 1].set(
                    jnp.where(keep, d, c * d - s * a))

            h = jax.lax.fori_loop(0, m, rotate, h)
            diagonal = jnp.hypot(h[j], h[j + 1])
            c, s = h[j] / safe(diagonal), h[j + 1] / safe(diagonal)
            hessenberg = hessenberg.at[:, j].set(h.at[j].set(diagonal).at[j + 1].set(0.0))
            g = g.at[j + 1].set(-s * g[j]).at[j].set(c * g[j])
            return basis, hessenberg, g, rotations.at[j].set(jnp.stack([c, s])), j + 1

        def more(inner):
            return (inner[4] < m) & (jnp.abs(inner[2][inner[4]]) > bound)

        basis, hessenberg, g, _, j = jax.lax.while_loop(more, arnoldi, start)
        used = jnp.arange(m) < j  # the upper triangle of the steps taken, the identity beyond
        upper = jnp.where(used[:, None] & used[None, :], hessenberg[:m], jnp.eye(m))
        y = jax.scipy.linalg.solve_triangular(upper, jnp.where(used, g[:m], 0.0))
        return x + preconditioner((y @ basis[:m]).reshape(shape)), jnp.abs(g[j]), count + 1

    def unconverged(state):
        return (state[1] > bound) & (state[2] < cycles)

    x, _, _ = jax.lax.while_loop(unconverged, cycle, (jnp.zeros_like(b), jnp.asarray(jnp.inf), 0))
    return x


def solve(reduced, g: Grid, coupling: str, tol: float = 1e-10):
    """The periodic steady state's ``Problem`` and real coefficients x, the relative
    residual reached (max-norm, relative to the forcing R(0)), and the Newton steps taken.

    Differentiable by implicit differentiation (``_root``), not through the iterations."""
    problem = Problem(reduced, g, coupling)
    x, residual, steps = _root(problem, tol)
    return problem, x, residual, steps.astype(int)


def channel_root(problem: Problem, tol: float):
    """Newton's method on the channels (``channel_residual``) from the static state z = 0:
    the real channel coefficients z, the loads F̂(z), the forcing R(0) = −Dₒᵤₜᵀ F̂(0)
    (max-norm) and the steps taken. A nonlinear contact takes damped steps with the exact
    Jacobian (``_damped_step``)."""
    rc, loads = problem.channel_residual(jnp.zeros(problem.channel_shape))
    scale = jnp.maximum(jnp.max(jnp.abs(rc)), 1e-300)
    forcing = jnp.max(jnp.abs(problem.real(_hermitian(loads @ problem.directions, problem.g.leading))))
    # each step solves to a fraction of the final tolerance, not of its own residual
    target = 1e-2 * tol * jnp.linalg.norm(rc)
    nonlinear = has_backlash(problem.reduced.system)

    def step(state):
        z, r, _, _, k = state
        if nonlinear:
            return _damped_step(problem, z, r, scale, target) + (k + 1,)
        z = z - _gmres(problem.channel_matrix, r, lambda v: v,
                       jnp.minimum(0.1, target / jnp.linalg.norm(r)))
        r, loads = problem.channel_residual(z)
        return z, r, loads, jnp.max(jnp.abs(r)) / scale, k + 1

    def going(state):
        return (state[3] > tol) & (state[4] < (NONLINEAR_STEPS if nonlinear else NEWTON_STEPS))

    z, _, loads, _, steps = jax.lax.while_loop(
        going, step, (jnp.zeros_like(rc), rc, loads, jnp.asarray(jnp.inf), 0))
    return z, loads, forcing, steps


@functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
def _root(problem: Problem, tol: float):
    """x with R(x) = 0 (``channel_root``), its modal residual relative to the forcing, and
    the steps taken (float)."""
    _, loads, forcing, steps = channel_root(problem, tol)
    x = problem.recover(loads)
    residual = jnp.max(jnp.abs(problem.residual(x))) / jnp.maximum(forcing, 1e-300)
    return x, residual, steps.astype(float)


def _damped_step(problem: Problem, z, r, scale, target):
    """One Newton step of the nonlinear contact (docs/theory.md §15): the exact Jacobian of
    the channel residual (a jvp, since the contact's slope depends on the state), and the
    step halved up to ``HALVINGS`` times until the residual falls, so that Newton's method
    started from the linear mesh's solution reaches a separating one. (z, r, loads, relative
    residual) after the step."""
    def matvec(v):
        return jax.jvp(lambda y: problem.channel_residual(y)[0], (z,), (v,))[1]

    d = _gmres(matvec, r, lambda v: v, jnp.minimum(0.1, target / jnp.linalg.norm(r)))
    size = jnp.max(jnp.abs(r))

    def worse(trial):
        return (trial[3] >= size) & (trial[4] < HALVINGS)

    def halve(trial):
        alpha = 0.5 ** (trial[4] + 1)
        rn, loads = problem.channel_residual(z - alpha * d)
        return z - alpha * d, rn, loads, jnp.max(jnp.abs(rn)), trial[4] + 1

    rn, loads = problem.channel_residual(z - d)
    z, rn, loads, size_n, _ = jax.lax.while_loop(worse, halve, (z - d, rn, loads, jnp.max(jnp.abs(rn)), 0))
    return z, rn, loads, size_n / scale


@_root.defjvp
def _root_tangent(tol, primals, tangents):
    """The implicit function theorem at the root: ∂R/∂x ẋ = −∂R/∂p ṗ, one linear solve
    (GMRES preconditioned by B(ω)⁻¹; reverse mode solves the transposed system with the
    transposed blocks). A custom JVP, not ``lax.custom_root``, so that a solve that is not
    differentiated does not trace the linear solves at all."""
    (problem,), (tangent,) = primals, tangents
    x, residual, steps = _root(problem, tol)
    _, forcing = jax.jvp(lambda p: p.residual(x), (problem,), (tangent,))
    structure = jax.ShapeDtypeStruct(problem.shape, jnp.float64)
    transposed = jax.linear_transpose(problem.precondition, structure)
    # B(ω)⁻¹ leaves I − B⁻¹J of the rank of the load channels' coefficients: a contact that
    # separates makes J as large as B, and GMRES needs up to that many steps
    cycles = CONTACT_CYCLES if has_backlash(problem.reduced.system) else CYCLES
    dx = jax.lax.custom_linear_solve(
        lambda v: jax.jvp(problem.residual, (x,), (v,))[1], -forcing,
        solve=lambda mv, b: _gmres(mv, b, problem.precondition, 1e-2 * tol, cycles),
        transpose_solve=lambda vm, b: _gmres(vm, b, lambda v: transposed(v)[0], 1e-2 * tol, cycles))
    return (x, residual, steps), (dx, jnp.zeros_like(residual), jnp.zeros_like(steps))


def _folded(problem: Problem, q, per_mesh: int):
    """Each shaft row's mesh series of coefficients q (2J+1 …, H+1, c) at ``per_mesh``
    mesh phases: (rows, per_mesh, c), harmonics beyond per_mesh/2 folded onto them, as
    sampling folds them."""
    g = problem.g
    weight = np.where(np.arange(g.harmonics + 1) == 0, 1.0, 2.0)[:, None]
    q = (weight * q).reshape(-1, g.harmonics + 1, q.shape[-1])  # (rows, H + 1, c)
    folded = jnp.zeros((q.shape[0], per_mesh, q.shape[-1]), complex)
    folded = folded.at[:, np.arange(g.harmonics + 1) % per_mesh].add(q)
    return per_mesh * jnp.fft.ifft(folded, axis=1)


def trajectory(problem: Problem, q, count: int, per_mesh: int, start=0.0):
    """The real series of complex coefficients q (2J+1 …, H+1, c) at ``count``
    samples t_k = start + k Tm/``per_mesh`` along the trajectory φm = ωm t, α = |Ω| t
    (``start`` a whole number of driving-gear revolutions, ``count`` of whole mesh periods):
    (count, c)."""
    wm = _speeds(problem.reduced, problem.g)[0]
    shaft = jnp.reshape(_row_frequencies(problem.reduced, problem.g), -1)  # each row's frequency
    turn = shaft * (2 * jnp.pi / (wm * per_mesh))  # in radians per sample
    within = _folded(problem, q, per_mesh)
    within = within * jnp.exp(1j * turn[:, None, None] * np.arange(per_mesh)[None, :, None])
    # (rows, periods); the shaft angles at ``start`` (the mesh phase there is 0)
    periods = np.arange(count // per_mesh)
    across = turn[:, None] * per_mesh * periods[None, :] + shaft[:, None] * start
    # Re Σr e^{i across} within as one real product (periods, 2 rows) @ (2 rows, samples · c)
    left = jnp.concatenate([jnp.cos(across), -jnp.sin(across)]).T
    right = jnp.concatenate([jnp.real(within), jnp.imag(within)]).reshape(2 * len(shaft), -1)
    return (left @ right).reshape(count, -1)


def sampled_rms(problem: Problem, q, per_mesh: int):
    """The RMS about the mean of the real series of coefficients q (2J+1 …, H+1, c)
    over ``trajectory``'s samples of whole hunting periods, without the samples: over them the
    shaft rows r are orthogonal, so the mean of x² is ½ Σr (|Wr|² + Re Wr W₋r) over the mesh
    phases, Wr the rows' folded mesh series (``_folded``), and the mean is row 0's. Exact while
    the retained shaft orders' differences stay below the teeth of the driving gear."""
    leading = problem.g.leading
    within = _folded(problem, q, per_mesh).reshape(*q.shape[:leading], per_mesh, q.shape[-1])
    opposite = _opposite(within, leading)
    square = 0.5 * jnp.sum(jnp.abs(within) ** 2 + jnp.real(within * opposite),
                           axis=tuple(range(leading)))
    mean = jnp.real(within[(0,) * leading])
    return jnp.sqrt(jnp.maximum(jnp.mean(square, axis=0) - jnp.mean(mean, axis=0) ** 2, 0.0))


FLOQUET_STEPS = 128
"""Split steps of the monodromy over one mesh period."""

UNSTABLE = 1e-6
"""A steady state is unstable when a Floquet multiplier exceeds 1 + 1e-6 in modulus
(an undamped mode that no load reaches has |μ| = 1 to round-off)."""


def floquet_max(reduced, g: Grid, problem: Problem | None = None, x=None):
    """The largest Floquet multiplier modulus |μ| of the variational equations over one
    mesh period Tm (docs/theory.md §13.4): ξ̇ = (A0 + ΔA(t)) ξ, ξ = (η, η̇),
    A0 = [[0, I], [−K, −D]], ΔA = −(kg(t) − k̄g) [0; V][V; 0]ᵀ with the grid's
    band-limited kg. The monodromy is the product of Strang steps
    exp(A0 h/2) exp(ΔA h) exp(A0 h/2) in A0's eigenvectors (``_state_modes``; a
    ``problem`` of the same design and speed lends its own, and its kg series), where
    exp(A0 h/2) is diagonal and exp(ΔA h) = I + ΔA h exactly (ΔA² = 0): a step costs O(n²).
    The eccentricity terms (of order e Ω² m, periodic over the hunting period, not Tm) are
    left out: the test is the parametric stability of the mesh, which decides it. A train's
    meshes turn at incommensurate periods: each pair's monodromy over its own mesh period,
    the other meshes at their mean stiffness, and the largest (docs/theory.md §14; the
    combination resonances of two stages are not tested).

    A mesh with backlash (docs/theory.md §15): the variational equations of the solution x of
    ``problem`` see the contact's linearisation (``_backlash.linearised``) along the solution's
    mesh period at zero shaft angles — a stiffness k(t) and a damping c(t) of the mesh, so
    ΔA = −[0; V](Δk [V; 0] + Δc [0; V])ᵀ, rank one, whose exponential is exact — over
    max(``FLOQUET_STEPS``, the grid's samples) steps."""
    if x is not None and has_backlash(reduced.system):
        return _contact_floquet_max(problem, x)
    r = reduced
    n = r.frequencies.shape[0]
    left, s, right = problem.modes if problem else _state_modes(_stiffness(r), r.damping)
    phases = 2 * np.pi * (np.arange(FLOQUET_STEPS) + 0.5) / FLOQUET_STEPS
    series = problem.series if problem else [mesh_series(r, g, p) for p in range(len(r.system.pairs))]
    largest = []
    for p, pair in enumerate(r.system.pairs):
        wm = jnp.abs(r.spins[pair.driving]) * pair.teeth[0]  # mesh angular frequency
        h = 2 * jnp.pi / wm / FLOQUET_STEPS
        kg = _series_at(series[p][0], phases) - r.mean_kg[p]
        # ΔA = −Δkg b cᵀ, b = [0; V], c = [V; 0]: in eigen-coordinates u = V⁻¹ b, w = Vᵀ c
        u = right @ r.mesh_modal[p]  # (2n,): V⁻¹'s force columns on V
        w = r.mesh_modal[p] @ left  # (2n,): V on V's displacement rows
        half = jnp.exp(s * h / 2)

        def step(m, dk, u=u, w=w, h=h, half=half):
            m = half[:, None] * m
            m = m - h * dk * u[:, None] * (w @ m)[None, :]
            return half[:, None] * m, None

        monodromy, _ = jax.lax.scan(step, jnp.eye(2 * n, dtype=complex), kg)
        largest.append(jnp.max(jnp.abs(linalg.eigvals(monodromy))))
    return jnp.max(jnp.stack(largest))


def _contact_floquet_max(problem: Problem, x):
    """``floquet_max`` of the solution x of a system with backlash."""
    return jnp.max(jnp.abs(contact_multipliers(problem, x)))


FOLD = 0.05
"""A steady state of a mesh with backlash is at a fold (turning point) of its response curve
when a real Floquet multiplier lies within 0.05 of +1 (``fold_margin``; docs/theory.md §15.5):
at the harmonic-balance fold the multiplier of the variational equations along the
band-limited solution is 1 only to the truncation (1.02 at the fold of the mesh oscillator with
16 harmonics, 0.989 at 1e-4 of the speed before it)."""

REAL = 1e-8
"""A Floquet multiplier is real when its imaginary part is below 1e-8 (round-off leaves ~1e-15;
a lightly damped mode whose frequency is a multiple of the mesh frequency has a complex pair
e^{(−ζ ± i) ω Tm} that passes close to +1 without being real)."""


def fold_margin(multipliers):
    """|μ − 1| of the real Floquet multiplier nearest +1 among ``multipliers`` (inf where none
    is real): the distance of a periodic steady state from a fold (saddle-node) of its
    response curve, where a real multiplier crosses +1 and the harmonic-balance Jacobian is
    singular (docs/theory.md §15.5). Complex multipliers are left out, whatever their modulus:
    an undamped mode that no load reaches has |μ| = 1 and crosses +1 only as a pair."""
    real = jnp.abs(jnp.imag(multipliers)) <= REAL
    return jnp.min(jnp.where(real, jnp.abs(multipliers - 1.0), jnp.inf))


def contact_multipliers(problem: Problem, x):
    """The Floquet multipliers (pairs with backlash × 2n,) of the variational equations of the
    solution x of a system with backlash over one mesh period (``floquet_max``: each such
    pair's monodromy, the contact linearised along the solution)."""
    r, g = problem.reduced, problem.g
    n = r.frequencies.shape[0]
    left, s, right = problem.modes
    steps = max(FLOQUET_STEPS, g.mesh_samples)
    phases = 2 * np.pi * (np.arange(steps) + 0.5) / steps
    q = problem.coefficients(x)
    multipliers = []
    for p, pair in enumerate(r.system.pairs):
        if pair.contact == "linear":
            continue
        wm = jnp.abs(r.spins[pair.driving]) * pair.teeth[0]
        h = 2 * jnp.pi / wm / steps
        # the δ series along the mesh phase (the last axis: the first pair's, the one a
        # train's backlash may sit on, ``_simulate.plan``), every shaft angle at zero
        c = (q @ r.mesh_modal[p]).reshape(-1, g.harmonics + 1).sum(axis=0)
        m = np.arange(c.shape[0])
        delta = _series_at(c, phases) + r.static_approach[p]
        rate = _series_at(1j * m * wm * c, phases)
        kg = _series_at(problem.series[p][0], phases)
        excitation = _series_at(problem.series[p][1], phases)
        stiffness, damping = backlash.linearised(
            pair, kg, backlash.approach(kg, excitation, delta), rate, r.mesh_damping[p])
        u = right @ r.mesh_modal[p]
        w = r.mesh_modal[p] @ left
        half = jnp.exp(s * h / 2)

        def step(m, change, u=u, w=w, h=h, half=half):
            dk, dc = change
            a = dk * w + dc * w * s  # (ΔK on δ, ΔC on δ̇) in eigen-coordinates
            lam = a @ u
            small = jnp.abs(h * lam) < 1e-8
            factor = jnp.where(small, -h * (1 - 0.5 * h * lam),
                               (jnp.exp(-h * lam) - 1) / jnp.where(small, 1.0, lam))
            m = half[:, None] * m
            m = m + factor * u[:, None] * (a @ m)[None, :]
            return half[:, None] * m, None

        monodromy, _ = jax.lax.scan(step, jnp.eye(2 * n, dtype=complex),
                                    (stiffness - r.mean_kg[p], damping - r.mesh_damping[p]))
        multipliers.append(linalg.eigvals(monodromy))
    return jnp.concatenate(multipliers)


def tail_energy(problem: Problem, x):
    """The DTE's energy in its highest retained mesh harmonics, as a fraction of its whole
    dynamic energy, the largest over the pairs: the truncation's measure (a later stage's
    highest harmonics are the extreme orders ±H of its own mesh axis)."""
    g = problem.g
    weight = np.where(np.arange(g.harmonics + 1) == 0, 1.0, 2.0)
    fractions = []
    for p, axis in enumerate(g.mesh_axes):
        q = problem.coefficients(x) @ problem.reduced.mesh_modal[p]  # (2J+1 …, H+1)
        energy = (weight * jnp.abs(q) ** 2).at[(0,) * (g.leading + 1)].set(0.0)
        if axis < 0:
            tail = energy[..., -1]
        else:
            j = g.shaft_orders[axis]
            tail = jnp.take(energy, np.array([j, j + 1]), axis=axis)  # orders +H and −H
        fractions.append(jnp.sum(tail) / jnp.maximum(jnp.sum(energy), 1e-300))
    return jnp.max(jnp.stack(fractions))


def torus_statistics(problem: Problem, x, rows, static, window: dict):
    """A train's statistics over the torus grid (docs/theory.md §14): its period, the LCM of
    the stages' hunting periods, is too long to sample, but along it the trajectory winds
    over the torus of the independent angles, so its time averages are the torus averages.
    ``rows``, ``static``: ``_simulate.output_rows``. Per pair (pairs,): the DTE's RMS about
    the mean and its peak-to-peak over the grid; the mesh force −(kg δ − kg ē + c δ̇) with kg
    and ē evaluated exactly at the grid's mesh phases (not their band-limited series), its
    RMS, mean, minimum and maximum and the fraction of the grid in tension; the gear centres' LOA and
    OLOA RMS (pairs, 2). The RMS of a band-limited series over the grid (four samples per
    retained order) is its Parseval sum; the force's are of the samples, as the time engine's
    are of its. The extremes (peak-to-peak, minimum and maximum force) are of the grid's samples and of the
    ``window``'s histories (``pair_dte``, ``pair_mesh_force`` (time, pairs)) together: four
    samples of a shaft angle miss a peak that the window's many turns catch."""
    r, g = problem.reduced, problem.g
    system = r.system
    pairs, disks = len(system.pairs), len(system.disks)
    q = problem.coefficients(x)
    channels = jnp.concatenate([q @ rows.T, 1j * problem.omega[..., None] * (q @ r.mesh_modal.T)],
                               axis=-1)
    samples = problem._synthesise(jnp.moveaxis(channels, -1, 0))
    samples = samples + jnp.concatenate([static, jnp.zeros(pairs)]).reshape(-1, *[1] * len(g.shape))
    delta, theta = samples[:pairs], samples[pairs:pairs + disks]
    centres = samples[pairs + disks:-pairs].reshape(pairs, 2, 2, -1)  # pair, gear, LOA/OLOA
    rate = samples[-pairs:]
    phases = _sample_angles(r, g)[0]
    angles = problem.angles.reshape(-1, disks)
    forces = []
    for p, (phase, axis) in enumerate(zip(phases, g.mesh_axes)):
        xi = r.geometries[p].base_pitch * phase / (2 * np.pi)
        kg, error = (_along(f, g, axis) for f in jax.vmap(lambda v, p=p: contact_state(r, p, v))(xi))
        ecc = jax.vmap(lambda a, th, p=p: eccentricity_mesh_error(r, p, a, th))(
            angles, theta.reshape(disks, -1).T).reshape(g.shape)
        forces.append(-(kg * delta[p] - kg * (error + ecc) + r.mesh_damping[p] * rate[p]))
    force = jnp.stack(forces).reshape(pairs, -1)
    delta = delta.reshape(pairs, -1)
    both = {k: jnp.concatenate([v, window[k].T], axis=1) for k, v in
            (("pair_dte", delta), ("pair_mesh_force", force))}

    def rms(v):
        return jnp.sqrt(jnp.mean((v - jnp.mean(v, axis=-1, keepdims=True)) ** 2, axis=-1))

    return {
        "pair_dte_rms_m": rms(delta),
        "pair_dte_pp_m": jnp.max(both["pair_dte"], axis=-1) - jnp.min(both["pair_dte"], axis=-1),
        "pair_mesh_force_rms_n": rms(force),
        "pair_mesh_force_mean_n": jnp.mean(force, axis=-1),
        "pair_mesh_force_min_n": jnp.min(both["pair_mesh_force"], axis=-1),
        "pair_mesh_force_max_n": jnp.max(both["pair_mesh_force"], axis=-1),
        "pair_tension_fraction": jnp.mean(force < 0, axis=-1),
        "pair_loa_rms_m": rms(centres[:, :, 0]),
        "pair_oloa_rms_m": rms(centres[:, :, 1]),
    }
