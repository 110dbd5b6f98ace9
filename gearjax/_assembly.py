"""Global assembly of M, K, G (docs/theory.md §1–4, 9; Eq. 2, 3, 21-a, 22, 25).

The system's DOF are every shaft node's (x, y, z, θx, θy, θz), shaft after
shaft (Eq. 1). The mesh of pair p enters as kg·V0 V0ᵀ on its two gear nodes
(Eq. 25); ``Matrices`` keeps the mesh apart so that the time-varying kg(t) of
the dynamics multiplies the same vectors.
"""

from __future__ import annotations

import functools
import math
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _traced as traced
from ._contact import iso6336_mesh_stiffness, k0_from_iso6336
from ._geometry import pair_geometry
from ._mesh import averaged_structure_vector
from ._shaft import shaft_matrices


class Matrices(eqx.Module):
    """The assembled system at one speed.

    - ``mass`` M and ``stiffness`` K of shafts, disks and bearings (no mesh); a bearing's
      cross-coupled kxy, kyx sit at its node's (x, y), (y, x) as given, so K is not
      symmetric when kxy ≠ kyx (docs/theory.md §3);
    - ``gyroscopic`` Σ_j Ω_j G_j at the system's speed (skew-symmetric);
    - ``bearing_damping``: the bearings' damping, diagonal plus cxy, cyx likewise;
    - ``mesh_vectors``: V0 of each pair placed on the global DOF, (pairs, q);
    - ``mean_mesh_stiffness``: the averaged-model kg of each pair [N/m].
    """

    mass: Float[Array, "q q"]
    stiffness: Float[Array, "q q"]
    gyroscopic: Float[Array, "q q"]
    bearing_damping: Float[Array, "q q"]
    mesh_vectors: Float[Array, "pairs q"]
    mean_mesh_stiffness: Float[Array, " pairs"]

    def mesh_stiffness_matrix(self, kg=None) -> Float[Array, "q q"]:
        """Σ_p kg_p V0_p V0_pᵀ (Eq. 25), at the mean stiffness unless ``kg`` is given."""
        kg = self.mean_mesh_stiffness if kg is None else kg
        return jnp.einsum("p,pi,pj->ij", kg, self.mesh_vectors, self.mesh_vectors)

    def total_stiffness(self, kg=None) -> Float[Array, "q q"]:
        return self.stiffness + self.mesh_stiffness_matrix(kg)


def contact_stiffness(pair, geometry):
    """k0 [N/m²], the mesh stiffness per unit contact length (Eq. 27).

    ``"iso6336"``: cγα of ISO 6336-1:2006 method B (``_contact``; CM = 0.8, CR = 1,
    CB for hfP = 1.25 mn, no low-load correction) spread over the mean contact
    length, k0 = cγα·cos βb/εα, so that the mean of k0 L(t) is ISO's cγα·b.
    """
    if pair.stiffness_model != "iso6336":
        return pair.stiffness_per_length
    eps = geometry.contact_ratio_transverse
    alpha_n = jnp.arctan(jnp.tan(pair.pressure_angle) * jnp.cos(pair.helix_angle))
    c_gamma = iso6336_mesh_stiffness(
        eps_alpha=eps, z1=pair.teeth[0], z2=pair.teeth[1], helix_angle=pair.helix_angle,
        normal_pressure_angle=alpha_n, x1=pair.addendum_modification[0],
        x2=pair.addendum_modification[1])
    return k0_from_iso6336(c_gamma, eps_alpha=eps, base_helix_angle=geometry.base_helix_angle)


def mean_mesh_stiffness(pair, geometry):
    """Averaged-model mesh stiffness [N/m]: kg, or k0·L̄ with L̄ = b εα / cos βb (Eq. 27)."""
    if pair.stiffness_model == "constant":
        return pair.mesh_stiffness
    mean_length = pair.face_width * geometry.contact_ratio_transverse / jnp.cos(
        geometry.base_helix_angle
    )
    return contact_stiffness(pair, geometry) * mean_length


def pair_dofs(system, pair) -> np.ndarray:
    """Global indices of the pair's 12 DOF (gear 1's six, then gear 2's)."""
    d1, d2 = system.disks[pair.driving], system.disks[pair.driven]
    a, b = system.dof(d1.shaft, d1.node), system.dof(d2.shaft, d2.node)
    return np.concatenate([np.arange(a, a + 6), np.arange(b, b + 6)])


def pair_rotation(system, pair) -> int:
    """Sense of the driving gear's spin (+1 about +Z), which selects Eq. 6–7's branch."""
    sign = system.shaft_spin_signs()[system.disks[pair.driving].shaft]
    return sign if sign != 0 else 1


def pair_state(system, pair):
    """Geometry, rotation sense and global DOF of a pair: what the mesh stages need."""
    rotation = pair_rotation(system, pair)
    return pair_geometry(pair, rotation), rotation, pair_dofs(system, pair)


