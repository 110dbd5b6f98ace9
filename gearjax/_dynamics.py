"""Time-domain dynamics of Eq. 22 in (truncated) flexible modal coordinates, with diffrax.

Pipeline: ``reduce`` (modes of M, K + k̄g V0V0ᵀ, damping, projected forces, once
per design) → ``acceleration`` (mesh state kg(t), ē(t) → F0, F1, F2 → solve for
η̈) → ``integrate`` (diffrax) → ``_response`` (DTE, mesh force, LOA/OLOA motion).

Rigid-body modes: the free axial and torsional motions (kzz = kθzθz = 0) are
dropped from the basis. That is exact when no load reaches them — balanced torques,
the mesh (V0ᵀφ = 0 for a rigid mode), eccentricity forces (x, y only) and Rayleigh
damping — so the response is the motion about the mean rotation (docs/theory.md §9.5);
``check_supports`` refuses a design where a load does reach one (an unsupported
shaft, a helical mesh's axial force on shafts without axial stiffness).

Modal truncation keeps the flexible modes below ``cutoff_hz`` and adds Ritz
vectors with the dropped modes' static flexibility along the load directions
(mesh V0, gear centres): without them a low cut-off misses the quasi-static
mesh compliance (at 420 rpm the Kubo DTE was 1.8 µm with a 3 kHz cut-off and
33 µm converged); with them it converges from 1.5 kHz up (33.1673 µm vs
33.1674 µm at 12 kHz). ``tests/test_dynamics.py`` checks convergence.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _backlash as backlash
from . import _linalg as linalg
from . import _traced as traced
from ._assembly import (
    assemble,
    bearing_skew,
    bearing_xy_dofs,
    contact_stiffness,
    is_symmetric,
    pair_state,
    without_skew,
)
from ._excitation import (
    contact_integrals,
    eccentricity_deviation,
    eccentricity_force,
    eccentricity_mass_row,
    mesh_position,
    misalignment_coefficients,
)
from ._modal import (
    RIGID_DIRECTIONS,
    RigidModes,
    checked_rigid_count,
    mass_normalised_modes,
    rigid_modes,
    shaft_rigid_motions,
)
from ._validation import ModelError

COUPLINGS = ("full", "simplified")


class Reduced(eqx.Module):
    """A design in flexible modal coordinates u = Φ η (mass-normalised Φ).

    The displacement is u = u_s + Φ η: ``static`` u_s solves K̄ u_s = F0 exactly
    (all flexible modes, so truncation does not distort the mean load), and η
    is the dynamic part in the retained modes. ``frequencies`` ω [rad/s] with the
    mean mesh stiffness; ``damping`` the modal C + G (n×n) at the system speed;
    ``mesh_modal`` Φᵀ V0 per pair and ``static_approach`` V0ᵀ u_s; ``mean_kg`` k̄g;
    ``mesh_damping`` c of the mesh damper; ``gear_rows`` Φ's rows (x, y, θz) per
    disk and ``gear_static`` u_s at them; ``spins`` the signed Ω of each disk's shaft;
    ``cross_rows`` Φ's rows at the bearings' (x, y) and ``cross_skew`` S, the bearings'
    skew stiffness (kxy − kyx)/2 there (``reduce``; zero for symmetric bearings).
    """

    system: object
    modes: Float[Array, "q n"]
    frequencies: Float[Array, " n"]
    damping: Float[Array, "n n"]
    mesh_modal: Float[Array, "pairs n"]
    mean_kg: Float[Array, " pairs"]
    mesh_damping: Float[Array, " pairs"]
    static: Float[Array, " q"]
    static_approach: Float[Array, " pairs"]
    gear_rows: Float[Array, "disks 3 n"]
    gear_static: Float[Array, "disks 3"]
    spins: Float[Array, " disks"]
    decay_rate: Float[Array, ""]
    geometries: tuple
    misalignment: Float[Array, "pairs 3"]
    contact_stiffness: Float[Array, " pairs"]
    cross_rows: Float[Array, "xy n"]
    cross_skew: Float[Array, "xy xy"]


def static_load(system) -> Float[Array, " q"]:
    """F0 (Eq. 21-c): the input torque T1 on θz of the input gear, in its sense of rotation,
    and the balancing output torque on the output gear (docs/theory.md §14): T1 times
    Z_driven/Z_driving of each pair on the torque path, its sign turned by each mesh (the
    gears of a pair turn in opposite senses) and once more so that it resists the output
    gear's rotation. For one pair, T2 = T1·Z2/Z1 of the same sign about +Z."""
    f = jnp.zeros(system.n_dof)
    if not system.pairs:
        return f
    train = system.train()
    gin, gout = system.disks[train.input], system.disks[train.output]
    t_in = system.shaft_spin_signs()[gin.shaft] * system.torque
    t_out = t_in
    for p, _ in train.path:
        t_out = -t_out * system.pairs[p].teeth[1] / system.pairs[p].teeth[0]
    return f.at[system.dof(gin.shaft, gin.node) + 5].add(t_in).at[
        system.dof(gout.shaft, gout.node) + 5].add(-t_out)


