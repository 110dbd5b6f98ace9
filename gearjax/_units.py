"""Units: every conversion between SI and the units at gearjax's edges, in one place.

Inside, gearjax computes in SI (m, kg, s, rad, N, Pa). Model files, ``--set`` names,
the command line and plots speak engineering units (rpm, mm, µm, degrees, mrad, GPa,
kN…), each named by the suffix of its key (``length_mm``, ``speed_rpm``). A factor
here is the SI value of one edge unit: ``value_si = value * FACTOR``.
"""

from __future__ import annotations

import math

# SI value of one unit of each edge quantity.
MM = 1e-3                  # m
UM = 1e-6                  # m
# Model files have always divided diameters by 1000 rather than multiplied them by 1e-3;
# the two differ in the last bit, and every built-in case's modes are pinned to the former.
MM_PER_M = 1e3
DEG = math.pi / 180        # rad
MRAD = 1e-3                # rad
RPM = math.pi / 30         # rad/s (2π rad per 60 s)
HZ = 2 * math.pi           # rad/s per Hz, for an angular frequency
GPA = 1e9                  # Pa
MPA = 1e6                  # Pa
KN = 1e3                   # N
KNM = 1e3                  # N m
GB = 1e9                   # bytes (decimal, as memory is reported)
# Mesh stiffness per face width: 1 N/(mm·µm) = 1e9 N/m² (ISO 6336's unit for c').
N_PER_MM_UM = 1e9          # N/m^2

# Unit name → SI factor. Names are those printed in messages and docs; "µm" and "um"
# are the same unit (model-file messages print "µm", key suffixes spell "um").
FACTORS: dict[str, float] = {
    "1": 1.0, "": 1.0,
    "m": 1.0, "mm": MM, "um": UM, "µm": UM,
    "rad": 1.0, "deg": DEG, "mrad": MRAD,
    "rad/s": 1.0, "rpm": RPM,
    "Pa": 1.0, "GPa": GPA, "MPa": MPA,
    "N": 1.0, "kN": KN, "N m": 1.0, "kN m": KNM,
    "kg": 1.0, "kg m^2": 1.0, "kg/m^3": 1.0,
    "N/m": 1.0, "N/m^2": 1.0, "N m/rad": 1.0, "N s/m": 1.0, "N m s/rad": 1.0,
    "Hz": 1.0, "s": 1.0, "N/(mm um)": N_PER_MM_UM,
}

# The unit of a parameter or model-file key is the suffix of its name; longer suffixes
# first, so that "_n_per_m2" is not read as "_n_per_m" and "_kg_m2" not as "_kg".
SUFFIX_UNITS: tuple[tuple[str, str], ...] = (
    ("_n_per_m2", "N/m^2"), ("_n_per_m", "N/m"), ("_um", "um"), ("_mm", "mm"), ("_deg", "deg"),
    ("_mrad", "mrad"), ("_rpm", "rpm"), ("_gpa", "GPa"), ("_kg_m2", "kg m^2"), ("_kg", "kg"),
    ("_nm", "N m"), ("_n_s_per_m", "N s/m"), ("_nm_per_rad", "N m/rad"),
    ("_nm_s_per_rad", "N m s/rad"), ("_kg_per_m3", "kg/m^3"),
)


def unit(name: str) -> str:
    """The unit of a parameter or key, read from its name's suffix ("1" when dimensionless)."""
    return next((u for suffix, u in SUFFIX_UNITS if name.endswith(suffix)), "1")


OUTPUT_UNITS: tuple[tuple[str, str], ...] = (
    ("_n_per_m", "N/m"), ("_m_per_n", "m/N"), ("_m_per_m", "1"), ("_hz", "Hz"), ("_deg", "deg"),
    ("_rpm", "rpm"), ("_s", "s"), ("_m", "m"), ("_n", "N"),
)
"""The SI units of output keys and CSV columns, by suffix (the longest first)."""


def output_unit(key: str) -> str:
    """The unit of an output key (``dte_rms_m``: m, ``rpm``: rpm), "1" for a ratio or a count."""
    return "rpm" if key == "rpm" else next((u for suffix, u in OUTPUT_UNITS if key.endswith(suffix)), "1")


def shown(unit_name: str) -> str:
    """A unit as messages print it (µm, not um)."""
    return {"um": "µm"}.get(unit_name, unit_name)


def factor(unit_name: str) -> float:
    """SI value of one ``unit_name``; an unknown unit is an error, never a silent 1."""
    try:
        return FACTORS[unit_name]
    except KeyError:
        raise ValueError(f"unknown unit {unit_name!r}; known: {', '.join(k for k in FACTORS if k)}") \
            from None


def to_si(value, unit_name: str):
    """``value`` given in ``unit_name``, in SI (works on floats, arrays and tracers)."""
    return value * factor(unit_name)


def from_si(value, unit_name: str):
    """The SI ``value`` in ``unit_name``."""
    return value / factor(unit_name)


def key_factor(name: str) -> float:
    """SI factor of the unit that the suffix of ``name`` implies."""
    return factor(unit(name))


# The speed and angle helpers below keep the operation order of the inline forms they
# replace (rpm·π/30, ω·30/π, np.degrees' x·(180/π)), so that results stay bit-identical;
# ``to_si``/``from_si`` multiply/divide by the factor, as the model files always did.
def rpm_to_rad_per_s(rpm):
    return rpm * math.pi / 30


def rad_per_s_to_rpm(omega):
    return omega * 30 / math.pi


def hz_to_rad_per_s(f):
    return f * HZ


def rad_per_s_to_hz(omega):
    return omega / HZ


def deg_to_rad(angle):
    return angle * DEG


def rad_to_deg(angle):
    return angle * (180 / math.pi)


def mm_to_m(x):
    return x * MM


def m_to_mm(x):
    return x / MM


def um_to_m(x):
    return x * UM


def m_to_um(x):
    return x / UM


# The SI unit of each edge unit, as the model constructors' messages name it.
SI_UNITS = {"mm": "m", "um": "m", "µm": "m", "deg": "rad", "mrad": "rad", "rpm": "rad/s", "GPa": "Pa",
            "MPa": "Pa", "kN": "N", "kN m": "N m", "1": ""}


def si_unit(unit_name: str) -> str:
    """The SI unit that ``unit_name`` converts to (itself when it is SI already)."""
    return SI_UNITS.get(unit_name, unit_name)
