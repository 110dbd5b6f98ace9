"""Model files (TOML): reading them into a ``System`` and writing one back.

A model file describes a ``System`` in engineering units, each named in its key
(``length_mm``, ``youngs_modulus_gpa``, ``eccentricity_um``…); ``model_from_toml``
converts every value to SI once, here, and builds the equinox modules, whose own checks
then apply. Every key, its unit, range and default is declared in gearjax/_schema.py
(documented in docs/model-files.md); a key that is not there is an error that lists the
valid ones, and a value out of its range is an error in the key's own unit.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable

import numpy as np
import tomli_w

from . import _schema as S
from ._geometry import gear_blank_inertia
from ._model import Bearing, Damping, Disk, GearPair, Shaft, System
from ._profiles import HarmonicProfile, ProfileTable, TipRelief
from ._schema import FILE_KEYS, PROFILE_SHAPES, REQUIRED
from ._units import MM, MM_PER_M
from ._validation import ModelError, check_range

__all__ = ["FILE_KEYS", "PROFILE_SHAPES", "model_from_toml", "model_to_toml"]

_SCHEMA_DEFAULT = object()  # "the default that the schema declares"
_POSITION_TOLERANCE_MM = 1e-3


# --------------------------------------------------------------------------- reading


def _kind(value) -> str:
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, str):
        return f"{value!r} (a string)"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return f"{value!r} (an array)"
    return f"{value!r} ({type(value).__name__})"


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Table:
    """One TOML table of a schema component, with its key path for messages that say where."""

    def __init__(self, data, path: str, source: str, component: S.Component, what: str = "a table"):
        self.path, self.source, self.component = path, source, component
        if not isinstance(data, dict):
            raise ModelError(f"{source}: {path}: expected {what}, got {_kind(data)}")
        keys = component.keys
        unknown = [k for k in data if k not in keys]
        if unknown:
            plural = "s" if len(unknown) > 1 else ""
            raise ModelError(f"{source}: {path}: unknown key{plural} {', '.join(map(repr, unknown))}; "
                             f"valid keys: {', '.join(keys)}")
        self.data = data

    def at(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path != "top level" else key

    def fail(self, key: str, message: str):
        raise ModelError(f"{self.source}: {self.at(key)}: {message}")

    def has(self, key: str) -> bool:
        return key in self.data

    def value(self, key: str, default=_SCHEMA_DEFAULT, **extra):
        """The value of ``key``, checked as the schema declares it (type, sign rule, plausible
        range), in the key's unit; ``default`` replaces the schema's where it depends on others."""
        q = self.component[key]
        default = q.default if default is _SCHEMA_DEFAULT else default
        if isinstance(default, list):
            default = list(default)
        lo, hi, lo_open, hi_open = q.reader_range
        if q.kind == "number":
            return self._number(key, default, q.unit, lo, hi, lo_open, hi_open, q.plausible)
        if q.kind in ("numbers", "integers"):
            return self._numbers(key, extra.get("length", q.length), default, q.unit, q.kind == "integers",
                                 lo, hi, extra.get("min_length", 1), q.plausible)
        if q.kind == "integer":
            return self._integer(key, default, lo)
        return self._string(key, default, q.choices or None)

    def _raw(self, key, default, what):
        if key not in self.data:
            if default is REQUIRED:
                self.fail(key, f"missing required key ({what})")
            return REQUIRED
        return self.data[key]

    def _plausible(self, key, values, plausible, unit):
        """The second, physical range of a key (``plausible`` = (lo, hi)), after its sign rule:
        values outside it are typing slips or unit mistakes that float64 cannot carry."""
        if plausible is not None:
            check_range(f"{self.source}: {self.at(key)}", values, *plausible, unit=unit)

    def _number(self, key, default, unit, lo, hi, lo_open, hi_open, plausible):
        what = f"a number [{unit}]" if unit else "a number"
        value = self._raw(key, default, what)
        if value is REQUIRED:
            return default
        if not _is_number(value):
            self.fail(key, f"expected {what}, got {_kind(value)}")
        check_range(f"{self.source}: {self.at(key)}", float(value), lo, hi, lo_open=lo_open,
                    hi_open=hi_open, unit=unit)
        self._plausible(key, float(value), plausible, unit)
        return float(value)

    def _integer(self, key, default, lo):
        value = self._raw(key, default, "an integer")
        if value is REQUIRED:
            return default
        if not isinstance(value, int) or isinstance(value, bool):
            self.fail(key, f"expected an integer, got {_kind(value)}")
        if lo is not None and value < lo:
            self.fail(key, f"{value} is out of range; valid range: integer >= {lo}")
        return value

    def _string(self, key, default, choices):
        what = "one of " + ", ".join(map(repr, choices)) if choices else "a string"
        value = self._raw(key, default, what)
        if value is REQUIRED:
            return default
        if not isinstance(value, str):
            self.fail(key, f"expected {what}, got {_kind(value)}")
        if choices and value not in choices:
            self.fail(key, f"{value!r} is not valid; valid values: {', '.join(map(repr, choices))}")
        return value

    def _numbers(self, key, length, default, unit, integer, lo, hi, min_length, plausible):
        kind = "integers" if integer else "numbers"
        what = (f"an array of {length} {kind}" if length else f"an array of {kind}") + (
            f" [{unit}]" if unit else "")
        value = self._raw(key, default, what)
        if value is REQUIRED:
            return default
        ok = isinstance(value, list) and all(
            (isinstance(v, int) and not isinstance(v, bool)) if integer else _is_number(v) for v in value)
        if not ok or (length is not None and len(value) != length) or len(value) < min_length:
            self.fail(key, f"expected {what}, got {_kind(value)}")
        check_range(f"{self.source}: {self.at(key)}", [float(v) for v in value], lo, hi, unit=unit)
        self._plausible(key, [float(v) for v in value], plausible, unit)
        return [int(v) for v in value] if integer else [float(v) for v in value]

    def table(self, key, component: S.Component) -> _Table | None:
        if key not in self.data:
            return None
        return _Table(self.data[key], self.at(key), self.source, component, what=f"a table [{self.at(key)}]")

    def tables(self, key, component: S.Component, required=False) -> list[_Table]:
        value = self.data.get(key)
        if value is None:
            if required:
                self.fail(key, f"missing: give at least one [[{self.at(key)}]] table")
            return []
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            self.fail(key, f"expected an array of tables [[{self.at(key)}]], got {_kind(value)}")
        return [_Table(v, f"{self.at(key)}[{i}]", self.source, component) for i, v in enumerate(value)]


def _si(t: _Table, key: str, default=_SCHEMA_DEFAULT):
    """The value of ``key`` converted to SI (a number or a list), None staying None."""
    value = t.value(key, default)
    factor = t.component[key].to_si
    if value is None or factor == 1.0:
        return value
    return [v * factor for v in value] if isinstance(value, list) else value * factor


def _built(source: str, path: str, make: Callable):
    """Run a model constructor; its ModelError gets the file and table path in front."""
    try:
        return make()
    except ModelError as err:
        if str(err).startswith(f"{source}: "):  # already says where (a key's own check)
            raise
        raise ModelError(f"{source}: {path}: {err}") from None


def _unique(tables, names, kind, source):
    seen = {}
    for t, n in zip(tables, names):
        if n in seen:
            raise ModelError(f"{source}: {t.at('name')}: {kind} name {n!r} is already used by "
                             f"{seen[n]}; names must be unique")
        seen[n] = t.path


def _lookup(t: _Table, key: str, names: list[str], kind: str) -> int:
    name = t._string(key, REQUIRED, None)
    if name not in names:
        t.fail(key, f"no {kind} named {name!r}; {kind}s in this file: {', '.join(map(repr, names))}")
    return names.index(name)


def _node(t: _Table, shaft: Shaft) -> int:
    """The node index from ``node``, or the node at ``position_mm`` along the shaft."""
    if t.has("node") and t.has("position_mm"):
        t.fail("node", "give either node or position_mm, not both")
    if t.has("node"):
        node = t.value("node")
        if not 0 <= node < shaft.n_nodes:
            t.fail("node", f"node {node} does not exist: shaft '{shaft.name}' has nodes 0 to "
                           f"{shaft.n_nodes - 1}")
        return node
    if not t.has("position_mm"):
        t.fail("node", "missing: give node (an index) or position_mm (along the shaft)")
    position = t.value("position_mm")
    nodes_mm = np.asarray(shaft.node_positions()) / MM
    node = int(np.argmin(np.abs(nodes_mm - position)))
    if abs(nodes_mm[node] - position) > _POSITION_TOLERANCE_MM:
        shown = ", ".join(f"{z:g}" for z in nodes_mm[:40]) + (", …" if len(nodes_mm) > 40 else "")
        t.fail("position_mm", f"{position:g} mm is not at a node of shaft '{shaft.name}' (its nodes "
                              f"are at {shown} mm); give a node position or change the elements")
    return node


def _segment(s: _Table) -> tuple:
    """(length, outer, inner [m], elements, shear) of one ``[[shaft.segment]]``."""
    length = _si(s, "length_mm")
    do = s.value("outer_diameter_mm")
    di = s.value("inner_diameter_mm")
    if not di < do:
        s.fail("inner_diameter_mm", f"{di:g} mm must be smaller than outer_diameter_mm = {do:g} mm; "
                                    f"valid range: [0, {do:g}) mm")
    return length, do / MM_PER_M, di / MM_PER_M, s.value("elements"), s.value("shear")


def _shaft(t: _Table) -> Shaft:
    name = t.value("name")
    segments = [_segment(s) for s in t.tables("segment", S.SEGMENT, required=True)]
    lengths, outer, inner, elements, shear = (list(column) for column in zip(*segments))
    return _built(t.source, t.path, lambda: Shaft(
        lengths=lengths, outer_diameters=outer, inner_diameters=inner,
        youngs_modulus=_si(t, "youngs_modulus_gpa"), poisson_ratio=t.value("poisson_ratio"),
        density=t.value("density_kg_per_m3"), elements=tuple(elements), name=name, shear=tuple(shear)))


def _profile(t: _Table | None, gear: int):
    if t is None:
        return HarmonicProfile()
    shape = t.value("shape")
    extra = [k for k in t.data if k not in PROFILE_SHAPES[shape]]
    if extra:
        t.fail(extra[0], f"not a key of shape = {shape!r}; valid keys: {', '.join(PROFILE_SHAPES[shape])}")
    if shape == "harmonic":
        make = lambda: HarmonicProfile(  # noqa: E731
            amplitude=_si(t, "amplitude_um"), phase=_si(t, "phase_deg"), order=t.value("order"),
            form=t.value("form"))
    elif shape == "tip_relief":
        make = lambda: TipRelief(depth=_si(t, "depth_um"), length=_si(t, "length_mm"), gear=gear)  # noqa: E731
    else:
        position = t.value("position_mm", min_length=2)
        deviation = t.value("deviation_um", length=len(position))
        make = lambda: ProfileTable(  # noqa: E731
            position=[p * S.PROFILE["position_mm"].to_si for p in position],
            deviation=[d * S.PROFILE["deviation_um"].to_si for d in deviation])
    return _built(t.source, t.path, make)


def _profiles(t: _Table) -> tuple:
    """The pair's two profile errors: the ``profile_error_um`` shortcut or the two tables."""
    errors = (t.table("driving_profile_error", S.PROFILE), t.table("driven_profile_error", S.PROFILE))
    if t.has("profile_error_um") and any(e is not None for e in errors):
        t.fail("profile_error_um", "give either profile_error_um or driving_profile_error/"
                                   "driven_profile_error tables, not both")
    if t.has("profile_error_um"):
        return (HarmonicProfile(amplitude=_si(t, "profile_error_um", REQUIRED), form="transmission"),
                HarmonicProfile())
    return _profile(errors[0], 1), _profile(errors[1], 2)


