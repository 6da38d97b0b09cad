"""Training-curve figures in the layout of the paper's Figures 9 and 10 (PNG bytes).

Each curve is the mean over seeds of the greedy evaluation (eval.csv) against
environment frames. Seeds are aligned on the union of their evaluation frames, linearly
interpolated, over the frame range every seed covers (no extrapolation). The shaded band
is a 95% bootstrap CI of the mean at each frame (rliable, `benchmarks.report.statistics`) with 3
or more seeds, the min-max over seeds with 2, and absent with 1; the figure's caption
says which bands it shows.

Figures are drawn with the object-oriented Agg API (no pyplot, no global state), so
rendering works headless and in threads. Colours are the Okabe-Ito colour-blind-safe
palette, set per algorithm in the registry; non-learning entries (Random and the
reference policies) are dashed, the oracle (the ceiling) dotted and PODQN is drawn
thicker, so lines differ without colour.
"""

from __future__ import annotations

import io
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.ticker import EngFormatter

from algos.registry import ALGORITHMS, base_name
from benchmarks.report import statistics
from benchmarks.report.paper_numbers import display_name

DPI = 150
FIG9_SIZE_IN = (11.0, 11.5)
FIG10_SIZE_IN = (11.0, 4.6)
CURVE_BOOTSTRAP_RESAMPLES = 1_000  # at most, for a drawn band; the tables' CIs use `--reps`
CURVE_METRICS = (("targets_found", "Targets found"), ("episode_reward", "Episode reward (team)"))
BAND_ALPHA = 0.16
TITLE_FONT = {"fontsize": 13, "fontweight": "bold"}
CAPTION_FONT = {"fontsize": 9.5, "color": "#444444"}

OKABE_ITO = {
    "black": "#000000",
    "orange": "#E69F00",
    "sky_blue": "#56B4E9",
    "bluish_green": "#009E73",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "reddish_purple": "#CC79A7",
    "grey": "#7F7F7F",
}


@dataclass(frozen=True)
class LineStyle:
    """How one curve is drawn."""

    colour: str
    dashes: str | tuple = "-"
    width: float = 1.7
    zorder: int = 2


N_UAVS_COLOURS = (OKABE_ITO["blue"], OKABE_ITO["orange"], OKABE_ITO["bluish_green"])
VARIANT_DASHES = (":", "-.", (0, (4, 1.5, 1, 1.5, 1, 1.5)), (0, (1, 3)), (0, (6, 1.5, 1, 1.5)))
"""Line patterns of variant labels, by their place in the table: the ablations of one
entry (`make ablate`) share its colour, so their patterns tell them apart."""
EXTRA_COLOURS = (OKABE_ITO["grey"], OKABE_ITO["reddish_purple"], OKABE_ITO["sky_blue"])


@dataclass(frozen=True)
class CurveBand:
    """Mean curve over seeds with its band (`band` is "ci", "minmax" or "none")."""

    frames: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    n_seeds: int
    band: str


def shared_frames(curves: Sequence[pd.DataFrame]) -> np.ndarray:
    """The union of the curves' evaluation frames within the range every curve covers."""
    if not curves:
        return np.empty(0)
    start = max(float(c["frames"].iloc[0]) for c in curves)
    stop = min(float(c["frames"].iloc[-1]) for c in curves)
    frames = np.unique(np.concatenate([c["frames"].to_numpy(dtype=float) for c in curves]))
    return frames[(frames >= start) & (frames <= stop)]


def aggregate_curves(
    curves: Sequence[pd.DataFrame], metric: str, reps: int = CURVE_BOOTSTRAP_RESAMPLES
) -> CurveBand | None:
    """Align seeds' curves on shared frames and reduce them; None if they do not overlap."""
    frames = shared_frames(curves)
    if frames.size == 0:
        return None
    values = np.stack(
        [np.interp(frames, c["frames"].to_numpy(float), c[metric].to_numpy(float)) for c in curves]
    )
    mean = values.mean(axis=0)
    if len(curves) >= 3:
        # Seeds x frames is rliable's runs x tasks: each frame's seeds resampled alone.
        _, ci = statistics.interval_estimates(
            {"curve": values}, statistics.column_means, min(reps, CURVE_BOOTSTRAP_RESAMPLES)
        )
        low, high = ci["curve"]
        constant = np.ptp(values, axis=0) == 0  # exact; keep float noise out of the band
        low, high = np.where(constant, mean, low), np.where(constant, mean, high)
        band = "ci"
    elif len(curves) == 2:
        low, high, band = values.min(axis=0), values.max(axis=0), "minmax"
    else:
        low, high, band = mean, mean, "none"
    return CurveBand(frames, mean, np.asarray(low), np.asarray(high), len(curves), band)


