"""The model-file schema: every quantity of every model component, declared once.

A ``Quantity`` is one model-file key: its unit (the suffix of its name, ``_units.unit``),
its valid range (the sign rule, then a ``plausible`` physical range that catches typing
slips and unit mistakes float64 cannot carry), its default, a one-line meaning, and the
model attribute (SI leaf, first index) it maps to. From these declarations derive:

- the model-file reader and its messages (``_modelfile``), in the key's unit;
- the writer (``_modelfile.model_to_toml``);
- the ``--set`` names (``_overrides``), from each component's ``overrides``;
- the ranges that the model constructors and the profile-error shapes check in SI
  (``check_key``, from ``si_range`` and ``si_plausible``);
- the key tables of docs/model-files.md (``python -m gearjax._schema --write``).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

from . import _units
from ._validation import _describe, check_range

REQUIRED = object()  # a key without a default


@dataclasses.dataclass(frozen=True)
class Quantity:
    """One model-file key.

    ``kind``: "number", "numbers" (an array, ``length`` long when given), "integer",
    "integers", "string" (``choices`` when closed), "ref" (the name of another table),
    "table" or "tables" (a sub-table, an array of tables). ``lo``/``hi`` (open when
    ``lo_open``/``hi_open``) are the sign rule in the key's unit, checked by the reader and
    (in SI) by the model; ``plausible`` = (lo, hi) the second, physical range, with ``why``
    its reason in the model's message. ``file_range`` = (lo, hi) replaces the reader's sign
    rule where the model alone checks the full range (its message names the model field).
    ``attr``/``index``: the model attribute, and the first component of an array leaf it
    fills (None: the whole attribute). ``default_doc``/``range_doc`` replace the derived
    texts of the docs' default and valid-range columns.
    """

    key: str
    kind: str
    doc: str
    default: Any = REQUIRED
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    plausible: tuple[float, float] | None = None
    why: str = ""
    file_range: tuple[float | None, float | None] | None = None
    length: int | None = None
    choices: tuple[str, ...] = ()
    attr: str | None = None
    index: int | None = None
    shapes: tuple[str, ...] = ()  # profile errors: the shapes this key belongs to
    default_doc: str = ""
    range_doc: str = ""

    @property
    def unit(self) -> str:
        """The key's unit as messages print it ("" when dimensionless)."""
        u = _units.unit(self.key) if self.kind in ("number", "numbers") else "1"
        return "" if u == "1" else _units.shown(u)

    @property
    def to_si(self) -> float:
        return _units.key_factor(self.key)

    @property
    def reader_range(self) -> tuple:
        """(lo, hi, lo_open, hi_open) that the reader checks, in the key's unit."""
        if self.file_range is not None:
            return (*self.file_range, False, False)
        return self.lo, self.hi, self.lo_open, self.hi_open


@dataclasses.dataclass(frozen=True)
class Override:
    """A ``--set`` name of a component: ``name`` sets components ``parts`` (offsets into the
    key's array; None for a scalar) of the leaf that ``key`` maps to, in ``key``'s unit.
    ``scale`` (0 sets the leaf to zero whatever the value) multiplies the SI factor."""

    name: str
    key: str
    parts: tuple[int | None, ...] = (None,)
    scale: float = 1.0
    listed: bool = True


@dataclasses.dataclass(frozen=True)
class Component:
    """One model-file table (``[[shaft]]``, ``[pair.driving_profile_error]``…)."""

    table: str
    heading: str
    intro: str
    quantities: tuple[Quantity, ...]
    overrides: tuple[Override, ...] = ()

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(q.key for q in self.quantities)

    def __getitem__(self, key: str) -> Quantity:
        for q in self.quantities:
            if q.key == key:
                return q
        raise KeyError(f"{self.table} has no key {key!r}")

    def si_range(self, key: str) -> tuple:
        """The sign rule of ``key`` in SI: (lo, hi, lo_open, hi_open)."""
        q = self[key]
        return (_scaled(q.lo, q.to_si), _scaled(q.hi, q.to_si), q.lo_open, q.hi_open)

    def si_plausible(self, key: str) -> tuple[float, float]:
        q = self[key]
        return tuple(_scaled(b, q.to_si) for b in q.plausible)


