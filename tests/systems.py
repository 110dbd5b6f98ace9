"""Reference systems for the tests, built in Python (independent of any case files).

- ``kahraman``: Case 1 of Yu et al. (2017), Table 1 (Kahraman et al. 1992), SPEC §11.
- ``kubo``: Case 2, Kubo's helical pair (Tables 3-4), SPEC §11, shaft layout "C".
- ``jeffcott``: a single overhung-disk rotor for the gyroscopic tests.
- ``pinned_shaft``: one shaft on very stiff lateral supports at both ends.

The paper's numbers used as truth by the tests are here too (``TABLE2_*``).
"""

from __future__ import annotations

import numpy as np

import gearjax as gj

KAHRAMAN_MATERIAL = dict(youngs_modulus=207.8e9, poisson_ratio=0.3, density=7806.0)
KUBO_MATERIAL = dict(youngs_modulus=206e9, poisson_ratio=0.3, density=7850.0)

# Inner diameters of the driven shaft's two segments for the readings of Table 1's
# "0 10" (SPEC §12 point 1); the team's choice is "both".
BORES = {"none": (0.0, 0.0), "one": (0.0, 0.010), "both": (0.010, 0.010)}


def kahraman(n=8, bore="both", lever="pitch", pressure_angle_deg=20.0, mesh_stiffness=1e8,
             driving_diameter=0.037, mounting_angle=0.0, speed=0.0):
    """Case 1 (SPEC §11): two 2 × 127 mm shafts, gears at mid-span, bearings at the ends.

    ``n`` elements per segment; ``bore`` one of ``BORES``; ``lever`` "pitch" or "base".
    """
    s1 = gj.Shaft(lengths=[0.127, 0.127], outer_diameters=[driving_diameter] * 2,
                  inner_diameters=[0.0, 0.0], elements=(n, n), name="driving shaft",
                  **KAHRAMAN_MATERIAL)
    s2 = gj.Shaft(lengths=[0.127, 0.127], outer_diameters=[0.037] * 2,
                  inner_diameters=list(BORES[bore]), elements=(n, n), name="driven shaft",
                  **KAHRAMAN_MATERIAL)
    gears = tuple(
        gj.Disk(mass=1.84, transverse_inertia=0.0009, polar_inertia=0.0018, shaft=j, node=n, name=nm)
        for j, nm in enumerate(("driving gear", "driven gear"))
    )
    kb = [1e9, 1e9, 0.0, 0.0, 0.0, 0.0]
    bearings = tuple(gj.Bearing(stiffness=kb, shaft=j, node=k) for j in (0, 1) for k in (0, 2 * n))
    pair = gj.GearPair(teeth=[28, 28], module=2 * 0.0445 / 28,
                       pressure_angle=np.radians(pressure_angle_deg), helix_angle=0.0,
                       face_width=0.02, driving=0, driven=1, mesh_stiffness=mesh_stiffness,
                       lever_radius=lever, mounting_angle=mounting_angle)
    return gj.System(shafts=(s1, s2), disks=gears, bearings=bearings, pairs=(pair,), speed=speed)


def kubo_pair(x=-0.21, **kw):
    """Kubo's helical pair (SPEC §11 Case 2), addendum referred to the transverse module."""
    args = dict(teeth=[50, 50], module=0.003, pressure_angle=np.radians(20.0),
                helix_angle=np.radians(25.323), face_width=0.02, driving=0, driven=1,
                addendum_modification=[x, x], stiffness_model="contact_length",
                stiffness_per_length=1.2e10, addendum_reference="transverse")
    args.update(kw)
    return gj.GearPair(**args)