def _pair(t: _Table, gear_names: list[str]) -> GearPair:
    driving = _lookup(t, "driving", gear_names, "gear")
    driven = _lookup(t, "driven", gear_names, "gear")
    if driving == driven:
        t.fail("driven", f"a gear cannot mesh with itself ({gear_names[driven]!r})")
    model = t.value("stiffness_model")
    kg_default = REQUIRED if model == "constant" else 0.0
    k0_default = REQUIRED if model == "contact_length" else 0.0
    profiles = _profiles(t)
    return _built(t.source, t.path, lambda: GearPair(
        teeth=[float(z) for z in t.value("teeth")],
        module=_si(t, "module_mm"),
        pressure_angle=_si(t, "pressure_angle_deg"),
        helix_angle=_si(t, "helix_angle_deg"),
        face_width=_si(t, "face_width_mm"),
        driving=driving, driven=driven,
        addendum_modification=t.value("addendum_modification"),
        addendum=t.value("addendum"),
        addendum_reference=t.value("addendum_reference"),
        mounting_angle=_si(t, "mounting_angle_deg"),
        stiffness_model=model,
        mesh_stiffness=t.value("mesh_stiffness_n_per_m", kg_default),
        stiffness_per_length=t.value("stiffness_per_length_n_per_m2", k0_default),
        lever_radius=t.value("lever_radius"),
        helix_in_normal=t.value("helix_in_normal"),
        misalignment=_si(t, "misalignment_mrad"),
        profile_errors=profiles,
        contact=t.value("contact"),
        backlash=_si(t, "backlash_um"),
        contact_smoothing=_si(t, "contact_smoothing_um"),
        name=t.value("name"),
    ))