def _rayleigh(system, omega_flexible):
    """a, b of C = aM + bK from (ω1, ζ1), (ω2, ζ2) (Eq. 23–24), written as
    a = 2ω1ω2 (ζ1/(ω1+ω2) − Δζ ω1/(ω2²−ω1²)), b = 2 (ζ1/(ω1+ω2) + Δζ ω2/(ω2²−ω1²)),
    Δζ = ζ2 − ζ1: the same numbers as Eq. 24's quotients, but exact when ζ1 = ζ2 however close
    the two modes are (a symmetric rotor's x and y modes coincide, where Eq. 24 is 0/0; the
    spur kubo-icr1.4's first two modes, 3.1e-9 rad/s apart, gave a and b 2.8e-5 off, now
    2e-16). Different ratios at one frequency have no fit (``check_rayleigh_modes``)."""
    i, j = system.damping.modes
    w1, w2 = omega_flexible[i - 1], omega_flexible[j - 1]
    z1, z2 = system.damping.ratios[0], system.damping.ratios[1]
    gap = w2**2 - w1**2
    split = (z2 - z1) / jnp.where(gap == 0, 1.0, gap)
    return 2 * w1 * w2 * (z1 / (w1 + w2) - split * w1), 2 * (z1 / (w1 + w2) + split * w2)


RAYLEIGH_GAP = 1e-9
"""Two flexible modes closer than this, relative, cannot take two different Rayleigh ratios."""


def check_rayleigh_modes(system, flexible_hz) -> None:
    """``ModelError`` when Rayleigh damping is asked for two different ratios at two modes of
    one frequency (concrete ``flexible_hz``): a/(2ω) + bω/2 takes one value there."""
    damping = system.damping
    if damping.model != "rayleigh":
        return
    (i, j), (z1, z2) = damping.modes, np.asarray(damping.ratios, float)
    f1, f2 = float(flexible_hz[i - 1]), float(flexible_hz[j - 1])
    if z1 != z2 and abs(f2 - f1) <= RAYLEIGH_GAP * max(abs(f1), abs(f2)):
        raise ModelError(
            f"damping.modes = ({i}, {j}) are at one frequency ({f1:.6g} and {f2:.6g} Hz), where "
            f"Rayleigh damping cannot give two different ratios (damping.ratios = ({z1:g}, "
            f"{z2:g})); pick modes at distinct frequencies, or give equal ratios")


def _mesh_damper(system, pair, mean_kg):
    """c = 2 ζm √(k̄g·me), me = 1/(Rb1²/Ip1 + Rb2²/Ip2) the pair's torsional mass."""
    geometry, _, _ = pair_state(system, pair)
    rb = geometry.base_radii
    ip1 = system.disks[pair.driving].polar_inertia
    ip2 = system.disks[pair.driven].polar_inertia
    me = 1 / (rb[0] ** 2 / ip1 + rb[1] ** 2 / ip2)
    return 2 * system.damping.mesh_ratio * jnp.sqrt(mean_kg * me)


