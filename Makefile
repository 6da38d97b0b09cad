# uav-search-bench. `make test` bootstraps .venv from requirements.lock on first use.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
BUDGET ?= default
SEEDS  ?= 0,1,2
JOBS   ?= 2
# The grid comes from the algorithm registry (every learner and reference policy), the
# slowest cells first (reports keep table order whatever the launch order).
ALGOS  ?= $(shell $(PY) -m algos grid)
SCENARIOS ?= search,paper,unknown
UAVS   ?= 5,4,3
OUT    ?= runs
# Extra Hydra overrides for every job of `make reproduce` (e.g. ARGS=hparams=paper), and
# extra options for its report (e.g. REPORT_ARGS='--algos dqn dqn@hparams=paper').
ARGS   ?=
REPORT_ARGS ?=
comma  := ,
space  := $(subst ,, )

TRIALS ?= 16

.PHONY: install test lint format demo bench-env bench-scale bench-train bench-compile smoke reproduce report tune lock clean benchmarl \
	results-search-hparams-paper results-paper-budget ablate tune-all confirm results-long results-apf ablate-memory ablate-tuned

install: $(STAMP)

$(STAMP): requirements.lock pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "need $(PYTHON) (set PYTHON=...)"; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadgroup -q --durations=15

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

format: $(STAMP)
	$(PY) -m ruff format .
	$(PY) -m ruff check --fix .

demo: $(STAMP)
	$(PY) -m benchmarks.demo --animate

bench-env: $(STAMP)
	$(PY) -m benchmarks.perf.env_throughput

# Issue 25: env speed and memory against n and num_envs, each learner's update against n,
# each point in its own process (peak memory), with fitted log-log exponents and a PNG.
bench-scale: $(STAMP)
	$(PY) -m benchmarks.perf.scale_costs --out results/bench_scale $(ARGS)

bench-train: $(STAMP)
	$(PY) -m benchmarks.perf.train_throughput

# Issue 26: where else torch.compile pays: each entry's greedy evaluation and each
# learner's stacked update, eager vs compiled in one process (README "Where else compiling pays").
bench-compile: $(STAMP)
	$(PY) -m benchmarks.perf.compile_gains --out results/bench_compile/compile_gains.csv

# Where a grid's cells run: LAUNCHER=joblib (JOBS cells at once on this machine, the
# default), submitit_local (the Slurm code path, locally), slurm (conf/hydra/launcher/
# slurm.yaml: one job per cell, seeds stacked inside; set its mem_gb from README "large").
LAUNCHER ?= joblib
LAUNCH = hydra/launcher=$(LAUNCHER) $(if $(filter joblib,$(LAUNCHER)),hydra.launcher.n_jobs=$(JOBS))

# Every registry entry x scenarios x UAV counts as one Hydra multirun, each job training
# all SEEDS side by side (one vmapped update), then one report over all scenarios and
# exactly those seeds (a folder may hold more, e.g. the ablation grid's seeds 3-4).
# Finished cells are skipped, so a grid can be completed in parts.
reproduce: $(STAMP)
	$(PY) -m benchmarks.train -m algo=$(ALGOS) env=$(SCENARIOS) env.n_uavs=$(UAVS) \
	    seed=$(firstword $(subst $(comma),$(space),$(SEEDS))) 'seeds=[$(SEEDS)]' budget=$(BUDGET) out_dir=$(OUT) threads=1 progress=false \
	    $(LAUNCH) $(ARGS)
	$(PY) -m benchmarks.report $(OUT)/$(BUDGET) --seeds $(subst $(comma),$(space),$(SEEDS)) \
	    $(if $(REPORT),--scenarios $(subst $(comma),$(space),$(SCENARIOS)) --out $(REPORT)) $(REPORT_ARGS)