_INERTIA_KEYS = ("mass_kg", "transverse_inertia_kg_m2", "polar_inertia_kg_m2")


def _blank_inertia(t: _Table, shaft: Shaft, pairs, index: int) -> tuple[float, float, float]:
    """(m, I, Ip) of a gear's blank, sized by the first pair it meshes in."""
    t.value("blank")
    given = [k for k in _INERTIA_KEYS if t.has(k)]
    if given:
        t.fail(given[0], "give either blank or mass_kg/transverse_inertia_kg_m2/polar_inertia_kg_m2, "
                         "not both")
    meshes = [(p, 0) for p in pairs if p.driving == index] + [(p, 1) for p in pairs if p.driven == index]
    if not meshes:
        t.fail("blank", "this gear meshes in no [[pair]], so its teeth, module and face width "
                        "(which size the blank) are unknown; give mass_kg and the inertias")
    pair, side = meshes[0]
    density = t.value("blank_density_kg_per_m3", float(shaft.density))
    bore = _si(t, "bore_diameter_mm")
    return tuple(float(v) for v in gear_blank_inertia(
        np.asarray(pair.teeth)[side], pair.module, pair.face_width, density, bore))


def _disk(t: _Table, shafts: list[Shaft], shaft_names: list[str], pairs, index: int, is_gear: bool):
    j = _lookup(t, "shaft", shaft_names, "shaft")
    node = _node(t, shafts[j])
    if is_gear and t.has("blank"):
        mass, transverse, polar = _blank_inertia(t, shafts[j], pairs, index)
    else:
        for key in ("bore_diameter_mm", "blank_density_kg_per_m3"):
            if t.has(key):
                t.fail(key, "only used with blank = \"pitch\"")
        mass, transverse, polar = (t.value(k) for k in _INERTIA_KEYS)
    return _built(t.source, t.path, lambda: Disk(
        mass=mass, transverse_inertia=transverse, polar_inertia=polar, shaft=j, node=node,
        eccentricity=_si(t, "eccentricity_um"), eccentricity_phase=_si(t, "eccentricity_phase_deg"),
        name=t.value("name")))


