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


WHIRL_STYLES = {"forward": {"color": "tab:blue", "label": "forward whirl"},
                "backward": {"color": "darkmagenta", "label": "backward whirl"},
                "": {"color": "0.2", "label": "no whirl (planar, torsional, axial, at rest)"}}
"""The colour and legend entry of a Campbell branch by its whirl."""

CRITICAL_STYLE = {"marker": "o", "ms": 6, "mfc": "none", "mec": "k", "ls": "none",
                  "label": "critical speed"}
"""The markers of the branches' crossings with the excitation lines."""


def _campbell_axes(ax, result, title):
    """The branches tracked by shape, coloured by whirl, every excitation line (each pair's
    1× and 2× mesh, each shaft's 1×), the critical speeds marked, the legend outside."""
    rpm = np.asarray(result.rpm)
    freqs = np.asarray(result.frequencies_hz if result.branches_hz is None else result.branches_hz)
    whirl = tuple(result.branch_whirl) or ("",) * freqs.shape[1]
    labelled = set()
    for m in range(freqs.shape[1]):
        style = dict(WHIRL_STYLES[whirl[m]])
        if whirl[m] in labelled:
            style.pop("label")
        labelled.add(whirl[m])
        ax.plot(rpm, freqs[:, m], lw=1.2, **style)
    top = 1.05 * float(np.max(freqs)) if freqs.size else 1.0
    _excitation_lines(ax, rpm, getattr(result, "excitations", ()))
    critical = result.critical_speeds()
    if critical:
        ax.plot([c.rpm for c in critical], [c.frequency_hz for c in critical], **CRITICAL_STYLE)
    ax.set_ylim(0.0, top)
    ax.set_xlim(float(rpm[0]), float(rpm[-1]) if rpm[-1] > rpm[0] else float(rpm[0]) + 1.0)
    ax.set_xlabel("input-shaft speed [rpm]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    legend_outside(ax)


def campbell_figure(result, uncoupled=None, title: str | None = None) -> Figure:
    """Campbell diagram: the natural frequencies over speed as branches tracked by mode shape
    (crossing branches cross), forward and backward whirl in their colours, every pair's 1× and
    2× mesh lines and every shaft's 1× line by name, the critical speeds (their crossings)
    marked; the legend outside the data.

    **Arguments**
    - ``result``: a ``CampbellResult``.
    - ``uncoupled``: optionally the ``CampbellResult`` of the same system without the
      mesh (``gearjax.without_mesh``), drawn side by side, as the paper's Fig. 5.
    - ``title``: a figure title (the model name, say).
    """
    panels = 1 if uncoupled is None else 2
    fig = new_figure(6.5 * panels + 2.5, 5.0)
    axes = fig.subplots(1, panels, sharey=True, squeeze=False)[0]
    _campbell_axes(axes[0], result, "with mesh coupling" if uncoupled is not None else "")
    if uncoupled is not None:
        _campbell_axes(axes[1], uncoupled, "without mesh ($k_g = 0$)")
        top = max(axes[0].get_ylim()[1], axes[1].get_ylim()[1])
        axes[0].set_ylim(0.0, top)
        # one legend for both panels: the coupled one may have branches the other lacks
        entries = legend_entries(axes)
        for ax in axes:
            ax.get_legend().remove()
        legend_outside(axes[1], handles=list(entries.values()), labels=list(entries))
    axes[0].set_ylabel("frequency [Hz]")
    return finish(fig, (), title)  # the Campbell axes have their grids


SHAPE_STYLES = {"x": "-", "y": "--", "theta_z": ":"}
"""The line style of each direction of a mode shape."""

SHAPE_SHARE = 0.01
"""A direction family (lateral x, y or torsion θz) is drawn when it holds at least this share
of the mode's kinetic energy: below it, its scaling to 1 would magnify rounding noise."""


def mode_shape_figure(result, modes=None, title: str | None = None) -> Figure:
    """Mode shapes of a ``ModalResult``: one panel per mode, each shaft's lateral x (solid),
    y (dashed) and torsional θz (dotted) displacement over its axial position [mm], lateral and
    torsion each normalised to a largest value of 1 (``ShaftShape``; a family with under 1 % of
    the mode's kinetic energy is left out), gears (triangles) and bearings (squares) marked on
    the axis, the frequency [Hz], label and whirl in each panel's title.

    **Arguments**
    - ``result``: a ``ModalResult``; ``modes`` the mode numbers (1-based, default the first
      six); ``title`` a figure title.
    """
    n = len(result.frequencies_hz)
    modes = list(range(1, min(n, 6) + 1) if modes is None else modes)
    wrong = [k for k in modes if not (isinstance(k, (int, np.integer)) and 1 <= k <= n)]
    if wrong or not modes:
        from ._validation import ModelError

        raise ModelError(f"mode_shape_figure: modes = {modes!r}; valid: mode numbers 1 to {n} "
                         "(the result's modes), at least one")
    columns = min(len(modes), 3)
    rows = -(-len(modes) // columns)
    fig = new_figure(4.2 * columns + 2.0, 3.2 * rows)
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    for ax in axes[len(modes):]:
        ax.set_visible(False)
    for ax, k in zip(axes, modes):
        share = result.energy[k - 1]
        drawn = {"x": sum(v for (_, c), v in share.items() if c in ("loa", "oloa")) >= SHAPE_SHARE,
                 "theta_z": sum(v for (_, c), v in share.items() if c == "torsional") >= SHAPE_SHARE}
        drawn["y"] = drawn["x"]
        for j, shaft in enumerate(result.shapes):
            colour = SHAFT_COLOURS[j % len(SHAFT_COLOURS)]
            for direction, ls in SHAPE_STYLES.items():
                if drawn[direction]:
                    symbol = "θz" if direction == "theta_z" else direction
                    ax.plot(shaft.position_mm, getattr(shaft, direction)[k - 1], color=colour, ls=ls,
                            lw=1.3, label=f"{shaft.name}: {symbol}")
            ax.plot(shaft.gears_mm, np.zeros(len(shaft.gears_mm)), "^", color=colour, ms=8,
                    label=f"{shaft.name}: gear")
            ax.plot(shaft.bearings_mm, np.zeros(len(shaft.bearings_mm)), "s", color=colour, ms=6,
                    mfc="none", label=f"{shaft.name}: bearing")
        whirl = result.whirl[k - 1]
        ax.set_title(f"mode {k}: {result.frequencies_hz[k - 1]:.2f} Hz\n{result.labels[k - 1]}"
                     + (f", {whirl} whirl" if whirl else ""), fontsize="medium")
        ax.set(xlabel="axial position [mm]", ylabel="normalised displacement [–]", ylim=(-1.1, 1.1))
    entries = legend_entries(axes[:len(modes)])
    fig.legend(list(entries.values()), list(entries), loc="outside right upper", fontsize="small")
    return finish(fig, axes[:len(modes)], title or f"mode shapes at {result.rpm:g} rpm")


LEGEND_OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "borderaxespad": 0.0,
                  "fontsize": "small"}
"""Where a legend goes: right of its axes, outside the data area, so that it hides no data."""


def legend_entries(axes) -> dict:
    """{label: handle} of every labelled artist of ``axes``, each label once, in the order
    first drawn: one legend for several panels."""
    entries = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    return entries


def legend_outside(ax, **options):
    """The legend of ``ax`` right of its axes (``LEGEND_OUTSIDE``; constrained layout makes room)."""
    return ax.legend(**{**LEGEND_OUTSIDE, **options})


ZOOM_MESH_PERIODS = 4
"""Mesh periods shown in a response's zoomed history panels."""

SIGNIFICANT = 1e-3
"""A mesh harmonic is significant at this fraction of the largest harmonic's amplitude or more."""

BEYOND = 2
"""A spectrum is drawn this many mesh harmonics past the last significant one."""

SIDEBANDS = 2
"""The shaft-rate sidebands marked on each side of a mesh harmonic: k·fm ± j·f_g, j = 1…"""


def at_frequencies(f, amp, freqs) -> np.ndarray:
    """The amplitudes of the spectrum (``f`` [Hz] evenly spaced from 0, ``amp``) at the bins
    nearest ``freqs`` [Hz]."""
    index = np.rint(np.asarray(freqs, float) / f[1]).astype(int)
    return np.asarray(amp)[np.clip(index, 0, len(f) - 1)]


def spectrum_top_hz(f, amp, mesh_hz: float) -> float:
    """The upper frequency [Hz] a spectrum is drawn to: ``BEYOND`` and a half mesh harmonics
    past the last one whose amplitude is ``SIGNIFICANT`` of the largest harmonic's, at most the
    Nyquist frequency ``f[-1]`` (a window sampled at 32 per mesh period, docs/theory.md §13.1,
    reaches 16·fm, where nothing but the folded tail is left to see)."""
    orders = np.arange(1, int(f[-1] // mesh_hz) + 1)
    peaks = at_frequencies(f, amp, orders * mesh_hz)
    significant = orders[peaks >= SIGNIFICANT * peaks.max()] if peaks.size and peaks.max() > 0 else [1]
    return min(float(f[-1]), (significant[-1] + BEYOND + 0.5) * mesh_hz)  # the last marker inside


def mesh_harmonics_hz(mesh_hz: float, top_hz: float) -> np.ndarray:
    """The mesh harmonics k·fm [Hz], k = 1, 2, …, up to ``top_hz``."""
    return mesh_hz * np.arange(1, int(top_hz / mesh_hz * (1 + 1e-12)) + 1)


def sidebands_hz(mesh_hz: float, shaft_hz: float, top_hz: float) -> np.ndarray:
    """The sidebands k·fm ± j·f_g [Hz], j = 1 … ``SIDEBANDS``, of every mesh harmonic up to
    ``top_hz``, in (0, ``top_hz``]: the mesh frequency modulated once per revolution of a gear
    spinning at f_g (its eccentricity, docs/theory.md §8.4, §9.3)."""
    j = np.arange(1, SIDEBANDS + 1) * shaft_hz
    bands = (mesh_harmonics_hz(mesh_hz, top_hz)[:, None] + np.concatenate([-j[::-1], j])).ravel()
    return bands[(bands > 0) & (bands <= top_hz)]


def _histories(whole, zoom, t_ms, curves, span_ms: float) -> None:
    """Each ``(values, keywords)`` of ``curves`` over the whole window on ``whole`` and over its
    first ``span_ms`` on ``zoom``, whose span is shaded on ``whole``."""
    inside = t_ms <= t_ms[0] + span_ms * (1 + 1e-9)
    for values, style in curves:
        whole.plot(t_ms, values, lw=0.7, **{k: v for k, v in style.items() if k != "label"})
        zoom.plot(t_ms[inside], values[inside], lw=1.1, **style)
    whole.axvspan(t_ms[0], t_ms[0] + span_ms, color="0.85", zorder=0)
    whole.set_xlim(t_ms[0], t_ms[-1])
    zoom.set_xlim(t_ms[0], t_ms[0] + span_ms)
    if any("label" in style for _, style in curves):
        legend_outside(zoom)


def _spectrum(ax, response, mesh_hz, teeth, where: str) -> None:
    """The DTE amplitude spectrum [µm] to ``spectrum_top_hz``, log scale, its mesh harmonics
    k·fm marked and numbered and, given the first pair's ``teeth``, each gear's shaft-rate
    sidebands k·fm ± j·f_g, f_g = fm/Z_g (docs/theory.md §13)."""
    f, amp = response.spectrum("dte")
    um = 1e6 * np.asarray(amp)
    top = spectrum_top_hz(f, um, mesh_hz) if mesh_hz else float(f[-1])
    shown = (f > 0) & (f <= top)
    ax.semilogy(f[shown], um[shown], lw=0.8, color="tab:blue", label="DTE")
    floor = max(float(um[shown].max(initial=0.0)), 1e-300) * 1e-6  # six decades: the sidebands show
    if mesh_hz:
        for k, fk in enumerate(mesh_harmonics_hz(mesh_hz, top), 1):
            ax.axvline(fk, color=MESH_COLOURS[0], ls="--", lw=0.9,
                       label="mesh harmonics $k f_m$" if k == 1 else None)
            ax.text(fk, 0.98, f" {k}×", transform=ax.get_xaxis_transform(), color=MESH_COLOURS[0],
                    ha="left", va="top", fontsize="small")
        for g, (name, z, marker) in enumerate(zip(("driving", "driven"), teeth or (), "v^")):
            bands = sidebands_hz(mesh_hz, mesh_hz / z, top)
            ax.plot(bands, np.maximum(at_frequencies(f, um, bands), floor), ls="none", marker=marker,
                    ms=5, color=SHAFT_COLOURS[g], label=f"sidebands $k f_m \\pm j f_{g + 1}$, {name} "
                    f"gear ($f_{g + 1}$ = {mesh_hz / z:.4g} Hz)")
    ax.set_xlim(0.0, top)
    ax.set_ylim(bottom=floor)
    fm = f", $f_m$ = {mesh_hz:.5g} Hz" if mesh_hz else ""
    ax.set(xlabel="frequency [Hz]", ylabel="DTE amplitude [µm]", title=f"DTE spectrum{where}{fm}")
    legend_outside(ax)


def response_figure(response, title: str | None = None, teeth=None) -> Figure:
    """One steady-state run: DTE [µm], mesh force [N] (every pair's, for a gear train) and the
    first pair's gear-centre LOA/OLOA motion [µm] over the whole window [ms], each beside its
    first ``ZOOM_MESH_PERIODS`` mesh periods; below, the first pair's DTE spectrum with its mesh
    harmonics marked and, given ``teeth`` (Z_driving, Z_driven of the first pair; default the
    run's own), the shaft-rate sidebands of each gear (docs/theory.md §10.4)."""
    teeth = teeth if teeth is not None else (getattr(response, "teeth", None) or None)
    fig = new_figure(12.0, 12.5)
    ax = fig.subplot_mosaic([["dte", "dte_zoom"], ["force", "force_zoom"],
                             ["centre", "centre_zoom"], ["spectrum", "spectrum"]],
                            width_ratios=(2, 1))
    t = 1e3 * np.asarray(response.time)
    mesh = tuple(getattr(response, "mesh_frequency_hz", ()))
    mesh_hz = float(mesh[0]) if mesh else None
    window_periods = (t[-1] - t[0]) * 1e-3 * mesh_hz if mesh_hz else 0.0
    periods = min(ZOOM_MESH_PERIODS, max(1, int(window_periods)))
    span = 1e3 * periods / mesh_hz if mesh_hz else (t[-1] - t[0]) / 10
    names = tuple(getattr(response, "pair_names", ()))
    train = len(names) > 1 and getattr(response, "pair_dte", None) is not None
    if train:  # every pair's DTE and mesh force, by name
        dte = [(1e6 * np.asarray(response.pair_dte)[:, p], {"label": n}) for p, n in enumerate(names)]
        force = [(np.asarray(response.pair_mesh_force)[:, p], {"label": n}) for p, n in enumerate(names)]
    else:
        dte = [(1e6 * np.asarray(response.dte), {"color": "tab:blue"})]
        force = [(np.asarray(response.mesh_force), {"color": "tab:red"})]
    centre = [(1e6 * (np.asarray(getattr(response, d))[:, g] - np.asarray(getattr(response, d))[:, g].mean()),
               {"label": f"{gear} {d.upper()}"})
              for g, gear in enumerate(("driving", "driven")) for d in ("loa", "oloa")]
    first = f" ({names[0]})" if len(names) > 1 else ""  # a train: these are the first pair's
    zoomed = f"first {periods} mesh periods" if mesh_hz else "first tenth of the window"
    for key, curves, label, what in (("dte", dte, "DTE $V_0^T u$ [µm]", "dynamic transmission error"),
                                     ("force", force, "mesh force [N]", "dynamic mesh force"),
                                     ("centre", centre, "gear centre about mean [µm]",
                                      f"gear-centre motion{first}")):
        _histories(ax[key], ax[key + "_zoom"], t, curves, span)
        ax[key].set(xlabel="time [ms]", ylabel=label, title=f"{what}, whole window")
        ax[key + "_zoom"].set(xlabel="time [ms]", ylabel=label, title=zoomed)
    _spectrum(ax["spectrum"], response, mesh_hz, teeth, first)
    return finish(fig, ax.values(), f"{title} at {response.rpm:g} rpm" if title else None)


def sweep_figure(result, title: str | None = None) -> Figure:
    """DTE RMS and peak-to-peak over speed [µm] (each pair's RMS, for a gear train), the
    gear-centre RMS [µm] and, when both couplings ran, Γ (Eq. 31, docs/theory.md §10.5) in %,
    one panel under the other on the same speeds."""
    panels = 3 if result.gamma_loa is not None else 2
    fig = new_figure(9.0, 3.2 * panels)
    axes = fig.subplots(panels, 1, sharex=True)
    rpm = result.rpm
    if getattr(result, "is_train", False):
        # a train: each pair's DTE RMS (the first pair's is the plain one)
        for p, name in enumerate(result.pair_names):
            axes[0].plot(rpm, 1e6 * np.asarray(result.stats["pair_dte_rms_m"])[:, p], marker=".",
                         label=f"RMS, {name}")
    else:
        axes[0].plot(rpm, 1e6 * result.stats["dte_rms_m"], marker=".", label="RMS")
        axes[0].plot(rpm, 1e6 * result.stats["dte_pp_m"], marker=".", label="peak-to-peak")
    axes[0].set(ylabel="DTE [µm]", title="dynamic transmission error")
    for g, name in enumerate(("driving", "driven")):
        axes[1].plot(rpm, 1e6 * result.stats["loa_rms_m"][:, g], label=f"{name} LOA")
        axes[1].plot(rpm, 1e6 * result.stats["oloa_rms_m"][:, g], label=f"{name} OLOA")
    first = f" ({result.pair_names[0]})" if getattr(result, "is_train", False) else ""
    axes[1].set(ylabel="RMS about mean [µm]", yscale="log", title=f"gear-centre motion{first}")
    if result.gamma_loa is not None:
        for g, (name, ls) in enumerate((("driving", "-"), ("driven", "--"))):
            axes[2].plot(rpm, 100 * np.asarray(result.gamma_loa)[:, g], ls=ls, color="tab:blue",
                         label=f"Γ LOA, {name} gear")
            axes[2].plot(rpm, 100 * np.asarray(result.gamma_oloa)[:, g], ls=ls, color="tab:orange",
                         label=f"Γ OLOA, {name} gear")
        axes[2].set(ylabel="Γ = (R′ − R)/R′ [%]", title="effect of the coupling terms (Eq. 31)")
    for ax in axes:
        legend_outside(ax)
    axes[-1].set_xlabel("input speed [rpm]")
    return finish(fig, axes, title)


GRID_LINES = 8
"""A grid axis of at most this many values is drawn as lines over the next axis; more, as a map."""

STATISTIC_NAMES = {"dte_rms_m": "DTE RMS", "dte_pp_m": "DTE peak-to-peak",
                   "mesh_force_rms_n": "mesh force RMS", "mesh_force_min_n": "mesh force minimum",
                   "tension_fraction": "time in tension", "loa_rms_m": "LOA RMS",
                   "oloa_rms_m": "OLOA RMS", "gamma_loa": "Γ LOA", "gamma_oloa": "Γ OLOA",
                   "floquet_max": "$|\\mu|_{max}$", "harmonics": "mesh harmonics",
                   "residual": "Newton residual"}
"""How a grid statistic is named on a figure (its unit comes from ``display_unit``)."""


def display_unit(key: str) -> tuple[float, str]:
    """The factor and unit a statistic ``key`` is drawn in, from its name: lengths (``_m``) in
    µm, forces (``_n``) in N, frequencies (``_hz``) in Hz, Γ (docs/theory.md §10.5) and
    fractions in %; anything else a plain number ("–")."""
    if key.startswith(("gamma_", "simplified_gamma_")) or key.endswith("_fraction"):
        return 100.0, "%"
    return next(((factor, name) for suffix, factor, name in (("_m", 1e6, "µm"), ("_n", 1.0, "N"),
                                                              ("_hz", 1.0, "Hz"))
                 if key.endswith(suffix)), (1.0, "–"))


def statistic_label(key: str, gear: int | None = None) -> str:
    """A statistic's axis label with its unit: "DTE RMS [µm]", "OLOA RMS, driven gear [µm]"."""
    base = key.removeprefix("simplified_")
    name = STATISTIC_NAMES.get(base, base) + (", simplified coupling" if base != key else "")
    gear_name = f", {('driving', 'driven')[gear]} gear" if gear is not None else ""
    return f"{name}{gear_name} [{display_unit(key)[1]}]"


def _grid_axes(result) -> list[tuple[str, str, np.ndarray]]:
    """Each axis of a grid as (name, unit, values): the parameters' (the unit from the name's
    suffix, "–" for a plain number), then the speeds'."""
    from ._units import shown, unit

    units = [{"1": "–"}.get(unit(n), shown(unit(n))) for n in result.names]
    return [(n, u, np.asarray(a, float)) for n, u, a in zip(result.names, units, result.axes)] \
        + [("input speed", "rpm", np.asarray(result.rpm, float))]


def _axis_label(name: str, unit: str) -> str:
    return f"{name} [{unit}]"


def _discrete_colours(fig, ax, values, label) -> list:
    """One colour per value of ``values`` (viridis), and a colour bar naming them."""
    from matplotlib import cm, colors

    v = np.sort(values)
    half = np.diff(v) / 2 if len(v) > 1 else np.array([0.5])
    mapping = cm.ScalarMappable(colors.BoundaryNorm(np.r_[v[0] - half[0], v[:-1] + half, v[-1] + half[-1]],
                                                    256), cmap="viridis")
    fig.colorbar(mapping, ax=ax, label=label, ticks=v)
    return [mapping.to_rgba(value) for value in values]


def grid_figure(result, key: str = "dte_rms_m", *, gear: int = 0, kind: str | None = None,
                title: str | None = None) -> Figure:
    """A parameter grid (``GridResult``, ``gearjax.load_grid``) over its axes that vary (more
    than one value): one statistic ``key`` (``display_unit``: DTE RMS in µm by default, Γ in
    %) against the last such axis (the speed, where it varies); with a second varying axis one
    line per value of the first (``kind="lines"``, the default for a parameter over speed with
    at most ``GRID_LINES`` values, a colour bar naming them) or a map over the two
    (``kind="map"``, the default for two parameters: pcolormesh, a colour bar with the
    statistic's unit). ``gear``: 0 driving or 1 driven, for the gear-centre
    statistics. Axes fixed at one value are named in the title; more than two varying axes are
    an error (plot a slice of the arrays)."""
    from ._validation import ModelError

    if key not in result.stats:
        raise ModelError(f"key = {key!r} is not a statistic of this grid; valid: "
                         f"{', '.join(sorted(result.stats))}")
    if kind not in (None, "lines", "map"):
        raise ModelError(f"kind = {kind!r}; valid: None (automatic), 'lines' or 'map'")
    values = np.asarray(result.stats[key], float)
    per_gear = values.ndim == len(result.shape) + 1
    if per_gear and gear not in (0, 1):
        raise ModelError(f"gear = {gear!r}; valid: 0 (driving) or 1 (driven)")
    values = values[..., gear] if per_gear else values
    grid_axes = _grid_axes(result)
    varying = [i for i, n in enumerate(result.shape) if n > 1]
    if len(varying) > 2:
        names = ", ".join(grid_axes[i][0] for i in varying)
        raise ModelError(f"the grid varies {len(varying)} axes ({names}); grid_figure draws two "
                         "at most: plot a slice of its arrays")
    fixed = [f"{name} = {axis[0]:g}" + ("" if u == "–" else f" {u}")
             for i, (name, u, axis) in enumerate(grid_axes) if i not in varying]
    data = display_unit(key)[0] * values.reshape([result.shape[i] for i in varying])
    label = statistic_label(key, gear if per_gear else None)
    fig = new_figure(8.5, 5.0)
    ax = fig.subplots()
    *lines, (x_name, x_unit, x) = [grid_axes[i] for i in varying or [len(grid_axes) - 1]]
    if not lines:
        ax.plot(x, data.ravel(), marker=".", color="tab:blue")
        ax.set_ylabel(label)
    elif kind == "map" or (kind is None and (varying[-1] < len(result.names)
                                             or len(lines[0][2]) > GRID_LINES)):
        mesh = ax.pcolormesh(x, lines[0][2], data, shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=label)
        ax.set_ylabel(_axis_label(*lines[0][:2]))
    else:
        for row, colour in zip(data, _discrete_colours(fig, ax, lines[0][2], _axis_label(*lines[0][:2]))):
            ax.plot(x, row, marker=".", color=colour)
        ax.set_ylabel(label)
    ax.set(xlabel=_axis_label(x_name, x_unit),
           title=label.split(" [")[0] + (f" at {', '.join(fixed)}" if fixed else ""))
    return finish(fig, (ax,), title)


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


def _vertical_lines(axes, xs, label: str, style: dict) -> None:
    """A vertical line at each of ``xs`` on every one of ``axes`` (stacked panels sharing x),
    one legend entry ``label`` on the first."""
    for k, x in enumerate(np.asarray(xs, float)):
        for ax in axes:
            ax.axvline(x, label=label if k == 0 and ax is axes[0] else None, **style)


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
        legend_outside(bottom)
    _vertical_lines((top, bottom), curve.folds_rpm, "fold (jump)", FOLD_STYLE)
    top.set(ylabel="DTE RMS [µm]",
            title=f"response curve, harmonic balance ({curve.harmonics} mesh harmonics)")
    legend_outside(top)
    bottom.set(xlabel="input-shaft speed [rpm]", ylabel="separation [%]")
    bottom.set_ylim(bottom=0.0)
    return finish(fig, (top, bottom), title)


def ste_figure(result, title: str | None = None) -> Figure:
    """One mesh cycle (``_ste.StaticTransmissionError``, docs/analyses.md): the mesh stiffness
    kg [N/µm] and, on the same roll-angle axis, the unloaded and loaded static transmission
    error [µm]; below, the STEs' harmonic amplitudes [µm] by mesh order. Legends sit outside
    the data, right of the axes."""
    fig = new_figure(8.0, 7.5)
    stiffness, ste, bars = fig.subplots(3, 1, height_ratios=(2, 2, 1.4))
    stiffness.sharex(ste)
    stiffness.tick_params(labelbottom=False)
    roll = np.asarray(result.roll_angle_deg, float)
    stiffness.plot(roll, 1e-6 * np.asarray(result.mesh_stiffness_n_per_m), color="tab:red",
                   label="mesh stiffness $k_g$")
    ste.plot(roll, 1e6 * np.asarray(result.unloaded_ste_m), color="tab:blue",
             label="unloaded STE $\\bar e$")
    ste.plot(roll, 1e6 * np.asarray(result.loaded_ste_m), color="tab:green",
             label=f"loaded STE $V_0^T u$, {result.torque_nm:g} N m")
    stiffness.set(ylabel="mesh stiffness [N/µm]", title=f"pair '{result.pair}': one mesh cycle, "
                  f"{result.mesh_cycle_deg:.4g}° of the driving gear")
    ste.set(xlabel="roll angle of the driving gear [deg]", ylabel="STE [µm]")
    ste.set_xlim(0.0, result.mesh_cycle_deg)
    order = np.asarray(result.order)
    width = 0.4
    bars.bar(order - width / 2, 1e6 * np.asarray(result.unloaded_ste_amplitude_m), width,
             color="tab:blue", label="unloaded")
    bars.bar(order + width / 2, 1e6 * np.asarray(result.loaded_ste_amplitude_m), width,
             color="tab:green", label="loaded")
    bars.set(xlabel="mesh order", ylabel="STE amplitude [µm]", xticks=order)
    for ax in (stiffness, ste, bars):
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    return finish(fig, (stiffness, ste, bars), title)


NATURAL_STYLE = {"color": "0.45", "ls": ":", "lw": 1.0}
"""The natural frequencies marked on a frequency response."""


def frf_figure(result, title: str | None = None) -> Figure:
    """Bode plot of the DTE per unit static transmission error (``_frf.FrequencyResponse``,
    docs/analyses.md): |DTE/ē| [m/m] on a log axis and its phase [deg] over frequency [Hz],
    each natural frequency in range a dotted vertical line on both."""
    fig = new_figure(7.5, 6.0)
    amplitude, phase = fig.subplots(2, 1, sharex=True)
    hz = np.asarray(result.frequency_hz, float)
    amplitude.semilogy(hz, result.dte_per_error_amplitude_m_per_m, color="tab:blue",
                       label="|DTE / e|")
    phase.plot(hz, result.dte_per_error_phase_deg, color="tab:blue")
    _vertical_lines((amplitude, phase), result.natural_frequencies_hz, "natural frequencies", NATURAL_STYLE)
    amplitude.set(ylabel="DTE per unit error [m/m]",
                  title=f"pair '{result.pair}' at {result.rpm:g} rpm, mesh at its mean stiffness")
    legend_outside(amplitude)
    phase.set(xlabel="frequency [Hz]", ylabel="phase [deg]", ylim=(-180.0, 180.0),
              yticks=np.arange(-180, 181, 90))
    phase.set_xlim(float(hz[0]), float(hz[-1]) if hz[-1] > hz[0] else float(hz[0]) + 1.0)
    return finish(fig, (amplitude, phase), title)


def unbalance_figure(result, title: str | None = None) -> Figure:
    """1× unbalance response over speed (``_frf.UnbalanceResponse``, docs/analyses.md): each
    gear centre's LOA (solid) and OLOA (dashed) amplitude [µm], and beside it its pair's DTE
    amplitude [µm], both on log axes."""
    fig = new_figure(11.0, 4.5)
    centre, dte = fig.subplots(1, 2)
    rpm = np.asarray(result.rpm, float)

    def um(amplitude):  # at rest there is no force: off the log axis, not clipped onto it
        amplitude = 1e6 * np.asarray(amplitude, float)
        return np.where(amplitude > 0, amplitude, np.nan)

    for g, name in enumerate(result.gears):
        colour = f"C{g % 10}"
        centre.plot(rpm, um(result.loa_amplitude_m[:, g]), color=colour, label=f"{name} LOA")
        centre.plot(rpm, um(result.oloa_amplitude_m[:, g]), color=colour, ls="--",
                    label=f"{name} OLOA")
        dte.plot(rpm, um(result.dte_amplitude_m[:, g]), color=colour,
                 label=f"{name} ({result.pairs[g]})")
    note = " (unit eccentricity 1 µm)" if result.assumed else ""
    centre.set(xlabel="input-shaft speed [rpm]", ylabel="1x amplitude [µm]", yscale="log",
               title=f"gear-centre motion under its own unbalance{note}")
    dte.set(xlabel="input-shaft speed [rpm]", ylabel="DTE 1x amplitude [µm]", yscale="log",
            title="dynamic transmission error")
    for ax in (centre, dte):
        legend_outside(ax)
    return finish(fig, (centre, dte), title)