def _scaled(bound, factor):
    return None if bound is None else bound * factor


def _leaf_unit(component, attr: str) -> str:
    """The SI unit(s) of a leaf: those of the keys that fill it ("N/m or N m/rad")."""
    units = [_units.si_unit(_units.unit(q.key)) for q in component.quantities if q.attr == attr]
    return " or ".join(dict.fromkeys(u for u in units if u))


def check_key(where: str, module, component, key: str, *, sign=True, plausible=True, unit=None):
    """The ranges that the schema declares for ``key`` (its sign rule, then its plausible
    range with the reason), checked in SI on the leaf of ``module`` that the key fills."""
    q = component[key]
    name, value = f"{where}.{q.attr}", getattr(module, q.attr)
    unit = _leaf_unit(component, q.attr) if unit is None else unit
    if sign:
        lo, hi, lo_open, hi_open = component.si_range(key)
        check_range(name, value, lo, hi, lo_open=lo_open, hi_open=hi_open, unit=unit)
    if plausible and q.plausible is not None:
        check_range(name, value, *component.si_plausible(key), unit=unit, why=q.why)


def _number(key, doc, default=REQUIRED, **kw):
    return Quantity(key, "number", doc, default, **kw)


def _numbers(key, doc, length=None, default=REQUIRED, **kw):
    return Quantity(key, "numbers", doc, default, length=length, **kw)


def _string(key, doc, default=REQUIRED, choices=(), **kw):
    return Quantity(key, "string", doc, default, choices=choices, **kw)


_PLACEMENT = (
    Quantity("shaft", "ref", "the shaft it sits on", range_doc="a shaft's `name`", attr="shaft"),
    Quantity("node", "integer", "node index on that shaft", default_doc="one of `node`, `position_mm`",
             range_doc="a node of that shaft", attr="node"),
    _number("position_mm", "axial position from the shaft's z = 0",
            default_doc="one of `node`, `position_mm`",
            range_doc="a node's position (within 1 µm); else the error lists the node positions"),
)
_BODY = (
    _number("mass_kg", "mass m", lo=0.0, plausible=(0.0, 1e6), why="up to 1000 t", attr="mass",
            default_doc="required unless `blank`"),
    _number("transverse_inertia_kg_m2", "I about a diameter", lo=0.0, plausible=(0.0, 1e8),
            why="a 1000 t body of 10 m radius", attr="transverse_inertia",
            default_doc="required unless `blank`"),
    _number("polar_inertia_kg_m2", "Ip about the axis", lo=0.0, plausible=(0.0, 1e8),
            why="a 1000 t body of 10 m radius", attr="polar_inertia",
            default_doc="required unless `blank`"),
)
_BLANK = (
    _string("blank", "gears only: derive m, I, Ip from the gear blank, a cylinder of the pitch "
            "diameter mt·Z and the pair's face width (`gearjax.gear_blank_inertia`), using the teeth, "
            "module and face width of the gear's (first) `[[pair]]`; the values are fixed at load "
            "(an override of the face width does not change them)", None, choices=("pitch",),
            default_doc="none", range_doc='`"pitch"`; not with the three keys above'),
    _number("bore_diameter_mm", "a bore through the blank", 0.0, lo=0.0, range_doc="≥ 0; only with `blank`"),
    _number("blank_density_kg_per_m3", "the blank's density", None, lo=0.0, lo_open=True,
            default_doc="the shaft's `density_kg_per_m3`", range_doc="> 0; only with `blank`"),
)
_ECCENTRICITY = (
    _number("eccentricity_um", "e, rotation centre to centre of mass (Eq. 17)", 0.0, lo=0.0,
            plausible=(0.0, 1e4), why="up to 10 mm: a small run-out", attr="eccentricity"),
    _number("eccentricity_phase_deg", "θe, initial phase of the eccentricity from +X", 0.0,
            attr="eccentricity_phase"),
)
_BODY_OVERRIDES = tuple(Override(q.key, q.key) for q in _BODY + _ECCENTRICITY)