def kubo(x=-0.21, n=4, mounting_angle=0.0, rotation=1, **pair_kw):
    """Case 2 with layout "C": overhang l3 (d1) | bearing | l1 (d2) | gear | l2 (d2) | bearing."""
    from gearjax._geometry import gear_blank_inertia

    segments = [(0.05, 0.0376), (0.1, 0.043), (0.1, 0.043)]
    shafts = tuple(
        gj.Shaft(lengths=[s[0] for s in segments], outer_diameters=[s[1] for s in segments],
                 inner_diameters=[0.0] * 3, elements=(n,) * 3, name=nm, **KUBO_MATERIAL)
        for nm in ("driving shaft", "driven shaft")
    )
    m, inertia, polar = gear_blank_inertia(50, 0.003, 0.02, 7850.0)
    gears = tuple(gj.Disk(mass=m, transverse_inertia=inertia, polar_inertia=polar, shaft=j,
                          node=2 * n, name=nm)
                  for j, nm in enumerate(("driving gear", "driven gear")))
    kb = [1e8, 1e8, 0.5e8, 1e6, 1e6, 0.0]
    bearings = tuple(gj.Bearing(stiffness=kb, shaft=j, node=k) for j in (0, 1) for k in (n, 3 * n))
    pair = kubo_pair(x, mounting_angle=mounting_angle, **pair_kw)
    return gj.System(shafts=shafts, disks=gears, bearings=bearings, pairs=(pair,), rotation=rotation)


def jeffcott(rotation=1, n=(4, 8), fixed_axial_torsion=False):
    """A steel shaft (0.2 m + 0.4 m, d = 25 mm) with a heavy disk 0.2 m from one bearing.

    The disk sits off mid-span so that the first bending modes tilt it and the
    gyroscopic moment splits them into forward and backward whirl.
    """
    shaft = gj.Shaft(lengths=[0.2, 0.4], outer_diameters=[0.025] * 2, inner_diameters=[0.0, 0.0],
                     elements=n, youngs_modulus=2.1e11, poisson_ratio=0.3, density=7800.0,
                     name="rotor")
    disk = gj.Disk(mass=5.0, transverse_inertia=0.02, polar_inertia=0.04, shaft=0, node=n[0])
    end = [1e8, 1e8, 0.0, 0.0, 0.0, 0.0]
    start = [1e8, 1e8, 1e8, 0.0, 0.0, 1e4] if fixed_axial_torsion else end
    bearings = (gj.Bearing(stiffness=start, shaft=0, node=0),
                gj.Bearing(stiffness=end, shaft=0, node=sum(n)))
    return gj.System(shafts=(shaft,), disks=(disk,), bearings=bearings, pairs=(), rotation=rotation)


def pinned_shaft(length, diameter, elements, support=1e11, axial=0.0, torsional=0.0,
                 youngs_modulus=2.1e11, poisson_ratio=0.3, density=7800.0):
    """One uniform solid shaft on lateral supports ``support`` [N/m] at both ends (no tilt
    restraint: pinned-pinned); ``axial`` and ``torsional`` stiffness at node 0 only."""
    shaft = gj.Shaft(lengths=[length], outer_diameters=[diameter], inner_diameters=[0.0],
                     elements=(elements,), youngs_modulus=youngs_modulus,
                     poisson_ratio=poisson_ratio, density=density)
    first = [support, support, axial, 0.0, 0.0, torsional]
    last = [support, support, 0.0, 0.0, 0.0, 0.0]
    bearings = (gj.Bearing(stiffness=first, shaft=0, node=0),
                gj.Bearing(stiffness=last, shaft=0, node=elements))
    return gj.System(shafts=(shaft,), disks=(), bearings=bearings, pairs=())


# Table 2 of Yu et al. (2017), Case 1 at 0 rpm [Hz] (SPEC §11).
TABLE2_PRESENT = np.array([559.57, 675.08, 676.67, 678.24, 2516.11, 3296.55, 3296.55, 3327.48,
                           3327.59, 6066.69, 6080.97, 6133.85, 6157.50])
TABLE2_REF11 = np.array([569.93, 675.14, 677.05, 679.11, 2516.56, 3294.67, 3294.67, 3341.30,
                         3341.30, 6051.07, 6058.55, 6071.44, 6099.14])
