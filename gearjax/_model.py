"""The system description: shafts, disks and gears, bearings, gear pairs.

Every float a user may sweep or differentiate is a pytree leaf; every integer
or flag that fixes the shape of the computation (element counts, which node a
gear sits on, which model option) is a static field. Units are SI throughout:
m, kg, s, rad, N, Pa.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._errors import HarmonicProfile
from ._validation import (
    ModelError,
    check_index,
    check_nonnegative,
    check_positive,
    check_range,
    check_shape,
)

Scalar = Float[Array, ""]


def _f(x):
    return jnp.asarray(x, dtype=float)


class Shaft(eqx.Module):
    """A shaft of circular (possibly hollow) Timoshenko segments along +Z.

    Each segment ``s`` has length ``lengths[s]`` [m], outer and inner diameters
    [m], and is divided into ``elements[s]`` equal finite elements. A shaft of
    m elements has m + 1 nodes, numbered from 0 at z = 0.
    """

    lengths: Float[Array, " seg"] = eqx.field(converter=_f)
    outer_diameters: Float[Array, " seg"] = eqx.field(converter=_f)
    inner_diameters: Float[Array, " seg"] = eqx.field(converter=_f)
    youngs_modulus: Scalar = eqx.field(converter=_f)
    poisson_ratio: Scalar = eqx.field(converter=_f)
    density: Scalar = eqx.field(converter=_f)
    elements: tuple[int, ...] = eqx.field(static=True)
    name: str = eqx.field(static=True, default="shaft")

    def __check_init__(self):
        n = len(self.elements)
        where = f"shaft '{self.name}'"
        if n == 0:
            raise ModelError(f"{where}: needs at least one segment")
        for field in ("lengths", "outer_diameters", "inner_diameters"):
            check_shape(f"{where}.{field}", getattr(self, field), (n,))
        for s, count in enumerate(self.elements):
            if not isinstance(count, (int, np.integer)) or count < 1:
                raise ModelError(
                    f"{where}.elements[{s}] = {count!r}; valid range: integer >= 1"
                )
        check_positive(f"{where}.lengths", self.lengths, "m")
        check_positive(f"{where}.outer_diameters", self.outer_diameters, "m")
        check_nonnegative(f"{where}.inner_diameters", self.inner_diameters, "m")
        if np.ndim(self.outer_diameters) == 1 and not _traced(self):
            for s, (do, di) in enumerate(zip(self.outer_diameters, self.inner_diameters)):
                if di >= do:
                    raise ModelError(
                        f"{where}.inner_diameters[{s}] = {float(di):g} m must be smaller than "
                        f"the outer diameter {float(do):g} m; valid range: [0, {float(do):g})"
                    )
        check_positive(f"{where}.youngs_modulus", self.youngs_modulus, "Pa")
        check_range(f"{where}.poisson_ratio", self.poisson_ratio, 0.0, 0.5, hi_open=True)
        check_positive(f"{where}.density", self.density, "kg/m^3")

    @property
    def n_elements(self) -> int:
        return sum(self.elements)

    @property
    def n_nodes(self) -> int:
        return self.n_elements + 1

    def element_segments(self) -> tuple[int, ...]:
        """The segment index of each element, in order along the shaft."""
        return tuple(s for s, count in enumerate(self.elements) for _ in range(count))

    def node_positions(self) -> Float[Array, " nodes"]:
        """Axial position z [m] of every node."""
        seg = np.asarray(self.element_segments())
        element_lengths = self.lengths[seg] / np.asarray(self.elements)[seg]
        return jnp.concatenate([jnp.zeros(1), jnp.cumsum(element_lengths)])

    def segment_end_nodes(self) -> tuple[int, ...]:
        """Node index at the start of each segment, and the last node."""
        return tuple(int(x) for x in np.concatenate([[0], np.cumsum(self.elements)]))


def _traced(module) -> bool:
    from ._validation import _is_concrete

    return not _is_concrete(module)


class Disk(eqx.Module):
    """A rigid disk (or gear body) at a shaft node: diag(m, m, m, I, I, Ip) (Eq. 21-a).

    ``mass`` [kg], ``transverse_inertia`` I and ``polar_inertia`` Ip [kg m^2];
    ``eccentricity`` e [m], the distance from the rotation centre to the centre of
    mass, at ``eccentricity_phase`` θe [rad] from +X at t = 0 (Eq. 17).
    """

    mass: Scalar = eqx.field(converter=_f)
    transverse_inertia: Scalar = eqx.field(converter=_f)
    polar_inertia: Scalar = eqx.field(converter=_f)
    shaft: int = eqx.field(static=True)
    node: int = eqx.field(static=True)
    eccentricity: Scalar = eqx.field(converter=_f, default=0.0)
    eccentricity_phase: Scalar = eqx.field(converter=_f, default=0.0)
    name: str = eqx.field(static=True, default="disk")

    def __check_init__(self):
        where = f"disk '{self.name}'"
        check_nonnegative(f"{where}.mass", self.mass, "kg")
        check_nonnegative(f"{where}.transverse_inertia", self.transverse_inertia, "kg m^2")
        check_nonnegative(f"{where}.polar_inertia", self.polar_inertia, "kg m^2")
        check_nonnegative(f"{where}.eccentricity", self.eccentricity, "m")
        check_range(f"{where}.eccentricity_phase", self.eccentricity_phase, unit="rad")


class Bearing(eqx.Module):
    """Lumped bearing at a shaft node: diagonal stiffness (Eq. 3) and damping.

    ``stiffness`` = (kxx, kyy, kzz, kθxθx, kθyθy, kθzθz) in N/m and N m/rad;
    ``damping`` likewise in N s/m and N m s/rad (zero in the paper).
    """

    stiffness: Float[Array, 6] = eqx.field(converter=_f)
    shaft: int = eqx.field(static=True)
    node: int = eqx.field(static=True)
    damping: Float[Array, 6] = eqx.field(converter=_f, default=(0.0,) * 6)
    name: str = eqx.field(static=True, default="bearing")

    def __check_init__(self):
        where = f"bearing '{self.name}'"
        check_shape(f"{where}.stiffness", self.stiffness, (6,))
        check_shape(f"{where}.damping", self.damping, (6,))
        check_nonnegative(f"{where}.stiffness", self.stiffness, "N/m or N m/rad")
        check_nonnegative(f"{where}.damping", self.damping, "N s/m or N m s/rad")


STIFFNESS_MODELS = ("constant", "contact_length", "iso6336")
LEVER_RADII = ("base", "pitch")
HELIX_IN_NORMAL = ("base", "reference")
ADDENDUM_REFERENCE = ("normal", "transverse")


class GearPair(eqx.Module):
    """An external cylindrical gear pair: disk ``driving`` (gear 1) meshes with ``driven``.

    Geometry (SPEC §5): ``teeth`` (Z1, Z2); ``module`` the transverse module mt [m];
    ``pressure_angle`` the transverse pressure angle φ [rad]; ``helix_angle`` β [rad]
    with the sign convention of Eq. 4 (β > 0: driving gear left-hand); ``face_width``
    b [m]; ``addendum_modification`` (x1, x2); ``addendum`` the addendum coefficient
    (tip radius ra = r + (addendum + x)·m, m the normal or transverse module as
    ``addendum_reference`` says); ``mounting_angle`` α [rad], the angle of O1→O2 from
    +X.

    Stiffness: ``stiffness_model = "constant"`` uses ``mesh_stiffness`` kg [N/m];
    ``"contact_length"`` uses kg(t) = k0·L(t) with ``stiffness_per_length`` k0
    [N/m^2] (Eq. 27), whose mean k0·L̄ is the stiffness of the averaged model;
    ``"iso6336"`` the same with k0 estimated from the geometry by ISO 6336-1 method B
    (``_assembly.contact_stiffness``).

    Errors (SPEC §8): ``profile_errors`` one shape per gear (e_f1, e_f2 of Eq. 19:
    ``HarmonicProfile``, ``TipRelief`` or ``ProfileTable``); ``misalignment``
    (θxm1, θym1, θxm2, θym2) [rad] (Eq. 16).

    Model options (SPEC §12): ``lever_radius`` "base" (default, Eq. 11) or "pitch"
    (the 2D models of Case 1's references); ``helix_in_normal`` "base" (default:
    the contact normal lies in the base plane, inclined at βb) or "reference"
    (β literally as printed in Eq. 11).
    """

    teeth: Float[Array, 2] = eqx.field(converter=_f)
    module: Scalar = eqx.field(converter=_f)
    pressure_angle: Scalar = eqx.field(converter=_f)
    helix_angle: Scalar = eqx.field(converter=_f)
    face_width: Scalar = eqx.field(converter=_f)
    driving: int = eqx.field(static=True)
    driven: int = eqx.field(static=True)
    addendum_modification: Float[Array, 2] = eqx.field(converter=_f, default=(0.0, 0.0))
    addendum: Scalar = eqx.field(converter=_f, default=1.0)
    mounting_angle: Scalar = eqx.field(converter=_f, default=0.0)
    mesh_stiffness: Scalar = eqx.field(converter=_f, default=0.0)
    stiffness_per_length: Scalar = eqx.field(converter=_f, default=0.0)
    profile_errors: tuple = (HarmonicProfile(), HarmonicProfile())
    misalignment: Float[Array, 4] = eqx.field(converter=_f, default=(0.0,) * 4)
    stiffness_model: str = eqx.field(static=True, default="constant")
    lever_radius: str = eqx.field(static=True, default="base")
    helix_in_normal: str = eqx.field(static=True, default="base")
    addendum_reference: str = eqx.field(static=True, default="normal")
    name: str = eqx.field(static=True, default="pair")

    def __check_init__(self):
        where = f"pair '{self.name}'"
        for field, options in (
            ("stiffness_model", STIFFNESS_MODELS),
            ("lever_radius", LEVER_RADII),
            ("helix_in_normal", HELIX_IN_NORMAL),
            ("addendum_reference", ADDENDUM_REFERENCE),
        ):
            value = getattr(self, field)
            if value not in options:
                raise ModelError(f"{where}.{field} = {value!r}; valid values: {', '.join(options)}")
        check_shape(f"{where}.teeth", self.teeth, (2,))
        check_shape(f"{where}.misalignment", self.misalignment, (4,))
        check_range(f"{where}.misalignment", self.misalignment, -0.1, 0.1, unit="rad")
        if len(self.profile_errors) != 2:
            raise ModelError(f"{where}.profile_errors needs one shape per gear (2), "
                             f"got {len(self.profile_errors)}")
        check_shape(f"{where}.addendum_modification", self.addendum_modification, (2,))
        check_range(f"{where}.teeth", self.teeth, 5.0, unit="teeth")
        check_positive(f"{where}.module", self.module, "m")
        check_range(f"{where}.pressure_angle", self.pressure_angle, 0.0, np.pi / 2,
                    lo_open=True, hi_open=True, unit="rad")
        check_range(f"{where}.helix_angle", self.helix_angle, -np.pi / 3, np.pi / 3,
                    lo_open=True, hi_open=True, unit="rad")
        check_positive(f"{where}.face_width", self.face_width, "m")
        check_range(f"{where}.addendum_modification", self.addendum_modification, -1.0, 1.0)
        check_positive(f"{where}.addendum", self.addendum)
        check_range(f"{where}.mounting_angle", self.mounting_angle, 0.0, 2 * np.pi,
                    hi_open=True, unit="rad")
        check_nonnegative(f"{where}.mesh_stiffness", self.mesh_stiffness, "N/m")
        check_nonnegative(f"{where}.stiffness_per_length", self.stiffness_per_length, "N/m^2")
        if not _traced(self):
            from ._geometry import pair_geometry

            g = pair_geometry(self, rotation=1)
            for i in range(2):
                if not float(g.tip_radii[i]) > float(g.base_radii[i]):
                    raise ModelError(
                        f"{where}: tip radius {float(g.tip_radii[i]):g} m of gear {i + 1} is "
                        f"not above its base radius {float(g.base_radii[i]):g} m; check "
                        "addendum_modification and addendum"
                    )
            eps = float(g.contact_ratio_transverse)
            if not eps >= 1.0:
                raise ModelError(
                    f"{where}: transverse contact ratio = {eps:.4f} is below 1 (no continuous "
                    "contact); valid range: >= 1. Check addendum_modification, addendum and "
                    "pressure_angle"
                )


DAMPING_MODELS = ("rayleigh", "mesh")


class Damping(eqx.Module):
    """Viscous damping (SPEC §9, Eq. 23–24).

    ``model = "rayleigh"`` (default): C = a·M + b·K fitted to damping ratios
    ``ratios`` (ζ1, ζ2) at the flexible modes numbered ``modes`` (1-based) of the
    system with its mean mesh stiffness. ``model = "mesh"``: a viscous mesh
    damper c = 2·ζm·ω_m·m_e along V0, with ζm = ``mesh_ratio`` at the mesh-dominated
    mode ω_m and m_e its modal mass seen by the mesh; bearing damping applies in
    both models.
    """

    ratios: Float[Array, 2] = eqx.field(converter=_f, default=(0.02, 0.02))
    mesh_ratio: Scalar = eqx.field(converter=_f, default=0.05)
    modes: tuple[int, int] = eqx.field(static=True, default=(1, 2))
    model: str = eqx.field(static=True, default="rayleigh")

    def __check_init__(self):
        if self.model not in DAMPING_MODELS:
            raise ModelError(f"damping.model = {self.model!r}; valid values: "
                             f"{', '.join(DAMPING_MODELS)}")
        check_shape("damping.ratios", self.ratios, (2,))
        check_range("damping.ratios", self.ratios, 0.0, 1.0)
        check_range("damping.mesh_ratio", self.mesh_ratio, 0.0, 1.0)
        m = self.modes
        if (len(m) != 2 or not all(isinstance(i, int) for i in m) or not 1 <= m[0] < m[1]):
            raise ModelError(f"damping.modes = {m!r}; valid: two increasing mode numbers >= 1")


class System(eqx.Module):
    """A geared rotor system (SPEC §1, Eq. 22).

    ``speed`` is the input shaft's speed |Ω| [rad/s]; ``rotation`` (+1 or -1) says
    whether it spins about +Z or -Z. The other shafts' speeds follow from the
    gear ratios (Ω2 = -Ω1·Z1/Z2). ``torque`` [N m] is the input torque T1 on the
    driving gear of the first pair, in the sense of its rotation; ``damping`` the
    viscous damping of the dynamics.
    """

    shafts: tuple[Shaft, ...]
    disks: tuple[Disk, ...]
    bearings: tuple[Bearing, ...]
    pairs: tuple[GearPair, ...]
    speed: Scalar = eqx.field(converter=_f, default=0.0)
    torque: Scalar = eqx.field(converter=_f, default=0.0)
    damping: Damping = Damping()
    rotation: int = eqx.field(static=True, default=1)
    input_shaft: int = eqx.field(static=True, default=0)

    def __check_init__(self):
        if not self.shafts:
            raise ModelError("system: needs at least one shaft")
        if self.rotation not in (1, -1):
            raise ModelError(f"system.rotation = {self.rotation!r}; valid values: +1 (about +Z), -1")
        check_index("system.input_shaft", self.input_shaft, len(self.shafts), "shaft")
        check_nonnegative("system.speed", self.speed, "rad/s")
        check_range("system.torque", self.torque, unit="N m")
        for kind, items in (("disk", self.disks), ("bearing", self.bearings)):
            for item in items:
                where = f"{kind} '{item.name}'"
                check_index(f"{where}.shaft", item.shaft, len(self.shafts), "shaft")
                n = self.shafts[item.shaft].n_nodes
                check_index(f"{where}.node", item.node, n,
                            f"node (shaft '{self.shafts[item.shaft].name}' has {n} nodes)")
        for pair in self.pairs:
            where = f"pair '{pair.name}'"
            check_index(f"{where}.driving", pair.driving, len(self.disks), "disk")
            check_index(f"{where}.driven", pair.driven, len(self.disks), "disk")
            a, b = self.disks[pair.driving].shaft, self.disks[pair.driven].shaft
            if a == b:
                raise ModelError(f"{where}: both gears sit on shaft {a}; they must be on two shafts")
        self.shaft_spin_signs()  # raises on an inconsistent gear train

    @property
    def n_dof(self) -> int:
        return 6 * sum(s.n_nodes for s in self.shafts)

    def node_offsets(self) -> tuple[int, ...]:
        """Global index of each shaft's node 0."""
        return tuple(int(x) for x in np.cumsum([0] + [s.n_nodes for s in self.shafts])[:-1])

    def dof(self, shaft: int, node: int) -> int:
        """Global index of the x DOF of a node; its six DOF follow (x, y, z, θx, θy, θz)."""
        return 6 * (self.node_offsets()[shaft] + node)

    def _train(self):
        """Static walk of the gear train from the input shaft: (ratio, sign) per shaft."""
        ratio: dict[int, list] = {self.input_shaft: [None, self.rotation]}
        pending = list(self.pairs)
        progressed = True
        while pending and progressed:
            progressed = False
            for pair in list(pending):
                a, b = self.disks[pair.driving].shaft, self.disks[pair.driven].shaft
                if a in ratio and b not in ratio:
                    ratio[b] = [(pair, a, b), -ratio[a][1]]
                elif b in ratio and a not in ratio:
                    ratio[a] = [(pair, b, a), -ratio[b][1]]
                elif a in ratio and b in ratio and ratio[a][1] == ratio[b][1]:
                    raise ModelError(f"pair '{pair.name}': gear train is inconsistent (loop)")
                else:
                    continue
                pending.remove(pair)
                progressed = True
        return ratio

    def shaft_spin_signs(self) -> tuple[int, ...]:
        """Sense (+1 about +Z, -1 about -Z) of each shaft; 0 for a shaft not in the train."""
        train = self._train()
        return tuple(train[j][1] if j in train else 0 for j in range(len(self.shafts)))

    def shaft_speeds(self, speed=None) -> Float[Array, " shafts"]:
        """Signed spin Ω_j [rad/s] of each shaft about +Z (gear ratios, SPEC §9)."""
        speed = self.speed if speed is None else speed
        train = self._train()
        values = {}

        def value(j):
            if j not in values:
                link, sign = train[j]
                if link is None:
                    values[j] = speed * sign
                else:
                    pair, src, dst = link
                    z1, z2 = pair.teeth[0], pair.teeth[1]
                    forward = self.disks[pair.driving].shaft == src
                    factor = z1 / z2 if forward else z2 / z1
                    values[j] = -value(src) * factor
            return values[j]

        return jnp.stack([value(j) if j in train else jnp.zeros(()) for j in range(len(self.shafts))])