TOP = Component("top level", "Top level", "", (
    _string("description", "one line shown by `gearjax case list`", "", range_doc="a string"),
    Quantity("system", "table", "speed, torque, sense of rotation", None, default_doc="defaults below",
             range_doc="table `[system]`"),
    Quantity("shaft", "tables", "the shafts", range_doc="array of tables `[[shaft]]`, at least one"),
    Quantity("gear", "tables", "the bodies that mesh in pairs", None, range_doc="array of tables `[[gear]]`"),
    Quantity("disk", "tables", "other rigid disks", None, range_doc="array of tables `[[disk]]`"),
    Quantity("bearing", "tables", "the supports", None, range_doc="array of tables `[[bearing]]`"),
    Quantity("pair", "tables", "the gear pairs", None, range_doc="array of tables `[[pair]]`, forming a "
             "tree over the shafts (docs/theory.md §14)"),
    Quantity("damping", "table", "viscous damping of the dynamics", None, default_doc="defaults below",
             range_doc="table `[damping]`"),
))

SYSTEM = Component("system", "`[system]`", "", (
    _number("speed_rpm", "input-shaft speed", 0.0, lo=0.0, attr="speed"),
    _number("torque_nm", "input torque T1 on the input gear, in its sense of rotation", 0.0, attr="torque"),
    _string("rotation", "the input shaft spins about +Z or −Z (selects Eq. 6–7's branch)", "+z",
            choices=("+z", "-z"), attr="rotation"),
    Quantity("input_shaft", "ref", "the input shaft; the other shafts' speeds follow from the gear ratios",
             None, default_doc="the first shaft", range_doc="a shaft's `name`", attr="input_shaft"),
    Quantity("input", "ref", "the input gear, on which the input torque acts", None,
             default_doc="the first pair's driving gear", range_doc="a gear's `name`",
             attr="input_gear"),
    Quantity("output", "ref", "the output gear, which carries the balancing output torque "
             "(the input torque times the ratio of the train between them)", None,
             default_doc="the last pair's driven gear", range_doc="a gear's `name`",
             attr="output_gear"),
), (Override("speed_rpm", "speed_rpm"), Override("torque_nm", "torque_nm")))

SHAFT = Component("shaft", "`[[shaft]]`",
                  "Shafts lie along +Z from z = 0; nodes are numbered from 0 at z = 0.", (
    _string("name", "used by gears, disks and bearings", range_doc="unique among shafts", attr="name"),
    _number("youngs_modulus_gpa", "Young's modulus E", lo=0.0, lo_open=True, plausible=(0.1, 1e5),
            why="0.1 to 100 000 GPa; shaft materials are 1 to 1050 GPa", attr="youngs_modulus"),
    _number("poisson_ratio", "ν (G = E/(2(1+ν)))", 0.3, lo=0.0, hi=0.5, hi_open=True, attr="poisson_ratio"),
    _number("density_kg_per_m3", "density ρ", lo=0.0, lo_open=True, plausible=(100.0, 3e4),
            why="foams to beyond osmium", attr="density"),
    Quantity("segment", "tables", "the segments, in order along the shaft",
             range_doc="array of tables `[[shaft.segment]]`, at least one"),
), tuple(Override(k, k) for k in ("youngs_modulus_gpa", "poisson_ratio", "density_kg_per_m3")))

