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


def _campbell_axes(ax, result, title):
    rpm = np.asarray(result.rpm)
    freqs = np.asarray(result.frequencies_hz)
    for m in range(freqs.shape[1]):
        ax.plot(rpm, freqs[:, m], color="tab:blue", lw=1.2, label="natural frequencies" if m == 0 else None)
    top = 1.05 * float(np.max(freqs)) if freqs.size else 1.0
    if result.mesh_frequency_per_rpm is not None:
        ax.plot(rpm, result.mesh_frequency_per_rpm * rpm, color="tab:red", ls="--", lw=1.2,
                label="mesh frequency $f_m = Z_1 \\Omega_1 / 2\\pi$")
    ax.set_ylim(0.0, top)
    ax.set_xlim(float(rpm[0]), float(rpm[-1]) if rpm[-1] > rpm[0] else float(rpm[0]) + 1.0)
    ax.set_xlabel("input-shaft speed [rpm]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small", framealpha=0.9)


def campbell_figure(result, uncoupled=None, title: str | None = None) -> Figure:
    """Campbell diagram (natural frequencies vs speed) with the mesh-frequency line.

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
    """One steady-state run: DTE, mesh force, gear-centre LOA/OLOA motion, DTE spectrum."""
    fig = new_figure(11.0, 7.5)
    (a, b), (c, d) = fig.subplots(2, 2)
    t = 1e3 * np.asarray(response.time)
    a.plot(t, 1e6 * np.asarray(response.dte), lw=0.8)
    a.set(xlabel="time [ms]", ylabel="DTE $V_0^T u$ [µm]", title="dynamic transmission error")
    b.plot(t, np.asarray(response.mesh_force), lw=0.8, color="tab:red")
    b.set(xlabel="time [ms]", ylabel="mesh force [N]", title="dynamic mesh force")
    for g, name in enumerate(("driving", "driven")):
        c.plot(t, 1e6 * (response.loa[:, g] - response.loa[:, g].mean()), lw=0.8, label=f"{name} LOA")
        c.plot(t, 1e6 * (response.oloa[:, g] - response.oloa[:, g].mean()), lw=0.8, label=f"{name} OLOA")
    c.set(xlabel="time [ms]", ylabel="gear centre about mean [µm]", title="gear-centre motion")
    c.legend(fontsize="small")
    f, amp = response.spectrum("dte")
    d.semilogy(f[1:], 1e6 * amp[1:], lw=0.8)
    d.set(xlabel="frequency [Hz]", ylabel="DTE amplitude [µm]", title="DTE spectrum")
    return finish(fig, (a, b, c, d), f"{title} at {response.rpm:g} rpm" if title else None)


def sweep_figure(result, title: str | None = None) -> Figure:
    """DTE RMS over speed, gear-centre RMS, and Γ (Eq. 31) when both couplings ran."""
    panels = 3 if result.gamma_loa is not None else 2
    fig = new_figure(5.5 * panels, 4.5)
    axes = fig.subplots(1, panels)
    rpm = result.rpm
    axes[0].plot(rpm, 1e6 * result.stats["dte_rms_m"], marker=".", label="RMS")
    axes[0].plot(rpm, 1e6 * result.stats["dte_pp_m"], marker=".", label="peak-to-peak")
    axes[0].set(xlabel="input speed [rpm]", ylabel="DTE [µm]", title="dynamic transmission error")
    axes[0].legend(fontsize="small")
    for g, name in enumerate(("driving", "driven")):
        axes[1].plot(rpm, 1e6 * result.stats["loa_rms_m"][:, g], label=f"{name} LOA")
        axes[1].plot(rpm, 1e6 * result.stats["oloa_rms_m"][:, g], label=f"{name} OLOA")
    axes[1].set(xlabel="input speed [rpm]", ylabel="RMS about mean [µm]", yscale="log",
                title="gear-centre motion")
    axes[1].legend(fontsize="small")
    if result.gamma_loa is not None:
        axes[2].plot(rpm, result.gamma_loa[:, 0], label="Γ LOA, driving gear")
        axes[2].plot(rpm, result.gamma_oloa[:, 0], label="Γ OLOA, driving gear")
        axes[2].set(xlabel="input speed [rpm]", ylabel="Γ = (R′ − R)/R′",
                    title="effect of the coupling terms (Eq. 31)")
        axes[2].legend(fontsize="small")
    return finish(fig, axes, title)