TABLE2_LABELS = (
    "coupled lateral-torsional",
    "1st lateral OLOA, driving shaft",
    "coupled lateral-torsional",
    "1st lateral OLOA, driven shaft",
    "coupled lateral-torsional",
    "2nd lateral LOA, driving shaft",
    "2nd lateral OLOA, driving shaft",
    "2nd lateral OLOA, driven shaft",
    "2nd lateral LOA, driven shaft",
    "3rd lateral OLOA, driving shaft",
    "coupled lateral-torsional",
    "3rd lateral OLOA, driven shaft",
    "coupled lateral-torsional",
)


def two_stage(teeth=(20, 40, 20, 40), n=4, torque=150.0, stiffness_model="contact_length",
              k0=(1.2e10, 1.2e10), eccentricity_um=(0.0, 0.0, 0.0, 0.0), helix_deg=15.0,
              intermediate_modulus=206e9, bearing=1e8, speed_rpm=1000.0, shaft_modulus=None):
    """A two-stage reducer on Kubo's shafts (SPEC §14): input shaft → stage 1 (module 3 mm)
    → intermediate shaft, its second gear → stage 2 (module 4 mm, mounted at 60°) → output
    shaft. Gears g1 (input), g2 and g3 (intermediate, compound), g4 (output); blanks of the
    pitch diameter. ``k0`` per stage [N/m²], or [N/m] with ``stiffness_model="constant"``;
    ``shaft_modulus`` [Pa], if given, every shaft's Young's modulus."""
    from gearjax._geometry import gear_blank_inertia

    segments = [(0.05, 0.0376), (0.1, 0.043), (0.1, 0.043)]
    shafts = tuple(
        gj.Shaft(lengths=[s[0] for s in segments], outer_diameters=[s[1] for s in segments],
                 inner_diameters=[0.0] * 3, elements=(n,) * 3, name=nm,
                 **{**KUBO_MATERIAL, **({"youngs_modulus": intermediate_modulus} if j == 1 else {}),
                    **({"youngs_modulus": shaft_modulus} if shaft_modulus else {})})
        for j, nm in enumerate(("input", "intermediate", "output")))
    modules = (0.003, 0.003, 0.004, 0.004)
    places = ((0, 2 * n), (1, 2 * n), (1, 3 * n - 1), (2, 3 * n - 1))
    disks = []
    for k, (z, (j, node)) in enumerate(zip(teeth, places)):
        m, inertia, polar = gear_blank_inertia(z, modules[k], 0.02, 7850.0)
        disks.append(gj.Disk(mass=m, transverse_inertia=inertia, polar_inertia=polar, shaft=j,
                             node=node, eccentricity=eccentricity_um[k] * 1e-6, name=f"g{k + 1}"))
    kb = [bearing, bearing, 0.5 * bearing, 1e6, 1e6, 0.0]
    bearings = tuple(gj.Bearing(stiffness=kb, shaft=j, node=k, name=f"b{j}{k}")
                     for j in range(3) for k in (n, 3 * n))
    key = "mesh_stiffness" if stiffness_model == "constant" else "stiffness_per_length"
    common = dict(pressure_angle=np.radians(20.0), helix_angle=np.radians(helix_deg),
                  face_width=0.02, stiffness_model=stiffness_model)
    pairs = (gj.GearPair(teeth=teeth[:2], module=0.003, driving=0, driven=1, name="stage1",
                         **{key: k0[0]}, **common),
             gj.GearPair(teeth=teeth[2:], module=0.004, driving=2, driven=3, name="stage2",
                         mounting_angle=np.radians(60.0), **{key: k0[1]}, **common))
    return gj.System(shafts=shafts, disks=tuple(disks), bearings=bearings, pairs=pairs,
                     speed=speed_rpm * np.pi / 30, torque=torque)