@traced.jit
def _survey(system, motions):
    # jit: op-by-op assembly and eigh cost several times one compiled call per process
    mats = assemble(system)
    # the spectrum of K̄'s symmetric part: the basis of ``reduce``
    stiffness = without_skew(mats.total_stiffness(), bearing_xy_dofs(system), bearing_skew(system)[0])
    lam = mass_normalised_modes(mats.mass, stiffness)[0]
    return lam, motions.T @ mats.mass @ motions, mats.mesh_vectors @ motions, mats.mean_mesh_stiffness


@dataclass(frozen=True)
class Spectrum:
    """A design's undamped spectrum with its mean mesh stiffness, from concrete values:
    ``eigenvalues`` λ = ω² ascending, the structure's ``rigid`` modes (``_modal.RigidModes``),
    ``mesh_rigid`` V0ᵀR per pair and ``mean_kg`` k̄g per pair [N/m]."""

    eigenvalues: np.ndarray
    rigid: RigidModes
    mesh_rigid: np.ndarray
    mean_kg: np.ndarray

    def flexible_hz(self, n_rigid: int) -> np.ndarray:
        """The natural frequencies [Hz] above the ``n_rigid`` rigid-body modes, ascending."""
        return np.sqrt(np.clip(self.eigenvalues[n_rigid:], 0, None)) / (2 * np.pi)


def undamped_spectrum(system) -> Spectrum:
    """The ``Spectrum`` of a concrete ``system`` (one compiled assembly and eigen solve)."""
    motions = shaft_rigid_motions(system)
    lam, mass_rigid, mesh_rigid, kg = (np.asarray(x) for x in _survey(system, jnp.asarray(motions)))
    return Spectrum(lam, rigid_modes(system, mass_rigid, mesh_rigid, kg), mesh_rigid, kg)


def mode_count(system, cutoff_hz: float, survey: Spectrum | None = None) -> tuple[int, int]:
    """(rigid-body modes, retained flexible modes below ``cutoff_hz``), from concrete values.

    The rigid-body count is the structure's (``_modal.rigid_modes``): scale-aware, and
    checked against the solve (``_modal.checked_rigid_count`` refuses a spectrum that
    float64 does not resolve).
    """
    survey = survey or undamped_spectrum(system)
    lam = survey.eigenvalues
    n_rigid = checked_rigid_count(lam, survey.rigid.count)
    f = survey.flexible_hz(n_rigid)
    n_keep = int(np.sum(f < cutoff_hz))
    if len(f) < max(system.damping.modes):
        raise ModelError(f"damping.modes = {system.damping.modes}: the system has only {len(f)} "
                         "flexible modes")
    check_rayleigh_modes(system, f)
    return n_rigid, n_keep


SUPPORT_TOLERANCE = 1e-12
"""A load falls on a free mode when more than this fraction of its rigid-body part does
(rounding leaves ~1e-32 for the balanced torques on the train's free rotation; a 1° helix
angle on shafts without axial stiffness puts 2e-4 of the torque on their axial motion)."""


def check_supports(system, survey: Spectrum):
    """Raise ``ModelError`` when a load of the dynamics acts on a free rigid-body mode.

    The steady state needs K̄ u = F0 to have a solution, i.e. F0 orthogonal to the rigid
    modes, and the dynamic loads (the mesh along V0, forces at the gear centres in x, y)
    must not drive one either, or the response drifts without bound. Free modes that no
    load reaches are fine: the train's rotation with kθzθz = 0 (balanced torques do not
    load it) and axial motion with kzz = 0 under a spur mesh. A helical mesh loads the
    axial direction through V0's axial entries, so its shafts need axial stiffness.
    Raises too for a pair without mesh stiffness that carries the torque.
    """
    rigid = survey.rigid
    torque = float(system.torque)
    for pair, kg in zip(system.pairs, survey.mean_kg):
        if torque != 0 and not kg > 0:
            raise ModelError(
                f"pair '{pair.name}' carries the torque T1 = {torque:g} N m but its mesh stiffness "
                f"is {float(kg):g} N/m ({_stiffness_field(pair)} = 0); valid range: > 0 N/m when "
                "a torque is applied (set system.torque_nm = 0 for uncoupled shafts)")
    if rigid.count == 0:
        return
    loads = []
    if torque != 0:
        loads.append((rigid.motions.T @ np.asarray(static_load(system)),
                      f"the torque T1 = {torque:g} N m"))
    for pair, v, kg in zip(system.pairs, survey.mesh_rigid, survey.mean_kg):
        if kg > 0:
            loads.append((v, f"the mesh force of pair '{pair.name}'"))
    for disk in system.disks:
        i = system.dof(disk.shaft, disk.node)
        loads += [(rigid.motions[i + k], "the forces at the gear centres") for k in (0, 1)]
    free: dict[str, list[str]] = {}
    culprits: list[str] = []
    for load, what in loads:
        share, motion = rigid.load_share(load)
        if share > SUPPORT_TOLERANCE:
            for name, directions in rigid.moving(system, motion).items():
                # the train's rotation is free by design (kθzθz = 0): name what restrains the rest
                directions = [d for d in directions if d != "rotation about z"] or directions
                free.setdefault(name, [])
                free[name] += [d for d in directions if d not in free[name]]
            culprits += [what] if what not in culprits else []
    if free:
        raise ModelError(_unsupported(system, free, culprits))


