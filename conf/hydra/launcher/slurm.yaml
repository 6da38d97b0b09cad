# Slurm via submitit: `python -m benchmarks.train -m hydra/launcher=slurm ...`.
# Edit partition / time / cpus for your cluster (or override on the command line,
# e.g. hydra.launcher.partition=gpu). One cell per job; results land in the same
# <out_dir>/<budget>/... folders as local runs, so `benchmarks.report` is unchanged.
defaults:
  - submitit_slurm

partition: null        # your Slurm partition, e.g. cpu
timeout_min: 30        # a default-budget cell takes ~2 minutes on one core
cpus_per_task: 1       # cells are single-threaded (pass threads=1)
mem_gb: 4
nodes: 1
tasks_per_node: 1
array_parallelism: 64  # how many cells may run at once
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
# Preemption (README "Launchers"): Slurm sends SIGUSR2 this many seconds before the time
# limit; the run checkpoints at its next batch boundary and submitit requeues the job,
# which resumes from checkpoint.pt. Leave room for one batch plus a checkpoint write.
signal_delay_s: 120
# How often a job may be requeued after hitting its time limit (0: never; preemptions
# by the scheduler are requeued regardless). Each requeue resumes bit-exactly.
max_num_timeout: 3
