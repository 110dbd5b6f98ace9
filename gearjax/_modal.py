"""Modal analysis and Campbell diagrams (SPEC §10).

The undamped gyroscopic system M ü + G u̇ + K u = 0 is solved in two pure
stages:

1. the generalised symmetric problem K φ = λ M φ (Cholesky of M, ``eigh``),
   giving mass-normalised modes Φ; the modes with λ ≈ 0 are the rigid-body
   modes (free axial and torsional motion when kzz = kθzθz = 0);
2. in those modal coordinates, η̈ + g η̇ + Λ η = 0 with g = Φᵀ G Φ skew; with
   the state z = (Λ^½ η, η̇) the state matrix is real skew-symmetric, so −i·A
   is Hermitian and ``eigh`` gives the whirl frequencies exactly, ± pairs, in
   a form that jit-compiles, vmaps over speeds and differentiates.

Labels (lateral LOA/OLOA and shaft, torsional, axial, coupled
lateral-torsional, forward/backward whirl) come from each mode's kinetic
energy distribution in the first pair's U-V-W frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import solve_triangular

from ._assembly import assemble, pair_state
from ._mesh import local_frame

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
    w, v = jnp.linalg.eigh(a)
    return w, v


@symmetric_eigh.defjvp
def _symmetric_eigh_jvp(primals, tangents):
    (a,), (da,) = primals, tangents
    w, v = jnp.linalg.eigh(a)
    projected = v.T @ da @ v
    gap = w[None, :] - w[:, None]
    repeated = jnp.abs(gap) <= 1e-13 * jnp.max(jnp.abs(w))  # includes the diagonal
    inverse_gap = jnp.where(repeated, 0.0, 1.0 / jnp.where(repeated, 1.0, gap))
    return (w, v), (jnp.diagonal(projected), v @ (inverse_gap * projected))


def mass_normalised_modes(mass, stiffness):
    """λ (ascending) and Φ with Φᵀ M Φ = I, Φᵀ K Φ = diag(λ), of K φ = λ M φ."""
    chol = jnp.linalg.cholesky(mass)
    a = solve_triangular(chol, solve_triangular(chol, stiffness, lower=True).T, lower=True)
    lam, psi = symmetric_eigh(0.5 * (a + a.T))
    return lam, solve_triangular(chol.T, psi, lower=False)


def gyroscopic_modes(lam, phi, gyroscopic):
    """Whirl frequencies ω ≥ 0 [rad/s] (ascending, q of them) and complex mode shapes.

    Solves η̈ + g η̇ + Λ η = 0, g = Φᵀ G Φ, through the Hermitian matrix −i·A of
    the skew-symmetric state matrix A = [[0, Λ^½], [−Λ^½, −g]]; for an
    eigenvalue iω the modal amplitude is η̂ = z₂/(iω) and the shape u = Φ η̂.
    """
    q = lam.shape[0]
    # The double where keeps grad finite: sqrt'(0) = inf at the rigid-body modes
    # (λ ≈ 0, clipped) would turn their zero cotangents into NaN.
    positive = lam > 0
    root = jnp.where(positive, jnp.sqrt(jnp.where(positive, lam, 1.0)), 0.0)
    g = phi.T @ gyroscopic @ phi
    state = jnp.block([[jnp.zeros((q, q)), jnp.diag(root)], [-jnp.diag(root), -g]])
    mu, z = jnp.linalg.eigh(-1j * state)
    omega, z = mu[q:], z[:, q:]  # the non-negative half of the ± pairs
    eta = z[q:] / (1j * jnp.where(omega > 0, omega, 1.0))
    return omega, phi @ eta


def natural_frequencies(system):
    """All q natural frequencies [Hz] at the system's speed, ascending, rigid ones ≈ 0.

    Pure and jit/vmap/grad-able; ``modal`` adds rigid-body separation and labels.
    """
    mats = assemble(system)
    lam, phi = mass_normalised_modes(mats.mass, mats.total_stiffness())
    omega, _ = gyroscopic_modes(lam, phi, mats.gyroscopic)
    return omega / (2 * jnp.pi)


def rigid_body_count(lam) -> int:
    lam = np.asarray(lam)
    return int(np.sum(lam < RIGID_TOLERANCE * np.max(np.abs(lam))))


@dataclass(frozen=True)
class ModalResult:
    """Flexible modes at one speed, ascending, with rigid-body modes apart.

    ``mode_shapes`` (q, n) are complex global DOF amplitudes (real at zero
    speed), scaled to a largest component of 1; ``whirl`` is "forward",
    "backward" or "" (planar or not spinning).
    """

    rpm: float
    frequencies_hz: np.ndarray
    labels: tuple[str, ...]
    whirl: tuple[str, ...]
    mode_shapes: np.ndarray
    rigid_body_modes: int
    rigid_body_shapes: np.ndarray
    energy: tuple[dict, ...]

    def table(self) -> str:
        lines = [f"Natural frequencies at {self.rpm:g} rpm "
                 f"({self.rigid_body_modes} rigid-body modes not listed)",
                 f"{'mode':>4}  {'frequency [Hz]':>14}  {'whirl':<8}  label"]
        for i, (f, lab, w) in enumerate(zip(self.frequencies_hz, self.labels, self.whirl)):
            lines.append(f"{i + 1:>4}  {f:>14.2f}  {w:<8}  {lab}")
        return "\n".join(lines)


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


def modal(system, rpm: float | None = None, n_modes: int | None = None) -> ModalResult:
    """Natural frequencies, shapes and labels of the flexible modes.

    **Arguments**
    - ``system``: a ``System``; ``rpm`` overrides its input-shaft speed.
    - ``n_modes``: how many flexible modes to return (all by default).
    """
    if rpm is not None:
        system = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(rpm * np.pi / 30))
    mats = assemble(system)
    lam, phi = mass_normalised_modes(mats.mass, mats.total_stiffness())
    lam, phi = np.asarray(lam), np.asarray(phi)
    n_rigid = rigid_body_count(lam)
    spins = np.asarray(system.shaft_speeds())
    frame, direction_names = _frames(system)
    if np.all(spins == 0):
        omega = np.sqrt(np.clip(lam, 0, None))
        shapes = _align_degenerate(system, frame, mats.mass, lam, phi).astype(complex)
    else:
        omega, shapes = (np.asarray(x) for x in gyroscopic_modes(lam, phi, mats.gyroscopic))
    order = np.argsort(omega)
    omega, shapes = omega[order], shapes[:, order]
    flexible = slice(n_rigid, None if n_modes is None else n_rigid + n_modes)
    shapes_f = shapes[:, flexible]
    shapes_f = shapes_f / shapes_f[np.argmax(np.abs(shapes_f), axis=0), np.arange(shapes_f.shape[1])]
    shares = _energy_shares(system, frame, mats.mass, shapes_f)
    labels, whirls = [], []
    for m in range(shapes_f.shape[1]):
        lab, w = _label(system, frame, shares[m], shapes_f[:, m], spins, direction_names)
        labels.append(lab)
        whirls.append(w)
    return ModalResult(
        rpm=float(system.speed) * 30 / np.pi,
        frequencies_hz=omega[flexible] / (2 * np.pi),
        labels=tuple(labels),
        whirl=tuple(whirls),
        mode_shapes=shapes_f,
        rigid_body_modes=n_rigid,
        rigid_body_shapes=np.real(phi[:, :n_rigid]),
        energy=tuple(shares),
    )


@dataclass(frozen=True)
class CampbellResult:
    """Flexible natural frequencies [Hz] (speeds × modes) over input-shaft speeds [rpm]."""

    rpm: np.ndarray
    frequencies_hz: np.ndarray
    rigid_body_modes: int
    mesh_frequency_per_rpm: float | None


def _campbell_frequencies(lam, phi, unit_gyroscopic, speeds):
    return jax.vmap(lambda w: gyroscopic_modes(lam, phi, w * unit_gyroscopic)[0])(speeds) / (
        2 * jnp.pi
    )


_campbell_jit = jax.jit(_campbell_frequencies)


def campbell(system, rpm, n_modes: int | None = None) -> CampbellResult:
    """Natural frequencies over a range of input speeds ``rpm``, vmapped over speeds.

    M and K do not depend on speed and G is linear in it, so the modes of K, M
    are computed once and only the gyroscopic stage is vmapped.
    """
    rpm = np.asarray(rpm, dtype=float)
    unit = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(1.0))
    mats = assemble(unit)
    lam, phi = mass_normalised_modes(mats.mass, mats.total_stiffness())
    n_rigid = rigid_body_count(lam)
    freqs = np.asarray(_campbell_jit(lam, phi, mats.gyroscopic, jnp.asarray(rpm * np.pi / 30)))
    stop = None if n_modes is None else n_rigid + n_modes
    mesh = None
    if system.pairs:
        mesh = float(system.pairs[0].teeth[0]) / 60.0 * _speed_ratio(system, system.pairs[0])
    return CampbellResult(rpm=rpm, frequencies_hz=freqs[:, n_rigid:stop], rigid_body_modes=n_rigid,
                          mesh_frequency_per_rpm=mesh)


def _speed_ratio(system, pair):
    """|Ω of the pair's driving shaft| per unit input speed."""
    unit = eqx.tree_at(lambda s: s.speed, system, jnp.asarray(1.0))
    return float(abs(unit.shaft_speeds()[system.disks[pair.driving].shaft]))