# The committed grids: `make results-search` (or -paper, -unknown) is `make reproduce` of
# one scenario with its seeds into results/grids/ (finished cells are skipped, so a grid
# can be completed in parts; only the cells' small outputs are committed, see .gitignore)
# and that scenario's report in results/<scenario>/.
GRID_SEEDS_search  := 0,1,2,3,4
GRID_SEEDS_paper   := 0,1,2,3,4
GRID_SEEDS_unknown := 0,1,2,3,4
GRID_SEEDS_large   := 0,1,2
# SPEC §8.5's realism grids (issue 24): every registry entry x 3/4/5 UAVs x 3 seeds.
GRID_SEEDS_comms   := 0,1,2
GRID_SEEDS_noisy   := 0,1,2
# A grid at other swarm sizes than UAVS (3-5), reported at exactly those.
GRID_UAVS_large    := 20,10
# The report names the registry's entries, so variant cells in the same folder (below)
# stay out of these reports; a learner that adopted values of its own on the scenario
# (conf/hparams_by_scenario/) keeps its cells trained with search's as the
# `<algo>@hparams=search` row beside it (SEARCH_VALUE_ROWS, benchmarks/rehome.py).
SEARCH_VALUE_ROWS = $(patsubst tuned_$(1)_%.yaml,%@hparams=search,$(notdir $(wildcard conf/hparams_by_scenario/tuned_$(1)_*.yaml)))
results-%:
	@test -n "$(GRID_SEEDS_$*)" || { echo "usage: make results-<search|paper|unknown|large|comms|noisy>"; exit 2; }
	$(MAKE) reproduce SCENARIOS=$* SEEDS=$(GRID_SEEDS_$*) OUT=results/grids REPORT=results/$* \
	    $(if $(GRID_UAVS_$*),UAVS=$(GRID_UAVS_$*)) \
	    REPORT_ARGS='--algos $(shell $(PY) -m algos all) $(call SEARCH_VALUE_ROWS,$*)$(if $(GRID_UAVS_$*), --n-uavs $(subst $(comma),$(space),$(GRID_UAVS_$*)))'

# SPEC §10: the on-policy learners at the paper's budget (5,000,000 frames per seed, 200
# envs per batch) on `unknown`, reported as their own budget in results/paper-budget/
# (never pooled with the default's), beside random, the references and the oracle at the
# same budget (SPEC §9: in every table). Those do not learn but still collect every frame:
# about 9 minutes per seed here, most of this grid's cost.
PAPER_BUDGET_SEEDS ?= 0,1,2
# (computed once, on first use: each `python -m algos` imports torch)
PAPER_BUDGET_ALGOS = $(eval PAPER_BUDGET_ALGOS := $(shell $(PY) -m algos on-policy),$(shell $(PY) -m algos non-learners))$(PAPER_BUDGET_ALGOS)
results-paper-budget:
	$(MAKE) reproduce SCENARIOS=unknown ALGOS=$(PAPER_BUDGET_ALGOS) BUDGET=paper \
	    SEEDS=$(PAPER_BUDGET_SEEDS) UAVS=3,4,5 OUT=results/grids REPORT=results/paper-budget \
	    REPORT_ARGS='--algos $(PAPER_BUDGET_ALGOS)'

# `search` once more with the paper's Table 1 settings (`hparams=paper`), learners only:
# each lands in <algo>@hparams=paper/ beside the tuned cell, and the report in
# results/search-hparams-paper/ puts the two side by side (random, the reference
# policies and the oracle too: the normalised score's ends and the ceiling).
PAPER_PAIRS = random $(foreach a,$(subst $(comma),$(space),$(LEARNERS)),$(a) $(a)@hparams=paper) \
    $(filter-out random,$(subst $(comma),$(space),$(shell $(PY) -m algos non-learners)))
LEARNERS = $(shell $(PY) -m algos q-learners)  # Table 1 fixes no on-policy values
results-search-hparams-paper:
	$(MAKE) reproduce SCENARIOS=search SEEDS=$(GRID_SEEDS_search) OUT=results/grids \
	    ALGOS=$(LEARNERS) ARGS=hparams=paper REPORT=results/search-hparams-paper \
	    REPORT_ARGS='--algos $(PAPER_PAIRS)'

