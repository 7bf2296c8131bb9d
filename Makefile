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
.PHONY: help venv test test-fast plant-bugs lint download inputs fetch-inputs synth imu data model-summary train-rgb train-depth \
        train-imu train-rgbd fuse train pretrain calibrate predict baselines evaluate-all table2 figure5 pipeline check \
        demo bench reproduce-check study study-report study-from-weights study-unseen generalisation curves budget \
        export-weights rehearse size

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

test: $(STAMP)  ## run the test suite (every tier)
	$(PY) -m pytest -q

test-fast: $(STAMP)  ## the fast tier: every test not marked slow (no training; renders only sequences of a few seconds)
	$(PY) -m pytest -q -m "not slow"

# Off the fast tier: one pytest run per plant (tools/plant_bugs.py; minutes). PLANTS="ck1 sp3" runs some of them.
PLANTS ?=
plant-bugs: $(STAMP)  ## plant each bug of tools/plant_bugs.py in a copy of the kit; its fast tests must turn red
	$(PY) tools/plant_bugs.py $(PLANTS)

# No venv needed: git and the standard library. Exit 1 where results/ is over its budget or holds weights elsewhere.
size:  ## the git pack, the tracked files and results/ (its largest items) against results/'s budget
	$(PYTHON) tools/repo_size.py

lint: $(STAMP)  ## ruff (lint and formatting) and mypy (types of paper_repro/)
	$(PY) -m ruff check paper_repro tests tools
	$(PY) -m ruff format --check paper_repro tests tools
	$(PY) -m mypy paper_repro

# --- data ---------------------------------------------------------------------------------------------
download: $(STAMP)  ## fetch, verify and extract TUM sequences into data/tum (SEQUENCES="fr1/room fr2/desk", MIRROR=URL)
	$(CLI) download $(SEQUENCES) --root $(TUM_ROOT) $(if $(MIRROR),--mirror $(MIRROR))

# The real TUM trajectories the synthetic sequences are rendered along (tum:<id> in the configs) are looked up in
# PAPER_REPRO_TUM_MIRROR (':'-separated folders; empty: none) or else ../shared/tum, then the kit's own copy
# (paper_repro/inputs/tum_trajectories/), then data/inputs/tum/ (fetch-inputs); each checked against its sha256 pin.
inputs: $(STAMP)  ## where each TUM trajectory of $(CONFIG) comes from (one line each; exit 2 if one is missing)
	$(CLI) inputs --experiment $(CONFIG)

fetch-inputs: $(STAMP)  ## fetch every TUM trajectory the kit pins from TUM's server into data/inputs/tum (MIRROR=URL)
	$(CLI) inputs --fetch $(if $(MIRROR),--mirror $(MIRROR))

synth: $(STAMP)  ## render the synthetic sequences (synth.sequences of $(CONFIG)) into synth.root
	$(CLI) synth --experiment $(CONFIG)

imu: $(STAMP)  ## synthesise imu.txt (100 Hz accel + gyro from ground truth) for every sequence of $(CONFIG)
	$(CLI) imu --experiment $(CONFIG)

data: $(STAMP)  ## the experiment's sequences (rendered if synthetic, downloaded if TUM) and their IMU
	$(CLI) prepare --experiment $(CONFIG)

# --- learning -----------------------------------------------------------------------------------------
# Builds every model at the profile's input size; the paper profile peaks at about 7.6 GB of RAM (fused model).
model-summary: $(STAMP)  ## Table I as built and each model's parameter counts -> results/$(EXP)/model_summary.json
	$(CLI) model-summary --experiment $(CONFIG) --json results/$(EXP)/model_summary.json

pretrain: $(STAMP)  ## pretrain the encoders of pretrain.modalities on exact optical flow -> pretrain.out_dir
	$(CLI) pretrain --experiment $(CONFIG)

train-rgb: $(STAMP) pretrain  ## train the RGB network of every split (runs/$(EXP)/<split>/rgb/seed<k>/)
	$(CLI) train --experiment $(CONFIG) --modality rgb