def draw(axes: Axes, curve: CurveBand, style: LineStyle, label: str) -> None:
    """One mean line and its shaded band."""
    axes.plot(
        curve.frames,
        curve.mean,
        color=style.colour,
        linestyle=style.dashes,
        linewidth=style.width,
        zorder=style.zorder,
        label=label,
        marker="o" if curve.frames.size == 1 else None,  # a lone evaluation is still visible
    )
    if curve.band != "none":
        axes.fill_between(
            curve.frames,
            curve.low,
            curve.high,
            color=style.colour,
            alpha=BAND_ALPHA,
            linewidth=0,
            zorder=style.zorder - 1,
        )


def style_axes(axes: Axes, title: str, ylabel: str, empty_note: str | None) -> None:
    """Title, labels, grid and a frame-count formatter; a note if nothing was drawn."""
    axes.set_title(title, loc="left", fontsize=11)
    axes.set_xlabel("Environment frames")
    axes.set_ylabel(ylabel)
    axes.xaxis.set_major_formatter(EngFormatter(sep=""))
    axes.grid(True, color="#DDDDDD", linewidth=0.7)
    axes.set_axisbelow(True)
    for side in ("top", "right"):
        axes.spines[side].set_visible(False)
    if empty_note:
        axes.text(
            0.5,
            0.5,
            empty_note,
            transform=axes.transAxes,
            ha="center",
            va="center",
            color=OKABE_ITO["grey"],
        )


def _band_caption(bands: Sequence[CurveBand]) -> str:
    """What the lines and shaded bands of a figure show."""
    kinds = {b.band for b in bands}
    seeds = sorted({b.n_seeds for b in bands})
    seed_text = f"{seeds[0]}" if len(seeds) == 1 else f"{seeds[0]}-{seeds[-1]}"
    parts = {
        "ci": "95% bootstrap CI of the mean over seeds (rliable; ≥3 seeds)",
        "minmax": "min-max over seeds (2 seeds)",
        "none": "no band (1 seed)",
    }
    shaded = "; ".join(parts[k] for k in ("ci", "minmax", "none") if k in kinds)
    return f"Lines: mean over {seed_text} seeds of the greedy evaluation. Shaded: {shaded}."


def png_bytes(figure: Figure) -> bytes:
    """The figure as PNG bytes at `DPI` (size fixed by the figure size, not cropped)."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI, facecolor="white")
    return buffer.getvalue()


def _fits_width(figure: Figure, artist: Artist) -> bool:
    """Whether the drawn `artist` is no wider than the figure (a PNG of fixed size clips
    whatever sticks out, and constrained layout does not shrink a legend or a caption)."""
    if not isinstance(figure.canvas, FigureCanvasAgg):
        FigureCanvasAgg(figure)
    extent = artist.get_window_extent(figure.canvas.get_renderer())
    return extent.width <= 0.98 * figure.bbox.width


def wrap_to_width(figure: Figure, text: str, **font: object) -> str:
    """`text` with line breaks where it must have them to fit the figure's width."""
    probe = figure.text(0, 0, text, **font)
    try:
        width = len(text)
        while width > 20 and not _fits_width(figure, probe):
            width = int(width * 0.9)
            probe.set_text(textwrap.fill(text, width))
        return probe.get_text()
    finally:
        probe.remove()


def figure_legend(
    figure: Figure, handles: Sequence[Artist], title: str, fontsize: float, max_columns: int
) -> Legend:
    """The legend above the panels, headed by the bold title, in the most columns (up to
    `max_columns`) that fit the figure's width: one row on a wide figure, several on a
    one-panel figure, never clipped at its edges."""
    title = wrap_to_width(figure, title, **TITLE_FONT)
    for columns in range(max(1, min(len(handles), max_columns)), 0, -1):
        legend = figure.legend(
            handles=list(handles),
            loc="outside upper center",
            ncol=columns,
            frameon=False,
            fontsize=fontsize,
            handlelength=2.6,
            title=title,
            title_fontproperties={
                "size": TITLE_FONT["fontsize"],
                "weight": TITLE_FONT["fontweight"],
            },
        )
        if columns == 1 or _fits_width(figure, legend):
            return legend
        legend.remove()
    raise AssertionError("unreachable: one column always returns")


def suptitle(figure: Figure, text: str) -> None:
    """The bold title above the panels (when no legend carries it), wrapped to fit."""
    figure.suptitle(wrap_to_width(figure, text, **TITLE_FONT), **TITLE_FONT)


def caption(figure: Figure, text: str) -> None:
    """The grey caption under the panels, wrapped to the figure's width."""
    figure.supxlabel(wrap_to_width(figure, text, **CAPTION_FONT), **CAPTION_FONT)