def _stiffness_field(pair) -> str:
    return "mesh_stiffness" if pair.stiffness_model == "constant" else "stiffness_per_length"


def _unsupported(system, free: dict, culprits: list) -> str:
    """One line: which shafts are free where, what loads them, what to add."""
    order = [RIGID_DIRECTIONS.index(d) for ds in free.values() for d in ds]
    (first, directions), *others = ((n, sorted(d, key=RIGID_DIRECTIONS.index)) for n, d in free.items())
    also = "".join(f" and shaft '{n}' in {', '.join(d)}" for n, d in others)
    helical = any(float(p.helix_angle) != 0 for p in system.pairs)
    hint = " (a helical mesh pushes its gears axially: give the bearings kzz > 0)" if (
        2 in order and helical) else ""
    what = " and ".join(culprits) + (" load" if len(culprits) > 1 else " loads")
    return (f"shaft '{first}' is not supported in {', '.join(directions)}{also}: no bearing "
            f"stiffness restrains that motion, and {what} it{hint}, so no steady state "
            "exists (the static deflection K u = F0 has no solution or the motion drifts); "
            "add [[bearing]] tables or bearing stiffness in those directions")


def modal_damping(system, n_rigid: int, n_keep: int, bearing_ritz: bool | None = None):
    """Of the retained modes: ω [rad/s], the modal damping ratio ζ = (ΦᵀCΦ)kk/(2ωk), how
    strongly the loads reach each (the largest over the load directions — V0, the disks'
    x, y, θz — of (φkᵀp)² relative to the best-reached mode's), and ``Reduced.decay_rate``.

    ``bearing_ritz`` as in ``reduce`` (None: decided here, from the concrete system).
    With cross-coupled bearings (concrete values) the modes are the damped eigenmodes of
    the reduced equations at k̄g (``_damped_modal_damping``), so that a mode which a
    bearing's skew stiffness destabilises shows as ζ < 0; traced, the diagonal's ζ.
    """
    coupled = cross_coupled(system)
    if bearing_ritz is None:
        bearing_ritz = coupled
    if coupled:
        return _damped_modal_damping(_reduce_jit(system, n_rigid, n_keep, bearing_ritz))
    return _modal_damping(system, n_rigid, n_keep, bearing_ritz)


_reduce_jit = jax.jit(lambda system, n_rigid, n_keep, bearing_ritz: reduce(
    system, n_rigid, n_keep, bearing_ritz), static_argnums=(1, 2, 3))


def _load_rows(r):
    """The load directions in the retained coordinates (V0 per pair, each disk's x, y, θz)."""
    return jnp.concatenate([r.mesh_modal, r.gear_rows.reshape(-1, r.frequencies.shape[0])])


@functools.partial(traced.jit, static_argnums=(1, 2, 3))
def _modal_damping(system, n_rigid: int, n_keep: int, bearing_ritz: bool):
    r = reduce(system, n_rigid, n_keep, bearing_ritz)
    power = _load_rows(r) ** 2
    reach = jnp.max(power / jnp.maximum(jnp.max(power, axis=1, keepdims=True), 1e-300), axis=0)
    zeta = 0.5 * jnp.diag(r.damping) / r.frequencies
    return r.frequencies, zeta, reach, r.decay_rate


