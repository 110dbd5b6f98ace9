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

from ._profiles import HarmonicProfile
from ._schema import (
    ADDENDUM_REFERENCE,
    BEARING,
    CONTACT_MODELS,
    DAMPING,
    DAMPING_MODELS,
    GEAR,
    HELIX_IN_NORMAL,
    LEVER_RADII,
    PAIR,
    SEGMENT,
    SHAFT,
    SHEAR_FORMS,
    STIFFNESS_MODELS,
    SYSTEM,
    check_key,
)
from ._units import m_to_mm, m_to_um
from ._validation import (
    ModelError,
    _is_concrete,
    check_index,
    check_shape,
    deg,
    floats,
    namespace,
)

Scalar = Float[Array, ""]

# Physically meaningful ranges of the model's scales [SI], declared with their model-file
# keys in gearjax/_schema.py; each constructor's docstring gives the reason. A model far
# outside them (E = 1e30 GPa, a 1e30 mm segment) is not a stiffer or longer rotor but a
# numerically meaningless one: its stiffness matrix spans more than float64 resolves, so
# its "rigid-body modes" and frequencies are rounding noise.
SEGMENT_LENGTH = SEGMENT.si_plausible("length_mm")                      # m
DIAMETER = SEGMENT.si_plausible("outer_diameter_mm")                    # m
YOUNGS_MODULUS = SHAFT.si_plausible("youngs_modulus_gpa")               # Pa
DENSITY = SHAFT.si_plausible("density_kg_per_m3")                       # kg/m^3
MASS = GEAR.si_plausible("mass_kg")                                     # kg
INERTIA = GEAR.si_plausible("transverse_inertia_kg_m2")                 # kg m^2
ECCENTRICITY = GEAR.si_plausible("eccentricity_um")                     # m
BEARING_STIFFNESS = BEARING.si_plausible("translational_stiffness_n_per_m")  # N/m, N m/rad
BEARING_DAMPING = BEARING.si_plausible("translational_damping_n_s_per_m")    # N s/m, N m s/rad
CROSS_STIFFNESS = BEARING.si_plausible("cross_stiffness_n_per_m")      # N/m, either sign
CROSS_DAMPING = BEARING.si_plausible("cross_damping_n_s_per_m")        # N s/m, either sign
MODULE = PAIR.si_plausible("module_mm")                                 # m
FACE_WIDTH = PAIR.si_plausible("face_width_mm")                         # m
PRESSURE_ANGLE_DEG = (10.0, 45.0)         # transverse, degrees (a physics check, not a key's range)
MESH_STIFFNESS = PAIR.si_plausible("mesh_stiffness_n_per_m")           # N/m
STIFFNESS_PER_LENGTH = PAIR.si_plausible("stiffness_per_length_n_per_m2")  # N/m^2
MAX_CONTACT_RATIO = 4.0                   # transverse


def _check_choices(name: str, values: tuple, choices: tuple, count: int):
    """A static per-segment option: one valid choice per segment."""
    if not isinstance(values, tuple) or len(values) != count:
        raise ModelError(f"{name} = {values!r}: needs one value per segment ({count})")
    for s, value in enumerate(values):
        if value not in choices:
            raise ModelError(f"{name}[{s}] = {value!r}; valid values: {', '.join(choices)}")


