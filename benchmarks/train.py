"""Hydra entry point: one benchmark cell, or a grid with -m.

    python -m benchmarks.train algo=podqn env.n_uavs=4 seed=1
    python -m benchmarks.train -m algo=random,dqn,double_dqn,dueling_dqn,vdn,qmix,podqn \
        env.n_uavs=3,4,5 seed=0,1,2 budget=default hydra/launcher=joblib

Each cell writes to <out_dir>/<budget>/<scenario>/<algo>/n<n_uavs>/seed<seed>/ (each of
the first three levels with its section's other overrides as "@k=v,..."); a finished cell
is skipped on re-launch and an interrupted one resumes from its checkpoint. `seeds=[..]`
trains several seeds side by side in one job (`algos.training.trainer.train_seeds`: one vmapped
update for all of them), into sibling seed<s> folders that single runs would write.

A refused config (a bad value or input file, a run folder of another config, a corrupt
or busy run folder, more memory than the machine has, an out_dir that cannot be written)
ends a single run with exit status 2 and the
one-line error; most are caught by `${checked:}` before Hydra creates any folder
(`conf/config.yaml`). In a multirun the error is Hydra's to report, per job.
`HYDRA_FULL_ERROR=1` shows the full trace.

The job returns its score (SPEC §7: mean targets found over the last 5 evaluations,
averaged over `seeds`), which is what a sweeper such as the Optuna one maximises.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from algos.registry import ALGORITHMS
from conf.checks import ConfigValueError, refuse
from conf.schema import register_configs
from envs.config import ConfigError

register_configs(ALGORITHMS)


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> float:
    from algos.training.run_folder import CorruptRunFolder, RunConfigMismatch, RunFolderBusy
    from conf.run_format import WriteError

    refused = (ConfigError, ConfigValueError, RunConfigMismatch, CorruptRunFolder, RunFolderBusy)
    try:
        return run_job(cfg)
    except (*refused, WriteError) as e:  # WriteError: a read-only or full disk mid-run
        if HydraConfig.get().mode == RunMode.MULTIRUN:
            raise
        refuse(e)
        raise  # unreachable: refuse() exits


def run_job(cfg: DictConfig) -> float:
    from algos.training.run_folder import RunFolder
    from algos.training.trainer import train, train_seeds  # heavy imports after Hydra validated cfg

    typed = OmegaConf.to_object(cfg)
    job_dir = Path(HydraConfig.get().runtime.output_dir)
    seeds = list(typed.seeds) or [typed.seed]
    # Each seed is recorded exactly as a single run of it would be.
    run_dirs = {s: job_dir if s == typed.seed else job_dir.with_name(f"seed{s}") for s in seeds}
    if len(seeds) == 1:
        single = dataclasses.replace(typed, seed=seeds[0], seeds=[])
        summaries = {seeds[0]: train(single, run_dirs[seeds[0]])}
    else:
        summaries = train_seeds(typed, run_dirs)
    scores = []
    for seed in seeds:
        summary, run_dir = summaries[seed], run_dirs[seed]
        scores.append(RunFolder(run_dir).score())
        final = summary["final"]
        print(
            f"[done] {summary['algo']} n={summary['n_uavs']} seed={seed}: "
            f"targets found {final['targets_found']:.2f} (last-5 mean {scores[-1]:.2f}), "
            f"reward {final['episode_reward']:.1f}, success {final['success_rate']:.2f}, "
            f"{summary['wall_time_s']:.0f}s"
        )
    return sum(scores) / len(scores)


if __name__ == "__main__":
    main()
