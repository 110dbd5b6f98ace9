"""Frequency response functions of the time-invariant model (docs/theory.md §9, §10; docs/analyses.md).

The mesh sits at its mean stiffness k̄g, so Eq. 22 is linear and time-invariant, and a
harmonic excitation X̂·e^{iωt} has the steady state that solves, in the flexible modal
coordinates of ``_dynamics.reduce`` (docs/theory.md §9.6–9.7, the residual vectors included),

    Z(ω, Ω) η̂ = f̂,    Z = Λ + PᵀSP − ω² I + iω (D₀ + Ω g),

D₀ the reduced damping at rest (Rayleigh, mesh damper and bearings, docs/theory.md §9.4),
g = Φᵀ G₁ Φ the gyroscopic matrix per rad/s of the input shaft (G is linear in the speed,
docs/theory.md §9.1) and PᵀSP the bearings' skew stiffness. One dense complex solve per
frequency, vmapped. Two excitations:

- ``frf``: a unit static transmission error ē at one mesh, the force k̄g·ē along V0
  (docs/theory.md §6, §9.1): the DTE receptance H_δ = DTE/ē, the mesh force per unit error
  and the DTE per unit mesh force, over frequency at one speed;
- ``unbalance_response``: each gear's mass eccentricity, the rotating force m·e·Ω² at its
  shaft's 1× frequency (Eq. 30's centrifugal term, docs/theory.md §9.3), over speed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from . import _traced as traced
from ._assembly import assemble, bearing_skew, bearing_xy_dofs, without_skew
from ._dynamics import check_supports, cross_coupled, mode_count, reduce, undamped_spectrum
from ._files import dataset
from ._modal import gyroscopic_modes, mass_normalised_modes, natural_frequencies, shaft_hz_per_rpm
from ._simulate import mesh_frequencies, output_rows, pair_names
from ._steady import at_speed
from ._study import pair_index
from ._units import hz_to_rad_per_s, rad_per_s_to_rpm, rpm_to_rad_per_s
from ._validation import ModelError, check_range

DEFAULT_POINTS = 1001
"""Frequencies of the default axis (``default_frequencies``): about 7 points per half-power
band of a 2 %-damped mode at a tenth of the range."""

RANGE_FACTOR = 1.5
"""The default axis ends at 1.5 × its highest mode, past that mode's resonance."""

MESH_SHARE = 0.05
"""A mode carrying at least 5 % of the mesh's static compliance is on the default axis."""

MIN_CUTOFF_HZ = 2000.0
"""The retained modes reach at least 2 kHz and twice the highest frequency of the analysis,
the dynamics' own rule (``_simulate.plan``); the residual vectors carry the rest statically."""

UNIT_ECCENTRICITY_M = 1e-6
"""The eccentricity of every gear when the model has none: 1 µm, the unit of the model
file's ``eccentricity_um`` (the response is linear in it)."""

MAX_ECCENTRICITY_M = 0.01
"""A disk's valid eccentricity (``_model.Disk``: a small run-out, Eq. 17–18)."""


@functools.partial(jax.jit, static_argnums=(1, 2, 3))
def _reduction(system, n_rigid: int, n_keep: int, bearing_ritz: bool):
    """``_dynamics.reduce`` at rest, and g = Φᵀ G₁ Φ per rad/s of the input shaft."""
    r = reduce(at_speed(system, jnp.asarray(0.0)), n_rigid, n_keep, bearing_ritz)
    return r, r.modes.T @ assemble(at_speed(system, jnp.asarray(1.0))).gyroscopic @ r.modes


def dynamic_stiffness(reduced, gyroscopic, omega, speed):
    """Z(ω, Ω) = Λ + PᵀSP − ω² I + iω (D₀ + Ω g) of the retained coordinates: ``reduced`` at
    rest, ``gyroscopic`` g per rad/s, ``omega`` ω [rad/s], ``speed`` Ω of the input shaft."""
    n = reduced.frequencies.shape[0]
    stiffness = jnp.diag(reduced.frequencies**2) + reduced.cross_rows.T @ (
        reduced.cross_skew @ reduced.cross_rows)
    return stiffness - omega**2 * jnp.eye(n) + 1j * omega * (reduced.damping + speed * gyroscopic)