def _bearing(t: _Table, shafts: list[Shaft], shaft_names: list[str]) -> Bearing:
    j = _lookup(t, "shaft", shaft_names, "shaft")
    node = _node(t, shafts[j])
    stiffness = t.value("translational_stiffness_n_per_m") + t.value("rotational_stiffness_nm_per_rad")
    damping = t.value("translational_damping_n_s_per_m") + t.value("rotational_damping_nm_s_per_rad")
    cross_stiffness, cross_damping = t.value("cross_stiffness_n_per_m"), t.value("cross_damping_n_s_per_m")
    return _built(t.source, t.path, lambda: Bearing(
        stiffness=stiffness, damping=damping, shaft=j, node=node, cross_stiffness=cross_stiffness,
        cross_damping=cross_damping, name=t.value("name", f"{shafts[j].name} node {node}")))


def _damping(t: _Table | None) -> Damping:
    if t is None:
        return Damping()
    modes = t.value("modes")
    if not modes[0] < modes[1]:
        t.fail("modes", f"{modes} must be two increasing flexible-mode numbers >= 1")
    return _built(t.source, t.path, lambda: Damping(
        model=t.value("model"), ratios=t.value("ratios"), modes=(modes[0], modes[1]),
        mesh_ratio=t.value("mesh_ratio")))


