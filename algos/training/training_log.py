"""TorchRL loggers behind one small interface (csv | wandb | tensorboard).

The run folder's eval.csv / train.csv are always written by the trainer; this only
adds the user's chosen live logger, and (wandb only) a video of the final policy.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from torchrl.record.loggers import CSVLogger, Logger


class TrainingLogger:
    def __init__(self, logger: Logger | None, videos: bool = False):
        self.logger = logger
        self.wants_video = videos and logger is not None
        """Whether `log_video` records anything (wandb); the trainer renders only then."""

    def log(self, scalars: dict[str, float], step: int, prefix: str) -> None:
        if self.logger is None:
            return
        for name, value in scalars.items():
            self.logger.log_scalar(f"{prefix}/{name}", float(value), step=step)

    def log_video(self, frames: np.ndarray, step: int, name: str = "eval/episode") -> None:
        """Log RGB frames `[F, H, W, 3]` (uint8) as one video; a no-op for csv/tensorboard.

        TorchRL's `log_video` and `wandb.Video(array)` encode through moviepy, which is not
        in the pinned stack; a GIF encoded here with Pillow goes to `wandb.Video` as bytes,
        which needs nothing else (works offline). TensorBoard's `add_video` needs moviepy
        too, so tensorboard runs get no video.
        """
        if not self.wants_video:
            return
        import wandb

        from envs.animation import encode_gif

        video = wandb.Video(io.BytesIO(encode_gif(frames)), format="gif")
        self.logger.log_metrics({name: video}, step=step)

    def finish(self) -> None:
        experiment = getattr(self.logger, "experiment", None)
        if hasattr(experiment, "finish"):  # wandb run
            experiment.finish()


def make_logger(cfg, run_path: Path) -> TrainingLogger:
    name = cfg.logger.name
    exp_name = f"{cfg.algo.name}_n{cfg.env.n_uavs}_seed{cfg.seed}"
    if name == "csv":
        return TrainingLogger(CSVLogger(exp_name=exp_name, log_dir=str(run_path / "logs")))
    if name == "tensorboard":
        from torchrl.record.loggers import TensorboardLogger

        return TrainingLogger(TensorboardLogger(exp_name=exp_name, log_dir=str(run_path / "tb")))
    if name == "wandb":
        from torchrl.record.loggers import WandbLogger

        return TrainingLogger(
            WandbLogger(
                exp_name=exp_name,
                offline=cfg.logger.wandb_mode == "offline",
                save_dir=str(run_path),
                project=cfg.logger.project,
            ),
            videos=True,
        )
    raise ValueError(f"logger.name must be one of csv, wandb, tensorboard, got {name!r}")
