"""TorchRL loggers behind one small interface (csv | wandb | tensorboard).

The run folder's eval.csv / train.csv are always written by the trainer; this only
adds the user's chosen live logger.
"""

from __future__ import annotations

from pathlib import Path

from torchrl.record.loggers import CSVLogger, Logger


class TrainingLogger:
    def __init__(self, logger: Logger | None):
        self.logger = logger

    def log(self, scalars: dict[str, float], step: int, prefix: str) -> None:
        if self.logger is None:
            return
        for name, value in scalars.items():
            self.logger.log_scalar(f"{prefix}/{name}", float(value), step=step)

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
            )
        )
    raise ValueError(f"logger.name must be one of csv, wandb, tensorboard, got {name!r}")