smoke:
	$(MAKE) reproduce BUDGET=smoke SEEDS=$(or $(SMOKE_SEEDS),0)

# SPEC §9 ablations on one scenario: PODQN and each single-component ablation (the
# overrides come from algos/podqn.py's ABLATIONS: `python -m algos ablation-overrides`)
# x 3/4/5 UAVs x seeds 0-4 stacked per job, into results/grids/ like the results-% grids,
# beside random, the reference policies and the oracle (the normalised score's ends and
# the ceiling; already there for a committed grid, and then skipped). The report, of
# those rows only, goes to results/ablations/<scenario>/ (P(PODQN > variant) in
# aggregate.md). Finished cells are skipped, so it can be completed in parts.
ABLATION_SEEDS := 0,1,2,3,4
# (each list computed once, on first use: `python -m algos` takes seconds to import torch)
ABLATION_OVERRIDES = $(eval ABLATION_OVERRIDES := $(subst $(comma),$(space),$(shell $(PY) -m algos ablation-overrides)))$(ABLATION_OVERRIDES)
ABLATION_ANCHORS = $(eval ABLATION_ANCHORS := $(shell $(PY) -m algos non-learners))$(ABLATION_ANCHORS)
# ABLATION_HPARAMS=<choice> adds `hparams=<choice>` to every PODQN row (training and
# report), the anchors unchanged (in ablate-tuned and results-long: to the variant's row;
# the tuned row is an hparams choice itself, and a long learner's search-valued row
# comes from SEARCH_VALUE_ROWS). Once PODQN adopts a scenario's own values, its committed
# ablations there, trained with search's, are the `,hparams=search` rows
# (benchmarks/rehome.py): `make ablate SCENARIO=unknown ABLATION_HPARAMS=search` reports
# them again, where plain `make ablate` trains the ablations of the adopted values.
ABLATION_HPARAMS ?=
HPARAMS_OVERRIDE = $(if $(ABLATION_HPARAMS),hparams=$(ABLATION_HPARAMS))
# A PODQN row's label with the choice (folder names sort their overrides: `hparams` last).
hparams_row = $(if $(ABLATION_HPARAMS),$(1)$(if $(findstring @,$(1)),$(comma),@)hparams=$(ABLATION_HPARAMS),$(1))
ABLATION_ROWS = $(subst $(comma),$(space),$(ABLATION_ANCHORS)) $(call hparams_row,podqn) $(foreach override,$(ABLATION_OVERRIDES),$(call hparams_row,podqn@$(override)))
ABLATION_TRAIN = $(PY) -m benchmarks.train -m env=$(SCENARIO) env.n_uavs=$(UAVS) \
    seed=$(firstword $(subst $(comma),$(space),$(ABLATION_SEEDS))) 'seeds=[$(ABLATION_SEEDS)]' \
    budget=$(BUDGET) out_dir=results/grids threads=1 progress=false $(LAUNCH)
