# Entry config of `python -m benchmarks.train`. Types come from conf/schema.py.
# A run's folder: <out_dir>/<budget>/<scenario>/<algo>/n<n_uavs>/seed<seed>/, where each
# of the first three levels carries its section's other overrides as "@key=value,...",
# so distinct configs never share a folder (conf/run_identity.py says which keys count).
# `${checked:}` (conf/schema.py) validates the whole config when Hydra resolves the
# folder, before it creates one: a refused config leaves nothing on disk.
defaults:
  - train_schema
  - env: paper
  - algo: podqn
  - budget: default
  - logger: csv
  # hparams=paper puts the paper's Table 1 settings over a learner's tuned defaults.
  - hparams: tuned
  - optional hparams_by_algo: ${hparams}_${algo}
  # A scenario's own tuned values (SPEC §9), where its study exists: the env preset picks
  # conf/hparams_by_scenario/tuned_<env>_<algo>.yaml over conf/algo/<algo>.yaml's values
  # (tuned on search). hparams=search keeps search's values on every scenario.
  - optional hparams_by_scenario: ${hparams}_${env}_${algo}
  - _self_

hydra:
  run:
    dir: ${checked:}${out_dir}/${budget.name}${variant:${hydra:overrides.task},budget}/${env.name}${variant:${hydra:overrides.task},env}/${algo.name}${variant:${hydra:overrides.task},algo}/n${env.n_uavs}/seed${seed}
  sweep:
    dir: ${checked:}${out_dir}
    subdir: ${checked:}${budget.name}${variant:${hydra:overrides.task},budget}/${env.name}${variant:${hydra:overrides.task},env}/${algo.name}${variant:${hydra:overrides.task},algo}/n${env.n_uavs}/seed${seed}
  job:
    chdir: false
