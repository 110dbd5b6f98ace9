"""Figures (matplotlib, Agg canvas; every function returns the Figure).

No pyplot state is touched: figures are built on ``matplotlib.figure.Figure``
with an Agg canvas, so they work headless and can be saved with ``savefig``.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def new_figure(width: float, height: float) -> Figure:
    """An empty Figure [inches] on an Agg canvas (no pyplot state)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def finish(fig: Figure, axes, title: str | None = None) -> Figure:
    """Light grids on ``axes`` and the optional ``title`` over the figure."""
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


MESH_COLOURS = ("tab:red", "tab:orange", "tab:purple", "tab:brown", "tab:pink")
"""One colour per pair's mesh lines (cycled beyond five pairs)."""

SHAFT_COLOURS = ("tab:green", "tab:cyan", "tab:gray", "tab:olive")
"""One colour per shaft's 1× line (cycled beyond four shafts)."""

ORDER_STYLES = {1: "--", 2: ":"}
"""The line style of each mesh order (dash-dot beyond)."""


def excitation_style(line, index: int) -> dict:
    """Matplotlib keywords of a Campbell excitation line (``_modal.Excitation``), ``index``
    counting its pair or shaft: a pair's mesh orders in its colour, dashed for 1×, dotted for
    2×; a shaft's 1× thin dash-dot in its own colour."""
    if line.kind == "shaft":
        return {"color": SHAFT_COLOURS[index % len(SHAFT_COLOURS)], "ls": "-.", "lw": 0.9}
    return {"color": MESH_COLOURS[index % len(MESH_COLOURS)],
            "ls": ORDER_STYLES.get(line.order, "-."), "lw": 1.2}


def _excitation_lines(ax, rpm, lines) -> None:
    """Every excitation line of a train, labelled by its pair or shaft."""
    sources = {kind: list(dict.fromkeys(line.source for line in lines if line.kind == kind))
               for kind in ("mesh", "shaft")}
    for line in lines:
        style = excitation_style(line, sources[line.kind].index(line.source))
        ax.plot(rpm, line.hz_per_rpm * rpm, label=line.name, **style)


def _campbell_axes(ax, result, title):
    rpm = np.asarray(result.rpm)
    freqs = np.asarray(result.frequencies_hz)
    for m in range(freqs.shape[1]):
        ax.plot(rpm, freqs[:, m], color="tab:blue", lw=1.2, label="natural frequencies" if m == 0 else None)
    top = 1.05 * float(np.max(freqs)) if freqs.size else 1.0
    lines = getattr(result, "excitations", ())
    if sum(line.kind == "mesh" and line.order == 1 for line in lines) > 1:
        # a train: every stage's mesh orders and every shaft's 1x (docs/theory.md §14)
        _excitation_lines(ax, rpm, lines)
    elif result.mesh_frequency_per_rpm is not None:
        ax.plot(rpm, result.mesh_frequency_per_rpm * rpm, color="tab:red", ls="--", lw=1.2,
                label="mesh frequency $f_m = Z_1 \\Omega_1 / 2\\pi$")
    ax.set_ylim(0.0, top)
    ax.set_xlim(float(rpm[0]), float(rpm[-1]) if rpm[-1] > rpm[0] else float(rpm[0]) + 1.0)
    ax.set_xlabel("input-shaft speed [rpm]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small", framealpha=0.9)


def campbell_figure(result, uncoupled=None, title: str | None = None) -> Figure:
    """Campbell diagram (natural frequencies vs speed) with the mesh-frequency line; for a
    gear train, every pair's 1× and 2× mesh lines and every shaft's 1× line, by name.

    **Arguments**
    - ``result``: a ``CampbellResult``.
    - ``uncoupled``: optionally the ``CampbellResult`` of the same system without the
      mesh (``gearjax.without_mesh``), drawn side by side, as the paper's Fig. 5.
    - ``title``: a figure title (the model name, say).
    """
    panels = 1 if uncoupled is None else 2
    fig = new_figure(6.5 * panels, 5.0)
    axes = fig.subplots(1, panels, sharey=True, squeeze=False)[0]
    _campbell_axes(axes[0], result, "with mesh coupling" if uncoupled is not None else "")
    if uncoupled is not None:
        _campbell_axes(axes[1], uncoupled, "without mesh ($k_g = 0$)")
        top = max(axes[0].get_ylim()[1], axes[1].get_ylim()[1])
        axes[0].set_ylim(0.0, top)
    axes[0].set_ylabel("frequency [Hz]")
    return finish(fig, (), title)  # the Campbell axes have their grids