SHEAR_FORMS = ("hollow", "solid")
SEGMENT = Component("shaft.segment", "`[[shaft.segment]]`",
                    "Written after its `[[shaft]]`; a segment of n elements adds n nodes.", (
    _number("length_mm", "segment length", lo=0.0, lo_open=True, plausible=(0.01, 1e5),
            why="0.01 mm to 100 m per segment", attr="lengths"),
    _number("outer_diameter_mm", "outer diameter", lo=0.0, lo_open=True, plausible=(0.1, 1e4),
            why="0.1 mm to 10 m", attr="outer_diameters"),
    _number("inner_diameter_mm", "bore", 0.0, lo=0.0, range_doc="[0, outer diameter)",
            attr="inner_diameters"),
    Quantity("elements", "integer", "number of equal Timoshenko elements", lo=1, attr="elements"),
    _string("shear", "the Timoshenko shear coefficient: `\"hollow\"`, Cowper's hollow-circle formula for "
            "this bore; `\"solid\"`, the solid-circle value 6(1+ν)/(7+6ν) whatever the bore", "hollow",
            choices=SHEAR_FORMS, attr="shear"),
), tuple(Override(k, k) for k in ("length_mm", "outer_diameter_mm", "inner_diameter_mm")))

GEAR = Component("gear", "`[[gear]]` and `[[disk]]`",
                 "Rigid bodies, diag(m, m, m, I, I, Ip) at a node. Gears come first in the `System`'s "
                 "disk list,\nin file order, then disks. `blank`, `bore_diameter_mm` and "
                 "`blank_density_kg_per_m3` are keys\nof `[[gear]]` only.", (
    _string("name", "pairs refer to gears by it", range_doc="unique among gears and disks", attr="name"),
    *_PLACEMENT, *_BODY, *_BLANK, *_ECCENTRICITY,
), _BODY_OVERRIDES)
DISK = Component("disk", "", "", (GEAR["name"], *_PLACEMENT, *_BODY, *_ECCENTRICITY), _BODY_OVERRIDES)

_AXES = ("xx", "yy", "zz")
BEARING = Component("bearing", "`[[bearing]]`",
                    "A lumped diagonal stiffness (Eq. 3) and damping at a node.", (
    _string("name", "name", default_doc='`"<shaft> node <n>"`', range_doc="unique among bearings",
            attr="name"),
    dataclasses.replace(_PLACEMENT[0], doc="the shaft"),
    dataclasses.replace(_PLACEMENT[1], doc="where, as for gears"),
    dataclasses.replace(_PLACEMENT[2], doc="where, as for gears",
                        range_doc="a node's position (within 1 µm)"),
    _numbers("translational_stiffness_n_per_m", "[kxx, kyy, kzz]", 3, lo=0.0, plausible=(0.0, 1e15),
             why="up to a fixed support", attr="stiffness", index=0),
    _numbers("rotational_stiffness_nm_per_rad", "[kθxθx, kθyθy, kθzθz]", 3, [0.0] * 3, lo=0.0,
             plausible=(0.0, 1e15), why="up to a fixed support", attr="stiffness", index=3),
    _numbers("translational_damping_n_s_per_m", "[cxx, cyy, czz]", 3, [0.0] * 3, lo=0.0,
             plausible=(0.0, 1e12), attr="damping", index=0),
    _numbers("rotational_damping_nm_s_per_rad", "[cθxθx, cθyθy, cθzθz]", 3, [0.0] * 3, lo=0.0,
             plausible=(0.0, 1e12), attr="damping", index=3),
    _numbers("cross_stiffness_n_per_m", "[kxy, kyx], cross-coupled translational stiffness", 2, [0.0] * 2,
             plausible=(-1e15, 1e15), why="up to a fixed support", attr="cross_stiffness", index=0,
             range_doc="2 numbers, each in [−1e15, 1e15]"),
    _numbers("cross_damping_n_s_per_m", "[cxy, cyx], cross-coupled translational damping", 2, [0.0] * 2,
             plausible=(-1e12, 1e12), attr="cross_damping", index=0,
             range_doc="2 numbers, each in [−1e12, 1e12]"),
), (
    *(Override(f"k{a}_n_per_m", "translational_stiffness_n_per_m", (i,)) for i, a in enumerate(_AXES)),
    *(Override(f"ktheta{a}_nm_per_rad", "rotational_stiffness_nm_per_rad", (i,))
      for i, a in enumerate("xyz")),
    Override("radial_stiffness_n_per_m", "translational_stiffness_n_per_m", (0, 1)),
    *(Override(f"c{a}_n_s_per_m", "translational_damping_n_s_per_m", (i,)) for i, a in enumerate(_AXES)),
    *(Override(f"ctheta{a}_nm_s_per_rad", "rotational_damping_nm_s_per_rad", (i,))
      for i, a in enumerate("xyz")),
    Override("kxy_n_per_m", "cross_stiffness_n_per_m", (0,)),
    Override("kyx_n_per_m", "cross_stiffness_n_per_m", (1,)),
    Override("cxy_n_s_per_m", "cross_damping_n_s_per_m", (0,)),
    Override("cyx_n_s_per_m", "cross_damping_n_s_per_m", (1,)),
))

