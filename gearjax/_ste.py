"""Static transmission error and mesh stiffness over one mesh cycle (docs/theory.md §7, §8,
§9.6, §10.2).

Over one mesh cycle of a pair — the driving gear turning 360°/Z1, the mesh position ξ
running over one transverse base pitch (ξ = Rb1·φ1, docs/theory.md §7.1) — three curves:

- the mesh stiffness kg(ξ) = k0·L(ξ) [N/m] (Eq. 27, §7.1–7.2);
- the unloaded static transmission error ē(ξ) [m], the contact-length-weighted mean of the
  profile errors and misalignment over the contact lines (Eq. 19, 25, §8.1);
- the loaded static transmission error V0ᵀu(ξ) [m] (the DTE's definition, §10.2), u the
  static deflection with the mesh stiffness frozen at that phase:

      [K̄ + (kg(ξ) − k̄g)·V0·V0ᵀ]·u = F0 + kg(ξ)·ē(ξ)·V0          (Eq. 22 without inertia)

with their mesh-order harmonics. The engine's own mesh state (``_dynamics.contact_state``)
gives kg and ē, and its static part (``_dynamics.reduce``, §9.6) the deflection.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _traced as traced
from ._assembly import assemble, bearing_xy_dofs, pair_state
from ._dynamics import (
    _static_coefficients,
    check_supports,
    contact_state,
    mode_count,
    reduce,
    undamped_spectrum,
)
from ._excitation import check_line_count
from ._simulate import pair_names
from ._study import pair_index
from ._units import m_to_um, rad_to_deg
from ._validation import ModelError, check_range

MIN_SAMPLES = 4
"""The fewest samples per mesh cycle: a mean and one harmonic below the Nyquist order."""

HARMONIC_KEYS = ("mesh_stiffness", "unloaded_ste", "loaded_ste")
"""The curves whose mesh-order harmonics are reported, and the stems of their keys."""

NEGLIGIBLE = 1e-10
"""Harmonic amplitudes below this fraction of a curve's largest magnitude are rounding."""

_UNITS = {"mesh_stiffness": "n_per_m", "unloaded_ste": "m", "loaded_ste": "m"}


def loaded_approach(kg, error, mean_kg, static_approach, compliance):
    """V0ᵀu [m] of [K̄ + (kg − k̄g)·V0V0ᵀ]·u = F0 + kg·ē·V0 (Sherman–Morrison).

    With the static approach δs = V0ᵀK̄⁺F0 (docs/theory.md §9.6) and the compliance along the
    mesh c = V0ᵀK̄⁺V0 [m/N] of the mean system, the rank-one change of the mesh stiffness
    gives exactly

        V0ᵀu = (δs + kg·ē·c) / (1 + (kg − k̄g)·c).

    On free torsion (kθzθz = 0) the mesh carries F = T1/(Rb1·cos βE) whatever kg, c = 1/k̄g
    and this is V0ᵀu = ē − F/kg (§10.2–10.3).
    """
    return (static_approach + kg * error * compliance) / (1.0 + (kg - mean_kg) * compliance)


def mesh_order_harmonics(signal, count: int):
    """Amplitudes and phases [deg] of the mesh orders 1…``count`` of ``signal``, sampled at
    equal steps over one whole mesh cycle (endpoint excluded):

        x(φ) = x̄ + Σ_k A_k·sin(2π·k·φ/φm + θ_k)

    the convention of the model's harmonic profile errors (docs/theory.md §8.2), so that an
    error A·sin(2π·n·ξ/pbt + φ0) reads back as A_n = A, θ_n = φ0. An order whose amplitude is
    rounding (below ``NEGLIGIBLE`` of the signal's largest magnitude) has no phase: 0 is given.
    """
    x = np.asarray(signal, float)
    spectrum = np.fft.rfft(x)[1:count + 1] * (2.0 / x.shape[0])
    amplitude = np.abs(spectrum)
    phase = (np.degrees(np.angle(spectrum)) + 270.0) % 360.0 - 180.0
    return amplitude, np.where(amplitude > NEGLIGIBLE * np.max(np.abs(x)), phase, 0.0)


@functools.partial(traced.jit, static_argnums=(2, 3, 4))
def _curves(system, xi, p: int, n_rigid: int, n_flexible: int):
    # Every flexible mode is kept, so the static solves below are exact; the residual
    # vectors that ``bearing_ritz`` chooses do not arise.
    reduced = reduce(system, n_rigid, n_flexible, False)
    mesh_vector = assemble(system).mesh_vectors[p]
    coefficients = _static_coefficients(reduced.modes, reduced.frequencies, mesh_vector,
                                        bearing_xy_dofs(system), reduced.cross_skew)
    compliance = reduced.mesh_modal[p] @ coefficients
    kg, error = jax.vmap(lambda x: contact_state(reduced, p, x))(xi)
    loaded = loaded_approach(kg, error, reduced.mean_kg[p], reduced.static_approach[p], compliance)
    return kg, error, loaded


