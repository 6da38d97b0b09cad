"""Animated search episodes: growing trails, moving sensor circles, targets turning found.

The animated counterpart of `envs.render`: one or more episodes (panels side by side, e.g.
random actions beside a reference policy on the same layout) drawn frame by frame and encoded
as a GIF by matplotlib's animation writer `PillowWriter`. Like the static
renderer it draws on a private `Figure` + Agg canvas, never `pyplot`.

An episode is an `EpisodeTrace`, built from the env's global `"state"` (SPEC §2.5: every
UAV's position and heading, every target's position and found flag), so anything that
records the state sequence of an episode can be animated; frame 0 is the reset state
and frame t the state after step t.
"""

from __future__ import annotations

import io
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

from envs import realism
from envs.config import EnvConfig
from envs.render import (
    FOUND_STYLE,
    MAX_LEGEND_UAVS,
    UNFOUND_STYLE,
    draw_obstacles,
    draw_uavs,
    draw_wind,
    faded,
    realism_legend_handles,
    sensor_circle,
    uav_colours,
)

DEFAULT_FPS = 8
"""Frames per second of a GIF: a 50-step episode plays in about 6 seconds."""
PANEL_INCHES = (4.8, 4.6)
LEGEND_INCHES = 1.7
LEFT_INCHES = 0.6
"""Room for the y label left of the first panel and for the legend right of the last."""


@dataclass(frozen=True)
class EpisodeTrace:
    """One episode's world, frame by frame (F = steps + 1 frames)."""

    positions: np.ndarray
    """UAV positions `[F, n, 2]`."""
    yaw: np.ndarray
    """UAV headings `[F, n]` (radians)."""
    targets: np.ndarray
    """Target positions `[F, m, 2]` (they move only with `target_speed > 0`)."""
    found: np.ndarray
    """Found flags `[F, m]` (never revert)."""
    out_of_touch: np.ndarray | None = None
    """SPEC §8.2: `[F, n]` UAVs that received no teammate's reading (drawn faded)."""

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def targets_found(self) -> int:
        """Targets found by the end of the episode (the last frame's count)."""
        return int(self.found[-1].sum())


def trace_from_states(states, config: EnvConfig, observations=None) -> EpisodeTrace:
    """An `EpisodeTrace` from the env's `"state"` rows `[F, 4n + 3m]` (tensor or array).

    Layout (`envs.dynamics.observe`): per UAV `[x/width, y/height, cos yaw, sin yaw]`,
    then per target `[x/width, y/height, found]`. `observations` `[F, n, obs_dim]`, when
    given, say which UAVs were out of touch at each frame (SPEC §8.2).
    """
    out_of_touch = None
    if observations is not None and realism.teammate_blocks(config):
        obs = observations.cpu() if hasattr(observations, "cpu") else torch.as_tensor(observations)
        out_of_touch = realism.out_of_touch(obs, config).numpy()
    states = np.asarray(states.cpu() if hasattr(states, "cpu") else states, dtype=np.float64)
    n = config.n_uavs
    scale = np.array([config.width, config.height])
    uavs = states[:, : 4 * n].reshape(-1, n, 4)
    targets = states[:, 4 * n :].reshape(states.shape[0], -1, 3)
    return EpisodeTrace(
        positions=uavs[..., :2] * scale,
        yaw=np.arctan2(uavs[..., 3], uavs[..., 2]),
        targets=targets[..., :2] * scale,
        found=targets[..., 2] > 0.5,
        out_of_touch=out_of_touch,
    )


