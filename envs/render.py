"""Matplotlib rendering of one search episode: map, targets, UAVs, sensor circles, trails.

Drawing goes through a private `Figure` + Agg canvas, never `pyplot`, so it needs no
display, leaves no global figure state behind and is safe to call from many envs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.image import imsave
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle

from envs.config import EnvConfig

# tab10 without its green and red, which are reserved for found / unfound targets.
UAV_PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
# Above this many UAVs a per-UAV legend entry would swamp the figure.
MAX_LEGEND_UAVS = len(UAV_PALETTE)
FOUND_STYLE = {"marker": "*", "color": "#2ca02c", "markersize": 14, "markeredgecolor": "black"}
UNFOUND_STYLE = {"marker": "X", "color": "#d62728", "markersize": 10, "markeredgecolor": "black"}


def uav_colours(n_uavs: int) -> np.ndarray:
    """One RGBA colour per UAV: a fixed palette for small teams, a cyan-magenta ramp beyond."""
    from matplotlib import colormaps
    from matplotlib.colors import to_rgba_array

    if n_uavs <= len(UAV_PALETTE):
        return to_rgba_array(UAV_PALETTE[:n_uavs])
    return colormaps["cool"](np.linspace(0.0, 1.0, n_uavs))


def render_search_map(
    positions: np.ndarray,
    yaw: np.ndarray,
    targets: np.ndarray,
    found: np.ndarray,
    trails: np.ndarray,
    config: EnvConfig,
    step: int,
    path: str | Path | None = None,
    size_inches: tuple[float, float] = (8.0, 6.4),
    dpi: int = 100,
) -> np.ndarray:
    """Draw the current map and return it as an HxWx3 uint8 RGB array.

    Args:
        positions: UAV positions `[n, 2]`; yaw: headings `[n]` (radians).
        targets: target positions `[m, 2]`; found: found flags `[m]`.
        trails: every UAV's positions so far `[T, n, 2]` (T >= 1, oldest first).
        config: the env config (map size, sensor range, t_limit).
        step: steps taken in this episode, shown in the title.
        path: if given, the image is also written there as a PNG (folders are created).
    """
    positions, yaw = np.asarray(positions, float), np.asarray(yaw, float)
    targets, found = np.asarray(targets, float), np.asarray(found, bool)
    trails = np.asarray(trails, float).reshape(-1, positions.shape[0], 2)
    n_uavs = positions.shape[0]

    figure = Figure(figsize=size_inches, dpi=dpi)
    canvas = FigureCanvasAgg(figure)
    axes = figure.add_subplot(1, 1, 1)
    axes.add_patch(
        Rectangle((0, 0), config.width, config.height, fill=False, edgecolor="black", linewidth=1.5)
    )

    colours = uav_colours(n_uavs)
    for index in range(n_uavs):
        colour = colours[index]
        axes.plot(trails[:, index, 0], trails[:, index, 1], color=colour, linewidth=1.2, alpha=0.8)
        axes.add_patch(
            Circle(
                tuple(positions[index]),
                config.sensor_range,
                facecolor=(*colour[:3], 0.08),
                edgecolor=colour,
                linestyle="--",
                linewidth=1.0,
            )
        )
    # Heading arrows show where each UAV flies next; length ~ one step at speed v.
    axes.quiver(
        positions[:, 0],
        positions[:, 1],
        np.cos(yaw),
        np.sin(yaw),
        color=colours,
        angles="xy",
        scale_units="xy",
        scale=1.0 / (2.5 * config.speed),
        width=0.006,
        zorder=4,
    )
    axes.scatter(positions[:, 0], positions[:, 1], c=colours, s=30, edgecolors="black", zorder=5)
    axes.scatter(*trails[0].T, facecolors="none", edgecolors=colours, marker="s", s=25, zorder=3)
    axes.plot(*targets[found].T, linestyle="none", zorder=6, **FOUND_STYLE)
    axes.plot(*targets[~found].T, linestyle="none", zorder=6, **UNFOUND_STYLE)

    _frame_axes(axes, trails, positions, config)
    axes.set_title(
        f"step {step}/{config.t_limit}   targets found {int(found.sum())}/{len(found)}"
        f"   ({n_uavs} UAV{'s' if n_uavs != 1 else ''})"
    )
    axes.legend(
        handles=_legend_handles(colours, int(found.sum()), int((~found).sum()), config),
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        borderaxespad=0.0,
        fontsize="small",
    )
    figure.tight_layout()
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    if path is not None:
        save_png(image, path)
    return image


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an HxWx3 uint8 array as a PNG, creating parent folders; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imsave(path, image)
    return path


def _frame_axes(axes, trails: np.ndarray, positions: np.ndarray, config: EnvConfig) -> None:
    # Show the whole map, widened so that every trail and current sensor circle fits.
    margin = 1.0
    points = np.concatenate(
        (trails.reshape(-1, 2), positions - config.sensor_range, positions + config.sensor_range)
    )
    low = np.minimum(points.min(axis=0), 0.0) - margin
    high = np.maximum(points.max(axis=0), (config.width, config.height)) + margin
    axes.set_xlim(low[0], high[0])
    axes.set_ylim(low[1], high[1])
    axes.set_aspect("equal")
    axes.set_xlabel("x (map units)")
    axes.set_ylabel("y (map units)")
    axes.grid(True, linewidth=0.3, alpha=0.5)


def _legend_handles(colours: np.ndarray, n_found: int, n_unfound: int, config: EnvConfig):
    handles = [
        Line2D([], [], linestyle="none", label=f"target found ({n_found})", **FOUND_STYLE),
        Line2D([], [], linestyle="none", label=f"target not found ({n_unfound})", **UNFOUND_STYLE),
    ]
    if len(colours) <= MAX_LEGEND_UAVS:
        handles += [
            Line2D([], [], color=colour, marker="o", markeredgecolor="black", label=f"uav_{i}")
            for i, colour in enumerate(colours)
        ]
    else:
        handles.append(
            Line2D([], [], color="grey", marker="o", markeredgecolor="black", label="UAV + trail")
        )
    handles += [
        Line2D(
            [],
            [],
            color="grey",
            marker="s",
            markerfacecolor="none",
            linestyle="none",
            label="start",
        ),
        Line2D(
            [], [], color="grey", linestyle="--", label=f"sensor range ({config.sensor_range:g})"
        ),
        Line2D([], [], color="black", linewidth=1.5, label="map boundary"),
    ]
    return handles