def model_from_toml(text: str, source: str = "<string>") -> System:
    """A ``System`` from model-file text; ``source`` names it in error messages."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ModelError(f"{source}: TOML syntax error: {err}") from None
    root = _Table(data, "top level", source, S.TOP)
    root.value("description")
    shaft_tables = root.tables("shaft", S.SHAFT, required=True)
    shaft_names = [t.value("name") for t in shaft_tables]
    _unique(shaft_tables, shaft_names, "shaft", source)
    shafts = [_shaft(t) for t in shaft_tables]

    gear_tables = root.tables("gear", S.GEAR)
    disk_tables = root.tables("disk", S.DISK)
    disk_names = [t.value("name") for t in gear_tables + disk_tables]
    _unique(gear_tables + disk_tables, disk_names, "gear/disk", source)
    pairs = [_pair(t, disk_names[:len(gear_tables)]) for t in root.tables("pair", S.PAIR)]
    disks = [_disk(t, shafts, shaft_names, pairs, i, i < len(gear_tables))
             for i, t in enumerate(gear_tables + disk_tables)]
    bearing_tables = root.tables("bearing", S.BEARING)
    bearings = [_bearing(t, shafts, shaft_names) for t in bearing_tables]
    _unique(bearing_tables, [b.name for b in bearings], "bearing", source)

    system = root.table("system", S.SYSTEM) or _Table({}, "system", source, S.SYSTEM)
    rotation = system.value("rotation")
    input_shaft = _lookup(system, "input_shaft", shaft_names, "shaft") if system.has("input_shaft") else 0
    gear_names = disk_names[:len(gear_tables)]
    ends = {key: _lookup(system, key, gear_names, "gear") if system.has(key) else None
            for key in ("input", "output")}
    return _built(source, "system", lambda: System(
        shafts=tuple(shafts), disks=tuple(disks), bearings=tuple(bearings), pairs=tuple(pairs),
        speed=_si(system, "speed_rpm"),
        torque=system.value("torque_nm"),
        damping=_damping(root.table("damping", S.DAMPING)),
        rotation=1 if rotation == "+z" else -1,
        input_shaft=input_shaft, input_gear=ends["input"], output_gear=ends["output"]))


# --------------------------------------------------------------------------- writing

# Keys the writer does not take from a leaf: the placement (written as ``node``), the
# blank shortcut (inertias are written as numbers) and the profile-error shortcut.
_NOT_WRITTEN = {"position_mm", "blank", "bore_diameter_mm", "blank_density_kg_per_m3", "profile_error_um"}
_SCALAR_KINDS = ("number", "integer", "string")


def _in_key_unit(q: S.Quantity, module):
    """The value of ``q``'s leaf in ``module``, in the key's unit, as TOML takes it."""
    leaf = getattr(module, q.attr)
    if q.kind == "string":
        return leaf
    if q.kind == "integer":
        return int(leaf)
    if q.kind == "integers":
        return [int(round(float(v))) for v in leaf]
    values = np.asarray(leaf, dtype=float)
    if q.kind == "number":
        return float(values) / q.to_si
    if q.index is not None:
        values = values[q.index:q.index + q.length]
    return [float(v) / q.to_si for v in values]


def _optional_written(q: S.Quantity, value, module) -> bool:
    """Keys added after the built-in cases were written appear only when they say something,
    so that the files of existing models are unchanged."""
    if q.key in ("cross_stiffness_n_per_m", "cross_damping_n_s_per_m"):
        return any(v != 0 for v in value)
    if q.key in ("contact", "backlash_um", "contact_smoothing_um"):
        return module.contact != "linear"
    return True


def _leaves(component: S.Component, module, skip=()) -> dict:
    """Every key of ``component`` that maps to a leaf or option of ``module``, in the schema's order."""
    out = {}
    for q in component.quantities:
        if q.attr is None or q.key in _NOT_WRITTEN or q.key in skip or q.kind in ("ref", "table", "tables"):
            continue
        value = _in_key_unit(q, module)
        if _optional_written(q, value, module):
            out[q.key] = value
    return out