class _Panel:
    """The artists of one episode's axes, updated in place at every frame."""

    def __init__(self, axes, trace: EpisodeTrace, label: str, config: EnvConfig, limits):
        self.axes, self.trace, self.label, self.config = axes, trace, label, config
        n = trace.positions.shape[1]
        colours = uav_colours(n)
        axes.add_patch(
            Rectangle((0, 0), config.width, config.height, fill=False, edgecolor="black", lw=1.5)
        )
        draw_obstacles(axes, config)  # SPEC §8.4 discs
        draw_wind(axes, config)  # SPEC §8.3: the configured heading, or its speed only
        self.colours = colours
        start = trace.positions[0]
        axes.scatter(*start.T, facecolors="none", edgecolors=colours, marker="s", s=25, zorder=3)
        self.trails = [
            axes.plot([], [], color=colours[i], linewidth=1.2, alpha=0.8)[0] for i in range(n)
        ]
        self.circles = []
        for i in range(n):
            circle = sensor_circle(start[i], colours[i], config)
            axes.add_patch(circle)
            self.circles.append(circle)
        self.arrows, self.uavs = draw_uavs(axes, start, trace.yaw[0], colours, config)
        self.found = axes.plot([], [], linestyle="none", zorder=6, **FOUND_STYLE)[0]
        self.unfound = axes.plot([], [], linestyle="none", zorder=6, **UNFOUND_STYLE)[0]
        (x_low, x_high), (y_low, y_high) = limits
        axes.set_xlim(x_low, x_high)
        axes.set_ylim(y_low, y_high)
        axes.set_aspect("equal")
        axes.set_xlabel("x (map units)")
        axes.grid(True, linewidth=0.3, alpha=0.5)

    def draw(self, frame: int) -> None:
        # A shorter episode (ended early: all found) holds its last frame.
        trace, t = self.trace, min(frame, self.trace.n_frames - 1)
        positions, yaw = trace.positions[t], trace.yaw[t]
        for i, trail in enumerate(self.trails):
            trail.set_data(trace.positions[: t + 1, i, 0], trace.positions[: t + 1, i, 1])
            self.circles[i].set_center(tuple(positions[i]))
        self.uavs.set_offsets(positions)
        if trace.out_of_touch is not None:
            self.uavs.set_facecolors(faded(self.colours, trace.out_of_touch[t]))
        self.arrows.set_offsets(positions)
        self.arrows.set_UVC(np.cos(yaw), np.sin(yaw))
        found = trace.found[t]
        self.found.set_data(*trace.targets[t][found].T)
        self.unfound.set_data(*trace.targets[t][~found].T)
        ended = "  (ended)" if frame >= trace.n_frames - 1 and t < self.config.t_limit else ""
        self.axes.set_title(
            f"{self.label}\nstep {t}/{self.config.t_limit}   "
            f"targets found {int(found.sum())}/{found.size}{ended}",
            fontsize="medium",
        )


def _limits(traces: Sequence[EpisodeTrace], config: EnvConfig):
    """Fixed axes limits for the whole animation (the same for every panel): the map,
    every UAV's sensor circle on every frame and every target, each with a margin."""
    reach = config.sensor_range + 1.0
    points = [np.array([[-1.0, -1.0], [config.width + 1.0, config.height + 1.0]])]
    for trace in traces:
        flat = trace.positions.reshape(-1, 2)
        points += [flat - reach, flat + reach, trace.targets.reshape(-1, 2)]
    points = np.concatenate(points)
    return tuple(zip(points.min(axis=0), points.max(axis=0), strict=True))


def _legend_handles(n_uavs: int, config: EnvConfig) -> list[Line2D]:
    handles = [
        Line2D([], [], linestyle="none", label="target found", **FOUND_STYLE),
        Line2D([], [], linestyle="none", label="target not found", **UNFOUND_STYLE),
    ]
    colours = uav_colours(n_uavs)
    if n_uavs <= MAX_LEGEND_UAVS:
        handles += [
            Line2D([], [], color=c, marker="o", markeredgecolor="black", label=f"uav_{i}")
            for i, c in enumerate(colours)
        ]
    else:
        handles.append(Line2D([], [], color="grey", marker="o", label="UAV + trail"))
    handles += [
        Line2D([], [], color="grey", marker="s", mfc="none", linestyle="none", label="start"),
        Line2D(
            [], [], color="grey", linestyle="--", label=f"sensor range ({config.sensor_range:g})"
        ),
        Line2D([], [], color="black", linewidth=1.5, label="map boundary"),
        *realism_legend_handles(config),
    ]
    return handles


