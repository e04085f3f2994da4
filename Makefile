# planrl — every target bootstraps .venv itself (see `make setup`).
SHELL := /bin/bash
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SEEDS ?= 0 1 2
FORCE ?= 0
JOBS ?= 2

.PHONY: setup test lint table1 bench ddpo-diagnosis sweep clean-runs help

help:
	@echo "make setup   - create .venv (torch==2.13.0 CPU first, then pip install -e '.[all]')"
	@echo "make test    - run the test suite"
	@echo "make table1  - train what is missing and write reports/out/table1.{csv,md}"
	@echo "make lint    - ruff"
	@echo "make sweep SWEEP=reward_weights [WORKERS=2] - the Optuna study sweeps/\$$SWEEP.yaml -> reports/out/sweep_*"
	@echo "make ddpo-diagnosis - the CrowdNav DDPO ablation (5 rungs x SEEDS) -> reports/out/ddpo_diagnosis.{md,png}"

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[all]'
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check planrl tests reports

table1: $(STAMP)
	SEEDS="$(SEEDS)" FORCE=$(FORCE) JOBS=$(JOBS) $(BIN)/python -m reports.table1

ddpo-diagnosis: $(STAMP)
	SEEDS="$(SEEDS)" $(BIN)/python -m reports.ddpo_ablation --jobs 2
	$(BIN)/python -m reports.ddpo_diagnosis --measure --seeds "$(SEEDS)"

SWEEP ?= reward_weights
WORKERS ?= 2
sweep: $(STAMP)
	$(BIN)/planrl sweep sweeps/$(SWEEP).yaml --workers $(WORKERS)

bench: $(STAMP)
	$(BIN)/python -m reports.bench