class Shaft(eqx.Module):
    """A shaft of circular (possibly hollow) Timoshenko segments along +Z.

    Each segment ``s`` has length ``lengths[s]`` [m], outer and inner diameters
    [m], and is divided into ``elements[s]`` equal finite elements. A shaft of
    m elements has m + 1 nodes, numbered from 0 at z = 0.

    Valid ranges (beyond them the element stiffnesses EI/l³, EA/l span more than
    float64 resolves next to bearings and mesh, and the lowest modes drown in rounding):

    - ``lengths`` 1e-5 to 100 m (0.01 mm to 100 m per segment);
    - ``outer_diameters`` 1e-4 to 10 m (0.1 mm to 10 m);
    - ``youngs_modulus`` 1e8 to 1e14 Pa (0.1 to 100 000 GPa): real shaft materials
      span about 1 GPa (polymers) to 1050 GPa (diamond); the margin above lets a
      shaft stand in for a rigid one;
    - ``density`` 100 to 30 000 kg/m³: foams to beyond osmium (22 590 kg/m³).
    """

    lengths: Float[Array, " seg"] = eqx.field(converter=floats)
    outer_diameters: Float[Array, " seg"] = eqx.field(converter=floats)
    inner_diameters: Float[Array, " seg"] = eqx.field(converter=floats)
    youngs_modulus: Scalar = eqx.field(converter=floats)
    poisson_ratio: Scalar = eqx.field(converter=floats)
    density: Scalar = eqx.field(converter=floats)
    elements: tuple[int, ...] = eqx.field(static=True)
    name: str = eqx.field(static=True, default="shaft")
    # Shear coefficient of each segment: "hollow" (Cowper's hollow-circle formula) or "solid"
    # (6(1+ν)/(7+6ν) whatever the bore). Left out, every segment is "hollow".
    shear: tuple[str, ...] = eqx.field(static=True, default=None)

    def __post_init__(self):
        # One option per segment, always a tuple, so that equal models have equal treedefs.
        if self.shear is None:
            self.shear = ("hollow",) * len(self.elements)
        elif isinstance(self.shear, list):
            self.shear = tuple(self.shear)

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
        for key in ("length_mm", "outer_diameter_mm", "inner_diameter_mm"):
            check_key(where, self, SEGMENT, key)
        if np.ndim(self.outer_diameters) == 1 and not _traced(self):
            for s, (do, di) in enumerate(zip(np.asarray(self.outer_diameters),
                                             np.asarray(self.inner_diameters))):
                if di >= do:
                    raise ModelError(
                        f"{where}.inner_diameters[{s}] = {float(di):g} m must be smaller than "
                        f"the outer diameter {float(do):g} m; valid range: [0, {float(do):g})"
                    )
        for key in ("youngs_modulus_gpa", "poisson_ratio", "density_kg_per_m3"):
            check_key(where, self, SHAFT, key)
        _check_choices(f"{where}.shear", self.shear, SHEAR_FORMS, n)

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
        xp, (lengths,) = namespace(self.lengths)
        seg = np.asarray(self.element_segments())
        element_lengths = lengths[seg] / np.asarray(self.elements)[seg]
        return xp.concatenate([xp.zeros(1), xp.cumsum(element_lengths)])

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

    Valid ranges: ``mass`` ≤ 1e6 kg and inertias ≤ 1e8 kg m² (a 1000 t body of 10 m
    radius; beyond, the mass matrix spans more than float64 resolves next to a shaft
    element's); ``eccentricity`` ≤ 0.01 m (10 mm: Eq. 17–18 treat it as a small
    run-out, a few µm to a few hundred µm in practice).
    """

    mass: Scalar = eqx.field(converter=floats)
    transverse_inertia: Scalar = eqx.field(converter=floats)
    polar_inertia: Scalar = eqx.field(converter=floats)
    shaft: int = eqx.field(static=True)
    node: int = eqx.field(static=True)
    eccentricity: Scalar = eqx.field(converter=floats, default=0.0)
    eccentricity_phase: Scalar = eqx.field(converter=floats, default=0.0)
    name: str = eqx.field(static=True, default="disk")

    def __check_init__(self):
        where = f"disk '{self.name}'"
        check_key(where, self, GEAR, "mass_kg")
        inertias = ("transverse_inertia_kg_m2", "polar_inertia_kg_m2")
        for key in inertias:  # both signs first, as before the ranges were declared per key
            check_key(where, self, GEAR, key, plausible=False)
        for key in inertias:
            check_key(where, self, GEAR, key, sign=False)
        check_key(where, self, GEAR, "eccentricity_um")
        check_key(where, self, GEAR, "eccentricity_phase_deg")


class Bearing(eqx.Module):
    """Lumped bearing at a shaft node: diagonal stiffness (Eq. 3) and damping.

    ``stiffness`` = (kxx, kyy, kzz, kθxθx, kθyθy, kθzθz) in N/m and N m/rad;
    ``damping`` likewise in N s/m and N m s/rad (zero in the paper).

    Valid ranges: stiffnesses ≤ 1e15 (10⁴ times a 1 m steel block's EA/L, i.e. a fixed
    support; stiffer, it drowns the shaft's own stiffness in float64 rounding), damping
    ≤ 1e12 (whose impedance at 1 kHz is as stiff as that).
    """

    stiffness: Float[Array, 6] = eqx.field(converter=floats)
    shaft: int = eqx.field(static=True)
    node: int = eqx.field(static=True)
    damping: Float[Array, 6] = eqx.field(converter=floats, default=(0.0,) * 6)
    name: str = eqx.field(static=True, default="bearing")
    # Cross-coupled translational terms (kxy, kyx) [N/m] and (cxy, cyx) [N s/m], any sign.
    cross_stiffness: Float[Array, 2] = eqx.field(converter=floats, default=(0.0, 0.0))
    cross_damping: Float[Array, 2] = eqx.field(converter=floats, default=(0.0, 0.0))

    def __check_init__(self):
        where = f"bearing '{self.name}'"
        check_shape(f"{where}.stiffness", self.stiffness, (6,))
        check_shape(f"{where}.damping", self.damping, (6,))
        check_shape(f"{where}.cross_stiffness", self.cross_stiffness, (2,))
        check_shape(f"{where}.cross_damping", self.cross_damping, (2,))
        for key in ("translational_stiffness_n_per_m", "translational_damping_n_s_per_m",
                    "cross_stiffness_n_per_m", "cross_damping_n_s_per_m"):
            check_key(where, self, BEARING, key)



class GearPair(eqx.Module):
    """An external cylindrical gear pair: disk ``driving`` (gear 1) meshes with ``driven``.

    Geometry (docs/theory.md §5): ``teeth`` (Z1, Z2); ``module`` the transverse module mt [m];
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

    Errors (docs/theory.md §8): ``profile_errors`` one shape per gear (e_f1, e_f2 of Eq. 19:
    ``HarmonicProfile``, ``TipRelief`` or ``ProfileTable``); ``misalignment``
    (θxm1, θym1, θxm2, θym2) [rad] (Eq. 16).

    Contact (docs/theory.md §15): ``contact = "linear"`` (the default) assumes the teeth never
    separate; ``"backlash"`` lets them separate and meet on the back flanks across the total
    ``backlash`` b [m] along the contact normal, the law smoothed over ``contact_smoothing``
    s [m] (1e-10 to 1e-6 m; b = 0 or b ≥ 4 s, so that the two flanks' smoothings stay apart).

    Model options (docs/theory.md §12): ``lever_radius`` "base" (default, Eq. 11) or "pitch"
    (the 2D models of Case 1's references); ``helix_in_normal`` "base" (default:
    the contact normal lies in the base plane, inclined at βb) or "reference"
    (β literally as printed in Eq. 11).

    Valid ranges and geometry checks (docs/reliability.md, "Physics validity"):

    - ``module`` 1e-4 to 0.1 m (0.1 to 100 mm, fine-pitch to mill gearing);
      ``face_width`` ≤ 5 m; ``mesh_stiffness`` ≤ 1e13 N/m and ``stiffness_per_length``
      ≤ 1e13 N/m² (real meshes are 1e8–1e10 N/m, k0 ≈ 1.2e10–2e10 N/m²).
    - ``pressure_angle`` (transverse) 10° to 45°: standard tooth systems have a
      normal pressure angle of 14.5–25°, which on a 60° helix is up to ~43° transverse;
      far outside, the contact ratio and tooth shape stop being a gear's (89° gives
      pointed teeth and εα = 36).
    - The tip circle is above the base circle, and 1 ≤ εα ≤ 4 (high-contact-ratio gears
      reach about 2.5).
    - No involute interference: neither tip reaches past the other gear's tangent point
      on the line of action, √(ra² − Rb²) ≤ a·sin φ for both gears (a = r1 + r2); a
      5-tooth pinion violates it, the mate's tip would cut into its flank below the
      base circle.
    - No pointed teeth: the transverse tip thickness s_at (``_geometry.tip_thickness``,
      ISO 21771) is > 0. A common design rule asks s_at ≥ 0.2–0.4·m against tip
      breakage; gearjax rejects only the geometrically impossible s_at ≤ 0.
    """

    teeth: Float[Array, 2] = eqx.field(converter=floats)
    module: Scalar = eqx.field(converter=floats)
    pressure_angle: Scalar = eqx.field(converter=floats)
    helix_angle: Scalar = eqx.field(converter=floats)
    face_width: Scalar = eqx.field(converter=floats)
    driving: int = eqx.field(static=True)
    driven: int = eqx.field(static=True)
    addendum_modification: Float[Array, 2] = eqx.field(converter=floats, default=(0.0, 0.0))
    addendum: Scalar = eqx.field(converter=floats, default=1.0)
    mounting_angle: Scalar = eqx.field(converter=floats, default=0.0)
    mesh_stiffness: Scalar = eqx.field(converter=floats, default=0.0)
    stiffness_per_length: Scalar = eqx.field(converter=floats, default=0.0)
    # made per pair, not at import: an array made at import would start JAX's backend before
    # a distributed run could join (jax.distributed.initialize must come first)
    profile_errors: tuple = eqx.field(default_factory=lambda: (HarmonicProfile(), HarmonicProfile()))
    misalignment: Float[Array, 4] = eqx.field(converter=floats, default=(0.0,) * 4)
    backlash: Scalar = eqx.field(converter=floats, default=0.0)
    contact_smoothing: Scalar = eqx.field(converter=floats, default=1e-8)
    stiffness_model: str = eqx.field(static=True, default="constant")
    contact: str = eqx.field(static=True, default="linear")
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
            ("contact", CONTACT_MODELS),
        ):
            value = getattr(self, field)
            if value not in options:
                raise ModelError(f"{where}.{field} = {value!r}; valid values: {', '.join(options)}")
        check_shape(f"{where}.teeth", self.teeth, (2,))
        check_shape(f"{where}.misalignment", self.misalignment, (4,))
        check_key(where, self, PAIR, "misalignment_mrad")
        if len(self.profile_errors) != 2:
            raise ModelError(f"{where}.profile_errors needs one shape per gear (2), "
                             f"got {len(self.profile_errors)}")
        check_shape(f"{where}.addendum_modification", self.addendum_modification, (2,))
        check_key(where, self, PAIR, "teeth", unit="teeth")
        check_key(where, self, PAIR, "module_mm")
        check_key(where, self, PAIR, "pressure_angle_deg")
        lo, hi = PRESSURE_ANGLE_DEG
        if _is_concrete(self.pressure_angle) and not lo <= deg(self.pressure_angle) <= hi:
            raise ModelError(
                f"{where}.pressure_angle = {float(self.pressure_angle):g} rad "
                f"({deg(self.pressure_angle):g} deg) is out of range; valid range: [{lo:g}, {hi:g}] "
                "deg (the transverse pressure angle: standard tooth systems have 14.5-25 deg "
                "normal, up to ~43 deg transverse on a 60 deg helix)")
        for key in ("helix_angle_deg", "face_width_mm", "addendum_modification", "addendum",
                    "mounting_angle_deg", "mesh_stiffness_n_per_m", "stiffness_per_length_n_per_m2",
                    "backlash_um", "contact_smoothing_um"):
            check_key(where, self, PAIR, key)
        if (_is_concrete(self.backlash) and _is_concrete(self.contact_smoothing)
                and 0 < float(self.backlash) < 4 * float(self.contact_smoothing)):
            raise ModelError(
                f"{where}.backlash = {m_to_um(self.backlash):g} µm is below 4 × contact_smoothing = "
                f"{4 * m_to_um(self.contact_smoothing):g} µm; valid: 0 (no backlash: the back flanks "
                "touch at once, the linear law) or >= 4 contact_smoothing, so that the smoothings "
                "of the two flanks stay apart")
        if not _traced(self):
            _check_tooth_geometry(self, where)


def _check_tooth_geometry(pair, where: str):
    """The checks of ``GearPair``'s docstring on the derived geometry (concrete values)."""
    from ._geometry import pair_geometry, tip_thickness

    g = pair_geometry(pair, rotation=1)
    rb, ra = np.asarray(g.base_radii), np.asarray(g.tip_radii)
    for i in range(2):
        if not ra[i] > rb[i]:
            raise ModelError(
                f"{where}: tip radius {ra[i]:g} m of gear {i + 1} is not above its base radius "
                f"{rb[i]:g} m; check addendum_modification and addendum"
            )
    eps = float(g.contact_ratio_transverse)
    if not eps >= 1.0:
        raise ModelError(
            f"{where}: transverse contact ratio = {eps:.4f} is below 1 (no continuous "
            "contact); valid range: >= 1. Check addendum_modification, addendum and "
            "pressure_angle"
        )
    thickness = np.asarray(tip_thickness(pair, g))
    for i in range(2):
        if not thickness[i] > 0:
            raise ModelError(
                f"{where}: gear {i + 1} has pointed teeth: its transverse tooth thickness at the "
                f"tip circle (da{i + 1} = {m_to_mm(2 * ra[i]):.3f} mm) is {m_to_mm(thickness[i]):.3f} mm "
                "(ISO 21771); valid range: > 0 mm. Reduce its addendum_modification or the "
                "addendum, or lower the pressure angle"
            )
    # Involute interference: contact must begin and end between the tangent points T1, T2
    # of the base circles on the line of action (length a·sin φ, Fig. 2d).
    reach = np.sqrt(ra**2 - rb**2)
    span = float(g.line_of_action)
    for i in range(2):
        if reach[i] > span:
            other = 2 - i
            raise ModelError(
                f"{where}: involute interference: the tip of gear {i + 1} (ra{i + 1} = "
                f"{m_to_mm(ra[i]):.3f} mm) reaches {m_to_mm(reach[i] - span):.3f} mm past the "
                f"tangent point of gear {other}'s base circle, so it would cut into gear {other}'s "
                f"flank below its base circle: sqrt(ra{i + 1}^2 - Rb{i + 1}^2) = "
                f"{m_to_mm(reach[i]):.3f} mm; valid range: <= a sin(phi) = {m_to_mm(span):.3f} mm. Give "
                f"gear {other} more teeth or a positive addendum_modification, lower gear "
                f"{i + 1}'s addendum_modification or the addendum, or raise the pressure angle"
            )
    if eps > MAX_CONTACT_RATIO:
        raise ModelError(
            f"{where}: transverse contact ratio = {eps:.4f} is out of range; valid range: "
            f"[1, {MAX_CONTACT_RATIO:g}] (high-contact-ratio gears reach about 2.5). Check "
            "addendum and pressure_angle"
        )



class Damping(eqx.Module):
    """Viscous damping (docs/theory.md §9, Eq. 23–24).

    ``model = "rayleigh"`` (default): C = a·M + b·K fitted to damping ratios
    ``ratios`` (ζ1, ζ2) at the flexible modes numbered ``modes`` (1-based) of the
    system with its mean mesh stiffness. ``model = "mesh"``: a viscous mesh
    damper c = 2·ζm·ω_m·m_e along V0, with ζm = ``mesh_ratio`` at the mesh-dominated
    mode ω_m and m_e its modal mass seen by the mesh; bearing damping applies in
    both models.
    """

    ratios: Float[Array, 2] = eqx.field(converter=floats, default=(0.02, 0.02))
    mesh_ratio: Scalar = eqx.field(converter=floats, default=0.05)
    modes: tuple[int, int] = eqx.field(static=True, default=(1, 2))
    model: str = eqx.field(static=True, default="rayleigh")

    def __check_init__(self):
        if self.model not in DAMPING_MODELS:
            raise ModelError(f"damping.model = {self.model!r}; valid values: "
                             f"{', '.join(DAMPING_MODELS)}")
        check_shape("damping.ratios", self.ratios, (2,))
        check_key("damping", self, DAMPING, "ratios")
        check_key("damping", self, DAMPING, "mesh_ratio")
        m = self.modes
        if (len(m) != 2 or not all(isinstance(i, int) for i in m) or not 1 <= m[0] < m[1]):
            raise ModelError(f"damping.modes = {m!r}; valid: two increasing mode numbers >= 1")


class System(eqx.Module):
    """A geared rotor system (docs/theory.md §1, Eq. 22), a gear train of any number of
    pairs forming a tree over the shafts (docs/theory.md §14).

    ``speed`` is the input shaft's speed |Ω| [rad/s]; ``rotation`` (+1 or -1) says
    whether it spins about +Z or -Z. The other shafts' speeds follow from the gear
    ratios (Ω2 = -Ω1·Z1/Z2 across each pair). ``torque`` [N m] is the input torque on
    the ``input_gear`` (a disk index; None: the first pair's driving gear), in the sense
    of its rotation; the ``output_gear`` (None: the last pair's driven gear) carries the
    balancing torque, ``torque`` × the ratio between them. ``damping`` the viscous
    damping of the dynamics.
    """

    shafts: tuple[Shaft, ...]
    disks: tuple[Disk, ...]
    bearings: tuple[Bearing, ...]
    pairs: tuple[GearPair, ...]
    speed: Scalar = eqx.field(converter=floats, default=0.0)
    torque: Scalar = eqx.field(converter=floats, default=0.0)
    damping: Damping = eqx.field(default_factory=Damping)  # not at import: see GearPair
    rotation: int = eqx.field(static=True, default=1)
    input_shaft: int = eqx.field(static=True, default=0)
    input_gear: int | None = eqx.field(static=True, default=None)
    output_gear: int | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if not self.shafts:
            raise ModelError("system: needs at least one shaft")
        if self.rotation not in (1, -1):
            raise ModelError(f"system.rotation = {self.rotation!r}; valid values: +1 (about +Z), -1")
        check_index("system.input_shaft", self.input_shaft, len(self.shafts), "shaft")
        check_key("system", self, SYSTEM, "speed_rpm")
        check_key("system", self, SYSTEM, "torque_nm")
        for kind, items in (("disk", self.disks), ("bearing", self.bearings)):
            for item in items:
                where = f"{kind} '{item.name}'"
                check_index(f"{where}.shaft", item.shaft, len(self.shafts), "shaft")
                n = self.shafts[item.shaft].n_nodes
                check_index(f"{where}.node", item.node, n,
                            f"node (shaft '{self.shafts[item.shaft].name}' has {n} nodes)")
        for field in ("input_gear", "output_gear"):
            if getattr(self, field) is not None:
                check_index(f"system.{field}", getattr(self, field), len(self.disks), "disk")
        for pair in self.pairs:
            where = f"pair '{pair.name}'"
            check_index(f"{where}.driving", pair.driving, len(self.disks), "disk")
            check_index(f"{where}.driven", pair.driven, len(self.disks), "disk")
            a, b = self.disks[pair.driving].shaft, self.disks[pair.driven].shaft
            if a == b:
                raise ModelError(f"{where}: both gears sit on shaft '{self.shafts[a].name}'; they "
                                 "must be on two shafts")
        self.train()  # raises on a loop, an unreached shaft or a reversed pair on the torque path

    @property
    def n_dof(self) -> int:
        return 6 * sum(s.n_nodes for s in self.shafts)

    def node_offsets(self) -> tuple[int, ...]:
        """Global index of each shaft's node 0."""
        return tuple(int(x) for x in np.cumsum([0] + [s.n_nodes for s in self.shafts])[:-1])

    def dof(self, shaft: int, node: int) -> int:
        """Global index of the x DOF of a node; its six DOF follow (x, y, z, θx, θy, θz)."""
        return 6 * (self.node_offsets()[shaft] + node)

    def train(self):
        """The static topology of the gear train (``_train.Train``)."""
        from ._train import train

        return train(self)

    def shaft_spin_signs(self) -> tuple[int, ...]:
        """Sense (+1 about +Z, -1 about -Z) of each shaft."""
        return self.train().signs

    def shaft_speeds(self, speed=None) -> Float[Array, " shafts"]:
        """Signed spin Ω_j [rad/s] of each shaft about +Z (gear ratios, docs/theory.md §14)."""
        speed = self.speed if speed is None else speed
        links = self.train().links
        values = {}

        def value(j):
            if j not in values:
                link = links[j]
                if link is None:
                    values[j] = speed * self.rotation
                else:
                    z1, z2 = self.pairs[link.pair].teeth[0], self.pairs[link.pair].teeth[1]
                    values[j] = -value(link.source) * (z1 / z2 if link.forward else z2 / z1)
            return values[j]

        return jnp.stack([value(j) for j in range(len(self.shafts))])