class SearchAnimation:
    """Episodes side by side, one panel each; the animation lasts the longest episode.

    Args:
        panels: (trace, label) per panel, e.g. `[(trace, "PODQN, search, n=3, seed 0")]`.
        config: the env config all panels share (map size, sensor range, t_limit).
        dpi: resolution; 80 gives a 50-step single-panel GIF of a few hundred kB.
    """

    def __init__(self, panels: Sequence[tuple[EpisodeTrace, str]], config: EnvConfig, dpi=80):
        if not panels:
            raise ValueError("SearchAnimation needs at least one (trace, label) panel")
        traces = [trace for trace, _ in panels]
        self.n_frames = max(trace.n_frames for trace in traces)
        width = LEFT_INCHES + PANEL_INCHES[0] * len(panels) + LEGEND_INCHES
        self.figure = Figure(figsize=(width, PANEL_INCHES[1]), dpi=dpi)
        FigureCanvasAgg(self.figure)
        self.dpi = dpi
        limits = _limits(traces, config)
        grid = self.figure.add_gridspec(
            1, len(panels), left=LEFT_INCHES / width, right=1 - LEGEND_INCHES / width, wspace=0.15
        )
        self.panels = [
            _Panel(self.figure.add_subplot(grid[0, k]), trace, label, config, limits)
            for k, (trace, label) in enumerate(panels)
        ]
        self.panels[0].axes.set_ylabel("y (map units)")
        self.figure.legend(
            handles=_legend_handles(traces[0].positions.shape[1], config),
            loc="center right",
            fontsize="small",
            frameon=False,
        )
        self.draw(0)

    def draw(self, frame: int) -> list:
        for panel in self.panels:
            panel.draw(frame)
        return []

    def frame(self, frame: int) -> np.ndarray:
        """Frame `frame` as an HxWx3 uint8 RGB array."""
        self.draw(frame)
        self.figure.canvas.draw()
        return np.asarray(self.figure.canvas.buffer_rgba())[..., :3].copy()

    def frames(self) -> np.ndarray:
        """Every frame, `[F, H, W, 3]` uint8 (for a logger's video)."""
        return np.stack([self.frame(k) for k in range(self.n_frames)])

    def gif_bytes(self, fps: int = DEFAULT_FPS) -> bytes:
        """The animation encoded by matplotlib's PillowWriter, one GIF frame per frame.

        The writer is driven directly (matplotlib's documented `saving` pattern) rather
        than through `FuncAnimation.save`, which would draw every frame twice on Agg.
        """
        writer = PillowWriter(fps=fps)
        # PillowWriter writes to a path; a private temporary folder keeps the caller's
        # destination untouched until it writes the finished bytes atomically.
        with tempfile.TemporaryDirectory(prefix="uav-animation-") as folder:
            path = Path(folder) / "episode.gif"
            with writer.saving(self.figure, path, self.dpi):
                for frame in range(self.n_frames):
                    self.draw(frame)
                    writer.grab_frame()
            return path.read_bytes()


def encode_gif(frames: np.ndarray, fps: int = DEFAULT_FPS) -> bytes:
    """RGB frames `[F, H, W, 3]` (uint8) as GIF bytes, with Pillow (matplotlib's own
    dependency): what a logger needs when it has frames rather than an animation."""
    from PIL import Image

    images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
    if not images:
        raise ValueError("encode_gif needs at least one frame")
    buffer = io.BytesIO()
    images[0].save(
        buffer,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=round(1000 / fps),
        loop=0,
    )
    return buffer.getvalue()