def geometry_summary(system) -> dict:
    """Geometry of the first pair (lengths in mm, angles in degrees) and its mean mesh stiffness; for a
    train, every pair's under ``pairs`` (by name)."""
    from ._validation import ModelError

    if not system.pairs:
        raise ModelError("the model has no gear pair")
    out = _pair_summary(system, system.pairs[0])
    if len(system.pairs) > 1:
        out["pairs"] = {p.name: _pair_summary(system, p) for p in system.pairs}
    return out


def _pair_summary(system, pair) -> dict:
    g, rotation, _ = pair_state(system, pair)

    def mm(x):  # lengths in mm, the gear engineer's unit
        values = [1e3 * float(v) for v in np.atleast_1d(np.asarray(x))]
        return values if np.ndim(x) else values[0]

    speed = abs(float(system.shaft_speeds()[system.disks[pair.driving].shaft]))
    return {
        "pair": pair.name,
        "teeth": [int(round(float(z))) for z in np.asarray(pair.teeth)],
        "contact_ratio_transverse": float(g.contact_ratio_transverse),
        "contact_ratio_overlap": float(g.contact_ratio_overlap),
        "contact_ratio_total": float(g.contact_ratio_total),
        "transverse_module_mm": mm(pair.module),
        "normal_module_mm": mm(g.normal_module),
        "face_width_mm": mm(pair.face_width),
        "helix_angle_deg": math.degrees(float(pair.helix_angle)),
        "transverse_pressure_angle_deg": math.degrees(float(pair.pressure_angle)),
        "pitch_radii_mm": mm(g.pitch_radii),
        "base_radii_mm": mm(g.base_radii),
        "tip_radii_mm": mm(g.tip_radii),
        "centre_distance_mm": mm(g.centre_distance),
        "base_pitch_mm": mm(g.base_pitch),
        "line_of_action_mm": mm(g.line_of_action),
        "active_path_mm": mm(jnp.stack([g.active_start, g.active_end])),
        "base_helix_angle_deg": math.degrees(float(g.base_helix_angle)),
        "plane_of_action_angle_deg": math.degrees(float(g.plane_of_action_angle)),
        "rotation": "+z" if rotation == 1 else "-z",
        "mean_mesh_stiffness_n_per_m": float(mean_mesh_stiffness(pair, g)),
        "mesh_frequency_hz": float(pair.teeth[0]) * speed / (2 * math.pi),
    }


def bearing_xy_dofs(system) -> np.ndarray:
    """(bearings, 2) global indices of each bearing node's x and y DOF."""
    rows = [system.dof(b.shaft, b.node) + np.arange(2) for b in system.bearings]
    return np.asarray(rows, dtype=int).reshape(-1, 2)


def bearing_skew(system):
    """Per bearing, s = (kxy − kyx)/2 and (cxy − cyx)/2: the skew-symmetric parts.

    K's skew part is Σ_b s_b (e_x e_yᵀ − e_y e_xᵀ) on each bearing's (x, y) DOF
    (``bearing_xy_dofs``); the symmetric part (kxy + kyx)/2 belongs to K's symmetric
    part, as do all other entries. Likewise for C. Zero-length arrays without bearings.
    """
    bearings = system.bearings
    if not bearings:
        return jnp.zeros(0), jnp.zeros(0)
    k = jnp.stack([0.5 * (b.cross_stiffness[0] - b.cross_stiffness[1]) for b in bearings])
    c = jnp.stack([0.5 * (b.cross_damping[0] - b.cross_damping[1]) for b in bearings])
    return k, c


def without_skew(matrix, dofs, skew):
    """``matrix`` less the bearings' skew part ``skew`` (per bearing) at ``dofs`` (B, 2).

    Exactly ``matrix`` (bit for bit) where the skew parts are zero.
    """
    if len(dofs) == 0:
        return matrix
    return matrix.at[dofs[:, 0], dofs[:, 1]].add(-skew).at[dofs[:, 1], dofs[:, 0]].add(skew)


def is_symmetric(system) -> bool | None:
    """Whether every bearing has kxy = kyx and cxy = cyx (K and C then symmetric).

    None when the values are traced (under ``jit``, ``vmap`` or ``grad``) and cannot be
    read; a static answer otherwise.
    """
    try:
        pairs = [(np.asarray(b.cross_stiffness), np.asarray(b.cross_damping))
                 for b in system.bearings]
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None
    return all(k[0] == k[1] and c[0] == c[1] for k, c in pairs)


OVERHEAD_BYTES = 0.5e9
"""What JAX, XLA and the compiled code take beside the matrices (measured: 0.2–0.5 GB)."""

MEMORY_CAP_BYTES = 16e9
"""No analysis plans beyond 16 GB however much memory is free: the dense eigen solve it
would feed costs O(q³) (a 3 700-DOF model already takes a minute on two cores), so a
model that large is an element count to reduce, not a machine to wait for."""

