"""Hydra entry point: one benchmark cell, or a grid with -m.

    python -m benchmarks.train algo=podqn env.n_uavs=4 seed=1
    python -m benchmarks.train -m algo=random,dqn,double_dqn,dueling_dqn,vdn,qmix,podqn \
        env.n_uavs=3,4,5 seed=0,1,2 budget=default hydra/launcher=joblib

Each cell writes to <out_dir>/<budget>/<algo>/n<n_uavs>/seed<seed>/; a finished cell is
skipped on re-launch and an interrupted one resumes from its checkpoint.
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from conf.schema import register_configs

register_configs()


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> float:
    from algos.trainer import train  # heavy imports after Hydra has validated the config

    typed = OmegaConf.to_object(cfg)
    summary = train(typed, HydraConfig.get().runtime.output_dir)
    final = summary["final"]
    print(
        f"[done] {summary['algo']} n={summary['n_uavs']} seed={summary['seed']}: "
        f"targets found {final['targets_found']:.2f}, reward {final['episode_reward']:.1f}, "
        f"success {final['success_rate']:.2f}, {summary['wall_time_s']:.0f}s"
    )
    return final["targets_found"]


if __name__ == "__main__":
    main()
