"""The steady state of one design at one speed: the per-sample stage of the pipeline.

assemble (``_assembly.assemble``) → modal reduction (``_dynamics.reduce``) → mesh state
(``_dynamics.mesh_state``) → right-hand side (``_dynamics.acceleration``) → steady state
(``steady_state`` here: ``_simulate.solve`` reduced to the statistics of docs/theory.md §10).

Every batched workflow maps this one function over its batch axis — speeds (``sweep``),
designs (``run_designs``), grid points (``grid_sweep``), a study's speeds (sensitivities,
optimisation) and a fit's speeds — so none of them carries a copy of the solve.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._model import System
from ._simulate import CONTACT, Plan, Settings, contact_statistics, dynamic_factor, solve, torus_summary


def _rms(x):
    return jnp.sqrt(jnp.mean((x - jnp.mean(x, axis=0)) ** 2, axis=0))


def _centre_rms(out, key: str):
    """The RMS of gear-centre history ``key``: the harmonic engine's own, exact from its
    coefficients (``_simulate._solve_harmonic``), where it gave one, so that a sweep's program
    drops the centres' samples over the hunting period."""
    return out[key + "_rms_m"] if key + "_rms_m" in out else _rms(out[key])


def statistics(out: dict[str, Array]) -> dict[str, Array]:
    """RMS (about the mean) and peak-to-peak of a run's histories, and whether the teeth
    stay in contact (``_simulate.contact_statistics``), in JAX."""
    stats = {
        "dte_rms_m": _rms(out["dte"]),
        "dte_pp_m": jnp.max(out["dte"]) - jnp.min(out["dte"]),
        "loa_rms_m": _centre_rms(out, "loa"),
        "oloa_rms_m": _centre_rms(out, "oloa"),
        "mesh_force_rms_n": _rms(out["mesh_force"]),
        # every pair's (pairs,), the first pair's as above
        "pair_dte_rms_m": _rms(out["pair_dte"]),
        "pair_dte_pp_m": jnp.max(out["pair_dte"], axis=0) - jnp.min(out["pair_dte"], axis=0),
        "pair_mesh_force_rms_n": _rms(out["pair_mesh_force"]),
        "pair_mesh_force_mean_n": jnp.mean(out["pair_mesh_force"], axis=0),
        "pair_mesh_force_min_n": jnp.min(out["pair_mesh_force"], axis=0),
        "pair_mesh_force_max_n": jnp.max(out["pair_mesh_force"], axis=0),
        "pair_tension_fraction": jnp.mean(out["pair_mesh_force"] < 0, axis=0),
        "pair_loa_rms_m": _centre_rms(out, "pair_loa"),  # (pairs, 2 gears), in each pair's frame
        "pair_oloa_rms_m": _centre_rms(out, "pair_oloa"),
        **contact_statistics(out["mesh_force"]),
        "status": out["status"],
        "steps": out["steps"],
        # the harmonic engine's own measures (``_simulate._solve_harmonic``)
        **{k: out[k] for k in HARMONIC if k in out},
        # a mesh with backlash: its contact (``_simulate.contact_outputs``)
        **{k: out[k] for k in (*CONTACT, *("pair_" + c for c in CONTACT)) if k in out},
    }
    # a train's harmonic balance: over the torus, not a window of its long period
    stats = {**stats, **torus_summary(out["torus"])} if "torus" in out else stats
    kv = dynamic_factor(stats["pair_mesh_force_max_n"], stats["pair_mesh_force_mean_n"])
    return {**stats, "pair_dynamic_factor": kv, "dynamic_factor": kv[0],
            "mesh_force_max_n": stats["pair_mesh_force_max_n"][0]}


HARMONIC = ("harmonics", "residual", "floquet_max", "tail_energy", "fold_margin")
"""The harmonic engine's measures; ``fold_margin`` a mesh with backlash's only."""


def at_speed(system: System, speed: Float[ArrayLike, ""]) -> System:
    """``system`` with its input-shaft speed set to ``speed`` [rad/s] (a tracer allowed)."""
    return eqx.tree_at(lambda s: s.speed, system, speed)


def steady_state(system: System, settings: Settings, plan: Plan,
                 speed: Float[ArrayLike, ""] | None = None) -> dict[str, Array]:
    """Statistics of one steady-state run of ``system`` (at ``speed`` [rad/s] if given).

    Pure, and jit/vmap/grad-able in every float leaf of ``system`` and in ``speed``;
    ``settings`` and ``plan`` are static. Returns ``statistics``: ``dte_rms_m``, ``dte_pp_m``,
    ``loa_rms_m`` and ``oloa_rms_m`` (per gear), ``mesh_force_rms_n``, the contact statistics,
    the solver ``status`` (0 = success) and its accepted ``steps``.
    """
    if speed is not None:
        system = at_speed(system, speed)
    return statistics(solve(system, settings, plan))
