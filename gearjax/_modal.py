"""Modal analysis and Campbell diagrams (docs/theory.md §10).

The undamped gyroscopic system M ü + G u̇ + K u = 0 is solved in two pure
stages:

1. the generalised symmetric problem K φ = λ M φ (Cholesky of M, ``eigh``),
   giving mass-normalised modes Φ; the modes with λ ≈ 0 are the rigid-body
   modes (free axial and torsional motion when kzz = kθzθz = 0);
2. in those modal coordinates, η̈ + g η̇ + Λ η = 0 with g = Φᵀ G Φ skew; with
   the state z = (Λ^½ η, η̇) the state matrix is real skew-symmetric, so −i·A
   is Hermitian and ``eigh`` gives the whirl frequencies exactly, ± pairs, in
   a form that jit-compiles, vmaps over speeds and differentiates.

With cross-coupled bearings (kxy ≠ kyx or cxy ≠ cyx, docs/theory.md §3) K or C is not
symmetric, and nothing is symmetrised: stage 1 takes K's symmetric part, and stage 2
becomes the damped non-symmetric problem η̈ + Φᵀ(C + G)Φ η̇ + (Λ + ΦᵀKskewΦ) η = 0
(``damped_modes``, a general eigen solve on concrete values) with complex eigenvalues
s = −σ ± iω_d: frequencies ω_d/2π and damping ratios −Re s/|s|. C is the bearings'
damping; the Rayleigh and mesh damping of docs/theory.md §9.4 enter only when asked for
(``modal(..., damping=True)``, below). Which path is decided from the concrete values
(``_assembly.is_symmetric``); symmetric systems take the undamped path unchanged.

A Campbell diagram lists its excitation lines (``excitations``): 1× and 2× every pair's mesh
frequency and 1× every shaft's speed, each from the gear ratios (docs/theory.md §10.1, §14).
Its branches are tracked by mode shape (the MAC between successive speeds), so that crossing
branches cross instead of swapping, and their crossings with the lines are the critical speeds
(``critical_speeds``).

``modal(..., damping=True)`` solves the damped gyroscopic system with the dynamics' damping
model (Rayleigh or mesh dampers, plus the bearings; docs/theory.md §9.4, §9.7) through the same
``damped_modes``: damping ratios and logarithmic decrements per mode at the running speed.

Labels (lateral LOA/OLOA and shaft, torsional, axial, coupled
lateral-torsional, forward/backward whirl) come from each mode's kinetic
energy distribution in the first pair's U-V-W frame.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import solve_triangular

from . import _linalg as linalg
from . import _traced as traced
from ._assembly import (
    assemble,
    bearing_skew,
    bearing_xy_dofs,
    check_memory,
    is_symmetric,
    pair_state,
    without_skew,
)
from ._files import dataset
from ._mesh import local_frame
from ._units import mm_to_m, rad_per_s_to_rpm, rpm_to_rad_per_s

MODAL_COPIES = 16
"""Dense q×q arrays at the peak of ``modal`` at rest (measured 13.8: assembly, Cholesky,
the two triangular solves, ``eigh`` and its workspace, the back-substitution)."""

GYROSCOPIC_COPIES = 36
"""The same at speed, with the 2q×2q complex Hermitian stage (measured 32)."""

CAMPBELL_SPEED_COPIES = 12
"""Dense q×q arrays per speed of a vmapped Campbell chunk (measured 10.5)."""

CAMPBELL_CHUNK = 8
"""Speeds per compiled Campbell call."""

RIGID_TOLERANCE = 1e-10
"""A mode is rigid when λ = ω² < RIGID_TOLERANCE·λ_max (ω below 1e-5·ω_max)."""


@jax.custom_jvp
def symmetric_eigh(a):
    """``jnp.linalg.eigh`` of a real symmetric matrix, with a derivative that stays finite
    at exactly repeated eigenvalues.

    Two identical shafts' local modes (or a shaft's x-z and y-z planes) can give
    bit-identical eigenvalues; the eigenvector derivative's 1/(λj − λi) is then inf and
    its zero cotangents become NaN. Within a repeated eigenvalue the eigenvectors are
    any rotation of each other, and the natural frequencies do not depend on which, so
    those coefficients are set to zero. Returns the tuple (w, v).
    """
    w, v = linalg.eigh(a)
    return w, v


@symmetric_eigh.defjvp
def _symmetric_eigh_jvp(primals, tangents):
    (a,), (da,) = primals, tangents
    w, v = linalg.eigh(a)
    projected = v.T @ da @ v
    gap = w[None, :] - w[:, None]
    repeated = jnp.abs(gap) <= 1e-13 * jnp.max(jnp.abs(w))  # includes the diagonal
    inverse_gap = jnp.where(repeated, 0.0, 1.0 / jnp.where(repeated, 1.0, gap))
    return (w, v), (jnp.diagonal(projected), v @ (inverse_gap * projected))


def mass_normalised_modes(mass, stiffness):
    """λ (ascending) and Φ with Φᵀ M Φ = I, Φᵀ K Φ = diag(λ), of K φ = λ M φ."""
    chol = linalg.cholesky(mass)
    a = solve_triangular(chol, solve_triangular(chol, stiffness, lower=True).T, lower=True)
    lam, psi = symmetric_eigh(0.5 * (a + a.T))
    return lam, solve_triangular(chol.T, psi, lower=False)


def gyroscopic_amplitudes(lam, phi, gyroscopic):
    """Whirl frequencies ω ≥ 0 [rad/s] (ascending, q of them) and the modal amplitudes η̂.

    Solves η̈ + g η̇ + Λ η = 0, g = Φᵀ G Φ, through the Hermitian matrix −i·A of
    the skew-symmetric state matrix A = [[0, Λ^½], [−Λ^½, −g]]; for an
    eigenvalue iω the modal amplitude is η̂ = z₂/(iω).
    """
    q = lam.shape[0]
    # The double where keeps grad finite: sqrt'(0) = inf at the rigid-body modes
    # (λ ≈ 0, clipped) would turn their zero cotangents into NaN.
    positive = lam > 0
    root = jnp.where(positive, jnp.sqrt(jnp.where(positive, lam, 1.0)), 0.0)
    g = phi.T @ gyroscopic @ phi
    state = jnp.block([[jnp.zeros((q, q)), jnp.diag(root)], [-jnp.diag(root), -g]])
    mu, z = linalg.eigh(-1j * state)
    omega, z = mu[q:], z[:, q:]  # the non-negative half of the ± pairs
    return omega, z[q:] / (1j * jnp.where(omega > 0, omega, 1.0))


def gyroscopic_modes(lam, phi, gyroscopic):
    """Whirl frequencies ω [rad/s] and complex mode shapes u = Φ η̂ (``gyroscopic_amplitudes``)."""
    omega, eta = gyroscopic_amplitudes(lam, phi, gyroscopic)
    return omega, phi @ eta


RESONANCE_LIMIT = 1 / np.sqrt(2)
"""From ζ = 1/√2 a mode's frequency response has no peak: such modes (Rayleigh's b·K
overdamps the highest ones) are listed after the resonant ones."""


def damped_modes(lam, phi, n_rigid: int, gyroscopic, damping, dofs, skew):
    """The non-symmetric (cross-coupled, damped, gyroscopic) eigenproblem, from concrete values.

    ``lam``, ``phi``: the modes of K's symmetric part (``mass_normalised_modes``); ``damping``
    the full C (cross terms as given); ``dofs`` (B, 2) and ``skew`` (B,) the bearings' x, y
    DOF and (kxy − kyx)/2 (``_assembly.bearing_skew``). In the flexible modes Φf,

        η̈ + Φfᵀ(C + G)Φf η̇ + (Λ + Φfᵀ Kskew Φf) η = 0,

    solved in the first-order state z = (Λ^½ η, η̇) with a general (non-Hermitian) eigen
    solve: eigenvalues s = −σ ± iω_d. One of each conjugate pair is kept (Im s ≥ 0; an
    overdamped mode's real pair gives one, at ω_d = 0). Ascending in ω_d, except that the
    modes of ζ ≥ ``RESONANCE_LIMIT`` come last, ascending in |s|. The rigid-body modes stay apart,
    exact when C, G and the cross terms do not couple them (docs/theory.md §9.5: a bearing
    with cross terms also has kxx, kyy > 0, so a rigid mode has no x, y there).

    Returns (ω_d [rad/s]; damping ratios −Re s/|s|; shapes Φf η̂ (q, n); s).
    """
    lam, phi = np.asarray(lam, float), np.asarray(phi, float)
    flex, lam_f = phi[:, n_rigid:], lam[n_rigid:]
    n = lam_f.shape[0]
    root = np.sqrt(np.clip(lam_f, 0.0, None))
    dofs = np.asarray(dofs, dtype=int).reshape(-1, 2)
    px, py = flex[dofs[:, 0]], flex[dofs[:, 1]]
    s_b = np.asarray(skew, float)[:, None]
    stiffness = np.diag(lam_f) + px.T @ (s_b * py) - py.T @ (s_b * px)
    d = flex.T @ (np.asarray(gyroscopic, float) + np.asarray(damping, float)) @ flex
    scale = np.where(root > 0, root, 1.0)
    state = np.block([[np.zeros((n, n)), np.diag(root)],
                      [-stiffness / scale[None, :], -d]])
    s, z = np.linalg.eig(state)
    keep = np.argsort(-s.imag, kind="stable")[:n]
    s, z = s[keep], z[:, keep]
    zeta = -s.real / np.where(np.abs(s) > 0, np.abs(s), 1.0)
    # the modes without a resonance peak after the others, by |s| (Rayleigh's b·K overdamps
    # the highest modes, whose slow roots would otherwise head the list at ω_d ≈ 0)
    peakless = zeta >= RESONANCE_LIMIT
    order = np.lexsort((np.where(peakless, np.abs(s), np.abs(s.imag)), peakless))
    s, z, zeta = s[order], z[:, order], zeta[order]
    eta = z[:n] / scale[:, None]
    return np.abs(s.imag), zeta, flex @ eta, s


def model_damping(system, mats, stiffness, lam, n_rigid: int) -> np.ndarray:
    """The dynamics' viscous damping C [N·s/m] (docs/theory.md §9.4), from concrete values: the
    bearings' Cb plus either Rayleigh a·M + b·K̄ (Eq. 23, a and b of Eq. 24 fitted to the
    flexible ω = √λ of ``stiffness`` K̄, its symmetric part, as the dynamics do) or one mesh
    damper c·V0·V0ᵀ per pair. Projected on the flexible modes it is D − ΦᵀGΦ of §9.7."""
    from ._dynamics import _mesh_damper, _rayleigh, check_rayleigh_modes  # _dynamics imports this module
    from ._validation import ModelError

    c = np.array(mats.bearing_damping, float)
    if system.damping.model != "rayleigh":
        for pair, v, kg in zip(system.pairs, np.asarray(mats.mesh_vectors), mats.mean_mesh_stiffness):
            c += float(_mesh_damper(system, pair, kg)) * np.outer(v, v)
        return c
    flexible = np.sqrt(np.clip(np.asarray(lam)[n_rigid:], 0.0, None))
    if len(flexible) < max(system.damping.modes):
        raise ModelError(f"damping.modes = {system.damping.modes}: the system has only "
                         f"{len(flexible)} flexible modes; valid range: 1 to {len(flexible)}")
    check_rayleigh_modes(system, flexible / (2 * np.pi))
    a, b = (float(x) for x in _rayleigh(system, flexible))
    return c + a * np.asarray(mats.mass, float) + b * np.asarray(stiffness, float)


def _cross_coupled_modes(system, mats, model: bool = False):
    """Symmetric part's (λ, Φ), rigid count and ``damped_modes`` of an assembled system, with
    the bearings' damping, or with ``model`` the dynamics' (``model_damping``)."""
    dofs = bearing_xy_dofs(system)
    skew, _ = bearing_skew(system)
    stiffness = without_skew(mats.total_stiffness(), dofs, skew)
    lam, phi = mass_normalised_modes(mats.mass, stiffness)
    lam, phi = np.asarray(lam), np.asarray(phi)
    n_rigid = structural_rigid_count(system, mats, lam)
    damping = (model_damping(system, mats, stiffness, lam, n_rigid) if model
               else mats.bearing_damping)
    omega, zeta, shapes, s = damped_modes(lam, phi, n_rigid, mats.gyroscopic, damping, dofs, skew)
    return lam, phi, n_rigid, omega, zeta, shapes, s


def natural_frequencies(system):
    """All q natural frequencies [Hz] at the system's speed, ascending, rigid ones ≈ 0.

    Pure and jit/vmap/grad-able; ``modal`` adds rigid-body separation and labels.
    With kxy ≠ kyx or cxy ≠ cyx at a bearing (concrete values), the damped frequencies
    ω_d of ``damped_modes`` (the rigid ones 0); traced, such a system raises instead of
    being symmetrised (the general eigen solve is not differentiated here: use ``modal``).
    """
    symmetric = is_symmetric(system)
    mats = assemble(system)
    if symmetric is False:
        _, _, n_rigid, omega, _, _, _ = _cross_coupled_modes(system, mats)
        return jnp.asarray(np.concatenate([np.zeros(n_rigid), omega]) / (2 * np.pi))
    stiffness = mats.total_stiffness()
    if symmetric is None and system.bearings:
        skew_k, skew_c = bearing_skew(system)
        stiffness = eqx.error_if(
            stiffness, jnp.any(skew_k != 0) | jnp.any(skew_c != 0),
            "natural_frequencies: a bearing has kxy != kyx or cxy != cyx, whose non-symmetric "
            "eigen solve needs concrete values; call it outside jit/vmap/grad, or use modal")
    lam, phi = mass_normalised_modes(mats.mass, stiffness)
    omega, _ = gyroscopic_modes(lam, phi, mats.gyroscopic)
    return omega / (2 * jnp.pi)


def rigid_body_count(lam) -> int:
    """Modes with λ < RIGID_TOLERANCE·λmax: the count relative to the stiffest mode alone.

    Not scale-aware (a shaft of E = 1e30 GPa makes every bearing mode "rigid"); the
    analyses count from the structure instead (``rigid_modes``, ``checked_rigid_count``).
    """
    lam = np.asarray(lam)
    return int(np.sum(lam < RIGID_TOLERANCE * np.max(np.abs(lam))))


SPREAD_LIMIT = 1e12
"""Largest λmax/λ of a flexible mode that float64 resolves: ``eigh`` is accurate to about
1e-16·λmax in absolute terms, so up to this spread the lowest flexible λ keeps ~1e-4 of
relative accuracy (its frequency 5e-5); beyond it the lowest modes are rounding noise."""

STRUCTURAL_TOLERANCE = 1e-12
"""A rigid-coordinate mode is free when μ ≤ 1e-12·μmax in the small problem of bearings and
mesh (whose entries are exact zeros for the free directions, whatever the shafts' scale)."""

RIGID_DIRECTIONS = ("x", "y", "z (axial)", "tilt about x", "tilt about y", "rotation about z")


def shaft_rigid_motions(system) -> np.ndarray:
    """(q, 6·shafts): each shaft's six rigid-body motions, the exact null space of its elements.

    Per shaft, about its mid-length z_c: translations x, y, z; tilts about x (y = −(z − z_c)·θx,
    since dy/dz = −θx) and about y (x = (z − z_c)·θy); rotation θz. The pivot at mid-length
    keeps translation and tilt nearly M-orthogonal, so a mode's coordinates read directly.
    """
    R = np.zeros((system.n_dof, 6 * len(system.shafts)))
    for j, shaft in enumerate(system.shafts):
        z = np.asarray(shaft.node_positions(), float)
        z = z - 0.5 * z[-1]
        rows, c = system.dof(j, 0) + 6 * np.arange(len(z)), 6 * j
        for k in (0, 1, 2, 5):
            R[rows + k, c + k] = 1.0
        R[rows + 1, c + 3], R[rows + 3, c + 3] = -z, 1.0
        R[rows + 0, c + 4], R[rows + 4, c + 4] = z, 1.0
    return R


@dataclass(frozen=True)
class RigidModes:
    """The structure's rigid-body modes: null vectors of K + Σ k̄g V0 V0ᵀ (Eq. 22, 25).

    Every null vector of the stiffness is a rigid motion of each shaft (the elements
    restrain all else), so the modes solve a small problem in the shafts' rigid-body
    coordinates R (``shaft_rigid_motions``): Rᵀ(K_bearings + Σ k̄g V0V0ᵀ)R b = μ RᵀMR b,
    free where μ ≈ 0. Its stiffness holds bearings and mesh only (RᵀK_shaft R = 0 exactly),
    so the count does not depend on how stiff the shafts are.

    ``motions`` R (q, 6·shafts); ``mass`` RᵀMR; ``coordinates`` (6·shafts, r), the free
    modes, RᵀMR-orthonormal (``motions @ coordinates`` is M-orthonormal).
    """

    motions: np.ndarray
    mass: np.ndarray
    coordinates: np.ndarray

    @property
    def count(self) -> int:
        return self.coordinates.shape[1]

    def load_share(self, rigid_load) -> tuple[float, np.ndarray]:
        """(share, motion) of a load f given as ``rigid_load`` = Rᵀf (its resultant on each
        shaft's rigid-body motions): the fraction of it that falls on the free modes,
        Σ (bᵀRᵀf)² / ((Rᵀf)ᵀ(RᵀMR)⁻¹Rᵀf) — dimensionless, 0 when the supports hold it —
        and the free motion it drives, B Bᵀ Rᵀf in rigid coordinates (independent of how
        the free modes' basis is chosen within their subspace)."""
        f = np.asarray(rigid_load, float)
        total = float(f @ np.linalg.solve(self.mass, f))
        if self.count == 0 or not total > 0:
            return 0.0, np.zeros_like(f)
        g = self.coordinates.T @ f
        return float(np.sum(g**2) / total), self.coordinates @ g

    def moving(self, system, motion) -> dict[str, list[str]]:
        """The directions each shaft moves in a rigid-coordinate ``motion`` (those with
        ≥ 1 % of its kinetic energy), by shaft name."""
        energy = np.asarray(motion) ** 2 * np.diag(self.mass)
        out = {}
        for j, shaft in enumerate(system.shafts):
            e = energy[6 * j:6 * j + 6]
            directions = [RIGID_DIRECTIONS[k] for k in range(6) if e[k] > 0.01 * energy.max()]
            if directions:
                out[shaft.name] = directions
        return out


def rigid_modes(system, mass_rigid, mesh_rigid, mean_kg) -> RigidModes:
    """The free modes from RᵀMR (``mass_rigid``), V0ᵀR per pair (``mesh_rigid``) and k̄g."""
    R = shaft_rigid_motions(system)
    stiffness = np.zeros((R.shape[1],) * 2)
    for bearing in system.bearings:
        i = system.dof(bearing.shaft, bearing.node) + np.arange(6)
        stiffness += R[i].T @ (np.asarray(bearing.stiffness, float)[:, None] * R[i])
    for v, k in zip(np.asarray(mesh_rigid, float), np.asarray(mean_kg, float)):
        stiffness += k * np.outer(v, v)
    mass = 0.5 * (np.asarray(mass_rigid, float) + np.asarray(mass_rigid, float).T)
    chol = np.linalg.cholesky(mass)
    a = np.linalg.solve(chol, np.linalg.solve(chol, stiffness).T)
    mu, w = np.linalg.eigh(0.5 * (a + a.T))
    free = mu <= STRUCTURAL_TOLERANCE * np.max(np.abs(mu))
    return RigidModes(R, mass, np.linalg.solve(chol.T, w[:, free]))


def checked_rigid_count(lam, expected: int) -> int:
    """The rigid-body count ``expected`` from the structure, once the solve resolves it.

    Raises ``ModelError`` when the spread λmax/λ of the lowest flexible mode exceeds
    ``SPREAD_LIMIT``: float64 cannot tell those modes from rigid ones, and the old relative
    rule (``rigid_body_count``) would have counted dozens of them as rigid.
    """
    lam = np.asarray(lam)
    if expected >= len(lam):
        return len(lam)
    top, first = float(np.max(np.abs(lam))), float(lam[expected])
    if not first * SPREAD_LIMIT > top:
        from ._validation import ModelError

        hz = lambda x: np.sqrt(max(x, 0.0)) / (2 * np.pi)  # noqa: E731
        spread = f"{top / first:.3g}" if first > 0 else "infinitely many"
        raise ModelError(
            f"the model's stiffness and mass scales span more than float64 resolves: its highest "
            f"eigenvalue is {spread} times its lowest flexible one (limit {SPREAD_LIMIT:g}), so "
            f"the lowest flexible modes ({hz(first):.4g} Hz against {hz(top):.4g} Hz) are rounding "
            f"noise (the solve counts {rigid_body_count(lam)} rigid-body modes where the supports "
            f"leave {expected}); bring youngs_modulus, segment lengths, elements, bearing and mesh "
            "stiffnesses and masses to their usual scales"
        )
    return expected


def structural_rigid_count(system, mats, lam) -> int:
    """The checked rigid-body count of assembled ``mats`` and their solve's λ."""
    R = shaft_rigid_motions(system)
    modes = rigid_modes(system, R.T @ np.asarray(mats.mass) @ R, np.asarray(mats.mesh_vectors) @ R,
                        mats.mean_mesh_stiffness)
    return checked_rigid_count(lam, modes.count)


def log_decrement(zeta):
    """Logarithmic decrement δ = ln(x_k/x_{k+1}) = 2πζ/√(1 − ζ²) of a mode with damping ratio
    ζ = −Re λ/|λ| (λ = −ζωn ± iωd): negative for a growing mode, inf from ζ ≥ 1 (overdamped,
    no oscillation to decrement)."""
    zeta = np.asarray(zeta, float)
    under = zeta < 1.0
    return np.where(under, 2 * np.pi * zeta / np.sqrt(np.where(under, 1.0 - zeta**2, 1.0)), np.inf)


@dataclass(frozen=True)
class ShaftShape:
    """One shaft's part of the mode shapes, as drawn: ``position_mm`` the nodes' axial
    positions [mm]; ``x``, ``y`` the lateral and ``theta_z`` the torsional displacement (modes
    × nodes), each direction at the phase of its own largest value (so that a whirling mode's
    x and y both show its shape), lateral and torsion each scaled to a largest value of 1 over
    all shafts (dimensionless); ``gears_mm``, ``bearings_mm`` where its disks and bearings sit."""

    name: str
    position_mm: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta_z: np.ndarray
    gears_mm: tuple[float, ...]
    bearings_mm: tuple[float, ...]

    def to_json(self) -> dict:
        return {"position_mm": self.position_mm.tolist(), "x_normalised": self.x.tolist(),
                "y_normalised": self.y.tolist(), "theta_z_normalised": self.theta_z.tolist(),
                "gears_mm": list(self.gears_mm), "bearings_mm": list(self.bearings_mm)}


def _peak_phase(u):
    """Re(u·e^{−i·arg u_peak}) per mode (columns of ``u``, nodes × modes)."""
    peak = u[np.argmax(np.abs(u), axis=0), np.arange(u.shape[1])]
    return np.real(u * np.exp(-1j * np.angle(peak)))


def shaft_shapes(system, shapes) -> tuple[ShaftShape, ...]:
    """The modal displacements (q, n) of ``shapes`` along each shaft (``ShaftShape``)."""
    nodes = np.asarray(shapes).reshape(-1, 6, np.shape(shapes)[-1])
    x, y, torsion = (_peak_phase(nodes[:, k]) for k in (0, 1, 5))
    scale_lateral = np.maximum(np.max(np.abs(np.concatenate([x, y])), axis=0), 1e-300)
    scale_torsion = np.maximum(np.max(np.abs(torsion), axis=0), 1e-300)
    offsets = system.node_offsets()
    out = []
    for j, shaft in enumerate(system.shafts):
        rows = slice(offsets[j], offsets[j] + shaft.n_nodes)
        z_mm = 1e3 * np.asarray(shaft.node_positions(), float)
        out.append(ShaftShape(
            shaft.name, z_mm, (x[rows] / scale_lateral).T, (y[rows] / scale_lateral).T,
            (torsion[rows] / scale_torsion).T,
            tuple(float(z_mm[d.node]) for d in system.disks if d.shaft == j),
            tuple(float(z_mm[b.node]) for b in system.bearings if b.shaft == j)))
    return tuple(out)


@dataclass(frozen=True)
class ModalResult:
    """Flexible modes at one speed, ascending, with rigid-body modes apart.

    ``mode_shapes`` (q, n) are complex global DOF amplitudes (real at zero
    speed), scaled to a largest component of 1; ``whirl`` is "forward",
    "backward" or "" (planar or not spinning); ``shapes`` the same along each shaft
    (``ShaftShape``: axial position [mm], x, y, θz normalised).

    ``damping_ratios`` is None for a symmetric system solved undamped (the default); with
    ``modal(..., damping=True)`` or cross-coupled bearings (kxy ≠ kyx or cxy ≠ cyx) the modes
    are the damped ones of ``damped_modes``: ``frequencies_hz`` ω_d/2π, ``damping_ratios``
    ζ = −Re λ/|λ| (negative: the mode grows, ``unstable``), ``log_decrements`` δ, ``eigenvalues``
    λ [1/s], and a non-spinning shaft's whirl taken about +Z. ``damping`` says which damping
    entered: "model" (the dynamics' Rayleigh or mesh dampers and the bearings), "bearings"
    (the bearings' alone: cross-coupled bearings, ``damping=False``) or "" (undamped).
    """

    rpm: float
    frequencies_hz: np.ndarray
    labels: tuple[str, ...]
    whirl: tuple[str, ...]
    mode_shapes: np.ndarray
    rigid_body_modes: int
    rigid_body_shapes: np.ndarray
    energy: tuple[dict, ...]
    damping_ratios: np.ndarray | None = None
    eigenvalues: np.ndarray | None = None
    shapes: tuple[ShaftShape, ...] = ()
    damping: str = ""

    @property
    def log_decrements(self) -> np.ndarray | None:
        """δ = 2πζ/√(1 − ζ²) per mode (``log_decrement``), None when undamped."""
        return None if self.damping_ratios is None else log_decrement(self.damping_ratios)

    @property
    def unstable(self) -> np.ndarray | None:
        """Per mode, whether it grows (ζ < 0), None when undamped."""
        return None if self.damping_ratios is None else np.asarray(self.damping_ratios) < 0

    def table(self) -> str:
        lines = [f"Natural frequencies at {self.rpm:g} rpm "
                 f"({self.rigid_body_modes} rigid-body modes not listed)",
                 f"{'mode':>4}  {'frequency [Hz]':>14}  {'whirl':<8}  label"]
        if self.damping_ratios is not None:
            damping = "the damping model and bearings" if self.damping == "model" else "bearings"
            lines[0] += f", damped ({damping}; log dec: the logarithmic decrement)"
            lines[1] = (f"{'mode':>4}  {'frequency [Hz]':>14}  {'damping':>9}  {'log dec':>9}  "
                        f"{'whirl':<8}  label")
            for i, (f, z, d, lab, w) in enumerate(zip(self.frequencies_hz, self.damping_ratios,
                                                      self.log_decrements, self.labels, self.whirl)):
                flag = "  UNSTABLE" if z < 0 else ""
                lines.append(f"{i + 1:>4}  {f:>14.2f}  {z:>9.4f}  {d:>9.4f}  {w:<8}  {lab}{flag}")
            return "\n".join(lines)
        for i, (f, lab, w) in enumerate(zip(self.frequencies_hz, self.labels, self.whirl)):
            lines.append(f"{i + 1:>4}  {f:>14.2f}  {w:<8}  {lab}")
        return "\n".join(lines)

    def to_xarray(self):
        """The modes as an ``xarray.Dataset`` over ``mode`` (1, 2, … as the table numbers them;
        xarray is an optional dependency), each variable with its ``units``:

        - ``frequencies_hz``, ``labels``, ``whirl``; when damped ``damping_ratios``,
          ``log_decrements``, ``unstable`` (1 where the mode grows: netCDF stores no booleans)
          and the eigenvalues λ as ``eigenvalue_real``, ``eigenvalue_imag`` [1/s];
        - ``mode_shape_real``, ``mode_shape_imag`` (mode, node, direction): ``mode_shapes`` per
          node of all shafts in order and per DOF (x, y, z, theta_x, theta_y, theta_z), and the
          rigid-body modes' (real) ``rigid_body_shapes`` over (rigid, node, direction);
        - ``shape_x``, ``shape_y``, ``shape_theta_z`` (mode, node): ``shapes`` as drawn, with
          the coordinates ``node_shaft`` (the shaft's name) and ``position_m`` along the shaft;
        - ``energy`` (mode, shaft, motion): the kinetic-energy share of each shaft's LOA, OLOA,
          axial and torsional motion, the shares the labels come from.

        ``rpm``, ``rigid_body_modes`` and ``damping`` are attributes."""
        def per_node(shapes):  # (DOFs, modes) → (modes, nodes, 6)
            shapes = np.asarray(shapes)
            return np.moveaxis(shapes.reshape(shapes.shape[0] // 6, 6, shapes.shape[1]), -1, 0)

        shape = per_node(self.mode_shapes)
        variables = {"frequencies_hz": self.frequencies_hz, "labels": np.array(self.labels, dtype=str),
                     "whirl": np.array(self.whirl, dtype=str), "mode_shape_real": shape.real,
                     "mode_shape_imag": shape.imag, "rigid_body_shape": per_node(self.rigid_body_shapes)}
        if self.damping_ratios is not None:
            s = np.asarray(self.eigenvalues)
            variables |= {"damping_ratios": self.damping_ratios, "log_decrements": self.log_decrements,
                          "unstable": self.unstable.astype(np.int8), "eigenvalue_real": s.real,
                          "eigenvalue_imag": s.imag}
        if self.shapes:
            variables |= {f"shape_{k}": np.concatenate([getattr(sh, k) for sh in self.shapes], axis=1)
                          for k in ("x", "y", "theta_z")}
            variables |= {"node_shaft": np.concatenate([[sh.name] * len(sh.position_mm)
                                                        for sh in self.shapes]),
                          "position_m": mm_to_m(np.concatenate([sh.position_mm for sh in self.shapes]))}
        coords = {"mode": np.arange(1, len(self.frequencies_hz) + 1),
                  "direction": ["x", "y", "z", "theta_x", "theta_y", "theta_z"]}
        if self.energy:
            shafts = list(dict.fromkeys(j for j, _ in self.energy[0]))
            motions = list(dict.fromkeys(c for _, c in self.energy[0]))
            variables["energy"] = np.array([[[share[(j, c)] for c in motions] for j in shafts]
                                            for share in self.energy])
            coords |= {"shaft": [self.shapes[j].name for j in shafts] if self.shapes else shafts,
                       "motion": motions}
        along = ("mode", "node", "direction")
        dims = {"mode_shape_real": along, "mode_shape_imag": along, "rigid_body_shape": ("rigid", *along[1:]),
                "energy": ("mode", "shaft", "motion"), "node_shaft": ("node",), "position_m": ("node",)}
        ds = dataset(variables, lambda k, ndim: dims.get(k, ("mode", "node")[:ndim]), coords,
                     {"rpm": self.rpm, "rigid_body_modes": self.rigid_body_modes, "damping": self.damping},
                     units={"eigenvalue_real": "1/s", "eigenvalue_imag": "1/s"})
        return ds.set_coords([k for k in ("node_shaft", "position_m") if k in ds])


def _ordinal(n: int) -> str:
    return f"{n}{ {1: 'st', 2: 'nd', 3: 'rd'}.get(n if n < 20 else n % 10, 'th') }"


def _frames(system):
    """Per-node 3×3 rotation to the first pair's U-V-W frame (identity without pairs)."""
    if system.pairs:
        geometry, rotation, _ = pair_state(system, system.pairs[0])
        return np.asarray(local_frame(geometry.plane_of_action_angle, rotation)), ("LOA", "OLOA")
    return np.eye(3), ("X", "Y")


def _local(frame, vectors):
    """Global DOF vectors (q, n) → (nodes, 6, n) in the U-V-W frame."""
    nodes = vectors.reshape(-1, 2, 3, vectors.shape[-1])
    return np.einsum("ab,nkbm->nkam", frame, nodes).reshape(-1, 6, vectors.shape[-1])


def _energy_shares(system, frame, mass, shapes):
    """Kinetic-energy share of each (shaft, category) for every mode."""
    ul = _local(frame, shapes)
    fl = _local(frame, np.asarray(mass) @ shapes)
    p = np.real(np.conj(ul) * fl)  # (nodes, 6, n)
    offsets = system.node_offsets() + (sum(s.n_nodes for s in system.shafts),)
    # Local DOF (u, v, w, θu, θv, θw): bending along U pairs with θv, along V with θu.
    categories = {"loa": [0, 4], "oloa": [1, 3], "axial": [2], "torsional": [5]}
    shares = []
    total = np.sum(p, axis=(0, 1))
    for m in range(shapes.shape[1]):
        share = {}
        for j in range(len(system.shafts)):
            rows = slice(offsets[j], offsets[j + 1])
            for name, cols in categories.items():
                share[(j, name)] = float(np.sum(p[rows, cols, m]) / total[m])
        shares.append(share)
    return shares


def _align_degenerate(system, frame, mass, lam, shapes, rtol=1e-6):
    """Rotate each cluster of equal frequencies so its modes separate into LOA and OLOA.

    At zero speed an isotropic shaft has repeated eigenvalues whose eigenvectors
    ``eigh`` returns in an arbitrary rotation; diagonalising the LOA kinetic
    energy within the cluster recovers the planar modes.
    """
    shapes = shapes.copy()
    n = len(lam)
    i = 0
    while i < n:
        j = i + 1
        while j < n and abs(lam[j] - lam[i]) <= rtol * abs(lam[i]):
            j += 1
        if j - i > 1:
            block = shapes[:, i:j]
            ul = _local(frame, block)
            fl = _local(frame, np.asarray(mass) @ block)
            loa = np.einsum("nkm,nkl->ml", ul[:, [0, 4]], fl[:, [0, 4]])
            first = slice(0, system.shafts[0].n_nodes)
            shaft0 = np.einsum("nkm,nkl->ml", ul[first], fl[first])
            # LOA energy separates the planes; an incommensurate weight of the first
            # shaft's energy separates identical shafts within a plane.
            mix = loa + 0.318 * shaft0
            _, rot = np.linalg.eigh(0.5 * (mix + mix.T))
            shapes[:, i:j] = block @ rot
        i = j
    return shapes


def _label(system, frame, share, shape, spins, direction_names):
    lateral = sum(v for (j, c), v in share.items() if c in ("loa", "oloa"))
    torsion = sum(v for (j, c), v in share.items() if c == "torsional")
    axial = sum(v for (j, c), v in share.items() if c == "axial")
    names = [s.name for s in system.shafts]
    loa_per_shaft = sorted(share[(j, "loa")] for j in range(len(names)))
    # The mesh couples the gears' motion along the line of action and their
    # torsion; like the paper's Table 2, a mode with both, or with LOA motion
    # shared by two meshing shafts, is "coupled lateral-torsional".
    shared = len(loa_per_shaft) > 1 and loa_per_shaft[-2] >= 0.1 * lateral
    if (torsion >= 0.05 and lateral >= 0.05) or shared:
        return "coupled lateral-torsional", ""
    if axial >= max(torsion, lateral):
        j = max(range(len(names)), key=lambda j: share[(j, "axial")])
        return f"axial, {names[j]}", ""
    if torsion >= lateral:
        return "torsional", ""
    j = max(range(len(names)), key=lambda j: share[(j, "loa")] + share[(j, "oloa")])
    loa, oloa = share[(j, "loa")], share[(j, "oloa")]
    frac = loa / max(loa + oloa, 1e-300)
    whirl = _whirl(system, shape, j, spins[j])
    direction = direction_names[0] if frac > 0.7 else direction_names[1] if frac < 0.3 else ""
    ordinal = _bending_order(system, frame, shape, j, 0 if frac >= 0.5 else 1)
    label = f"{_ordinal(ordinal)} lateral{' ' + direction if direction else ''}, {names[j]}"
    return label, whirl


def _bending_order(system, frame, shape, shaft, component):
    """1 + sign changes of the lateral deflection along the shaft (small values skipped)."""
    start = system.node_offsets()[shaft]
    ul = _local(frame, shape[:, None])[start:start + system.shafts[shaft].n_nodes, component, 0]
    ul = ul * np.exp(-1j * np.angle(ul[np.argmax(np.abs(ul))]))
    d = np.real(ul)
    d = d[np.abs(d) > 0.05 * np.max(np.abs(d))]
    return 1 + int(np.sum(np.sign(d[1:]) != np.sign(d[:-1])))


def _whirl(system, shape, shaft, spin) -> str:
    """Forward when the gear-centre orbits turn with the shaft's spin, backward against it."""
    if spin == 0:
        return ""
    start = system.node_offsets()[shaft]
    n = system.shafts[shaft].n_nodes
    xy = shape.reshape(-1, 6)[start:start + n, :2]
    x, y = xy[:, 0], xy[:, 1]
    # Shapes are amplitudes of e^{+iωt}: x = 1, y = −i traces x = cos ωt, y = sin ωt,
    # a counter-clockwise orbit about +Z, for which Im(conj(x)·y) < 0; hence the minus.
    sense = -2 * np.sum(np.imag(np.conj(x) * y)) / max(np.sum(np.abs(x) ** 2 + np.abs(y) ** 2), 1e-300)
    if abs(sense) < 0.1:
        return ""
    return "forward" if np.sign(sense) == np.sign(spin) else "backward"


def modal(system, rpm: float | None = None, n_modes: int | None = None,
          damping: bool = False) -> ModalResult:
    """Natural frequencies, shapes and labels of the flexible modes.

    **Arguments**
    - ``system``: a ``System``; ``rpm`` overrides its input-shaft speed.
    - ``n_modes``: how many flexible modes to return (all by default).
    - ``damping``: solve the damped gyroscopic system M ü + (C + G) u̇ + K̄ u = 0 with the
      dynamics' damping C (``model_damping``): damped frequencies, damping ratios and
      logarithmic decrements per mode at the speed (default: undamped, as docs/theory.md §10.1).
    """
    if rpm is not None:
        system = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(rpm_to_rad_per_s(rpm)))
    spins = np.asarray(system.shaft_speeds())
    symmetric = is_symmetric(system)
    damped = bool(damping) or not symmetric
    check_memory(system, MODAL_COPIES if np.all(spins == 0) and not damped else GYROSCOPIC_COPIES,
                 "the modal analysis")
    mats = assemble(system)
    frame, direction_names = _frames(system)
    zeta = s = None
    if damped:
        # the damped non-symmetric solve, rigid modes first
        lam, phi, n_rigid, omega_d, zeta_d, shapes_d, s_d = _cross_coupled_modes(system, mats,
                                                                                 bool(damping))
        omega = np.concatenate([np.zeros(n_rigid), omega_d])
        shapes = np.concatenate([phi[:, :n_rigid].astype(complex), shapes_d], axis=1)
        zeta = np.concatenate([np.zeros(n_rigid), zeta_d])
        s = np.concatenate([np.zeros(n_rigid, complex), s_d])
        if not symmetric:  # cross terms make a still rotor whirl: about +Z when not spinning
            spins = np.where(spins == 0, 1.0, spins)
    else:
        lam, phi = mass_normalised_modes(mats.mass, mats.total_stiffness())
        lam, phi = np.asarray(lam), np.asarray(phi)
        n_rigid = structural_rigid_count(system, mats, lam)
        if np.all(spins == 0):
            omega = np.sqrt(np.clip(lam, 0, None))
            shapes = _align_degenerate(system, frame, mats.mass, lam, phi).astype(complex)
        else:
            omega, shapes = (np.asarray(x) for x in gyroscopic_modes(lam, phi, mats.gyroscopic))
        order = np.argsort(omega)
        omega, shapes = omega[order], shapes[:, order]
    flexible = slice(n_rigid, None if n_modes is None else n_rigid + n_modes)
    shapes_f = _unit_peak(shapes[:, flexible])
    shares = _energy_shares(system, frame, mats.mass, shapes_f)
    labels, whirls = _labels(system, frame, direction_names, shares, shapes_f, spins)
    if zeta is not None:
        zeta, s = zeta[flexible], s[flexible]
    return ModalResult(
        rpm=rad_per_s_to_rpm(float(system.speed)),
        frequencies_hz=omega[flexible] / (2 * np.pi),
        labels=labels,
        whirl=whirls,
        mode_shapes=shapes_f,
        rigid_body_modes=n_rigid,
        rigid_body_shapes=np.real(phi[:, :n_rigid]),
        energy=tuple(shares),
        damping_ratios=zeta,
        eigenvalues=s,
        shapes=shaft_shapes(system, shapes_f),
        damping="model" if damping else "bearings" if damped else "",
    )


def _unit_peak(shapes):
    """Each column scaled so that its largest component is 1."""
    return shapes / shapes[np.argmax(np.abs(shapes), axis=0), np.arange(shapes.shape[1])]


def _labels(system, frame, direction_names, shares, shapes, spins):
    """(labels, whirls) of the modes ``shapes`` (q, n) from their energy ``shares``."""
    pairs = [_label(system, frame, shares[m], shapes[:, m], spins, direction_names)
             for m in range(shapes.shape[1])]
    return tuple(p[0] for p in pairs), tuple(p[1] for p in pairs)


MESH_ORDERS = (1, 2)
"""The multiples of each pair's mesh frequency a Campbell diagram lists: the mesh stiffness
and the transmission error excite at the mesh frequency and its harmonics (docs/theory.md
§7, §8), the first two carrying most of it."""


@dataclass(frozen=True)
class Excitation:
    """A line of a Campbell diagram: an excitation frequency proportional to the input speed.

    ``kind`` "mesh" (``order`` × a pair's mesh frequency, Z_driving·|Ω_driving|/2π) or
    "shaft" (once per revolution of a shaft, |Ω_shaft|/2π: eccentricity and unbalance,
    docs/theory.md §8.4, §9.3); ``source`` the pair's or shaft's name; ``hz_per_rpm`` the
    frequency [Hz] per rpm of the input shaft, each shaft's speed from the gear ratios
    (docs/theory.md §14).
    """

    name: str
    kind: str
    source: str
    order: int
    hz_per_rpm: float

    def to_json(self) -> dict:
        return {"name": self.name, "kind": self.kind, "source": self.source, "order": self.order,
                "hz_per_rpm": self.hz_per_rpm}


def shaft_hz_per_rpm(system) -> np.ndarray:
    """Each shaft's spin frequency |Ω_j|/2π [Hz] per rpm of the input shaft: |Ω_j/Ω_input|/60."""
    return np.abs(np.asarray(system.shaft_speeds(1.0), float)) / 60.0


def mesh_hz_per_rpm(system, pair) -> float:
    """A pair's mesh frequency Z_driving·|Ω_driving|/2π [Hz] per rpm of the input shaft."""
    return float(pair.teeth[0]) / 60.0 * _speed_ratio(system, pair)


def excitations(system, orders=MESH_ORDERS) -> tuple[Excitation, ...]:
    """The Campbell diagram's excitation lines: ``orders`` × every pair's mesh frequency, then
    every shaft's once per revolution, named "PAIR mesh Nx" and "shaft SHAFT 1x" (without
    the kind's word where the name has it already: "mesh 1x", "driving shaft 1x")."""
    from ._simulate import pair_names  # _simulate imports this module through _dynamics

    lines = [Excitation(f"{_named(name, 'mesh')} {k}x", "mesh", name, k, k * mesh_hz_per_rpm(system, pair))
             for pair, name in zip(system.pairs, pair_names(system)) for k in orders]
    lines += [Excitation(f"{_named(shaft.name, 'shaft')} 1x", "shaft", shaft.name, 1, float(hz))
              for shaft, hz in zip(system.shafts, shaft_hz_per_rpm(system))]
    return tuple(lines)


def _named(name: str, kind: str) -> str:
    """An excitation source as its line's name says it: "stage1 mesh", "shaft rotor", but
    "mesh" and "driving shaft" as they are."""
    if kind in name.split():
        return name
    return f"{name} {kind}" if kind == "mesh" else f"{kind} {name}"


TRACK_MARGIN = 4
"""Modes above the last listed one that the branch tracking follows too, so that a listed
branch whose mode crosses the top of the list is still found."""


def mac(a, b) -> np.ndarray:
    """Modal assurance criterion |aᵢᴴ bⱼ|² / (|aᵢ|² |bⱼ|²) between the columns of ``a`` and
    ``b``. In the mass-orthonormal modal coordinates η it is the mass-weighted MAC of the shapes
    Φη: 1 for the same shape, 0 for M-orthogonal ones."""
    a, b = np.asarray(a), np.asarray(b)
    cross = np.abs(np.conj(a).T @ b) ** 2
    norms = np.sum(np.abs(a) ** 2, axis=0)[:, None] * np.sum(np.abs(b) ** 2, axis=0)[None, :]
    return cross / np.maximum(norms, 1e-300)


def track(previous, shapes) -> tuple[np.ndarray, np.ndarray]:
    """(order, MAC): the modes ``shapes`` (d, w) assigned one to one to the branches whose shapes
    at the previous speed are ``previous`` (d, w), the assignment of largest total MAC; branch b
    continues as mode ``order[b]``, its ``MAC`` with its previous shape."""
    from scipy.optimize import linear_sum_assignment

    m = mac(previous, shapes)
    rows, cols = linear_sum_assignment(-m)
    order = np.empty(m.shape[1], int)
    order[rows] = cols
    return order, m[rows, cols]


@dataclass(frozen=True)
class CriticalSpeed:
    """A crossing of a Campbell branch with an excitation line: the input-shaft speed ``rpm``
    [rpm] and the frequency ``frequency_hz`` [Hz] where the line's excitation meets the mode;
    ``branch`` its number (1-based, the order of the branches at the first speed), ``label``
    and ``whirl`` those of its mode at the last speed."""

    excitation: str
    branch: int
    label: str
    whirl: str
    rpm: float
    frequency_hz: float

    def to_json(self) -> dict:
        return {"excitation": self.excitation, "branch": self.branch, "label": self.label,
                "whirl": self.whirl, "rpm": self.rpm, "frequency_hz": self.frequency_hz}


@dataclass(frozen=True)
class CampbellResult:
    """Flexible natural frequencies [Hz] (speeds × modes) over input-shaft speeds [rpm].

    ``frequencies_hz`` are sorted at each speed; ``branches_hz`` (speeds × modes) the same
    modes tracked by shape (``track``: the MAC with the branch's shape at the previous speed,
    ``branch_mac``), so that crossing branches cross; branch b is the b-th mode at the first
    speed, ``branch_labels`` and ``branch_whirl`` its label and whirl at the last speed.
    ``damping_ratios`` (speeds × modes, sorted as ``frequencies_hz``; ``branch_damping_ratios``
    tracked) with cross-coupled bearings, where the frequencies are the damped ones
    (``damped_modes``); None for a symmetric system (undamped).
    ``mesh_frequency_per_rpm`` is the first pair's mesh frequency [Hz per rpm] (None without
    a pair); ``excitations`` every pair's mesh orders and every shaft's 1× (``excitations``);
    ``branch_slopes_hz_per_rpm`` (speeds × modes) each branch's exact df/d(rpm) [Hz/rpm] (None
    with cross-coupled bearings), from which ``critical_speeds`` interpolates cubically.
    """

    rpm: np.ndarray
    frequencies_hz: np.ndarray
    rigid_body_modes: int
    mesh_frequency_per_rpm: float | None
    damping_ratios: np.ndarray | None = None
    excitations: tuple[Excitation, ...] = ()
    branches_hz: np.ndarray | None = None
    branch_labels: tuple[str, ...] = ()
    branch_whirl: tuple[str, ...] = ()
    branch_mac: np.ndarray | None = None
    branch_damping_ratios: np.ndarray | None = None
    branch_slopes_hz_per_rpm: np.ndarray | None = None

    def critical_speeds(self) -> tuple[CriticalSpeed, ...]:
        """The crossings of the branches with the excitation lines (``critical_speeds``)."""
        return self._critical

    @functools.cached_property
    def _critical(self) -> tuple[CriticalSpeed, ...]:
        # once per result: the table, the plot, the CSV and the JSON all read them
        return critical_speeds(self)

    def to_xarray(self):
        """The diagram as an ``xarray.Dataset`` (xarray is an optional dependency), each
        variable with its ``units``, named as the fields are:

        - over (rpm, mode): ``frequencies_hz`` sorted at each speed, ``damping_ratios``;
        - over (rpm, branch): the tracked ``branches_hz``, ``branch_mac``,
          ``branch_damping_ratios``, ``branch_slopes_hz_per_rpm`` [Hz/rpm]; over branch
          ``branch_labels`` and ``branch_whirl`` (modes and branches numbered from 1);
        - over ``excitation`` (the lines by name): ``excitation_kind``, ``excitation_source``,
          ``excitation_order``, ``excitation_hz_per_rpm`` [Hz/rpm];
        - over ``critical``: the ``critical_speeds``, ``critical_excitation``,
          ``critical_branch``, ``critical_label``, ``critical_whirl``, ``critical_rpm``,
          ``critical_frequency_hz``.

        ``rigid_body_modes`` and ``mesh_frequency_per_rpm`` [Hz/rpm] are attributes."""
        branched = self.branches_hz is not None
        lines, critical = self.excitations, self.critical_speeds()
        variables = {"frequencies_hz": self.frequencies_hz, "damping_ratios": self.damping_ratios,
                     "branches_hz": self.branches_hz, "branch_mac": self.branch_mac,
                     "branch_damping_ratios": self.branch_damping_ratios,
                     "branch_slopes_hz_per_rpm": self.branch_slopes_hz_per_rpm,
                     "branch_labels": np.array(self.branch_labels, dtype=str) if branched else None,
                     "branch_whirl": np.array(self.branch_whirl, dtype=str) if branched else None,
                     "excitation_kind": np.array([x.kind for x in lines], dtype=str),
                     "excitation_source": np.array([x.source for x in lines], dtype=str),
                     "excitation_order": np.array([x.order for x in lines], dtype=int),
                     "excitation_hz_per_rpm": np.array([x.hz_per_rpm for x in lines], dtype=float)}
        for key, kind in (("excitation", str), ("branch", int), ("label", str), ("whirl", str),
                          ("rpm", float), ("frequency_hz", float)):
            variables[f"critical_{key}"] = np.array([getattr(c, key) for c in critical], dtype=kind)

        def dims(key, ndim):
            if key.startswith(("excitation_", "critical_")):
                return (key.split("_")[0],)
            return ("rpm", "branch")[2 - ndim:] if key.startswith("branch") else ("rpm", "mode")

        modes = np.shape(self.frequencies_hz)[-1]
        coords = {"rpm": self.rpm, "mode": np.arange(1, modes + 1),
                  "excitation": np.array([x.name for x in lines], dtype=str)}
        if branched:
            coords["branch"] = np.arange(1, np.shape(self.branches_hz)[-1] + 1)
        attrs = {"rigid_body_modes": self.rigid_body_modes}
        if self.mesh_frequency_per_rpm is not None:
            attrs["mesh_frequency_per_rpm"] = self.mesh_frequency_per_rpm
        return dataset(variables, dims, coords, attrs,
                       units={k: "Hz/rpm" for k in ("branch_slopes_hz_per_rpm", "excitation_hz_per_rpm")})


def _brackets(rpm, values, slope):
    """g = values − slope·rpm, the speeds where g = 0 and the i where g changes sign between
    speeds i and i + 1."""
    r = np.asarray(rpm, float)
    g = np.asarray(values, float) - slope * r
    return g, r[g == 0], np.flatnonzero(g[:-1] * g[1:] < 0)


def line_crossings(rpm, values, slope) -> np.ndarray:
    """The speeds where a branch ``values`` (one per ``rpm``) meets the line slope·rpm: at each
    sign change of g = values − slope·rpm between successive speeds, the root of g's linear
    interpolation, r = r_i − g_i (r_{i+1} − r_i)/(g_{i+1} − g_i) (a zero of g at a speed counts
    once). Exact where the branch is straight between the two speeds; otherwise its error falls
    with the square of the speed step."""
    r = np.asarray(rpm, float)
    g, zeros, cross = _brackets(r, values, slope)
    roots = r[cross] - g[cross] * (r[cross + 1] - r[cross]) / (g[cross + 1] - g[cross])
    return np.sort(np.concatenate([zeros, roots]))


def _critical(result, branch: int, line, rpm) -> CriticalSpeed:
    labels = tuple(result.branch_labels) or ("",) * (branch + 1)
    whirl = tuple(result.branch_whirl) or ("",) * (branch + 1)
    return CriticalSpeed(line.name, branch + 1, labels[branch], whirl[branch], float(rpm),
                         float(line.hz_per_rpm * rpm))


HERMITE_BISECTIONS = 60
"""Bisections of the cubic's root on [0, 1]: 2⁻⁶⁰ of the speed step, below float64's."""


def hermite_crossing(r0, r1, f0, f1, s0, s1, slope):
    """The root in [r0, r1] of g(r) = p(r) − slope·r, p the cubic Hermite interpolant of a branch
    with values f0, f1 [Hz] and slopes s0, s1 [Hz/rpm] at r0, r1 [rpm] (g(r0), g(r1) of opposite
    signs), by bisection. Its error falls with the fourth power of the speed step, the linear
    interpolation's with the square."""
    h = r1 - r0

    def g(t):
        t2, t3 = t * t, t * t * t
        p = ((2 * t3 - 3 * t2 + 1) * f0 + (t3 - 2 * t2 + t) * h * s0 + (-2 * t3 + 3 * t2) * f1
             + (t3 - t2) * h * s1)
        return p - slope * (r0 + t * h)

    lo, hi, g_lo = np.zeros_like(h), np.ones_like(h), g(np.zeros_like(h))
    for _ in range(HERMITE_BISECTIONS):
        mid = 0.5 * (lo + hi)
        same = g(mid) * g_lo > 0
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    return r0 + 0.5 * (lo + hi) * h


def critical_speeds(result) -> tuple[CriticalSpeed, ...]:
    """Critical speeds of a ``CampbellResult``: every crossing of every tracked branch
    (``branches_hz``; the sorted frequencies of a result without them) with every excitation
    line (each pair's 1× and 2× mesh, each shaft's 1×; docs/theory.md §10.1), ordered by speed.
    Between the two speeds around a sign change of f − h·rpm, the root of the cubic Hermite
    interpolant of the branch through its exact slopes (``branch_slopes_hz_per_rpm``,
    ``hermite_crossing``), or without slopes of the linear one (``line_crossings``)."""
    branches = result.branches_hz if result.branches_hz is not None else result.frequencies_hz
    branches = np.asarray(branches, float)
    slopes = result.branch_slopes_hz_per_rpm
    rpm = np.asarray(result.rpm, float)
    out = []
    for line in result.excitations:
        for b in range(branches.shape[1]):
            if slopes is None:
                roots = line_crossings(rpm, branches[:, b], line.hz_per_rpm)
            else:
                _, zeros, i = _brackets(rpm, branches[:, b], line.hz_per_rpm)
                f, s = branches[:, b], np.asarray(slopes, float)[:, b]
                roots = np.concatenate([zeros, hermite_crossing(rpm[i], rpm[i + 1], f[i], f[i + 1],
                                                                s[i], s[i + 1], line.hz_per_rpm)])
            out += [_critical(result, b, line, r) for r in roots]
    return tuple(sorted(out, key=lambda c: (c.rpm, c.branch)))


def _campbell_modes(lam, phi, unit_gyroscopic, speeds, window):
    """Over ``speeds`` [rad/s]: the frequencies [Hz] (speeds × q), and of the modes ``window``
    (start, stop) their amplitudes η (speeds × q × modes) and slopes df/d(rpm) [Hz/rpm].

    The slope is exact (Hellmann–Feynman): the Hermitian H = −i·A of ``gyroscopic_amplitudes``
    depends on the speed Ω through its block i·Ω·g₁ (g₁ = Φᵀ G₁ Φ at unit speed), so for a unit
    eigenvector z = (z₁, z₂), z₂ = iω·η, dω/dΩ = z₂ᴴ (i·g₁) z₂ = ω²·i·ηᴴ g₁ η, and
    df/d(rpm) = (dω/dΩ)/60."""
    g1 = phi.T @ unit_gyroscopic @ phi

    def one(w):
        omega, eta = gyroscopic_amplitudes(lam, phi, w * unit_gyroscopic)
        omega_w, eta_w = omega[window[0]:window[1]], eta[:, window[0]:window[1]]
        slope = jnp.real(1j * omega_w**2 * jnp.einsum("qm,qp,pm->m", jnp.conj(eta_w), g1, eta_w))
        return omega / (2 * jnp.pi), eta_w, slope / 60
    return jax.vmap(one)(speeds)


_campbell_jit = traced.jit(_campbell_modes, static_argnums=(4,))


def _branches(system, rpm, mass, freqs, amplitudes, shapes_last, slopes=None, zetas=None):
    """The ``CampbellResult`` fields of the branches: the modes tracked over speed (``track``),
    labelled at the last speed.

    ``mass`` M; ``freqs`` (speeds × w) [Hz], ``amplitudes`` (speeds × d × w) and optionally
    ``slopes`` [Hz/rpm] and damping ratios ``zetas`` (speeds × w) of the tracked window;
    ``shapes_last`` (q × w) the physical shapes at the last speed. All w branches: the caller
    keeps the listed ones (``_listed``)."""
    orders, macs = [np.arange(freqs.shape[1])], [np.ones(freqs.shape[1])]
    previous = amplitudes[0]
    for eta in amplitudes[1:]:
        order, m = track(previous, eta)
        orders.append(order)
        macs.append(m)
        previous = eta[:, order]
    orders = np.asarray(orders)
    pick = lambda a: None if a is None else np.take_along_axis(np.asarray(a), orders, axis=1)  # noqa: E731
    frame, names = _frames(system)
    spins = np.asarray(system.shaft_speeds(rpm_to_rad_per_s(float(rpm[-1]))))
    shapes = _unit_peak(shapes_last[:, orders[-1]])
    labels, whirl = _labels(system, frame, names, _energy_shares(system, frame, mass, shapes),
                            shapes, spins)
    return dict(branches_hz=pick(freqs), branch_labels=labels, branch_whirl=whirl,
                branch_mac=np.asarray(macs), branch_slopes_hz_per_rpm=pick(slopes),
                branch_damping_ratios=pick(zetas))


def _listed(branches: dict, n: int, shape) -> dict:
    """The first ``n`` branches of ``_branches``' fields, the arrays shaped ``shape`` × n."""
    return {k: v if v is None else (v[..., :n].reshape(shape + (n,)) if isinstance(v, np.ndarray)
                                    else v[:n]) for k, v in branches.items()}


def campbell(system, rpm, n_modes: int | None = None) -> CampbellResult:
    """Natural frequencies over a range of input speeds ``rpm``, vmapped over speeds.

    M and K do not depend on speed and G is linear in it, so the modes of K, M
    are computed once and only the gyroscopic stage is vmapped. With cross-coupled
    bearings (kxy ≠ kyx or cxy ≠ cyx) each speed gets the damped solve of
    ``damped_modes`` instead, one after another. The branches are tracked by shape over
    the speeds in the order given (``_branches``), with their exact slopes over speed
    (``_campbell_modes``) for the critical speeds (``critical_speeds``).
    """
    rpm = np.asarray(rpm, dtype=float)
    unit = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(1.0))
    if not is_symmetric(system):
        return _campbell_cross_coupled(system, unit, rpm, n_modes)
    chunk = max(1, min(CAMPBELL_CHUNK, rpm.size))
    check_memory(system, GYROSCOPIC_COPIES + CAMPBELL_SPEED_COPIES * chunk, "the Campbell diagram")
    mats = assemble(unit)
    lam, phi = mass_normalised_modes(mats.mass, mats.total_stiffness())
    n_rigid = structural_rigid_count(system, mats, np.asarray(lam))
    q = len(lam)
    window = (n_rigid, q if n_modes is None else min(q, n_rigid + n_modes + TRACK_MARGIN))
    # Speeds in chunks of one compiled shape: the vmapped gyroscopic stage holds a
    # 2q×2q complex matrix per speed, which for all speeds at once outgrows memory.
    speeds = rpm_to_rad_per_s(rpm.reshape(-1))
    padded = np.concatenate([speeds, np.repeat(speeds[-1:], -len(speeds) % chunk)])
    pieces = [tuple(np.asarray(x) for x in _campbell_jit(
        lam, phi, mats.gyroscopic, jnp.asarray(padded[i:i + chunk]), window))
        for i in range(0, len(padded), chunk)]
    stop = None if n_modes is None else n_rigid + n_modes
    if not pieces:
        return CampbellResult(rpm=rpm, frequencies_hz=np.zeros(rpm.shape + (0,)),
                              rigid_body_modes=n_rigid, mesh_frequency_per_rpm=_first_mesh(system),
                              excitations=excitations(system))
    freqs, eta, slopes = (np.concatenate([p[k] for p in pieces])[:len(speeds)] for k in range(3))
    listed = freqs[:, n_rigid:stop].shape[1]
    branches = _branches(system, rpm.reshape(-1), mats.mass, freqs[:, window[0]:window[1]], eta,
                         np.asarray(phi) @ eta[-1], slopes=slopes)
    freqs = freqs.reshape(rpm.shape + freqs.shape[1:])
    return CampbellResult(rpm=rpm, frequencies_hz=freqs[..., n_rigid:stop], rigid_body_modes=n_rigid,
                          mesh_frequency_per_rpm=_first_mesh(system), excitations=excitations(system),
                          **_listed(branches, listed, rpm.shape))


def _first_mesh(system) -> float | None:
    """The first pair's mesh frequency [Hz per rpm], None without a pair."""
    return mesh_hz_per_rpm(system, system.pairs[0]) if system.pairs else None


def _campbell_cross_coupled(system, unit, rpm, n_modes):
    """``campbell`` of a system with non-symmetric bearings: ``damped_modes`` per speed."""
    check_memory(system, GYROSCOPIC_COPIES, "the Campbell diagram")
    mats = assemble(unit)
    dofs = bearing_xy_dofs(system)
    skew, _ = bearing_skew(system)
    lam, phi = mass_normalised_modes(mats.mass, without_skew(mats.total_stiffness(), dofs, skew))
    lam, phi = np.asarray(lam), np.asarray(phi)
    n_rigid = structural_rigid_count(system, mats, lam)
    n_flex = len(lam) - n_rigid
    width = n_flex if n_modes is None else min(n_modes, n_flex)
    window = n_flex if n_modes is None else min(n_flex, n_modes + TRACK_MARGIN)
    flexible = phi[:, n_rigid:]
    to_modal = flexible.T @ np.asarray(mats.mass)  # η = Φfᵀ M u
    unit_g = np.asarray(mats.gyroscopic)
    freqs, zetas, amplitudes = [], [], []
    for w in rpm_to_rad_per_s(rpm.reshape(-1)):
        omega, zeta, shapes, _ = damped_modes(lam, phi, n_rigid, w * unit_g, mats.bearing_damping,
                                              dofs, skew)
        freqs.append(omega[:window] / (2 * np.pi))
        zetas.append(zeta[:window])
        amplitudes.append(to_modal @ shapes[:, :window])
    branches = {}
    if amplitudes:
        branches = _listed(_branches(system, rpm.reshape(-1), mats.mass, np.asarray(freqs),
                                     amplitudes, shapes[:, :window], zetas=np.asarray(zetas)),
                           width, rpm.shape)
    freqs = np.asarray(freqs).reshape(rpm.shape + (window,))[..., :width]
    zetas = np.asarray(zetas).reshape(rpm.shape + (window,))[..., :width]
    return CampbellResult(rpm=rpm, frequencies_hz=freqs, rigid_body_modes=n_rigid,
                          mesh_frequency_per_rpm=_first_mesh(system), damping_ratios=zetas,
                          excitations=excitations(system), **branches)


def _speed_ratio(system, pair):
    """|Ω of the pair's driving shaft| per unit input speed."""
    unit = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(1.0))
    return float(abs(unit.shaft_speeds()[system.disks[pair.driving].shaft]))