STIFFNESS_MODELS = ("constant", "contact_length", "iso6336")
CONTACT_MODELS = ("linear", "backlash")
LEVER_RADII = ("base", "pitch")
HELIX_IN_NORMAL = ("base", "reference")
ADDENDUM_REFERENCE = ("normal", "transverse")
PAIR = Component("pair", "`[[pair]]`",
                 "An external cylindrical gear pair ([theory §5–8](theory.md#5-gear-pair-geometry)).", (
    _string("name", "name", "pair", range_doc="a string", attr="name"),
    Quantity("driving", "ref", "the driving gear (gear 1)", range_doc="a gear's `name`", attr="driving"),
    Quantity("driven", "ref", "the driven gear (gear 2), on another shaft",
             range_doc="a gear's `name`, not the driving one", attr="driven"),
    Quantity("teeth", "integers", "[Z1, Z2]", length=2, lo=5.0, file_range=(None, None), attr="teeth",
             range_doc="2 integers, each ≥ 5 (and no interference, "
                       "[reliability](reliability.md#3-physics-validity))"),
    _number("module_mm", "transverse module mt (normal module mn = mt cos β)", lo=0.0, lo_open=True,
            plausible=(0.1, 100.0), why="0.1 to 100 mm", attr="module"),
    _number("pressure_angle_deg", "transverse pressure angle φ", 20.0, lo=0.0, hi=90.0, lo_open=True,
            hi_open=True, attr="pressure_angle"),
    _number("helix_angle_deg", "β; Eq. 4's sign: > 0 driving gear left-hand, 0 spur", 0.0, lo=-60.0, hi=60.0,
            lo_open=True, hi_open=True, attr="helix_angle"),
    _number("face_width_mm", "face width b", lo=0.0, lo_open=True, plausible=(0.0, 5000.0),
            attr="face_width"),
    _number("addendum", "addendum coefficient ha (tip radius ra = r + (ha + x)·m)", 1.0, lo=0.0, lo_open=True,
            attr="addendum", default_doc="1.0"),
    _numbers("addendum_modification", "[x1, x2]", 2, [0.0, 0.0], lo=-1.0, hi=1.0, file_range=(None, None),
             attr="addendum_modification", index=0),
    _string("addendum_reference", "the module m in the tip radius: mn or mt", "normal",
            choices=ADDENDUM_REFERENCE, attr="addendum_reference"),
    _number("mounting_angle_deg", "α, angle of the line O1→O2 from +X", 0.0, lo=0.0, hi=360.0, hi_open=True,
            attr="mounting_angle"),
    _string("stiffness_model", "`\"constant\"` (kg), `\"contact_length\"` (kg(t) = k0·L(t), Eq. 27) or "
            "`\"iso6336\"` (k0 estimated from the geometry by ISO 6336-1 method B, "
            "`_assembly.contact_stiffness`; needs neither kg nor k0), "
            "[theory §7](theory.md#7-mesh-stiffness)", "constant", choices=STIFFNESS_MODELS,
            attr="stiffness_model"),
    _number("mesh_stiffness_n_per_m", "kg", lo=0.0, plausible=(0.0, 1e13), why="real meshes are 1e8-1e10 N/m",
            attr="mesh_stiffness", default_doc='required for `"constant"`, else 0'),
    _number("stiffness_per_length_n_per_m2", "k0, stiffness per unit contact-line length", lo=0.0,
            plausible=(0.0, 1e13), why="k0 is about 1.2e10-2e10 N/m^2", attr="stiffness_per_length",
            default_doc='required for `"contact_length"`, else 0'),
    _string("lever_radius", "the radius of the mesh's lever arms in the structure vector: base (Eq. 9) or "
            "pitch", "base", choices=LEVER_RADII, attr="lever_radius"),
    _string("helix_in_normal", "the angle of the contact normal in E (Eq. 11): βb, or β as printed", "base",
            choices=HELIX_IN_NORMAL, attr="helix_in_normal"),
    _numbers("misalignment_mrad", "[θxm1, θym1, θxm2, θym2] (Eq. 16)", 4, [0.0] * 4, lo=-100.0, hi=100.0,
             attr="misalignment", index=0),
    _string("contact", "`\"linear\"` (the teeth never separate) or `\"backlash\"` (drive-side contact, "
            "separation and back-side contact, [theory §15](theory.md#15-contact-and-tooth-separation))",
            "linear", choices=CONTACT_MODELS, attr="contact"),
    _number("backlash_um", "b, the total backlash along the contact normal (`\"backlash\"` contact)", 0.0,
            lo=0.0, plausible=(0.0, 5000.0), why="real backlash is 10-1000 um", attr="backlash"),
    _number("contact_smoothing_um", "s, the smoothing length of the contact law (`\"backlash\"` contact; "
            "[theory §15.2](theory.md#152-the-smoothed-law))", 0.01, lo=0.0, lo_open=True,
            plausible=(1e-4, 1.0), why="1e-4 to 1 um: below, the law's kinks defeat the solvers; above, "
                                        "it blurs the contact of real meshes", attr="contact_smoothing"),
    _number("profile_error_um", "shortcut: an overall profile error ef as a harmonic of the mesh position in "
            "the `\"transmission\"` form, all on the driving gear (the driven gear's is 0)", None, lo=0.0,
            default_doc="none", range_doc="≥ 0; not together with the two tables below"),
    Quantity("driving_profile_error", "table", "table `[pair.driving_profile_error]`: the driving gear's "
             "flank error e_f1", None, default_doc="none (0)", range_doc="a profile-error table"),
    Quantity("driven_profile_error", "table", "table `[pair.driven_profile_error]`: the driven gear's "
             "flank error e_f2", None, default_doc="none (0)", range_doc="a profile-error table"),
), (
    Override("module_mm", "module_mm"),
    Override("pressure_angle_deg", "pressure_angle_deg"),
    Override("helix_angle_deg", "helix_angle_deg"),
    Override("face_width_mm", "face_width_mm"),
    Override("mounting_angle_deg", "mounting_angle_deg"),
    Override("mesh_stiffness_n_per_m", "mesh_stiffness_n_per_m"),
    Override("stiffness_per_length_n_per_m2", "stiffness_per_length_n_per_m2"),
    Override("addendum", "addendum"),
    Override("backlash_um", "backlash_um"),
    Override("contact_smoothing_um", "contact_smoothing_um"),
    Override("addendum_modification", "addendum_modification", (0, 1)),
    Override("addendum_modification_driving", "addendum_modification", (0,)),
    Override("addendum_modification_driven", "addendum_modification", (1,)),
    Override("teeth", "teeth", (0, 1)),
    Override("teeth_driving", "teeth", (0,)),
    Override("teeth_driven", "teeth", (1,)),
    *(Override(f"misalignment_{gear}_{axis}_mrad", "misalignment_mrad", (2 * g + a,))
      for g, gear in enumerate(("driving", "driven")) for a, axis in enumerate("xy")),
))