def response_figure(response, title: str | None = None) -> Figure:
    """One steady-state run: DTE, mesh force (every pair's, for a gear train), the first
    pair's gear-centre LOA/OLOA motion and DTE spectrum."""
    fig = new_figure(11.0, 7.5)
    (a, b), (c, d) = fig.subplots(2, 2)
    t = 1e3 * np.asarray(response.time)
    names = tuple(getattr(response, "pair_names", ()))
    if len(names) > 1 and getattr(response, "pair_dte", None) is not None:
        # a train: every pair's DTE and mesh force, by name
        for p, name in enumerate(names):
            a.plot(t, 1e6 * np.asarray(response.pair_dte)[:, p], lw=0.8, label=name)
            b.plot(t, np.asarray(response.pair_mesh_force)[:, p], lw=0.8, label=name)
        a.legend(fontsize="small")
        b.legend(fontsize="small")
    else:
        a.plot(t, 1e6 * np.asarray(response.dte), lw=0.8)
        b.plot(t, np.asarray(response.mesh_force), lw=0.8, color="tab:red")
    a.set(xlabel="time [ms]", ylabel="DTE $V_0^T u$ [µm]", title="dynamic transmission error")
    b.set(xlabel="time [ms]", ylabel="mesh force [N]", title="dynamic mesh force")
    for g, name in enumerate(("driving", "driven")):
        c.plot(t, 1e6 * (response.loa[:, g] - response.loa[:, g].mean()), lw=0.8, label=f"{name} LOA")
        c.plot(t, 1e6 * (response.oloa[:, g] - response.oloa[:, g].mean()), lw=0.8, label=f"{name} OLOA")
    first = f" ({names[0]})" if len(names) > 1 else ""  # a train: these are the first pair's
    c.set(xlabel="time [ms]", ylabel="gear centre about mean [µm]", title=f"gear-centre motion{first}")
    c.legend(fontsize="small")
    f, amp = response.spectrum("dte")
    d.semilogy(f[1:], 1e6 * amp[1:], lw=0.8)
    d.set(xlabel="frequency [Hz]", ylabel="DTE amplitude [µm]", title=f"DTE spectrum{first}")
    return finish(fig, (a, b, c, d), f"{title} at {response.rpm:g} rpm" if title else None)


def sweep_figure(result, title: str | None = None) -> Figure:
    """DTE RMS over speed (each pair's, for a gear train), gear-centre RMS, and Γ (Eq. 31)
    when both couplings ran."""
    panels = 3 if result.gamma_loa is not None else 2
    fig = new_figure(5.5 * panels, 4.5)
    axes = fig.subplots(1, panels)
    rpm = result.rpm
    if getattr(result, "is_train", False):
        # a train: each pair's DTE RMS (the first pair's is the plain one)
        for p, name in enumerate(result.pair_names):
            axes[0].plot(rpm, 1e6 * np.asarray(result.stats["pair_dte_rms_m"])[:, p], marker=".",
                         label=f"RMS, {name}")
    else:
        axes[0].plot(rpm, 1e6 * result.stats["dte_rms_m"], marker=".", label="RMS")
        axes[0].plot(rpm, 1e6 * result.stats["dte_pp_m"], marker=".", label="peak-to-peak")
    axes[0].set(xlabel="input speed [rpm]", ylabel="DTE [µm]", title="dynamic transmission error")
    axes[0].legend(fontsize="small")
    for g, name in enumerate(("driving", "driven")):
        axes[1].plot(rpm, 1e6 * result.stats["loa_rms_m"][:, g], label=f"{name} LOA")
        axes[1].plot(rpm, 1e6 * result.stats["oloa_rms_m"][:, g], label=f"{name} OLOA")
    first = f" ({result.pair_names[0]})" if getattr(result, "is_train", False) else ""
    axes[1].set(xlabel="input speed [rpm]", ylabel="RMS about mean [µm]", yscale="log",
                title=f"gear-centre motion{first}")
    axes[1].legend(fontsize="small")
    if result.gamma_loa is not None:
        axes[2].plot(rpm, result.gamma_loa[:, 0], label="Γ LOA, driving gear")
        axes[2].plot(rpm, result.gamma_oloa[:, 0], label="Γ OLOA, driving gear")
        axes[2].set(xlabel="input speed [rpm]", ylabel="Γ = (R′ − R)/R′",
                    title="effect of the coupling terms (Eq. 31)")
        axes[2].legend(fontsize="small")
    return finish(fig, axes, title)