@dataclass(frozen=True)
class StaticTransmissionError:
    """One mesh cycle of pair ``pair``: curves over ``roll_angle_deg`` (the driving gear's
    roll angle from the instant a contact line enters the path of contact, docs/theory.md
    §7.2), and each curve's mesh orders 1…N (``order``) as amplitude and phase [deg] of
    x̄ + Σ A_k sin(2π·k·φ/φm + θ_k) (``mesh_order_harmonics``).

    The loaded STE is V0ᵀu, the DTE's sign (§10.2): a driving torque makes it negative.
    """

    pair: str
    teeth: int
    torque_nm: float
    roll_angle_deg: np.ndarray
    mesh_stiffness_n_per_m: np.ndarray
    unloaded_ste_m: np.ndarray
    loaded_ste_m: np.ndarray
    order: np.ndarray
    mesh_stiffness_amplitude_n_per_m: np.ndarray
    mesh_stiffness_phase_deg: np.ndarray
    unloaded_ste_amplitude_m: np.ndarray
    unloaded_ste_phase_deg: np.ndarray
    loaded_ste_amplitude_m: np.ndarray
    loaded_ste_phase_deg: np.ndarray

    @property
    def mesh_cycle_deg(self) -> float:
        """One mesh cycle of the driving gear, 360°/Z1 [deg]."""
        return 360.0 / self.teeth

    @property
    def mean_mesh_stiffness_n_per_m(self) -> float:
        return float(np.mean(self.mesh_stiffness_n_per_m))

    @property
    def mesh_stiffness_pp_n_per_m(self) -> float:
        return float(np.ptp(self.mesh_stiffness_n_per_m))

    @property
    def unloaded_ste_pp_m(self) -> float:
        return float(np.ptp(self.unloaded_ste_m))

    @property
    def loaded_ste_pp_m(self) -> float:
        return float(np.ptp(self.loaded_ste_m))

    @property
    def loaded_ste_mean_m(self) -> float:
        return float(np.mean(self.loaded_ste_m))

    def harmonics(self) -> dict:
        """The harmonics table: ``order`` and each curve's amplitude and phase, unit-named."""
        table = {"order": self.order.tolist()}
        for stem in HARMONIC_KEYS:
            for part in (f"amplitude_{_UNITS[stem]}", "phase_deg"):
                table[f"{stem}_{part}"] = getattr(self, f"{stem}_{part}").tolist()
        return table

    def csv_columns(self) -> dict:
        """One row per sample: the roll angle and the three curves."""
        return {key: getattr(self, key) for key in
                ("roll_angle_deg", "mesh_stiffness_n_per_m", "unloaded_ste_m", "loaded_ste_m")}

    def to_json(self) -> dict:
        return {"pair": self.pair, "teeth": self.teeth, "torque_nm": self.torque_nm,
                "mesh_cycle_deg": self.mesh_cycle_deg,
                **{k: np.asarray(v).tolist() for k, v in self.csv_columns().items()},
                "mean_mesh_stiffness_n_per_m": self.mean_mesh_stiffness_n_per_m,
                "mesh_stiffness_pp_n_per_m": self.mesh_stiffness_pp_n_per_m,
                "unloaded_ste_pp_m": self.unloaded_ste_pp_m,
                "loaded_ste_pp_m": self.loaded_ste_pp_m,
                "loaded_ste_mean_m": self.loaded_ste_mean_m,
                "harmonics": self.harmonics()}

    def to_xarray(self):
        """The curves over ``roll_angle_deg`` and the harmonics over ``order`` as an
        ``xarray.Dataset`` (xarray is optional: ``pip install xarray``), each with ``units``."""
        from ._files import dataset

        curves, table = self.csv_columns(), self.harmonics()
        coords = {"roll_angle_deg": curves.pop("roll_angle_deg"), "order": table.pop("order")}
        return dataset({**curves, **table}, lambda k, _: ("roll_angle_deg",) if k in curves else ("order",),
                       coords, {"pair": self.pair, "teeth": self.teeth, "torque_nm": self.torque_nm})

    def table(self, model: str) -> str:
        """The text ``gearjax ste`` prints: the means and peak-to-peaks, then the harmonics."""
        n = self.roll_angle_deg.shape[0]
        lines = [f"model: {model}, pair '{self.pair}' ({self.teeth} teeth on the driving gear): one "
                 f"mesh cycle = {self.mesh_cycle_deg:.6g} deg of roll, {n} samples, "
                 f"T1 = {self.torque_nm:g} N m",
                 f"{'mean mesh stiffness':<34} {1e-6 * self.mean_mesh_stiffness_n_per_m:>12.4f} N/µm",
                 f"{'mesh stiffness peak-to-peak':<34} {1e-6 * self.mesh_stiffness_pp_n_per_m:>12.4f} N/µm",
                 f"{'STE peak-to-peak, unloaded':<34} {m_to_um(self.unloaded_ste_pp_m):>12.4f} µm",
                 f"{'STE peak-to-peak, loaded':<34} {m_to_um(self.loaded_ste_pp_m):>12.4f} µm",
                 f"{'STE mean, loaded (V0ᵀu)':<34} {m_to_um(self.loaded_ste_mean_m):>12.4f} µm",
                 "mesh-order harmonics, x̄ + Σ A sin(2π k φ/φm + θ):",
                 f"{'order':>5} {'kg [N/µm]':>11} {'θ [deg]':>8} {'unloaded [µm]':>14} {'θ [deg]':>8} "
                 f"{'loaded [µm]':>12} {'θ [deg]':>8}"]
        kg, unloaded, loaded = (1e-6 * self.mesh_stiffness_amplitude_n_per_m,
                                m_to_um(self.unloaded_ste_amplitude_m), m_to_um(self.loaded_ste_amplitude_m))
        for k, order in enumerate(self.order):
            lines.append(f"{order:>5d} {kg[k]:>11.4f} {self.mesh_stiffness_phase_deg[k]:>8.1f} "
                         f"{unloaded[k]:>14.4f} {self.unloaded_ste_phase_deg[k]:>8.1f} "
                         f"{loaded[k]:>12.4f} {self.loaded_ste_phase_deg[k]:>8.1f}")
        return "\n".join(lines)

    def figure(self, title: str | None = None):
        """kg and the STEs over the roll angle, and the STE harmonics by mesh order."""
        from ._plot import ste_figure

        return ste_figure(self, title=title)