PROFILE_FORMS = ("profile", "transmission")
PROFILE = Component("profile_error", "`[pair.driving_profile_error]`, `[pair.driven_profile_error]`",
                    "A profile-error table, written after its `[[pair]]`, has a `shape` and that shape's "
                    "keys only\n(another key is an error listing the valid ones). Positions are along the "
                    "line of action from\nthe start of the active path of contact (gearjax/_profiles.py,\n"
                    "[theory §8.2](theory.md#82-profile-errors-ef1-ef2)). The shape a key belongs to leads "
                    "its\nmeaning.", (
    _string("shape", "the kind of error", choices=("harmonic", "tip_relief", "table"),
            shapes=("harmonic", "tip_relief", "table")),
    _number("amplitude_um", "e(s) = amplitude·sin(2π·order·s/pbt + phase)", lo=0.0, attr="amplitude",
            shapes=("harmonic",)),
    _number("phase_deg", "phase", 0.0, attr="phase", shapes=("harmonic",)),
    Quantity("order", "integer", "harmonic of the base pitch (1: mesh frequency)", 1, lo=1, attr="order",
             shapes=("harmonic",)),
    _number("depth_um", "linear relief depth at this gear's tip", lo=0.0, attr="depth",
            shapes=("tip_relief",)),
    _number("length_mm", "length of the relieved path toward the tip", lo=0.0, lo_open=True, attr="length",
            shapes=("tip_relief",)),
    _numbers("position_mm", "path positions", attr="position", shapes=("table",),
             range_doc="at least 2, strictly increasing"),
    _numbers("deviation_um", "deviations at those positions (linear interpolation, constant outside)",
             attr="deviation", shapes=("table",), range_doc="as many as `position_mm`"),
    _string("form", "`\"profile\"`, a flank undulation at every contact point, averaged along the contact "
            "lines; `\"transmission\"`, the line-averaged error ē(ξ) itself is the harmonic (the paper's "
            "single \"ef\")", "profile", choices=PROFILE_FORMS, attr="form", shapes=("harmonic",)),
))
PROFILE_SHAPES = {shape: tuple(q.key for q in PROFILE.quantities if shape in q.shapes)
                  for shape in PROFILE["shape"].choices}
