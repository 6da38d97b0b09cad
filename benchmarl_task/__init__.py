"""BenchMARL on the UAV search task: an optional extra with its own venv (.venv-benchmarl).

BenchMARL 1.5.2 needs torchrl < 0.12, so it cannot share the main venv (torchrl 0.15).
`make benchmarl` builds `.venv-benchmarl` from `benchmarl_task/requirements.lock` and runs
`python -m benchmarl_task.run` with it; the run folders it writes are read by
`benchmarks.report` (main venv) beside our own algorithms.

Modules:
    scenarios   conf/env/<name>.yaml -> EnvConfig fields, with a plain YAML loader
    task        the BenchMARL `Task` / `TaskClass` for `UAVSearchEnv`
    evaluation  our greedy evaluation protocol (a copy of `algos.training.evaluation`, tested equal)
    outputs     the run-folder format of `algos.training.run_folder`, written without importing it
    run         the CLI: train one BenchMARL experiment, evaluate it our way, write the folder

This package is not named `benchmarl` on purpose: run from the repository root, such a
folder would shadow the installed BenchMARL package. Only `task` and `run` import
BenchMARL; the other modules need just torch, torchrl, tensordict and PyYAML, so the main
test suite can check them.
"""