train-depth: $(STAMP) pretrain  ## train the depth network of every split
	$(CLI) train --experiment $(CONFIG) --modality depth

train-imu: $(STAMP)  ## train the IMU network of every split
	$(CLI) train --experiment $(CONFIG) --modality imu

train-rgbd: train-rgb train-depth  ## the RGB-D ablation, initialised from the RGB and depth networks
	$(CLI) train --experiment $(CONFIG) --modality rgbd

fuse: train-rgb train-depth train-imu train-rgbd  ## the fused network, initialised from the trained ones (train.fused_init)
	$(CLI) train --experiment $(CONFIG) --modality fused

train: train-rgb train-depth train-imu train-rgbd fuse  ## every network of the experiment

calibrate: $(STAMP)  ## gains of the networks of calibrate.modalities fitted on the validation sequences (none: no-op)
	$(CLI) calibrate --experiment $(CONFIG)

predict: $(STAMP)  ## trajectories of every trained network on the test sequences -> results/$(EXP)/trajectories/
	$(CLI) predict --experiment $(CONFIG)

baselines: $(STAMP)  ## the classical baselines (OpenCV RGB-D odometry, flow-depth least squares with and without the gyro gate) and zero motion on the test sequences
	$(CLI) baseline opencv --experiment $(CONFIG)
	$(CLI) baseline flow_depth --experiment $(CONFIG)
	$(CLI) baseline flow_depth_gyro --experiment $(CONFIG)
	$(CLI) baseline zero --experiment $(CONFIG)

# --- reports ------------------------------------------------------------------------------------------
evaluate-all: $(STAMP)  ## ATE and RPE of every trajectory -> results/$(EXP)/metrics.json
	$(CLI) evaluate-all --experiment $(CONFIG)

table2: evaluate-all  ## Table II from metrics.json -> results/$(EXP)/table2.{md,csv,tex}
	$(CLI) table2 --experiment $(CONFIG)

figure5: $(STAMP)  ## Figure 5 -> results/$(EXP)/figure5.{png,pdf} and pointclouds/<sequence>.ply
	$(CLI) figure5 --experiment $(CONFIG)

check: $(STAMP)  ## the reproduction check of $(EXP): artifacts parse, metrics recompute, fused beats zero motion
	$(CLI) check --experiment $(CONFIG)

pipeline: data pretrain train calibrate predict baselines table2 figure5  ## everything, in order, for experiments/$(EXP).toml

demo:  ## set-up included: the whole pipeline on the embedded default (synthetic data, CPU-sized networks)
	@start=$$(date +%s); $(MAKE) --no-print-directory pipeline EXP=demo && \
	echo "make demo: finished in $$(( $$(date +%s) - start )) s" && cat results/demo/table2.md && \
	echo "outputs: results/demo/{metrics.json,table2.md,table2.csv,table2.tex,figure5.png,figure5.pdf,config.toml}," \
	     "results/demo/trajectories/, results/demo/pointclouds/; checkpoints in runs/demo/"

# --- the study (experiments/study.toml): the paper's splits on synthetic data, 3 seeds, shipped weights ------
generalisation: $(STAMP)  ## per-frame RPE vs zero motion on train / validation / test -> results/$(EXP)/generalisation.{json,md}
	$(CLI) generalisation --experiment $(CONFIG)

curves: $(STAMP)  ## learning curves (train and validation loss) -> results/$(EXP)/learning_curves.png
	$(CLI) curves --experiment $(CONFIG)

budget: $(STAMP)  ## the per-frame accuracy the ATE goals need ([budget]) -> results/$(EXP)/budget.{json,md,png}
	$(CLI) budget --experiment $(CONFIG)

export-weights: $(STAMP)  ## copy the trained networks into results/$(EXP)/weights/ with MANIFEST.sha256
	$(CLI) export-weights --experiment $(CONFIG)