def _damped_modal_damping(r):
    """``modal_damping`` from the eigenmodes of η̈ + D η̇ + (Λ + PᵀSP) η = 0 (numpy, concrete):
    ω = |Im s|, ζ = −Re s/|s|, reach from |pᵀη̂|² of the unit-norm η̂, decay the least
    σ = −Re s over the decaying roots (ζ > 1e-9, all 2n of them: an overdamped mode's slower
    root counts), in the state (Λ^½ η, η̇) of ``_modal.damped_modes``."""
    omega = np.asarray(r.frequencies, float)
    n = omega.shape[0]
    rows, skew = np.asarray(r.cross_rows, float), np.asarray(r.cross_skew, float)
    stiffness = np.diag(omega**2) + rows.T @ skew @ rows
    state = np.block([[np.zeros((n, n)), np.diag(omega)],
                      [-stiffness / omega[None, :], -np.asarray(r.damping, float)]])
    s, z = np.linalg.eig(state)
    # the slowest decay over all 2n roots: an overdamped mode's slower real root
    ratio = -s.real / np.maximum(np.abs(s), 1e-300)
    decay = np.min(np.where(ratio > 1e-9, -s.real, np.inf))
    keep = np.argsort(-s.imag, kind="stable")[:n]
    s, z = s[keep], z[:, keep]
    order = np.argsort(np.abs(s.imag), kind="stable")
    s, eta = s[order], z[:n, order] / omega[:, None]
    eta = eta / np.maximum(np.linalg.norm(eta, axis=0), 1e-300)
    power = np.abs(np.asarray(_load_rows(r)) @ eta) ** 2
    reach = np.max(power / np.maximum(np.max(power, axis=1, keepdims=True), 1e-300), axis=0)
    zeta = -s.real / np.maximum(np.abs(s), 1e-300)
    return np.abs(s.imag), zeta, reach, decay


def load_direction_count(system, bearings: bool = False) -> int:
    """The columns of ``load_directions``."""
    return len(system.pairs) + 2 * (len(system.disks) + (len(system.bearings) if bearings else 0))


def load_directions(system, mats, bearings: bool = False) -> Float[Array, "q r"]:
    """Where the time-varying forces act: V0 of each pair, x and y of each disk, and with
    ``bearings`` x and y of each bearing (where cross-coupled bearing forces act)."""
    cols = [v for v in mats.mesh_vectors]
    nodes = [(d.shaft, d.node) for d in system.disks]
    nodes += [(b.shaft, b.node) for b in system.bearings] if bearings else []
    for shaft, node in nodes:
        i = system.dof(shaft, node)
        cols += [jnp.zeros(system.n_dof).at[i].set(1.0), jnp.zeros(system.n_dof).at[i + 1].set(1.0)]
    return jnp.stack(cols, axis=1)


def cross_coupled(system) -> bool:
    """Whether a bearing of the concrete ``system`` has kxy ≠ kyx or cxy ≠ cyx (False when
    traced): the static choice of ``reduce``'s ``bearing_ritz``."""
    return is_symmetric(system) is False


def _residual_modes(system, mats, rest, rest_omega, bearings: bool = False):
    """Ritz vectors carrying the static flexibility of the dropped modes (mode acceleration).

    For the load directions P, the dropped modes' static response is
    Φr Λr⁻¹ Φrᵀ P; M-orthonormalised and K-diagonalised within the dropped
    subspace, these vectors complete the retained modes so that a quasi-static
    load along P (the mesh, the gear centres) is resolved exactly however low
    the cut-off. With ``bearings`` the bearings' x, y join P: a cross-coupled bearing's
    force acts there (a 60-DOF pair at its default cut-off: gear-centre OLOA RMS 11 % off
    the direct frequency-response solve without them, 0.1 % with them).
    """
    directions = load_directions(system, mats, bearings)
    if rest.shape[1] <= directions.shape[1]:  # a small model: the dropped modes themselves
        return rest, rest_omega
    coeff = (rest.T @ directions) / rest_omega[:, None] ** 2
    gram = coeff.T @ coeff
    # Orthonormalise the coefficients (P may be rank-deficient), then diagonalise K.
    w, v = linalg.eigh(gram)
    basis = coeff @ (v / jnp.sqrt(jnp.maximum(w, w[-1] * 1e-14)))
    lam, q = linalg.eigh(basis.T @ (rest_omega[:, None] ** 2 * basis))
    return rest @ (basis @ q), jnp.sqrt(lam)