def _check_count(name: str, value, least: int, most: int | None = None, why: str = ""):
    valid = (f"integer {least} to {most}" if most is not None else f"integer >= {least}") + why
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
        raise ModelError(f"{name} = {value!r} is not an integer; valid range: {valid}")
    if value < least or (most is not None and value > most):
        raise ModelError(f"{name} = {value} is out of range; valid range: {valid}")


def static_transmission_error(system, pair: str | None = None, samples: int = 256,
                              torque: float | None = None,
                              harmonics: int = 10) -> StaticTransmissionError:
    """Mesh stiffness and static transmission error over one mesh cycle (docs/theory.md
    §7–8, §10.2).

    **Arguments**
    - ``system``: a ``System`` with at least one gear pair.
    - ``pair``: the pair's name (a gear train; ``gearjax geometry`` lists them), None: the
      first. In a train the other pairs keep their mean stiffness and no error.
    - ``samples``: equally spaced mesh phases over the cycle (endpoint excluded), >= 4.
    - ``torque``: the input torque T1 [N·m] of the loaded STE; None: the model's.
    - ``harmonics``: mesh orders 1…N reported, N below the Nyquist order (samples − 1)/2.

    The unloaded STE ē holds the profile errors and misalignment; the gears' eccentricities,
    whose error turns once per revolution, not per mesh cycle (§8.4), are left out.
    Raises ``ModelError`` for bad arguments before anything is compiled, and, after the
    eigenvalue survey, for a design without a static solution (``_dynamics.check_supports``).
    """
    if not system.pairs:
        raise ModelError("the model has no gear pair: the static transmission error needs one")
    _check_count("samples", samples, MIN_SAMPLES)
    _check_count("harmonics", harmonics, 1, (samples - 1) // 2,
                 f" (below the Nyquist order of {samples} samples)")
    p = pair_index(system, pair)
    if torque is not None:
        check_range("torque", torque, unit="N m")
        system = eqx.tree_at(lambda s: s.torque, system, jnp.asarray(torque, dtype=float))
    gear_pair = system.pairs[p]
    geometry, _, _ = pair_state(system, gear_pair)
    check_line_count(geometry, f"pair '{gear_pair.name}'")
    survey = undamped_spectrum(system)
    check_supports(system, survey)
    n_rigid, n_flexible = mode_count(system, math.inf, survey)
    xi = float(geometry.base_pitch) * np.arange(samples) / samples
    kg, error, loaded = (np.asarray(x, float) for x in _curves(system, jnp.asarray(xi), p, n_rigid,
                                                                n_flexible))
    tables = {}
    for stem, curve in zip(HARMONIC_KEYS, (kg, error, loaded)):
        tables[f"{stem}_amplitude_{_UNITS[stem]}"], tables[f"{stem}_phase_deg"] = \
            mesh_order_harmonics(curve, harmonics)
    return StaticTransmissionError(
        pair=pair_names(system)[p], teeth=int(round(float(gear_pair.teeth[0]))),
        torque_nm=float(system.torque),
        roll_angle_deg=np.asarray(rad_to_deg(xi / float(geometry.base_radii[0])), float),
        mesh_stiffness_n_per_m=kg, unloaded_ste_m=error, loaded_ste_m=loaded,
        order=np.arange(1, harmonics + 1), **tables)