study-report: predict baselines table2 figure5 generalisation curves budget  ## every report of a trained $(EXP)
	$(CLI) check --experiment $(CONFIG)

study:  ## the study end to end (render, train 3 seeds x 5 networks x 3 splits, report, ship weights); resumable
	@start=$$(date +%s); $(MAKE) --no-print-directory data train EXP=study && \
	$(MAKE) --no-print-directory calibrate export-weights study-report study-unseen EXP=study && \
	echo "make study: finished in $$(( $$(date +%s) - start )) s" && cat results/study/table2.md

# Sequences no study network ever saw: rendered along other real TUM trajectories, in rooms of their own (seeds
# 9001-9003), each run through the shipped networks of the split with that camera.
UNSEEN := data/unseen
STUDY_WEIGHTS := results/study/weights
define unseen_run
	$(CLI) synth --experiment experiments/study.toml --trajectory $(2) --out $(UNSEEN)/$(1) --camera $(3) \
	  --start $(4) --duration $(5) --seed $(6)
	$(CLI) imu --experiment experiments/study.toml $(UNSEEN)/$(1)
	$(CLI) unseen --experiment experiments/study.toml --sequence $(UNSEEN)/$(1) --out results/study/unseen \
	  --cache-dir data/cache \
	  $(foreach m,fused rgbd rgb depth imu,$(foreach k,0 1 2,--model $(STUDY_WEIGHTS)/$(7)/$(m)/seed$(k)/model.keras))
endef

study-unseen: $(STAMP)  ## the shipped study networks on three never-seen sequences -> results/study/unseen/
	$(call unseen_run,unseen_fr3_cabinet,tum:fr3_cabinet,fr3,0,38,9001,fr3)
	$(call unseen_run,unseen_fr1_desk,tum:fr1_desk,fr1,2.6,15,9002,fr1)
	$(call unseen_run,unseen_fr2_pioneer_360,tum:fr2_pioneer_360,fr2,0,40,9003,fr2)

study-from-weights:  ## Table II, Figure 5 and the rest from the shipped weights in results/study/weights (no training)
	$(MAKE) --no-print-directory data study-report EXP=study

# The paper profile at full network size on a local TUM mirror (tools/rehearse.py, REPRODUCE.md section 1): archives
# rendered along the six paper sequences' real trajectories (REHEARSE_SECONDS of each, their real ground-truth gaps
# kept), served on 127.0.0.1, fetched by `paper-repro download`; then every stage, a few optimizer steps per network.
# Work in data/rehearsal/ and runs/rehearsal/; per-stage time and memory in results/rehearsal/. Resumable.
REHEARSE_SECONDS ?= 15
REHEARSE_RATE ?= 30
REHEARSE_STRIDE ?= 60
REHEARSE_ARGS ?=
rehearse: $(STAMP)  ## the paper profile end to end at full size on a local TUM mirror -> results/rehearsal/ (~28 GB disk, ~23 GiB RAM)
	$(PY) tools/rehearse.py run --seconds $(REHEARSE_SECONDS) --rate $(REHEARSE_RATE) --stride $(REHEARSE_STRIDE) \
	  $(REHEARSE_ARGS)

bench: $(STAMP)  ## speed and memory figures (needs make demo first for the data and the bf16 ATE) -> results/bench.json
	$(CLI) bench

# .ci/run calls it with PAPER_REPRO_TUM_MIRROR set to an empty folder: every input from the kit's own copy.
reproduce-check: $(STAMP)  ## CI: the demo's and study's inputs, the smoke profile end to end, then check it and the committed demo and study results
	$(CLI) inputs --experiment experiments/demo.toml --experiment experiments/study.toml
	$(MAKE) --no-print-directory pipeline EXP=smoke
	$(CLI) check --experiment experiments/smoke.toml
	$(CLI) check --experiment experiments/demo.toml --committed
	$(CLI) check --experiment experiments/study.toml --committed
