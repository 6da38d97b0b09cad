# uav-search-bench. `make test` bootstraps .venv from requirements.lock on first use.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
BUDGET ?= default
SEEDS  ?= 0,1,2
JOBS   ?= 2
# The grid comes from the algorithm registry (every learner and reference policy).
ALGOS  ?= $(shell $(PY) -m algos.registry all)
SCENARIOS ?= search,paper,unknown
UAVS   ?= 3,4,5
OUT    ?= runs

TRIALS ?= 16

.PHONY: install test lint format demo bench-env bench-train smoke reproduce report tune lock clean

install: $(STAMP)

$(STAMP): requirements.lock pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "need $(PYTHON) (set PYTHON=...)"; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadgroup -q

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

format: $(STAMP)
	$(PY) -m ruff format .
	$(PY) -m ruff check --fix .

demo: $(STAMP)
	$(PY) -m benchmarks.demo --animate

bench-env: $(STAMP)
	$(PY) -m benchmarks.env_throughput

bench-train: $(STAMP)
	$(PY) -m benchmarks.train_throughput

# Every registry entry x scenarios x UAV counts x seeds as one Hydra multirun, then one
# report over all scenarios. Finished cells are skipped, so a grid can be completed in parts.
reproduce: $(STAMP)
	$(PY) -m benchmarks.train -m algo=$(ALGOS) env=$(SCENARIOS) env.n_uavs=$(UAVS) \
	    seed=$(SEEDS) budget=$(BUDGET) out_dir=$(OUT) threads=1 progress=false \
	    hydra/launcher=joblib hydra.launcher.n_jobs=$(JOBS)
	$(PY) -m benchmarks.report $(OUT)/$(BUDGET)

smoke:
	$(MAKE) reproduce BUDGET=smoke SEEDS=$(or $(SMOKE_SEEDS),0)

# A resumable Optuna study of one learner on env=search (SPEC §7), then its trials CSV and
# best values under results/tuning/. Every learner gets the same TRIALS and search space.
tune: $(STAMP)
	@test -n "$(ALGO)" || { echo "usage: make tune ALGO=<learner> [TRIALS=16] [JOBS=2]"; exit 2; }
	$(PY) -m benchmarks.tune $(ALGO) --trials $(TRIALS) --jobs $(JOBS)

report: $(STAMP)
	$(PY) -m benchmarks.report $(OUT)/$(BUDGET)

lock:
	$(PY) -m pip freeze --exclude-editable | sed '1i # Exact versions tested (pip freeze of .venv). Regenerate with: make lock' > requirements.lock

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis
