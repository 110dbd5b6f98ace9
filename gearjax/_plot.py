"""Figures (matplotlib, Agg canvas; every function returns the Figure).

No pyplot state is touched: figures are built on ``matplotlib.figure.Figure``
with an Agg canvas, so they work headless and can be saved with ``savefig``.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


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
    fig = Figure(figsize=(6.5 * panels, 5.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, panels, sharey=True, squeeze=False)[0]
    _campbell_axes(axes[0], result, "with mesh coupling" if uncoupled is not None else "")
    if uncoupled is not None:
        _campbell_axes(axes[1], uncoupled, "without mesh ($k_g = 0$)")
        top = max(axes[0].get_ylim()[1], axes[1].get_ylim()[1])
        axes[0].set_ylim(0.0, top)
    axes[0].set_ylabel("frequency [Hz]")
    if title:
        fig.suptitle(title)
    return fig
