# Entry config of `python -m benchmarks.train`. Types come from conf/schema.py.
defaults:
  - train_schema
  - env: paper
  - algo: podqn
  - budget: default
  - logger: csv
  - _self_

hydra:
  run:
    dir: ${out_dir}/${budget.name}/${algo.name}/n${env.n_uavs}/seed${seed}
  sweep:
    dir: ${out_dir}/${budget.name}
    subdir: ${algo.name}/n${env.n_uavs}/seed${seed}
  job:
    chdir: false