def _unique_names(items, fallback: str) -> list[str]:
    names = [getattr(item, "name", fallback) for item in items]
    return [n if names.count(n) == 1 else f"{n} {i}" for i, n in enumerate(names)]


def _profile_table(table: str, shape) -> dict:
    kinds = {HarmonicProfile: "harmonic", TipRelief: "tip_relief", ProfileTable: "table"}
    if type(shape) not in kinds:
        raise ModelError(f"{table}: cannot write a profile error of type {type(shape).__name__}")
    name = kinds[type(shape)]
    keys = [k for k in PROFILE_SHAPES[name] if k != "shape"]
    return {"shape": name, **{k: _in_key_unit(S.PROFILE[k], shape) for k in keys}}


def _segment_table(shaft: Shaft, s: int) -> dict:
    """Segment ``s``: component s of each per-segment leaf or option of the shaft."""
    out = {}
    for q in S.SEGMENT.quantities:
        value = getattr(shaft, q.attr)[s]
        if q.key == "shear" and all(form == "hollow" for form in shaft.shear):
            continue  # the default; files of models without the option stay as they were
        out[q.key] = (value if q.kind == "string" else int(value) if q.kind == "integer"
                      else float(value) / q.to_si)
    return out


def _shaft_table(shaft: Shaft, name: str) -> dict:
    segments = [_segment_table(shaft, s) for s in range(len(shaft.elements))]
    return {"name": name, **_leaves(S.SHAFT, shaft, skip=("name",)), "segment": segments}


def _placed(item, name: str, shaft_names: list[str]) -> dict:
    return {"name": name, "shaft": shaft_names[item.shaft], "node": int(item.node)}


def _system_dict(system: System, description: str) -> dict:
    shaft_names = _unique_names(system.shafts, "shaft")
    disk_names = _unique_names(system.disks, "disk")
    meshing = {p.driving for p in system.pairs} | {p.driven for p in system.pairs}
    out: dict = {"description": description} if description else {}
    out["system"] = {**_leaves(S.SYSTEM, system, skip=("rotation",)),
                     "rotation": "+z" if system.rotation == 1 else "-z",
                     "input_shaft": shaft_names[system.input_shaft],
                     **{key: disk_names[d] for key, d in (("input", system.input_gear),
                                                          ("output", system.output_gear))
                        if d is not None}}
    out["damping"] = {**_leaves(S.DAMPING, system.damping, skip=("modes",)),
                      "modes": [int(m) for m in system.damping.modes]}
    out["shaft"] = [_shaft_table(s, n) for s, n in zip(system.shafts, shaft_names)]
    for kind, gears in (("gear", True), ("disk", False)):
        tables = [{**_placed(d, disk_names[i], shaft_names), **_leaves(S.DISK, d, skip=("name", "node"))}
                  for i, d in enumerate(system.disks) if (i in meshing) == gears]
        if tables:
            out[kind] = tables
    if system.bearings:
        out["bearing"] = [{**_placed(b, n, shaft_names), **_leaves(S.BEARING, b, skip=("name", "node"))}
                          for b, n in zip(system.bearings, _unique_names(system.bearings, "bearing"))]
    if system.pairs:
        out["pair"] = [{"name": n, "driving": disk_names[p.driving], "driven": disk_names[p.driven],
                        **_leaves(S.PAIR, p, skip=("name",)),
                        "driving_profile_error": _profile_table("pair.driving_profile_error",
                                                                p.profile_errors[0]),
                        "driven_profile_error": _profile_table("pair.driven_profile_error",
                                                               p.profile_errors[1])}
                       for p, n in zip(system.pairs, _unique_names(system.pairs, "pair"))]
    return out


def model_to_toml(system: System, description: str = "") -> str:
    """The model file of ``system`` (all values explicit); ``load_model`` reads it back.

    Disks that mesh in a pair are written as ``[[gear]]`` tables and come first,
    as ``load_model`` orders them; inertias are written as numbers (a derived
    blank is not remembered). Duplicate names get their index appended.
    """
    header = "# gearjax model file (written by gearjax.model_to_toml); units are in the key names.\n"
    return header + tomli_w.dumps(_system_dict(system, description))