def _skew_block(skew) -> Float[Array, "xy xy"]:
    """S with Kskew = E S Eᵀ, E the bearings' (x, y) unit columns (``bearing_xy_dofs``
    flattened): block-diagonal [[0, s], [−s, 0]] per bearing, s = (kxy − kyx)/2."""
    b = skew.shape[0]
    pattern = jnp.asarray([[0.0, 1.0], [-1.0, 0.0]])
    return jnp.einsum("bc,ij->bicj", jnp.diag(skew), pattern).reshape(2 * b, 2 * b)


def _static_coefficients(flexible, omega, load, dofs, skew_block):
    """y with K̄ (Φf y) = F0 in all flexible modes Φf, K̄ including the bearings' skew part.

    Φfᵀ K̄ Φf = Λ + Pᵀ S P with P = Φf's rows at the bearings' x, y, so by Woodbury
    y = Λ⁻¹g − Λ⁻¹ Pᵀ S (I + P Λ⁻¹ Pᵀ S)⁻¹ P Λ⁻¹g, g = Φfᵀ F0: a 2B × 2B solve. Exact
    (the rigid modes carry no x, y at a bearing with kxx, kyy > 0), and bit for bit
    Λ⁻¹g when S = 0.
    """
    coeff = (flexible.T @ load) / omega**2
    if len(dofs) == 0:
        return coeff
    p = flexible[dofs.reshape(-1)]  # (2B, nf)
    w = (p / omega**2) @ p.T
    small = jnp.eye(p.shape[0]) + w @ skew_block
    correction = skew_block @ linalg.solve(small, p @ coeff)
    return coeff - (p.T @ correction) / omega**2