@traced.jit
def harmonic_response(reduced, gyroscopic, omegas, speeds, loads):
    """η̂ of Z(ω, Ω) η̂ = f̂ at each (ω, Ω, f̂) of ``omegas``, ``speeds`` (m,) and ``loads``
    (m, n, k): a dense complex solve per point, vmapped."""
    return jax.vmap(lambda w, s, f: jnp.linalg.solve(dynamic_stiffness(reduced, gyroscopic, w, s), f))(
        omegas, speeds, loads.astype(complex))


POINT_CHUNK = 64
"""``_solve`` pads the points to a multiple of 64: one compiled shape for most calls."""


def _solve(reduced, gyroscopic, omegas, speeds, loads) -> np.ndarray:
    """``harmonic_response`` of concrete points, padded with copies of the last to a multiple
    of ``POINT_CHUNK`` and cut back."""
    m = len(omegas)
    take = np.minimum(np.arange(-(-m // POINT_CHUNK) * POINT_CHUNK), m - 1)
    eta = harmonic_response(reduced, gyroscopic, jnp.asarray(omegas)[take], jnp.asarray(speeds)[take],
                            jnp.asarray(loads)[take])
    return np.asarray(eta)[:m]


_output_rows = traced.jit(output_rows)


@traced.jit
def _whirl_hz(frequencies, gyroscopic):
    """``_modal.gyroscopic_modes``' frequencies [Hz] of η̈ + g η̇ + diag(ω²) η = 0."""
    return gyroscopic_modes(frequencies**2, jnp.eye(frequencies.shape[0]), gyroscopic)[0] / (2 * jnp.pi)


def _natural_hz(system, reduced, gyroscopic, n_rigid: int) -> np.ndarray:
    """The flexible natural frequencies [Hz] at the system's speed: the undamped gyroscopic
    modes of the retained coordinates (``_modal.gyroscopic_modes``; below the cut-off, where
    the retained modes are the system's); with cross-coupled bearings the damped ones of
    ``_modal.natural_frequencies``."""
    if cross_coupled(system):
        return np.asarray(natural_frequencies(system))[n_rigid:]
    return np.asarray(_whirl_hz(reduced.frequencies, system.speed * gyroscopic))


def _phase_deg(h):
    return np.degrees(np.angle(h))


def _cutoff(system, top_hz: float, cutoff_hz) -> float:
    """``cutoff_hz``, else 2 × the higher of the mesh frequencies and ``top_hz``, ≥ 2 kHz."""
    if cutoff_hz is not None:
        return float(cutoff_hz)
    mesh = float(np.max(mesh_frequencies(system, float(system.speed))))
    return max(2.0 * max(mesh, top_hz), MIN_CUTOFF_HZ)


def _speed(system, rpm):
    """``system`` at ``rpm`` (None: its own speed), checked finite and ≥ 0."""
    if rpm is None:
        return system
    check_range("rpm", rpm, 0.0, unit="rpm")
    return at_speed(system, jnp.asarray(rpm_to_rad_per_s(float(rpm))))


def _survey(system):
    """The spectrum of a concrete ``system`` whose loads reach no free mode
    (``_dynamics.check_supports``)."""
    survey = undamped_spectrum(system)
    check_supports(system, survey)
    return survey


@traced.jit
def mesh_compliance_shares(system):
    """Per pair and mode, k̄g (V0ᵀφ_k)²/ω_k²: mode k's share of the mesh's static receptance
    H_δ(0) = Σ_k k̄g (V0ᵀφ_k)²/ω_k² (φ mass-normalised, K̄'s symmetric part as in ``reduce``),
    with the eigenvalues ω_k² ascending; rigid modes, V0ᵀφ = 0 (docs/theory.md §9.5), give 0."""
    mats = assemble(system)
    stiffness = without_skew(mats.total_stiffness(), bearing_xy_dofs(system), bearing_skew(system)[0])
    lam, phi = mass_normalised_modes(mats.mass, stiffness)
    energy = mats.mean_mesh_stiffness[:, None] * (mats.mesh_vectors @ phi) ** 2
    positive = lam > 1e-300
    return lam, jnp.where(positive, energy / jnp.where(positive, lam, 1.0), 0.0)


def default_frequencies(system, p: int, survey) -> np.ndarray:
    """``DEFAULT_POINTS`` from 0 to ``RANGE_FACTOR`` × the higher of the highest mode below
    the dynamics' cut-off (``_cutoff``) and the highest mode with ``MESH_SHARE`` of pair
    ``p``'s static compliance (``mesh_compliance_shares``): the mesh-dominated modes, which
    may lie above the cut-off, are on the axis."""
    lam, shares = (np.asarray(x) for x in mesh_compliance_shares(system))
    hz = np.sqrt(np.clip(lam[survey.rigid.count:], 0.0, None)) / (2 * np.pi)
    shares = shares[p, survey.rigid.count:]
    below = hz[hz < _cutoff(system, 0.0, None)]
    dominant = hz[(shares > 0) & (shares >= MESH_SHARE * shares.sum())]
    top = np.concatenate([hz[:1], below[-1:], dominant[-1:]]).max()
    return np.linspace(0.0, RANGE_FACTOR * top, DEFAULT_POINTS)


@dataclass(frozen=True)
class FrequencyResponse:
    """The mesh's frequency response functions at one speed (docs/analyses.md).

    ``frequency_hz`` the axis [Hz]; complex, per unit harmonic static transmission error ē at
    pair ``pair``: ``dte_per_error`` H_δ = DTE/ē [m/m] and ``mesh_force_per_error_n_per_m``
    F/ē = k̄g·(1 − H_δ) − iω·c·H_δ [N/m] (docs/theory.md §10.3); ``dte_per_force_m_per_n``
    the DTE per unit force along V0, H_δ/k̄g [m/N]. ``natural_frequencies_hz`` the flexible
    (gyroscopic, undamped) natural frequencies at ``rpm`` within the axis; ``retained_modes``
    the flexible modes below ``cutoff_hz`` (plus the residual vectors).
    """

    rpm: float
    pair: str
    frequency_hz: np.ndarray
    dte_per_error: np.ndarray
    mesh_force_per_error_n_per_m: np.ndarray
    dte_per_force_m_per_n: np.ndarray
    mean_mesh_stiffness_n_per_m: float
    natural_frequencies_hz: np.ndarray
    retained_modes: int
    cutoff_hz: float

    @property
    def dte_per_error_amplitude_m_per_m(self) -> np.ndarray:
        return np.abs(self.dte_per_error)

    @property
    def dte_per_error_phase_deg(self) -> np.ndarray:
        return _phase_deg(self.dte_per_error)

    @property
    def mesh_force_per_error_amplitude_n_per_m(self) -> np.ndarray:
        return np.abs(self.mesh_force_per_error_n_per_m)

    @property
    def mesh_force_per_error_phase_deg(self) -> np.ndarray:
        return _phase_deg(self.mesh_force_per_error_n_per_m)

    @property
    def dte_per_force_amplitude_m_per_n(self) -> np.ndarray:
        return np.abs(self.dte_per_force_m_per_n)

    @property
    def dte_per_force_phase_deg(self) -> np.ndarray:
        return _phase_deg(self.dte_per_force_m_per_n)

    @property
    def peak_hz(self) -> float:
        """The frequency of the largest |H_δ| on the axis [Hz]."""
        return float(self.frequency_hz[np.argmax(self.dte_per_error_amplitude_m_per_m)])

    def csv_columns(self) -> dict:
        return {"frequency_hz": self.frequency_hz,
                "dte_per_error_amplitude_m_per_m": self.dte_per_error_amplitude_m_per_m,
                "dte_per_error_phase_deg": self.dte_per_error_phase_deg,
                "dte_per_error_real_m_per_m": self.dte_per_error.real,
                "dte_per_error_imag_m_per_m": self.dte_per_error.imag,
                "mesh_force_per_error_amplitude_n_per_m": self.mesh_force_per_error_amplitude_n_per_m,
                "mesh_force_per_error_phase_deg": self.mesh_force_per_error_phase_deg,
                "dte_per_force_amplitude_m_per_n": self.dte_per_force_amplitude_m_per_n,
                "dte_per_force_phase_deg": self.dte_per_force_phase_deg}

    def _scalars(self) -> dict:
        """The analysis' settings and its peak: JSON keys and Dataset attributes alike."""
        return {"rpm": self.rpm, "pair": self.pair, "cutoff_hz": self.cutoff_hz,
                "retained_modes": self.retained_modes,
                "mean_mesh_stiffness_n_per_m": self.mean_mesh_stiffness_n_per_m,
                "peak_hz": self.peak_hz}

    def to_json(self) -> dict:
        return {**self._scalars(), "natural_frequencies_hz": self.natural_frequencies_hz.tolist(),
                **{k: np.asarray(v, float).tolist() for k, v in self.csv_columns().items()}}

    def to_xarray(self):
        """The functions over ``frequency_hz`` as an ``xarray.Dataset`` (xarray is an optional
        dependency), named as ``csv_columns`` names them (amplitude and phase, and H_δ's real
        and imaginary parts: netCDF stores no complex numbers), each with its ``units``;
        ``natural_frequencies_hz`` over ``natural``; the scalars of ``to_json`` as attributes."""
        columns = self.csv_columns()
        axis = columns.pop("frequency_hz")
        return dataset({**columns, "natural_frequencies_hz": self.natural_frequencies_hz},
                       lambda k, _: ("natural",) if k == "natural_frequencies_hz" else ("frequency_hz",),
                       {"frequency_hz": axis}, self._scalars())

    def table(self) -> str:
        amp = self.dte_per_error_amplitude_m_per_m
        lines = [f"DTE per unit static transmission error at pair '{self.pair}', {self.rpm:g} rpm "
                 f"(mean mesh stiffness {self.mean_mesh_stiffness_n_per_m:.6g} N/m; "
                 f"{self.retained_modes} modes below {self.cutoff_hz:g} Hz)",
                 f"  {self.frequency_hz[0]:g} to {self.frequency_hz[-1]:g} Hz, "
                 f"{len(self.frequency_hz)} points; largest |DTE/e| = {amp.max():.6g} m/m at "
                 f"{self.peak_hz:.6g} Hz",
                 f"{'natural frequency [Hz]':>24}  {'|DTE/e| there [m/m]':>20}  {'phase [deg]':>12}"]
        for f in self.natural_frequencies_hz:
            k = int(np.argmin(np.abs(self.frequency_hz - f)))
            lines.append(f"{f:>24.2f}  {amp[k]:>20.6g}  {self.dte_per_error_phase_deg[k]:>12.2f}")
        return "\n".join(lines)

    def figure(self, title: str | None = None):
        from ._plot import frf_figure

        return frf_figure(self, title)


def frf(system, hz=None, rpm=None, pair=None, cutoff_hz=None) -> FrequencyResponse:
    """Frequency response of the DTE to a harmonic unit static transmission error at a mesh.

    **Arguments**
    - ``system``: a ``System`` with at least one gear pair (concrete values).
    - ``hz``: the frequencies [Hz], finite and ≥ 0; default ``default_frequencies``: 0 to
      1.5 × the highest retained mode or mesh-dominated mode.
    - ``rpm``: the input-shaft speed [rpm] of the gyroscopic terms (default: the model's).
    - ``pair``: the excited and observed pair, by name (default: the first).
    - ``cutoff_hz``: keep the flexible modes below it, plus the residual vectors (default:
      twice the highest of the mesh frequencies and of ``hz``, at least 2 kHz).

    H_δ(ω) = k̄g·V0ᵀ Φ Z(ω, Ω)⁻¹ Φᵀ V0 (docs/theory.md §6, §9.1: the error enters as the force
    k̄g·ē·V0). Raises ``ModelError`` for bad input before anything is compiled.
    """
    if not system.pairs:
        raise ModelError("frf needs at least one gear pair")
    p = pair_index(system, pair)
    system = _speed(system, rpm)
    if hz is not None:
        hz = np.atleast_1d(np.asarray(hz, float))
        if hz.ndim != 1 or hz.size == 0:
            raise ModelError(f"hz has shape {hz.shape}; valid: one or more frequencies [Hz]")
        check_range("hz", hz, 0.0, unit="Hz")
    if cutoff_hz is not None:
        check_range("cutoff_hz", cutoff_hz, 0.0, lo_open=True, unit="Hz")
    survey = _survey(system)
    hz = default_frequencies(system, p, survey) if hz is None else hz
    cutoff = _cutoff(system, float(hz.max()), cutoff_hz)
    n_rigid, n_keep = mode_count(system, cutoff, survey)
    reduced, gyroscopic = _reduction(system, n_rigid, n_keep, cross_coupled(system))
    vector = reduced.mesh_modal[p]
    omegas = hz_to_rad_per_s(hz)
    eta = _solve(reduced, gyroscopic, omegas, np.full(hz.shape, float(system.speed)),
                 jnp.broadcast_to(vector[:, None], hz.shape + (vector.shape[0], 1)))[..., 0]
    per_force = eta @ np.asarray(vector)
    kg, c = float(reduced.mean_kg[p]), float(reduced.mesh_damping[p])
    per_error = kg * per_force
    natural = _natural_hz(system, reduced, gyroscopic, n_rigid)
    natural = natural[natural < cutoff]
    return FrequencyResponse(
        rpm=float(rad_per_s_to_rpm(float(system.speed))),
        pair=pair_names(system)[p],
        frequency_hz=hz,
        dte_per_error=per_error,
        mesh_force_per_error_n_per_m=kg * (1 - per_error) - 1j * omegas * c * per_error,
        dte_per_force_m_per_n=per_force,
        mean_mesh_stiffness_n_per_m=kg,
        natural_frequencies_hz=natural[(natural >= hz.min()) & (natural <= hz.max())],
        retained_modes=n_keep,
        cutoff_hz=cutoff,
    )


@dataclass(frozen=True)
class UnbalanceResponse:
    """The 1× response of each gear to its own mass eccentricity, over input-shaft speed.

    ``gears`` the disks of the pairs, by name, and ``pairs`` the pair whose frame (LOA, OLOA,
    docs/theory.md §10.4) and DTE each is reported in (its first); ``eccentricity_m`` per gear,
    ``assumed`` True when the model has none and every gear was given ``UNIT_ECCENTRICITY_M``.
    Per speed and gear: ``frequency_hz`` the gear shaft's 1× |Ω|/2π, ``force_n`` m·e·Ω², and the
    steady-state amplitudes [m] ``loa_amplitude_m``, ``oloa_amplitude_m`` of the gear centre and
    ``dte_amplitude_m`` of its pair's DTE. Each gear's response is to its own force alone.
    """

    rpm: np.ndarray
    gears: tuple[str, ...]
    pairs: tuple[str, ...]
    eccentricity_m: np.ndarray
    assumed: bool
    frequency_hz: np.ndarray
    force_n: np.ndarray
    loa_amplitude_m: np.ndarray
    oloa_amplitude_m: np.ndarray
    dte_amplitude_m: np.ndarray

    @property
    def note(self) -> str | None:
        if not self.assumed:
            return None
        return (f"the model has no gear eccentricity: every gear has a unit eccentricity of "
                f"{UNIT_ECCENTRICITY_M * 1e6:g} um (the response is linear in it)")

    def csv_columns(self) -> dict:
        columns = {"rpm": self.rpm}
        for g, name in enumerate(self.gears):
            columns.update({f"{name}_frequency_hz": self.frequency_hz[:, g],
                            f"{name}_force_n": self.force_n[:, g],
                            f"{name}_loa_amplitude_m": self.loa_amplitude_m[:, g],
                            f"{name}_oloa_amplitude_m": self.oloa_amplitude_m[:, g],
                            f"{name}_dte_amplitude_m": self.dte_amplitude_m[:, g]})
        return columns

    def to_json(self) -> dict:
        out = {"rpm": self.rpm.tolist(), "assumed_eccentricity": self.assumed,
               "gears": {name: {"pair": pair, "eccentricity_m": float(e),
                                "frequency_hz": self.frequency_hz[:, g].tolist(),
                                "force_n": self.force_n[:, g].tolist(),
                                "loa_amplitude_m": self.loa_amplitude_m[:, g].tolist(),
                                "oloa_amplitude_m": self.oloa_amplitude_m[:, g].tolist(),
                                "dte_amplitude_m": self.dte_amplitude_m[:, g].tolist()}
                         for g, (name, pair, e) in enumerate(zip(self.gears, self.pairs,
                                                                 self.eccentricity_m))}}
        return {**out, "note": self.note} if self.assumed else out

    def to_xarray(self):
        """The amplitudes over ``rpm`` × ``gear`` (the gears by name) as an ``xarray.Dataset``
        (xarray is an optional dependency), each with its ``units``; ``eccentricity_m`` and the
        coordinate ``pair`` over ``gear``; ``assumed_eccentricity`` (1: the unit eccentricity of
        ``note``, which is then an attribute too) an attribute."""
        per_gear = {"frequency_hz": self.frequency_hz, "force_n": self.force_n,
                    "loa_amplitude_m": self.loa_amplitude_m, "oloa_amplitude_m": self.oloa_amplitude_m,
                    "dte_amplitude_m": self.dte_amplitude_m, "pair": np.array(self.pairs, dtype=str),
                    "eccentricity_m": self.eccentricity_m}
        attrs = {"assumed_eccentricity": int(self.assumed), **({"note": self.note} if self.assumed else {})}
        return dataset(per_gear, lambda k, ndim: ("rpm", "gear")[2 - ndim:],
                       {"rpm": self.rpm, "gear": list(self.gears)}, attrs).set_coords("pair")

    def table(self) -> str:
        lines = [self.note] if self.assumed else []
        for g, (name, pair, e) in enumerate(zip(self.gears, self.pairs, self.eccentricity_m)):
            lines += [f"gear '{name}' (pair '{pair}'), eccentricity {e * 1e6:g} um: 1x amplitudes [um]",
                      f"{'speed [rpm]':>12}  {'1x [Hz]':>10}  {'LOA':>12}  {'OLOA':>12}  {'DTE':>12}"]
            for k, rpm in enumerate(self.rpm):
                lines.append(f"{rpm:>12.1f}  {self.frequency_hz[k, g]:>10.3f}  "
                             f"{1e6 * self.loa_amplitude_m[k, g]:>12.6g}  "
                             f"{1e6 * self.oloa_amplitude_m[k, g]:>12.6g}  "
                             f"{1e6 * self.dte_amplitude_m[k, g]:>12.6g}")
        return "\n".join(lines)

    def figure(self, title: str | None = None):
        from ._plot import unbalance_figure

        return unbalance_figure(self, title)


def _gears(system):
    """The disks of the pairs, in disk order, each with its first pair's index."""
    first = {}
    for p, pair in enumerate(system.pairs):
        for g in (pair.driving, pair.driven):
            first.setdefault(g, p)
    return sorted(first.items())


def unbalance_response(system, rpm, eccentricity_m=None, cutoff_hz=None) -> UnbalanceResponse:
    """Steady-state 1× response of each gear centre (LOA, OLOA) and of its pair's DTE to the
    gear's mass eccentricity, over input-shaft speeds ``rpm`` [rpm].

    **Arguments**
    - ``system``: a ``System`` with at least one gear pair (concrete values).
    - ``rpm``: input-shaft speeds [rpm], finite and ≥ 0.
    - ``eccentricity_m``: every gear's eccentricity [m], 0 to 0.01 m (default: the model's, for
      the gears that have one; a unit ``UNIT_ECCENTRICITY_M`` on every gear if none has).
    - ``cutoff_hz``: as in ``frf`` (default: twice the highest 1× and mesh frequency, ≥ 2 kHz).

    The force of gear d is m_d·e_d·Ω_d² turning with its shaft, (1, −i·sgn Ω_d)·e^{i|Ω_d|t} on
    the node's (x, y) (Eq. 30, docs/theory.md §9.3); the system is that at the speed, its
    gyroscopic matrix included. The coupling terms of Eq. 28 and the eccentricity's
    transmission error (Eq. 17–18) are not in this linear response (docs/analyses.md).
    """
    if not system.pairs:
        raise ModelError("unbalance needs at least one gear pair")
    rpm = np.atleast_1d(np.asarray(rpm, float))
    if rpm.ndim != 1 or rpm.size == 0:
        raise ModelError(f"rpm has shape {rpm.shape}; valid: one or more speeds [rpm]")
    check_range("rpm", rpm, 0.0, unit="rpm")
    gears = _gears(system)
    if eccentricity_m is not None:
        check_range("eccentricity_m", eccentricity_m, 0.0, MAX_ECCENTRICITY_M, unit="m")
        ecc = np.full(len(gears), float(eccentricity_m))
    else:
        ecc = np.array([float(system.disks[g].eccentricity) for g, _ in gears])
    assumed = eccentricity_m is None and not np.any(ecc > 0)
    if assumed:
        ecc = np.full(len(gears), UNIT_ECCENTRICITY_M)
    keep = ecc > 0 if eccentricity_m is None else np.ones(len(gears), bool)
    gears, ecc = [gears[k] for k in np.flatnonzero(keep)], ecc[keep]
    ratios = np.asarray(system.shaft_speeds(1.0), float)[[system.disks[g].shaft for g, _ in gears]]
    if cutoff_hz is not None:
        check_range("cutoff_hz", cutoff_hz, 0.0, lo_open=True, unit="Hz")
    top = float(rpm.max()) * float(np.max(shaft_hz_per_rpm(system)))
    cutoff = _cutoff(at_speed(system, jnp.asarray(rpm_to_rad_per_s(float(rpm.max())))), top, cutoff_hz)
    n_rigid, n_keep = mode_count(system, cutoff, _survey(system))
    reduced, gyroscopic = _reduction(system, n_rigid, n_keep, cross_coupled(system))
    rows, _ = _output_rows(reduced)
    pairs, disks = len(system.pairs), len(system.disks)
    speeds = rpm_to_rad_per_s(rpm)
    spins = np.outer(speeds, ratios)  # signed Ω_d (speeds, gears)
    loads, observed = [], []
    for (g, p), ratio in zip(gears, ratios):
        gear_rows = reduced.gear_rows[g]
        loads.append(gear_rows[0] - 1j * np.sign(ratio) * gear_rows[1])
        centre = pairs + disks + 4 * p + 2 * (0 if system.pairs[p].driving == g else 1)
        observed.append(jnp.stack([rows[centre], rows[centre + 1], rows[p]]))
    loads = jnp.stack(loads)  # (gears, n): per unit force
    n_speeds, n_gears = spins.shape
    eta = _solve(reduced, gyroscopic, np.abs(spins).ravel(), np.repeat(speeds, n_gears),
                 jnp.tile(loads, (n_speeds, 1))[..., None])[..., 0]
    eta = eta.reshape(n_speeds, n_gears, -1)
    unit = np.asarray(jnp.einsum("gkn,sgn->sgk", jnp.stack(observed), eta))  # per unit force
    masses = np.array([float(system.disks[g].mass) for g, _ in gears])
    force = masses * ecc * spins**2
    amplitude = np.abs(unit) * force[..., None]
    names = pair_names(system)
    return UnbalanceResponse(
        rpm=rpm, gears=tuple(system.disks[g].name for g, _ in gears),
        pairs=tuple(names[p] for _, p in gears), eccentricity_m=ecc, assumed=assumed,
        frequency_hz=np.abs(spins) / (2 * np.pi), force_n=force,
        loa_amplitude_m=amplitude[..., 0], oloa_amplitude_m=amplitude[..., 1],
        dte_amplitude_m=amplitude[..., 2])