# Harmonic profile errors, set from the pair: (override name, amplitude/phase key, gear, scale).
# profile_error_um is the overall ef on the driving gear with the driven gear's set to 0 (as yu2017).
PROFILE_OVERRIDES = (
    ("profile_error_um", (("amplitude_um", 0, 1.0), ("amplitude_um", 1, 0.0))),
    ("profile_error_driving_um", (("amplitude_um", 0, 1.0),)),
    ("profile_error_driven_um", (("amplitude_um", 1, 1.0),)),
    ("profile_error_phase_deg", (("phase_deg", 0, 1.0),)),
    ("profile_error_phase_driving_deg", (("phase_deg", 0, 1.0),)),
    ("profile_error_phase_driven_deg", (("phase_deg", 1, 1.0),)),
)

DAMPING_MODELS = ("rayleigh", "mesh")
DAMPING = Component("damping", "`[damping]`", "[Theory §9.4](theory.md#94-damping-eq-2324), Eq. 23–24.", (
    _string("model", "`\"rayleigh\"`: C = aM + bK̄ from two modes; `\"mesh\"`: a viscous mesh damper "
            "c = 2ζm√(k̄g·me) along V0. Bearing damping adds in both", "rayleigh", choices=DAMPING_MODELS,
            attr="model"),
    _numbers("ratios", "[ζ1, ζ2] for the Rayleigh fit", 2, [0.02, 0.02], lo=0.0, hi=1.0,
             file_range=(0.0, None), attr="ratios", index=0),
    Quantity("modes", "integers", "[i, j], the flexible modes (1-based) the ratios apply to", [1, 2], lo=1,
             length=2, attr="modes", range_doc="2 increasing integers ≥ 1"),
    _number("mesh_ratio", "ζm of the mesh damper", 0.05, lo=0.0, hi=1.0, attr="mesh_ratio"),
), (
    Override("ratio", "ratios", (0, 1)),
    Override("ratio_1", "ratios", (0,)),
    Override("ratio_2", "ratios", (1,)),
    Override("mesh_ratio", "mesh_ratio"),
))

