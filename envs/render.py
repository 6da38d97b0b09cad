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

from envs import realism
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
DISC_STYLE = {"facecolor": (0.4, 0.4, 0.4, 0.35), "edgecolor": "dimgrey", "hatch": "//"}
OUT_OF_TOUCH_ALPHA = 0.25
"""SPEC §8.2: a UAV that received no teammate's reading this step is drawn this faint."""
WIND_ARROW_PER_SPEED = 10.0
"""Length of the wind arrow (map units) per unit of wind speed."""


def draw_obstacles(axes, config: EnvConfig) -> int:
    """The no-fly discs of `config.obstacles_file` (SPEC §8.4), hatched grey; returns K."""
    discs = realism.load_obstacles(config)
    if discs is None:
        return 0
    for x, y, radius in discs.tolist():
        axes.add_patch(Circle((x, y), radius, linewidth=1.0, zorder=1, **DISC_STYLE))
    return discs.shape[0]


def draw_wind(axes, config: EnvConfig, wind: np.ndarray | None = None) -> None:
    """A wind arrow in the map's upper right (SPEC §8.3): `wind` `[2]` (the episode's
    velocity) or, without it, the configured heading; a drawn heading is only named."""
    if not realism.windy(config):
        return
    label = f"wind {config.wind_speed:g}"
    if config.wind_gust > 0:
        label += f" + gusts {config.wind_gust:g}"
    if wind is None and config.wind_direction is not None:
        heading = np.radians(config.wind_direction)
        wind = config.wind_speed * np.array([np.cos(heading), np.sin(heading)])
    anchor = np.array([config.width * 0.85, config.height * 0.9])
    if wind is None or not np.any(wind):
        label += " (heading drawn per episode)" if config.wind_speed > 0 else ""
    else:
        tip = anchor + WIND_ARROW_PER_SPEED * np.asarray(wind, float)
        axes.annotate(
            "",
            xy=tuple(tip),
            xytext=tuple(anchor),
            arrowprops={"arrowstyle": "-|>", "color": "steelblue", "lw": 2.0},
            zorder=7,
        )
    axes.text(*anchor, label, color="steelblue", fontsize="small", ha="right", va="bottom")


def realism_legend_handles(config: EnvConfig) -> list:
    """Legend entries for what SPEC §8 adds to a map: discs and faded (out of touch) UAVs."""
    from matplotlib.patches import Patch

    handles = []
    if config.obstacles_file:
        handles.append(Patch(label="no-fly disc", linewidth=1.0, **DISC_STYLE))
    if realism.teammate_blocks(config):
        handles.append(
            Line2D(
                [],
                [],
                color="grey",
                marker="o",
                alpha=OUT_OF_TOUCH_ALPHA,
                linestyle="none",
                label="out of touch (faded)",
            )
        )
    return handles


def faded(colours: np.ndarray, out_of_touch: np.ndarray | None) -> np.ndarray:
    """The UAV colours with those out of touch (SPEC §8.2) made faint."""
    colours = np.array(colours, dtype=float)
    if out_of_touch is not None:
        colours[np.asarray(out_of_touch, bool), 3] = OUT_OF_TOUCH_ALPHA
    return colours


def uav_colours(n_uavs: int) -> np.ndarray:
    """One RGBA colour per UAV: a fixed palette for small teams, a cyan-magenta ramp beyond."""
    from matplotlib import colormaps
    from matplotlib.colors import to_rgba_array

    if n_uavs <= len(UAV_PALETTE):
        return to_rgba_array(UAV_PALETTE[:n_uavs])
    return colormaps["cool"](np.linspace(0.0, 1.0, n_uavs))


def sensor_circle(position, colour, config: EnvConfig) -> Circle:
    """A UAV's sensing disc (radius `sensor_range`), dashed in its colour."""
    return Circle(
        tuple(position),
        config.sensor_range,
        facecolor=(*colour[:3], 0.08),
        edgecolor=colour,
        linestyle="--",
        linewidth=1.0,
    )


def draw_uavs(axes, positions: np.ndarray, yaw: np.ndarray, colours, config: EnvConfig):
    """Each UAV as a dot with a heading arrow; returns (arrows, dots) for animation.

    An arrow shows where the UAV flies next: its length is 2.5 steps at speed v.
    """
    arrows = axes.quiver(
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
    dots = axes.scatter(
        positions[:, 0], positions[:, 1], c=colours, s=30, edgecolors="black", zorder=5
    )
    return arrows, dots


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
    wind: np.ndarray | None = None,
    out_of_touch: np.ndarray | None = None,
) -> np.ndarray:
    """Draw the current map and return it as an HxWx3 uint8 RGB array.

    Args:
        positions: UAV positions `[n, 2]`; yaw: headings `[n]` (radians).
        targets: target positions `[m, 2]`; found: found flags `[m]`.
        trails: every UAV's positions so far `[T, n, 2]` (T >= 1, oldest first).
        config: the env config (map size, sensor range, t_limit).
        step: steps taken in this episode, shown in the title.
        path: if given, the image is also written there as a PNG (folders are created).
        wind: the episode's wind velocity `[2]` (SPEC §8.3), drawn as an arrow.
        out_of_touch: `[n]` UAVs that received no teammate's reading (SPEC §8.2): faded.
    The obstacles file's discs (SPEC §8.4) are drawn from `config`.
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

    draw_obstacles(axes, config)
    draw_wind(axes, config, wind)
    colours = faded(uav_colours(n_uavs), out_of_touch)
    for index in range(n_uavs):
        colour = colours[index]
        axes.plot(
            trails[:, index, 0], trails[:, index, 1], color=colour, linewidth=1.2, alpha=colour[3]
        )
        axes.add_patch(sensor_circle(positions[index], colour, config))
    draw_uavs(axes, positions, yaw, colours, config)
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
        *realism_legend_handles(config),
    ]
    return handles