MESH_OSCILLATOR = dict(kg=2e7, polar_inertia=0.03, teeth=30, module=0.003, mesh_ratio=0.05)
"""The torsional mesh oscillator of Kahraman & Singh (1990) as a gearjax model
(``mesh_oscillator``): a spur pair with constant kg on short, stiff shafts and bearings."""


def mesh_oscillator(*, torque=10.0, error=1e-6, backlash=2.5e-6, contact="backlash", rpm=1000.0,
                    smoothing=1e-8, bearing=2e10, kg=MESH_OSCILLATOR["kg"],
                    mesh_ratio=MESH_OSCILLATOR["mesh_ratio"], stiffness_model="constant"):
    """Two 30-tooth, 3 mm spur gears (Ip = 0.03 kg m²) each at one end of a one-element shaft
    0.1 m long and 0.1 m thick with a collar (Ip = 0.03 kg m²) at the other end, bearings of
    ``bearing`` [N/m] at both ends, the mesh damper ζm = ``mesh_ratio``, a harmonic
    transmission error of amplitude ``error`` [m] at the mesh frequency and ``torque`` [N m].
    Gears and collars are made heavy (200 kg, 5 kg m² about a diameter), so that the stiff
    parts' modes stay within 20× the mesh mode and the time engine takes a few thousand
    steps per run. The gear centres' motion and the shafts' torsion hold about 1e-3 of the
    mesh mode's energy, so the model is the one-degree-of-freedom
    m_e ẍ + c ẋ + kg f(x − ē) = F̄ with m_e = I/(2 Rb²), I the polar inertia of a shaft
    line (``line_inertia``), to that order (docs/theory.md §15.4)."""
    shafts = tuple(gj.Shaft(lengths=[0.1], outer_diameters=[0.1], inner_diameters=[0.0], elements=(1,),
                            name=name, youngs_modulus=2.1e11, poisson_ratio=0.3, density=7800.0)
                   for name in ("driving shaft", "driven shaft"))
    inertia = MESH_OSCILLATOR["polar_inertia"]
    disks = tuple(gj.Disk(mass=200.0, transverse_inertia=5.0, polar_inertia=ip, shaft=j, node=k, name=name)
                  for (j, k), ip, name in zip(((0, 0), (1, 0), (0, 1), (1, 1)), (inertia, inertia) + COLLARS,
                                              ("driving gear", "driven gear", "collar 1", "collar 2")))
    bearings = tuple(gj.Bearing(stiffness=[bearing, bearing, 0, 0, 0, 0],
                                damping=[2e5, 2e5, 0, 2e3, 2e3, 0], shaft=j, node=k)
                     for j in (0, 1) for k in (0, 1))
    z = MESH_OSCILLATOR["teeth"]
    pair = gj.GearPair(teeth=[z, z], module=MESH_OSCILLATOR["module"], pressure_angle=np.radians(20.0),
                       helix_angle=0.0, face_width=0.02, driving=0, driven=1, mesh_stiffness=kg,
                       stiffness_per_length=kg / 0.02 / 1.6, stiffness_model=stiffness_model,
                       profile_errors=(gj.HarmonicProfile(amplitude=error, form="transmission"),
                                       gj.HarmonicProfile()),
                       contact=contact, backlash=backlash, contact_smoothing=smoothing)
    return gj.System(shafts=shafts, disks=disks, bearings=bearings, pairs=(pair,),
                     speed=rpm * np.pi / 30, torque=torque,
                     damping=gj.Damping(mesh_ratio=mesh_ratio, model="mesh"))


COLLARS = (0.03, 0.02)
"""The collars' polar inertias [kg m²]: unequal, so that each shaft's twist moves the mesh
(equal ones have a twist mode with δ = 0, which no damper reaches)."""


def line_inertia():
    """The polar inertias [kg m²] of ``mesh_oscillator``'s two shaft lines: gear, collar and
    the shaft's ρ π d⁴ L / 32."""
    return np.array(COLLARS) + MESH_OSCILLATOR["polar_inertia"] + 7800.0 * np.pi * 0.1**4 * 0.1 / 32