STABLE_STYLE = {"color": "tab:blue", "ls": "-", "lw": 1.6}
UNSTABLE_STYLE = {"color": "tab:red", "ls": "--", "lw": 1.4}
FOLD_STYLE = {"color": "0.35", "ls": ":", "lw": 1.0}
"""The response curve's stable and unstable branches and its fold (jump) lines."""


def _branch_lines(ax, curve, values, labels: bool = True) -> None:
    """``values`` (one per point) over speed along the curve's branches
    (``ResponseCurve.branches``: neighbouring pieces share their end point, so the line is
    unbroken), stable solid and unstable dashed, each kind labelled once (if ``labels``)."""
    rpm = np.asarray(curve.rpm, float)
    stable = np.asarray(curve.stable, bool)
    cuts = np.flatnonzero(stable[1:] != stable[:-1]) + 1
    labelled = set()
    for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, len(rpm)]):
        end = min(hi + 1, len(rpm))
        kind = bool(stable[lo])
        label = None if kind in labelled or not labels else ("stable" if kind else "unstable (|μ|max > 1)")
        labelled.add(kind)
        ax.plot(rpm[lo:end], values[lo:end], label=label, **(STABLE_STYLE if kind else UNSTABLE_STYLE))


def response_curve_figure(curve, title: str | None = None) -> Figure:
    """A response curve (``ResponseCurve``, docs/theory.md §15.5): the DTE RMS [µm] over the
    input speed, stable points solid and unstable ones dashed in another colour, a dotted
    vertical line at each fold (where a sweep jumps), and below it, on the same speeds, the
    fraction of the period the teeth are apart [%] (and on the back flanks, where they reach
    them). The curve may turn back in speed: each point is drawn in its order along it."""
    fig = new_figure(7.5, 6.0)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    _branch_lines(top, curve, 1e6 * np.asarray(curve.dte_rms_m, float))
    _branch_lines(bottom, curve, 100 * np.asarray(curve.separation_fraction, float), labels=False)
    back = 100 * np.asarray(curve.back_contact_fraction, float)
    if np.any(back > 0):
        bottom.plot(np.asarray(curve.rpm, float), back, color="tab:green", lw=1.0,
                    label="back-flank contact")
        bottom.legend(loc="best", fontsize="small", framealpha=0.9)
    for k, fold in enumerate(np.asarray(curve.folds_rpm, float)):
        top.axvline(fold, label="fold (jump)" if k == 0 else None, **FOLD_STYLE)
        bottom.axvline(fold, **FOLD_STYLE)
    top.set(ylabel="DTE RMS [µm]",
            title=f"response curve, harmonic balance ({curve.harmonics} mesh harmonics)")
    top.legend(loc="best", fontsize="small", framealpha=0.9)
    bottom.set(xlabel="input-shaft speed [rpm]", ylabel="separation [%]")
    bottom.set_ylim(bottom=0.0)
    return finish(fig, (top, bottom), title)