def reduce(system, n_rigid: int, n_keep: int, bearing_ritz: bool | None = None) -> Reduced:
    """Project Eq. 22 on flexible modes n_rigid … n_rigid + n_keep (static counts).

    Cross-coupled bearings (docs/theory.md §3): the basis is that of K̄'s symmetric part
    (kxy, kyx enter it as (kxy + kyx)/2), plus the residual vectors; the skew part
    Kskew = (K̄ − K̄ᵀ)/2 enters the modal equations as ΦᵀKskewΦ = Pᵀ S P (``cross_rows`` P,
    ``cross_skew`` S) and the damping as assembled (cxy, cyx in the full ΦᵀCΦ). The static
    deflection solves the full K̄ u_s = F0 in all flexible modes (``_static_coefficients``).
    Exact in the retained subspace (a Galerkin projection of the non-symmetric terms), and
    bit for bit today's reduction when kxy = kyx and cxy = cyx (docs/theory.md §9.6–9.7).

    ``bearing_ritz`` (static) adds the bearings' x, y to the residual vectors' load
    directions (``_residual_modes``); None: ``cross_coupled(system)``, which is False when
    the system is traced, so a jitted caller decides it outside and passes it.
    """
    if bearing_ritz is None:
        bearing_ritz = cross_coupled(system)
    mats = assemble(system)
    dofs = bearing_xy_dofs(system)
    skew, _ = bearing_skew(system)
    lam, phi = mass_normalised_modes(mats.mass, without_skew(mats.total_stiffness(), dofs, skew))
    omega_all = jnp.sqrt(jnp.clip(lam[n_rigid:], 0.0))
    flexible = phi[:, n_rigid:]
    skew_block = _skew_block(skew)
    static = flexible @ _static_coefficients(flexible, omega_all, static_load(system), dofs,
                                             skew_block)
    ritz, ritz_omega = _residual_modes(system, mats, flexible[:, n_keep:], omega_all[n_keep:],
                                       bearing_ritz)
    phi = jnp.concatenate([flexible[:, :n_keep], ritz], axis=1)
    omega = jnp.concatenate([omega_all[:n_keep], ritz_omega])
    # C as assembled, cross-coupled cxy, cyx included unsymmetrised: a full n×n ΦᵀCΦ
    damping = phi.T @ (mats.gyroscopic + mats.bearing_damping) @ phi
    pairs = system.pairs
    mesh_damping = jnp.zeros(len(pairs))
    if system.damping.model == "rayleigh":
        a, b = _rayleigh(system, omega_all)
        damping = damping + jnp.diag(a + b * omega**2)
    else:
        mesh_damping = jnp.stack([_mesh_damper(system, p, k) for p, k in
                                  zip(pairs, mats.mean_mesh_stiffness)]) if pairs else mesh_damping
    mesh_modal = mats.mesh_vectors @ phi
    damping = damping + jnp.einsum("p,pi,pj->ij", mesh_damping, mesh_modal, mesh_modal)
    rows, gear_static = [], []
    for disk in system.disks:
        i = np.array([0, 1, 5]) + system.dof(disk.shaft, disk.node)
        rows.append(phi[i])
        gear_static.append(static[i])
    spins = system.shaft_speeds()
    modal_zeta = 0.5 * jnp.diag(damping) / omega
    states = [pair_state(system, p) for p in pairs]
    return Reduced(
        cross_rows=phi[dofs.reshape(-1)],
        cross_skew=skew_block,
        system=system,
        modes=phi,
        frequencies=omega,
        damping=damping,
        mesh_modal=mesh_modal,
        mean_kg=mats.mean_mesh_stiffness,
        mesh_damping=mesh_damping,
        static=static,
        static_approach=mats.mesh_vectors @ static,
        gear_rows=jnp.stack(rows) if rows else jnp.zeros((0, 3, n_keep)),
        gear_static=jnp.stack(gear_static) if rows else jnp.zeros((0, 3)),
        spins=jnp.stack([spins[d.shaft] for d in system.disks]) if rows else jnp.zeros(0),
        # The settling rule follows the slowest *damped* mode: an undamped one (a lateral
        # mode the mesh damper does not reach) never decays, and unexcited it stays at rest.
        decay_rate=jnp.min(jnp.where(modal_zeta > 1e-9, modal_zeta * omega, jnp.inf)),
        geometries=tuple(g for g, _, _ in states),
        contact_stiffness=jnp.stack([contact_stiffness(p, g) for p, (g, _, _) in zip(pairs, states)])
        if pairs else jnp.zeros(0),
        misalignment=jnp.stack([misalignment_coefficients(p, g, r) for p, (g, r, _) in
                                zip(pairs, states)]) if pairs else jnp.zeros((0, 3)),
    )


def mesh_state(reduced: Reduced, t, theta):
    """kg(t) and the mesh excitation force k·∫e dℓ of every pair (Eq. 21-e, 25, 27).

    ``theta`` are the disks' torsional perturbations θz, which enter the
    eccentricity deviation through Φi (Eq. 17–18).
    """
    system = reduced.system
    angles = reduced.spins * t
    kgs, excitations = [], []
    for p, pair in enumerate(system.pairs):
        xi = mesh_position(t, pair, reduced.geometries[p], reduced.spins[pair.driving])
        kg, local_error = contact_state(reduced, p, xi)
        kgs.append(kg)
        excitations.append(kg * (local_error + eccentricity_mesh_error(reduced, p, angles, theta)))
    return jnp.stack(kgs), jnp.stack(excitations)


def contact_state(reduced: Reduced, p: int, xi):
    """kg(ξ) [N/m] and the contact-length-weighted mean ē(ξ) [m] of the profile errors and
    misalignment of pair ``p`` at mesh position ξ (Eq. 21-e, 25, 27)."""
    pair = reduced.system.pairs[p]
    length, integral = contact_integrals(xi, pair, reduced.geometries[p], reduced.misalignment[p])
    if pair.stiffness_model == "constant":
        kg = reduced.mean_kg[p] + 0.0 * xi
    else:
        kg = reduced.contact_stiffness[p] * length  # k0 L(ξ), Eq. 27
    return kg, integral / length


