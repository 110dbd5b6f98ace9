"""3D mesh model: local frame, structure vector and its average (docs/theory.md §6; Eq. 7–14, 25–26).

The local frame U-V-W sits at the driving gear's centre O1: U along the line of
action (driving → driven), V from O1 to the driving base circle's tangent point
(off line of action), W axial. A contact point Mj has local coordinates
(uj, Rb1, wj), with wj measured from the gears' mid-face plane.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from ._geometry import PairGeometry
from ._validation import namespace


def local_frame(psi, rotation: int) -> Float[Array, "3 3"]:
    """T of Eq. 7: rows are U, V, W in global X-Y-Z, so that local = T @ global."""
    xp, (psi,) = namespace(psi)
    s, c = xp.sin(psi), xp.cos(psi)
    if rotation == 1:
        return xp.array([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, -1.0]])
    return xp.array([[-s, c, 0.0], [-c, -s, 0.0], [0.0, 0.0, 1.0]])


def pair_transform(psi, rotation: int) -> Float[Array, "12 12"]:
    """Ξ = blockdiag(T, T, T, T) of Eq. 13, mapping the pair's 12 global DOF to local."""
    return jnp.kron(jnp.eye(4), local_frame(psi, rotation))


def normal_angle(pair, geometry: PairGeometry):
    """The angle of the contact normal that enters Eq. 11 (docs/theory.md §12 point 7).

    The involute helicoid's normal lies in the base plane, perpendicular to the
    contact lines, which are inclined at the base helix angle βb; gearjax uses βb
    by default. ``helix_in_normal="reference"`` uses β as Eq. 11 prints it.
    """
    if pair.helix_in_normal == "base":
        return geometry.base_helix_angle
    return pair.helix_angle


def lever_radii(pair, geometry: PairGeometry):
    """Radii of the two gears' contact lever arms: base radii (Eq. 9), or pitch radii."""
    return geometry.base_radii if pair.lever_radius == "base" else geometry.pitch_radii


def structure_vector_local(u, w, pair, geometry: PairGeometry) -> Float[Array, 12]:
    """E(Mj) of Eq. 11: normal approach δ(Mj) = E(Mj)ᵀ q at contact point (u, Rb1, w).

    Built from Eq. 8–9 as it is derived: δ = Σ_i (η_i + ω_i × O_iMj)·n_i with
    n1 = (−cos β, 0, sin β) = −n2, O1Mj = (u, Rb1, w), O2Mj = (−(ug − u), −Rb2, w).
    """
    beta = normal_angle(pair, geometry)
    rb = lever_radii(pair, geometry)
    ug = geometry.line_of_action
    n1 = jnp.stack([-jnp.cos(beta), 0.0 * beta, jnp.sin(beta)])
    arm1 = jnp.stack([u, rb[0], w])
    arm2 = jnp.stack([-(ug - u), -rb[1], w])
    return jnp.concatenate([n1, jnp.cross(arm1, n1), -n1, jnp.cross(arm2, -n1)])


def structure_vector(u, w, pair, geometry: PairGeometry, rotation: int) -> Float[Array, 12]:
    """V(Mj) = Ξᵀ E(Mj) (Eq. 14): δ(Mj) = V(Mj)ᵀ u for the pair's global DOF u."""
    xi = pair_transform(geometry.plane_of_action_angle, rotation)
    return xi.T @ structure_vector_local(u, w, pair, geometry)


def mean_contact_point(geometry: PairGeometry):
    """Centroid (ū, w̄) of the active zone, the contact points' average over a period.

    The contact lines sweep the active rectangle (active path of contact) × (face
    width) uniformly over one mesh period, so the average of Eq. 26 weights every
    point of that rectangle alike; w is measured from mid-face, so w̄ = 0.
    """
    return 0.5 * (geometry.active_start + geometry.active_end), 0.0 * geometry.active_end


def averaged_structure_vector(pair, geometry: PairGeometry, rotation: int) -> Float[Array, 12]:
    """V0 of Eq. 26, the structure vector averaged over a mesh period and the face.

    V(Mj) is affine in the contact coordinates (only the two bending-slope entries
    depend on Mj), so its average is V at the active zone's centroid (docs/theory.md §6,
    §12 point 8).
    """
    u_bar, w_bar = mean_contact_point(geometry)
    return structure_vector(u_bar, w_bar, pair, geometry, rotation)
