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

.DEFAULT_GOAL := help
.PHONY: help venv test lint synth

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

synth: $(STAMP)  ## render the synthetic default (synth.sequences of $(CONFIG)) into data/synthetic/
	$(CLI) synth --experiment $(CONFIG)