def eccentricity_mesh_error(reduced: Reduced, p: int, angles, theta):
    """ē_e of pair ``p`` (Eq. 17–18): its gears' eccentricities seen along the mesh normal,
    at the disks' rotation angles Ω t (``angles``) and torsional perturbations θz."""
    system = reduced.system
    pair = system.pairs[p]
    gears = (pair.driving, pair.driven)
    disks = [system.disks[g] for g in gears]
    phases = jnp.stack([angles[g] + theta[g] + d.eccentricity_phase for g, d in zip(gears, disks)])
    ecc = jnp.stack([d.eccentricity for d in disks])
    return eccentricity_deviation(phases, ecc, pair, reduced.geometries[p])


def acceleration(reduced: Reduced, t, eta, deta, coupling: str):
    """η̈ of M ü + (C + G) u̇ + K(t) u = F0 + F1 + F2 in modal coordinates (Eq. 22).

    With ``coupling="full"`` the θ̈z terms of Eq. 28 sit on the left-hand side:
    (I + Σ_d w_d c_dᵀ) η̈ = r, w_d = m e (−sin Φ φx + cos Φ φy), c_d = φθz, solved
    exactly (Woodbury) at every evaluation.
    """
    system = reduced.system
    rows = reduced.gear_rows
    theta = rows[:, 2] @ eta + reduced.gear_static[:, 2]
    rate = rows[:, 2] @ deta
    # K̄ u_s = F0 cancels the static load; the mesh keeps its fluctuation on u_s.
    rhs = -reduced.frequencies**2 * eta - reduced.damping @ deta
    # the bearings' skew stiffness ΦᵀKskewΦ η = Pᵀ S P η (zero for symmetric bearings)
    rhs = rhs - reduced.cross_rows.T @ (reduced.cross_skew @ (reduced.cross_rows @ eta))
    if system.pairs:
        kg, excitation = mesh_state(reduced, t, theta)
        delta = reduced.mesh_modal @ eta + reduced.static_approach
        rhs = rhs + reduced.mesh_modal.T @ (excitation - (kg - reduced.mean_kg) * delta)
        if has_backlash(system):  # what separation and back-side contact change (§15)
            rate = reduced.mesh_modal @ deta
            rhs = rhs + reduced.mesh_modal.T @ jnp.stack([
                backlash.correction(pair, kg[p], excitation[p], delta[p], rate[p],
                                    reduced.mesh_damping[p]) for p, pair in enumerate(system.pairs)])
    if not system.disks:
        return rhs
    mass = jnp.stack([d.mass for d in system.disks])
    ecc = jnp.stack([d.eccentricity for d in system.disks])
    phase = reduced.spins * t + theta + jnp.stack([d.eccentricity_phase for d in system.disks])
    fx, fy = eccentricity_force(mass, ecc, phase, reduced.spins, rate, 0.0, coupling)
    rhs = rhs + rows[:, 0].T @ fx + rows[:, 1].T @ fy
    if coupling == "simplified":
        return rhs
    mx, my = eccentricity_mass_row(mass, ecc, phase)
    w = (mx[:, None] * rows[:, 0] + my[:, None] * rows[:, 1]).T  # (n, disks)
    c = rows[:, 2]  # (disks, n)
    small = jnp.eye(len(system.disks)) + c @ w
    return rhs - w @ _solve_small(small, c @ rhs)


def has_backlash(system) -> bool:
    """Whether a pair of ``system`` has the nonlinear contact law (docs/theory.md §15)."""
    return any(p.contact == "backlash" for p in system.pairs)


def _solve_small(a, b):
    """a⁻¹ b for the disks' d×d Woodbury system; closed form for d ≤ 2 (the usual pair),
    which is several times cheaper on a CPU than a LAPACK call per evaluation."""
    if a.shape == (1, 1):
        return b / a[0, 0]
    if a.shape == (2, 2):
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        return jnp.stack([a[1, 1] * b[0] - a[0, 1] * b[1], a[0, 0] * b[1] - a[1, 0] * b[0]]) / det
    return linalg.solve(a, b)