ASSEMBLY_COPIES = 10
"""Dense q×q float64 arrays alive at the peak of ``assemble`` (measured 8.1 by the peak
resident memory at 1 332 and 2 532 DOF: M, K, G, C and the copies of their indexed
updates); the other analyses state theirs where they check (``check_memory``)."""


def available_memory() -> float | None:
    """Bytes the system can still give this process (MemAvailable), or None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def dense_memory(n_dof: int, copies: float) -> float:
    """Bytes of ``copies`` dense n_dof × n_dof float64 arrays plus the fixed overhead."""
    return copies * 8.0 * n_dof**2 + OVERHEAD_BYTES


def check_memory(system, copies: float, what: str = "the analysis"):
    """Raise ``ModelError`` before allocating when ``copies`` dense q×q arrays cannot fit.

    The limit is 80 % of the available memory (the rest for Python and the system) and
    at most ``MEMORY_CAP_BYTES``. It depends on the DOF count only, which is static, so
    the check runs under ``jit`` and ``vmap`` too.
    """
    q = system.n_dof
    need = dense_memory(q, copies)
    available = available_memory()
    limit, reason = MEMORY_CAP_BYTES, f"the {MEMORY_CAP_BYTES / 1e9:.0f} GB cap of gearjax"
    if available is not None and 0.8 * available < limit:
        limit, reason = 0.8 * available, f"80 % of the {available / 1e9:.1f} GB available"
    if need <= limit:
        return
    from ._validation import ModelError

    elements = ", ".join(f"'{s.name}' {list(s.elements)}" for s in system.shafts)
    raise ModelError(
        f"{what} does not fit in memory: the model has {q} DOF, and its dense {q}x{q} matrices "
        f"need about {need / 1e9:.1f} GB ({copies:g} copies of {8e-9 * q * q:.2f} GB), more "
        f"than {limit / 1e9:.1f} GB ({reason}); reduce the elements per segment (now {elements}): "
        "a few per segment resolve the modes below the mesh frequency, the built-in cases use 4-8"
    )


def assemble(system, shear: bool = True) -> Matrices:
    """Assemble M, K (without mesh), G at the system speed, and the mesh vectors.

    **Arguments**
    - ``system``: a ``System``.
    - ``shear``: False gives Euler–Bernoulli shaft elements (Φ = 0).

    Raises ``ModelError`` before allocating anything when the dense matrices cannot fit
    in memory (``check_memory``).
    """
    return Matrices(*_assembled(system, shear))


# One compiled program, not hundreds of eager ops, and kept with its trace (``_traced``): a
# second run of any command loads it instead of tracing the assembly again (~1 s on a CPU).
@functools.partial(traced.jit, static_argnums=(1,))
def _assembled(system, shear: bool) -> tuple:
    check_memory(system, ASSEMBLY_COPIES, "assembling the matrices")
    q = system.n_dof
    M = jnp.zeros((q, q))
    K = jnp.zeros((q, q))
    G = jnp.zeros((q, q))
    C = jnp.zeros((q, q))
    spins = system.shaft_speeds()
    for j, shaft in enumerate(system.shafts):
        Ms, Ks, Gs = shaft_matrices(shaft, shear)
        start = system.dof(j, 0)
        block = slice(start, start + Ms.shape[0])
        M = M.at[block, block].add(Ms)
        K = K.at[block, block].add(Ks)
        G = G.at[block, block].add(spins[j] * Gs)
    for disk in system.disks:
        i = system.dof(disk.shaft, disk.node)
        diag = jnp.stack([disk.mass] * 3 + [disk.transverse_inertia] * 2 + [disk.polar_inertia])
        M = M.at[i + np.arange(6), i + np.arange(6)].add(diag)
        gyro = spins[disk.shaft] * disk.polar_inertia
        G = G.at[i + 3, i + 4].add(gyro).at[i + 4, i + 3].add(-gyro)
    for bearing in system.bearings:
        i = system.dof(bearing.shaft, bearing.node) + np.arange(6)
        K = K.at[i, i].add(bearing.stiffness)
        C = C.at[i, i].add(bearing.damping)
        # Cross-coupled terms (kxy, kyx), (cxy, cyx) at (x, y), kept as given (docs/theory.md §3).
        K = K.at[i[:2], i[1::-1]].add(bearing.cross_stiffness)
        C = C.at[i[:2], i[1::-1]].add(bearing.cross_damping)
    vectors, stiffnesses = [], []
    for pair in system.pairs:
        geometry, rotation, dofs = pair_state(system, pair)
        vectors.append(jnp.zeros(q).at[dofs].set(averaged_structure_vector(pair, geometry, rotation)))
        stiffnesses.append(mean_mesh_stiffness(pair, geometry))
    return (M, K, G, C, jnp.stack(vectors) if vectors else jnp.zeros((0, q)),
            jnp.stack(stiffnesses) if stiffnesses else jnp.zeros((0,)))