def algo_style(algo: str, index: int) -> LineStyle:
    """The registry entry's style (dashed if it does not learn, dotted for a ceiling such
    as the oracle); a variant label (`dqn@algo.lr=...`) gets its entry's colour and a
    dotted pattern by its `index` in the table (`VARIANT_DASHES`), an unknown entry a
    spare colour, dotted."""
    cls = ALGORITHMS.get(algo)
    if cls is None:
        known = ALGORITHMS.get(base_name(algo))
        if known is None:
            return LineStyle(EXTRA_COLOURS[index % len(EXTRA_COLOURS)], ":")
        return LineStyle(known.colour, VARIANT_DASHES[index % len(VARIANT_DASHES)])
    dashes = ":" if cls.ceiling else "-" if cls.learns else "--"
    return LineStyle(cls.colour, dashes, cls.line_width, 3 if cls.line_width > 2 else 2)


def render_fig9(
    curves: Mapping[tuple[str, int], Sequence[pd.DataFrame]],
    algos: Sequence[str],
    n_uavs: Sequence[int],
    context: str = "",
    reps: int = CURVE_BOOTSTRAP_RESAMPLES,
) -> bytes:
    """Figure 9: rows = UAV counts, columns = targets found / episode reward, a line per algo."""
    figure = Figure(
        figsize=(FIG9_SIZE_IN[0], FIG9_SIZE_IN[1] * len(n_uavs) / 3), layout="constrained"
    )
    grid = figure.subplots(
        len(n_uavs), len(CURVE_METRICS), squeeze=False, sharex=True, sharey="col"
    )
    drawn: list[CurveBand] = []
    for row, n in enumerate(n_uavs):
        for column, (metric, label) in enumerate(CURVE_METRICS):
            axes = grid[row, column]
            before = len(drawn)
            for index, algo in enumerate(algos):
                curve = aggregate_curves(curves.get((algo, n), ()), metric, reps)
                if curve is not None:
                    draw(axes, curve, algo_style(algo, index), display_name(algo))
                    drawn.append(curve)
            panel = chr(ord("a") + row * len(CURVE_METRICS) + column)
            note = None if len(drawn) > before else "no finished runs"
            style_axes(axes, f"({panel}) {n} UAVs: {label.lower()}", label, note)
            if row < len(n_uavs) - 1:
                axes.set_xlabel("")
    handles = [
        Line2D([], [], color=s.colour, linestyle=s.dashes, linewidth=s.width, label=display_name(a))
        for i, a in enumerate(algos)
        if any(curves.get((a, n)) for n in n_uavs)
        for s in [algo_style(a, i)]
    ]
    title = "Training curves per algorithm (layout of the paper's Figure 9)"
    if context:
        title = f"{title}: {context}"
    if handles:  # the title heads the legend, so constrained layout stacks them cleanly
        figure_legend(figure, handles, title, fontsize=11, max_columns=len(handles))
    else:
        suptitle(figure, title)
    if drawn:
        caption(figure, _band_caption(drawn))
    return png_bytes(figure)


def render_fig10(
    curves: Mapping[tuple[str, int], Sequence[pd.DataFrame]],
    n_uavs: Sequence[int],
    context: str = "",
    algo: str = "podqn",
    reps: int = CURVE_BOOTSTRAP_RESAMPLES,
) -> bytes:
    """Figure 10: one algorithm (PODQN) across UAV counts, a line per UAV count."""
    figure = Figure(figsize=FIG10_SIZE_IN, layout="constrained")
    grid = figure.subplots(1, len(CURVE_METRICS), squeeze=False)
    drawn: list[CurveBand] = []
    for column, (metric, label) in enumerate(CURVE_METRICS):
        axes = grid[0, column]
        before = len(drawn)
        for index, n in enumerate(n_uavs):
            curve = aggregate_curves(curves.get((algo, n), ()), metric, reps)
            if curve is not None:
                colour = (N_UAVS_COLOURS + EXTRA_COLOURS)[index % 6]
                draw(axes, curve, LineStyle(colour, width=2.0), f"{n} UAVs")
                drawn.append(curve)
        note = None if len(drawn) > before else f"no finished {display_name(algo)} runs"
        style_axes(axes, f"({chr(ord('a') + column)}) {label}", label, note)
        if len(drawn) > before:
            axes.legend(frameon=False, fontsize=10)
    suffix = f": {context}" if context else ""
    suptitle(
        figure,
        f"{display_name(algo)} across UAV counts (layout of the paper's Figure 10){suffix}",
    )
    if drawn:
        caption(figure, _band_caption(drawn))
    return png_bytes(figure)


_algo_style = algo_style  # the name the registry tests use