ENV_PRESETS = $(basename $(notdir $(wildcard conf/env/*.yaml)))
ablate: $(STAMP)
	$(if $(and $(SCENARIO),$(wildcard conf/env/$(SCENARIO).yaml)),,$(error usage: make ablate SCENARIO=<$(subst $(space),|,$(ENV_PRESETS))>))
	$(if $(ABLATION_HPARAMS),$(ABLATION_TRAIN) algo=$(ABLATION_ANCHORS) && $(ABLATION_TRAIN) algo=podqn $(HPARAMS_OVERRIDE),$(ABLATION_TRAIN) algo=podqn$(comma)$(ABLATION_ANCHORS))
	$(foreach override,$(ABLATION_OVERRIDES),$(ABLATION_TRAIN) algo=podqn $(override) $(HPARAMS_OVERRIDE) && ) true
	$(PY) -m benchmarks.report results/grids/$(BUDGET) --scenarios $(SCENARIO) --seeds $(subst $(comma),$(space),$(ABLATION_SEEDS)) \
	    --out results/ablations/$(SCENARIO) --algos $(ABLATION_ROWS) --focus $(call hparams_row,podqn)

# Does memory pay once the conv front end is gone? The ablations above drop the GRU from
# Table 1's network, where it may only make up for the conv front end; this drops it from
# the linear-front-end variant (MEMORY_BASE) too, same seeds and budget, and reports the
# two side by side (P(with GRU > without) in aggregate.md) in
# results/ablations/<scenario>-memory/. Finished cells are skipped.
MEMORY_BASE := algo.front_end=linear
MEMORY_ROWS = $(subst $(comma),$(space),$(ABLATION_ANCHORS)) $(call hparams_row,podqn@$(MEMORY_BASE)) $(call hparams_row,podqn@$(MEMORY_BASE)$(comma)algo.recurrent=false)
ablate-memory: $(STAMP)
	$(if $(and $(SCENARIO),$(wildcard conf/env/$(SCENARIO).yaml)),,$(error usage: make ablate-memory SCENARIO=<$(subst $(space),|,$(ENV_PRESETS))>))
	$(ABLATION_TRAIN) algo=$(ABLATION_ANCHORS)
	$(ABLATION_TRAIN) algo=podqn $(MEMORY_BASE) $(HPARAMS_OVERRIDE)
	$(ABLATION_TRAIN) algo=podqn $(MEMORY_BASE) algo.recurrent=false $(HPARAMS_OVERRIDE)
	$(PY) -m benchmarks.report results/grids/$(BUDGET) --scenarios $(SCENARIO) --seeds $(subst $(comma),$(space),$(ABLATION_SEEDS)) \
	    --out results/ablations/$(SCENARIO)-memory --algos $(MEMORY_ROWS) --focus $(call hparams_row,podqn@$(MEMORY_BASE))

# Does the variant's own study lift it? The linear-front-end variant with the values its
# study on the scenario confirmed (TUNED_CHOICE: the `hparams` choice `benchmarks.confirm
# --adopt` wrote for `podqn@front_end=linear`), same seeds and budget, beside the untuned
# variant (MEMORY_BASE) and the anchors; P(tuned > X) and the share of the gap to the
# oracle it closes, per UAV count, in results/ablations/<scenario>-tuned/. A scenario
# without confirmed values would train the untuned variant again: refused.
TUNED_CHOICE := front_end-linear
TUNED_ROWS = $(subst $(comma),$(space),$(ABLATION_ANCHORS)) $(call hparams_row,podqn@$(MEMORY_BASE)) podqn@hparams=$(TUNED_CHOICE)
ablate-tuned: $(STAMP)
	$(if $(wildcard conf/hparams_by_scenario/$(TUNED_CHOICE)_$(SCENARIO)_podqn.yaml),,$(error usage: make ablate-tuned SCENARIO=<$(subst $(space),|,$(patsubst $(TUNED_CHOICE)_%_podqn.yaml,%,$(notdir $(wildcard conf/hparams_by_scenario/$(TUNED_CHOICE)_*_podqn.yaml))))> (the scenarios where hparams=$(TUNED_CHOICE) has confirmed values)))
	$(ABLATION_TRAIN) algo=$(ABLATION_ANCHORS)
	$(ABLATION_TRAIN) algo=podqn $(MEMORY_BASE) $(HPARAMS_OVERRIDE)
	$(ABLATION_TRAIN) algo=podqn hparams=$(TUNED_CHOICE)
	$(PY) -m benchmarks.report results/grids/$(BUDGET) --scenarios $(SCENARIO) --seeds $(subst $(comma),$(space),$(ABLATION_SEEDS)) \
	    --out results/ablations/$(SCENARIO)-tuned --algos $(TUNED_ROWS) --focus podqn@hparams=$(TUNED_CHOICE)

# SPEC §9's longer budget (issue 23): is a learner still improving at the default's end,
# and does 4x the frames (`budget=long`) change the ranking? PODQN, its best ablation
# variant (LONG_VARIANT, what `make ablate SCENARIO=unknown` found), QMIX, VDN and Dueling
# DQN on `unknown` with 4 UAVs x 3 seeds, beside random, the references and the oracle at
# the same budget (the report refuses mixed budgets), into results/grids/long/; report and
# sample-efficiency curves in results/long/, with the `@hparams=search` rows of the long
# learners only (another learner's adoption on `unknown` has no long cells to report).
# P(improvement) is PODQN's: with ABLATION_HPARAMS=search, its search-valued row's.
# Finished cells are skipped.
LONG_LEARNERS ?= podqn,qmix,vdn,dueling_dqn
LONG_VARIANT  ?= algo.front_end=linear
LONG_TRAIN = $(PY) -m benchmarks.train -m env=unknown env.n_uavs=4 seed=0 'seeds=[0,1,2]' \
    budget=long out_dir=results/grids threads=1 progress=false $(LAUNCH)
results-long: $(STAMP)
	$(LONG_TRAIN) algo=$(LONG_LEARNERS),$(ABLATION_ANCHORS)
	$(LONG_TRAIN) algo=podqn $(LONG_VARIANT) $(HPARAMS_OVERRIDE)
	$(PY) -m benchmarks.report results/grids/long --seeds 0 1 2 --scenarios unknown --n-uavs 4 \
	    --out results/long --algos $(subst $(comma),$(space),$(ABLATION_ANCHORS) $(LONG_LEARNERS)) $(call hparams_row,podqn@$(LONG_VARIANT)) \
	    $(filter $(addsuffix @hparams=search,$(subst $(comma),$(space),$(LONG_LEARNERS))),$(call SEARCH_VALUE_ROWS,unknown)) \
	    --focus $(call hparams_row,podqn)

# The paper's potential-field claim (§4.6, Eq. 23: the field keeps UAVs apart): PODQN,
# random and the references on `search` with the field off (`env.apf=false`, which lands
# in the scenario folder `search@env.apf=false`), seeds 0-4 as in the committed `search`
# grid, whose cells (field on) are the other half; one report of both scenarios in
# results/apf/ (collisions per episode and targets found side by side).
APF_SEEDS := 0,1,2,3,4
APF_SCENARIO := search@env.apf=false
results-apf: $(STAMP)
	$(PY) -m benchmarks.train -m env=search env.apf=false env.n_uavs=$(UAVS) \
	    seed=$(firstword $(subst $(comma),$(space),$(APF_SEEDS))) 'seeds=[$(APF_SEEDS)]' \
	    algo=$(ABLATION_ANCHORS),podqn budget=$(BUDGET) out_dir=results/grids threads=1 progress=false $(LAUNCH)
	$(PY) -m benchmarks.report results/grids/$(BUDGET) --scenarios search $(APF_SCENARIO) \
	    --seeds $(subst $(comma),$(space),$(APF_SEEDS)) --out results/apf \
	    --algos $(subst $(comma),$(space),$(ABLATION_ANCHORS)) podqn

# A resumable Optuna study of one learner on one scenario (SPEC §7, §9; search by
# default), then its trials CSV, best values and a copy of the study under
# results/tuning/<scenario>/ (the copy is what a fresh clone continues). Every
# learner gets the same TRIALS and search space (SPACE: conf/tune_space/, wide by
# default; search's committed studies are narrow). ARGS passes more, e.g. --adopt, or a
# variant's fixed overrides (algo.front_end=linear), which make a study of its own.
# An exported study is extended only by naming it: RESUME=1 passes --resume $(ALGO) (a
# variant's study: ARGS='--resume <name> algo....'). `make tune-all SCENARIO=unknown
# TRIALS=24 [RESUME=1]` runs the study of every Q-learner in turn.
tune: $(STAMP)
	@test -n "$(ALGO)" || { echo "usage: make tune ALGO=<learner> [SCENARIO=search] [TRIALS=16] [JOBS=2] [SPACE=wide] [RESUME=1] [ARGS=...]"; exit 2; }
	$(PY) -m benchmarks.tune $(ALGO) --scenario $(or $(SCENARIO),search) --trials $(TRIALS) \
	    --jobs $(JOBS) $(if $(SPACE),--space $(SPACE)) $(if $(RESUME),--resume $(ALGO)) $(ARGS)

# A finished study's top trials and the incumbent retrained on fresh seeds 200-202
# (benchmarks/confirm.py); ARGS=--adopt makes the winner the scenario's defaults when a
# trial beats the incumbent there (`make tune ... ARGS=--adopt` does both steps).
confirm: $(STAMP)
	@test -n "$(ALGO)" || { echo "usage: make confirm ALGO=<learner> [SCENARIO=unknown] [ARGS=--adopt]"; exit 2; }
	$(PY) -m benchmarks.confirm $(ALGO) --scenario $(or $(SCENARIO),unknown) $(ARGS)

tune-all: $(STAMP)
	$(foreach learner,$(subst $(comma),$(space),$(shell $(PY) -m algos q-learners)),$(MAKE) tune ALGO=$(learner) STAMP= && ) true

report: $(STAMP)
	$(PY) -m benchmarks.report $(OUT)/$(BUDGET)

lock:
	$(PY) -m pip freeze --exclude-editable | sed '1i # Exact versions tested (pip freeze of .venv). Regenerate with: make lock' > requirements.lock

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis

# BenchMARL extra (README "BenchMARL"): its own venv, since BenchMARL 1.5.2 needs
# torchrl < 0.12. Trains BM_ALGOS with BenchMARL at BM_FRAMES (a smoke budget, about a
# minute per algorithm on 2 cores), runs our random policy and reference policies on the
# same scenario at the same frames and evaluation schedule (the report refuses mixed
# budgets), and reports them together. The BenchMARL venv never touches .venv.
BM_VENV      := .venv-benchmarl
BM_PY        := $(BM_VENV)/bin/python
BM_LOCK      := benchmarl_task/requirements.lock
BM_STAMP     := $(BM_VENV)/.installed
BM_ALGOS     ?= mappo qmix
BM_BASELINES ?= random,keep_yaw,prior_seek,lawnmower
BM_SCENARIO  ?= search
BM_UAVS      ?= 3
BM_SEED      ?= 0
BM_FRAMES    ?= 10000
BM_EVAL      ?= 2000
BM_OUT       ?= $(OUT)/benchmarl

$(BM_STAMP): $(BM_LOCK)
	@command -v $(PYTHON) >/dev/null || { echo "need $(PYTHON) (set PYTHON=...)"; exit 1; }
	test -x $(BM_PY) || $(PYTHON) -m venv $(BM_VENV)
	$(BM_PY) -m pip install --quiet --upgrade pip
	$(BM_PY) -m pip install --quiet -r $(BM_LOCK)
	touch $(BM_STAMP)

benchmarl: $(BM_STAMP) $(STAMP)
	for algo in $(BM_ALGOS); do \
	    $(BM_PY) -m benchmarl_task.run --algorithm $$algo --scenario $(BM_SCENARIO) \
	        --n-uavs $(BM_UAVS) --seed $(BM_SEED) --frames $(BM_FRAMES) --eval-every $(BM_EVAL) \
	        --out $(BM_OUT) || exit 1; \
	done
	$(PY) -m benchmarks.train -m algo=$(BM_BASELINES) env=$(BM_SCENARIO) env.n_uavs=$(BM_UAVS) \
	    seed=$(BM_SEED) budget=smoke budget.total_frames=$(BM_FRAMES) budget.eval_every=$(BM_EVAL) \
	    threads=1 progress=false hydra.sweep.dir=$(BM_OUT) \
	    'hydra.sweep.subdir=$${env.name}/$${algo.name}/n$${env.n_uavs}/seed$${seed}'
	$(PY) -m benchmarks.report $(BM_OUT) --scenarios $(BM_SCENARIO) --n-uavs $(BM_UAVS) \
	    --seeds $(BM_SEED) --algos $(subst $(comma),$(space),$(BM_BASELINES)) \
	    $(addprefix benchmarl_,$(BM_ALGOS))
