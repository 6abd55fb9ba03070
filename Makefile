# rsac_rl: the two README commands are `make train` and `make test`; both build .venv from nothing.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
ARGS   ?=

.PHONY: help install train test test-slow test-ray lint format docs bench results-index sweep ablation paper notebooks clean

help:
	@echo "make train | test | test-slow | test-ray | lint | format | docs | bench | results-index | sweep | ablation | paper | notebooks | clean"

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml setup.py | $(BIN)/python
	@# uv with pip's configuration (.ci/uv_install.py: about twice as fast on a fresh machine); pip if that fails
	$(BIN)/python .ci/uv_install.py $(VENV) dev || { $(BIN)/pip install --quiet --upgrade pip && \
		$(BIN)/pip install --quiet --no-compile -e '.[dev]'; }
	@# byte-compile on both cores (pip's own pass is serial and took ~90 of ~200 s): without .pyc files every
	@# process under PYTHONDONTWRITEBYTECODE compiles torch again (~18 s per import instead of ~6); third-party
	@# test folders are skipped, and a file that does not compile on this Python (torch ships 3.12-only
	@# helpers) is left to import time, as pip leaves it
	@$(BIN)/python -m compileall -q -j 0 -x '/tests?/' $(VENV)/lib rsac_rl > /dev/null || true
	@touch $(STAMP)

install: $(STAMP)

train: $(STAMP)
	$(BIN)/rsac-train $(ARGS)

test: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/pytest -q -m "not slow" -n 2 --dist loadgroup $(ARGS)

test-slow: $(STAMP)
	$(BIN)/pip install --quiet -e '.[docs]'  # tests/test_docs.py builds the site
	$(BIN)/pytest -q -m slow $(ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# the documentation site into site/ (generated pages: docs/hooks/gen_pages.py); `$(BIN)/mkdocs serve` shows it
docs: $(STAMP)
	$(BIN)/pip install --quiet -e '.[docs]'
	$(BIN)/mkdocs build --strict

# the Ray launcher's test (the ray extra is in no other target: it is large and pins cloudpickle)
test-ray: $(STAMP)
	$(BIN)/pip install --quiet -e '.[ray]'
	$(BIN)/python -c "import hydra_plugins.hydra_ray_launcher, ray"  # fail here, not as a pytest skip
	OMP_NUM_THREADS=1 $(BIN)/pytest -q tests/test_launchers.py -k ray $(ARGS)

# benchmarks/results/INDEX.md: every result file with its command, commit, date and machine
results-index: $(STAMP)
	$(BIN)/python benchmarks/results_index.py

bench: $(STAMP)
	@mkdir -p benchmarks/results
	@for b in benchmarks/*.py; do \
	  grep -q '__main__' $$b || continue; \
	  [ $$b = benchmarks/results_index.py ] && continue; \
	  name=$$(basename $$b .py); out=benchmarks/results/$${name}_$$(git rev-parse --short HEAD).json; \
	  echo "== $$b -> $$out"; $(BIN)/python $$b > $$out && cat $$out; \
	done
	$(BIN)/python benchmarks/results_index.py

# the paper's grids (Tables 3-7), then issue 15's (expert quality; the ablation with the 8-heading expert, among
# moving obstacles, without expert experience at 40k frames and for random start/target pairs), 5 seeds each:
# 230 runs, of which 35 repeat an earlier grid's config and are copied from it and 45 start from an earlier run's
# pre-training (reuse_runs; benchmarks/paper_reuse.py); fewer seeds: make paper ARGS="seed=0,1".
# The grids, their order and their tables' options live in the experiment registry (rsac_rl/experiments.py:
# python -m rsac_rl.experiments list); these variables ask it when make paper's recipe runs (after the install)
EXPERIMENTS = $(BIN)/python -m rsac_rl.experiments
GRIDS = $(shell $(EXPERIMENTS) grids)
# two jobs fill both cores: each run's update in one thread (algo.parallel_update=false: same numbers, ~4.5 %
# less wall time for a pair of jobs than with two threads each, benchmarks/results/parallel_update_grid_fb792ec.json)
LAUNCH ?= hydra/launcher=joblib hydra.launcher.n_jobs=2 algo.parallel_update=false

# make paper's before / after RL tables (rsac-report before-after -> report/before_after_<grid>.{json,md},
# written before the report, which shows each in its grid's section): the ratio pre-trained and after RL, RL's
# change, success and collisions, the paired difference from a reference arm; a grid's options: the registry's
TABLES = $(shell $(EXPERIMENTS) table-args $(1))
TABLE_GRIDS = $(shell $(EXPERIMENTS) grids --tables)

sweep: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/rsac-train -m +experiment=nstep $(LAUNCH) hydra.sweep.dir=multirun/nstep $(ARGS)
	$(BIN)/rsac-report multirun/nstep

ablation: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/rsac-train -m +experiment=ablation $(LAUNCH) hydra.sweep.dir=multirun/ablation $(ARGS)
	$(BIN)/rsac-report multirun/ablation

paper: $(STAMP)
	for g in $(GRIDS); do \
	  OMP_NUM_THREADS=1 $(BIN)/rsac-train -m +experiment=$$g $(LAUNCH) hydra.sweep.dir=multirun/paper/$$g \
	    reuse_runs=$(CURDIR)/multirun/paper $(ARGS) || exit 1; \
	done
	mkdir -p report
	$(foreach g,$(filter $(TABLE_GRIDS),$(GRIDS)),\
	  $(BIN)/rsac-report before-after multirun/paper/$(g) $(call TABLES,$(g)) \
	    --markdown report/before_after_$(g).md > report/before_after_$(g).json || exit 1;)
	$(BIN)/rsac-report grid-times $(addprefix multirun/paper/,$(GRIDS)) > report/grid_times.json.tmp \
	  && mv report/grid_times.json.tmp report/grid_times.json
	$(BIN)/rsac-report $(addprefix multirun/paper/,$(GRIDS)) --out report

notebooks: $(STAMP)
	$(BIN)/pip install --quiet jupyterlab && $(BIN)/jupyter lab notebooks/

clean:
	rm -rf outputs multirun site .pytest_cache .ruff_cache