COMPONENTS = (TOP, SYSTEM, SHAFT, SEGMENT, GEAR, DISK, BEARING, PAIR, PROFILE, DAMPING)
# Valid keys of every table of a model file, in the order docs/model-files.md lists them.
FILE_KEYS: dict[str, tuple[str, ...]] = {c.table: c.keys for c in COMPONENTS}


# --------------------------------------------------------------------------- docs


def _doc_unit(q: Quantity) -> str:
    pretty = {"kg/m^3": "kg/m³", "kg m^2": "kg m²", "N/m^2": "N/m²"}
    return pretty.get(q.unit, q.unit) or "–"


def _doc_value(v) -> str:
    if isinstance(v, str):
        return f'`"{v}"`'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_doc_value(x) for x in v) + "]"
    return f"{v:g}"


def _doc_default(q: Quantity) -> str:
    if q.default_doc:
        return q.default_doc
    if q.default is REQUIRED:
        return "required"
    if q.default is None:
        return "none"
    return _doc_value(q.default)


def _doc_interval(lo, hi, lo_open, hi_open) -> str:
    """A valid range as the docs print it: the messages' form with ≥, ≤ and a true minus."""
    text = _describe(lo, hi, lo_open, hi_open)
    return "finite" if text == "any finite number" else (
        text.replace(">=", "≥").replace("<=", "≤").replace("-", "−"))


def _doc_range(q: Quantity) -> str:
    if q.range_doc:
        return q.range_doc
    if q.kind == "string":
        return ", ".join(f'`"{c}"`' for c in q.choices) if q.choices else "a string"
    if q.kind == "integer":
        return f"integer ≥ {q.lo:g}"
    interval = _doc_interval(q.lo, q.hi, q.lo_open, q.hi_open)
    if q.kind in ("numbers", "integers"):
        each = ("in " + interval) if interval.startswith(("[", "(")) else interval
        return f"{q.length} numbers, each {each}"
    return interval


def _doc_meaning(c: Component, q: Quantity) -> str:
    """A profile-error key's meaning is led by the shape it belongs to."""
    return f'`"{q.shapes[0]}"`: {q.doc}' if c is PROFILE and q.key != "shape" else q.doc


def component_table(c: Component) -> str:
    rows = ["| key | unit | default | valid range | meaning |", "|---|---|---|---|---|"]
    rows += [f"| `{q.key}` | {_doc_unit(q)} | {_doc_default(q)} | {_doc_range(q)} | {_doc_meaning(c, q)} |"
             for q in c.quantities]
    return "\n".join(rows)


_AFTER = {"pair": "Besides the ranges of single keys, a pair is refused when a tip radius is not above its "
                  "base\nradius or the transverse contact ratio is below 1 (the message names both and the "
                  "keys to\ncheck)."}
BEGIN = ("<!-- model-file tables: generated by `python -m gearjax._schema --write`; "
         "edit gearjax/_schema.py -->")
END = "<!-- end of generated model-file tables -->"


def reference() -> str:
    """The key tables of docs/model-files.md, one per model-file table."""
    parts = []
    for c in COMPONENTS:
        if not c.heading:  # [[disk]] shares the [[gear]] table
            continue
        parts.append(f"### {c.heading}")
        if c.intro:
            parts.append(c.intro)
        parts.append(component_table(c))
        if c.table in _AFTER:
            parts.append(_AFTER[c.table])
    return "\n\n".join(parts)


DOC = Path(__file__).resolve().parents[1] / "docs" / "model-files.md"


def with_reference(text: str) -> str:
    """``text`` (docs/model-files.md) with the generated section between its markers replaced."""
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n\n{reference()}\n\n{END}{tail}"


if __name__ == "__main__":
    if "--write" in sys.argv:
        DOC.write_text(with_reference(DOC.read_text(encoding="utf-8")), encoding="utf-8")
    else:
        print(reference())
