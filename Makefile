# planrl — every target bootstraps .venv itself (see `make setup`).
SHELL := /bin/bash
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# PROFILE=smoke runs every stage and row of Table 1 on tiny schedules (conf/profiles/smoke/) for one seed
ifeq ($(PROFILE),smoke)
SEEDS ?= 0
endif
SEEDS ?= 0 1 2
FORCE ?= 0
JOBS ?= 2
# test workers (pytest-xdist): the suite's budget is 10 minutes on 2 cores, one thread per worker
TEST_JOBS ?= 2
# PROFILE=paper composes conf/profiles/paper/ (MID's paper-size network, longer schedules, DDPM-100; for a
# GPU or a cluster): its runs go to runs/paper/, its tables to reports/out/profiles/paper/.
PROFILE ?= cpu
export PLANRL_PROFILE := $(PROFILE)

.PHONY: setup test lint table1 table1-budget table2 table3 ablation-dt ablations figures reports closed-loop bench ddpo-diagnosis backbone-probe sweep clean-runs help

help:
	@echo "make setup   - create .venv (torch==2.13.0 first, the CPU build without a GPU; then pip install -e '.[all]')"
	@echo "make test    - run the test suite on TEST_JOBS=2 pytest-xdist workers (lists the 15 slowest tests)"
	@echo "make table1  - train what is missing and write reports/out/paper/table1.{csv,md}"
	@echo "make table1-budget - project make table1's fresh-clone wall on JOBS lanes from its recorded walls -> reports/out/paper/table1_budget.md"
	@echo "make table2 / table3 - the single-reward and (non-)differentiable-reward ablations -> reports/out/paper/table{2,3}.*"
	@echo "make ablations  - Tables 2-4 and Fig. 5 in one schedule (both lanes busy) -> reports/out/paper/"
	@echo "make ablation-dt - Table 4 (DT on/off) and Fig. 5 (fixed thresholds vs DT) -> reports/out/paper/table4.*, threshold_ablation.*"
	@echo "make figures - Fig. 3 scenes (backbone vs Ours), Fig. 4 (a plan over fine-tuning), training curves -> reports/out/paper/fig*.png"
	@echo "make reports - all of the tables and figures above"
	@echo "make closed-loop - every CrowdNav row of Table 1 drives the robot in the simulator -> reports/out/studies/closed_loop.*"
	@echo "make backbone-probe - two backbone sizes x two training lengths on val -> reports/out/studies/backbone_probe_crowdnav_seed0.md"
	@echo "make lint    - ruff"
	@echo "make sweep SWEEP=reward_weights [WORKERS=2] - the Optuna study sweeps/\$$SWEEP.yaml -> reports/out/sweep_*"
	@echo "make ddpo-diagnosis - the CrowdNav DDPO ablation (its ladder's rungs x SEEDS) -> reports/out/studies/ddpo_diagnosis.{md,png}"

# torch: where no GPU is found (no nvidia-smi), PyTorch's CPU build from its CPU wheel index, not PyPI's
# multi-GB CUDA build; as an extra index, so a torch wheel pip finds on disk (find-links) still installs
# offline. TORCH_INDEX= takes PyPI's default build.
TORCH_INDEX ?= $(if $(shell command -v nvidia-smi 2>/dev/null),,--extra-index-url https://download.pytorch.org/whl/cpu)

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0 $(TORCH_INDEX)
	$(BIN)/pip install -q -e '.[all]'
	touch $(STAMP)

test: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n $(TEST_JOBS) --durations=15

lint: $(STAMP)
	$(BIN)/ruff check planrl tests reports

table1: $(STAMP)
	SEEDS="$(SEEDS)" FORCE=$(FORCE) JOBS=$(JOBS) $(BIN)/python -m reports.paper.table1

table1-budget: $(STAMP)
	$(BIN)/python -m reports.paper.table1_budget --lanes $(JOBS)

table2 table3 ablation-dt ablations: $(STAMP)
	SEEDS="$(SEEDS)" FORCE=$(FORCE) JOBS=$(JOBS) $(BIN)/python -m reports.paper.ablations $@
	SEEDS="$(SEEDS)" $(BIN)/python -m reports.paper.claims

figures: $(STAMP)
	$(BIN)/python -m reports.paper.figures

reports: table1 table2 table3 ablation-dt figures

closed-loop: $(STAMP)
	SEEDS="$(SEEDS)" JOBS=$(JOBS) OMP_NUM_THREADS=1 $(BIN)/python -m reports.studies.closed_loop --jobs $(JOBS)

backbone-probe: $(STAMP)
	$(BIN)/python -m reports.studies.backbone_probe --finetune --jobs $(JOBS)

ddpo-diagnosis: $(STAMP)
	SEEDS="$(SEEDS)" $(BIN)/python -m reports.studies.ddpo_ablation --jobs 2
	$(BIN)/python -m reports.studies.ddpo_diagnosis --measure --seeds "$(SEEDS)"

SWEEP ?= reward_weights
WORKERS ?= 2
sweep: $(STAMP)
	$(BIN)/planrl sweep sweeps/$(SWEEP).yaml --workers $(WORKERS)

bench: $(STAMP)
	$(BIN)/python -m reports.bench.bench
