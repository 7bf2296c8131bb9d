# paper_repro: every stage of the pipeline is a target. `make help` lists them.
# EXP selects experiments/$(EXP).toml for the targets that run an experiment.
EXP ?= paper
PYTHON ?= python3
VENV ?= .venv
TF_VARIANT ?= cpu
CONFIG := experiments/$(EXP).toml
PY := $(VENV)/bin/python
CLI := $(PY) -m paper_repro
STAMP := $(VENV)/.installed-$(TF_VARIANT)
# `make download` fetches these into $(TUM_ROOT); `paper` is the paper's six train and test sequences.
SEQUENCES ?= paper
TUM_ROOT ?= data/tum
MIRROR ?=

.DEFAULT_GOAL := help
.PHONY: help venv test lint download imu model-summary synth

help:  ## list the targets
	@grep -E '^[a-z0-9-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/' | expand -t 20

# The virtual environment is rebuilt only when pyproject.toml changes (the stamp is older than it).
# TF_VARIANT=gpu replaces the CPU build of TensorFlow with the CUDA build after the install.
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@if [ "$(TF_VARIANT)" = "gpu" ]; then \
	  v=$$($(PY) -c 'import importlib.metadata as m; print(m.version("tensorflow-cpu"))'); \
	  $(PY) -m pip uninstall --quiet -y tensorflow-cpu && \
	  $(PY) -m pip install --quiet "tensorflow[and-cuda]==$$v"; fi
	@rm -f $(VENV)/.installed-*
	@touch $@

venv: $(STAMP)  ## create .venv and install the kit with its test tools (idempotent)

test: $(STAMP)  ## run the test suite
	$(PY) -m pytest -q

lint: $(STAMP)  ## ruff: lint and formatting
	$(PY) -m ruff check paper_repro tests
	$(PY) -m ruff format --check paper_repro tests

download: $(STAMP)  ## fetch, verify and extract TUM sequences into data/tum (SEQUENCES="fr1/room fr2/desk", MIRROR=URL)
	$(CLI) download $(SEQUENCES) --root $(TUM_ROOT) $(if $(MIRROR),--mirror $(MIRROR))
imu: $(STAMP)  ## synthesise imu.txt (100 Hz accel + gyro from ground truth) for every sequence of experiments/EXP.toml
	$(CLI) imu --experiment $(CONFIG)

# Builds every model at the profile's input size; the paper profile peaks at about 7.6 GB of RAM (fused model).
model-summary: $(STAMP)  ## Table I as built and each model's parameter counts -> results/$(EXP)/model_summary.json
	$(CLI) model-summary --experiment $(CONFIG) --json results/$(EXP)/model_summary.json
synth: $(STAMP)  ## render the synthetic default (synth.sequences of $(CONFIG)) into data/synthetic/
	$(CLI) synth --experiment $(CONFIG)
