"""Training sections: one optimizer step per modality at the paper profile, each in its own child process
(:mod:`paper_repro.bench.child`, so each peak resident memory is its own), ``mixed_bfloat16`` against
``float32`` at the demo profile (``train_bf16``), and the step with and without XLA there (``train_xla``)."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import keras
import numpy as np
import tensorflow as tf

from paper_repro.bench.roofline import model_macs_per_pair
from paper_repro.bench.timing import POLICIES, log, random_inputs, timed
from paper_repro.config import ExperimentConfig, load_experiment
from paper_repro.train import build_experiment_model, pose_loss

# --------------------------------------------------------------------------------------------------------
# Training step under mixed_bfloat16 against float32


def _random_batches(cfg: ExperimentConfig, modality: str, batches: int) -> list[tuple[dict, tf.Tensor]]:
    """``batches`` random (inputs, targets) batches of ``modality`` at ``cfg``'s batch size and window."""
    rng = np.random.default_rng(0)
    batch, window = cfg.train.batch_size, cfg.train.window
    data = []
    for _ in range(batches):
        x = {k: tf.constant(v) for k, v in random_inputs(rng, modality, cfg, batch, window).items()}
        data.append((x, tf.constant(rng.normal(0, 0.02, (batch, window, 6)).astype(np.float32))))
    return data


def _timed_variants(
    cfg: ExperimentConfig, modality: str, variants: dict[str, dict], *, steps: int, batches: int
) -> dict:
    """Optimizer steps of ``modality`` under each variant (``{name: {"dtype_policy": ..., "jit_compile": ...}}``),
    every one from the same initial weights on the same ``batches`` random batches (cycled): per variant the median
    step time (the first, traced or compiled, step left out), the training loss of every step, whether Keras
    compiled it with XLA, and the evaluation loss (no dropout, batch-norm moving statistics) on the batches
    before and after the steps."""
    data = _random_batches(cfg, modality, batches)
    out: dict = {}
    initial = None
    for name, variant in variants.items():
        keras.utils.set_random_seed(0)
        model = build_experiment_model(cfg, modality, dtype_policy=variant.get("dtype_policy"))
        if initial is None:
            initial = model.get_weights()
        else:
            model.set_weights(initial)
        model.compile(
            optimizer=keras.optimizers.Adam(cfg.train.learning_rate),
            loss=pose_loss(cfg.train.rotation_weight),
            jit_compile=variant.get("jit_compile", "auto"),  # Keras' own choice unless the variant says
        )

        def evaluation_loss(model=model):
            return float(np.mean([np.asarray(model.test_on_batch(x, y)).ravel()[0] for x, y in data]))

        before = evaluation_loss()
        losses, times = [], []
        for i in range(steps):
            x, y = data[i % batches]
            start = time.perf_counter()
            loss = model.train_on_batch(x, y)
            times.append(time.perf_counter() - start)
            losses.append(float(np.asarray(loss).ravel()[0]))
        step_s = statistics.median(times[1:]) if steps > 1 else times[0]
        out[name] = {
            "median_step_s": step_s,
            "samples_per_s": cfg.train.batch_size / step_s,
            "first_step_s": times[0],
            "compiled_with_xla": bool(model.jit_compile),
            "training_losses": losses,
            "evaluation_loss_before": before,
            "evaluation_loss_after": evaluation_loss(),
        }
        del model
        keras.backend.clear_session()
    return out


def bench_train_xla(cfg: ExperimentConfig, *, modalities: tuple[str, ...], steps: int, batches: int = 2) -> dict:
    """Optimizer steps of each modality at ``cfg``'s profile without and with XLA (``train.jit_compile``),
    :func:`_timed_variants`: step times and the speedup. The same function, rounded differently (the evaluation
    loss before the steps shows it); XLA draws dropout's masks otherwise, so the runs part after the first step
    (the evaluation loss after them). TensorFlow's op determinism must be off (Keras drops XLA under it)."""
    out: dict = {"batch_size": cfg.train.batch_size, "window": cfg.train.window, "steps": steps, "modalities": {}}
    variants = {"graph": {"jit_compile": False}, "xla": {"jit_compile": True}}
    for modality in modalities:
        row = _timed_variants(cfg, modality, variants, steps=steps, batches=batches)
        row["speedup_xla"] = row["graph"]["median_step_s"] / row["xla"]["median_step_s"]
        out["modalities"][modality] = row
        log(
            f"  training step {modality}: graph {row['graph']['median_step_s'] * 1e3:.1f} ms, "
            f"XLA {row['xla']['median_step_s'] * 1e3:.1f} ms ({row['speedup_xla']:.2f}x)"
        )
    return out


def bench_train_bf16(cfg: ExperimentConfig, *, modality: str = "fused", steps: int, batches: int = 2) -> dict:
    """Optimizer steps of ``modality`` at ``cfg``'s profile under ``float32`` and ``mixed_bfloat16``
    (:func:`_timed_variants`): step times, training losses and the evaluation loss before and after. A reported
    figure: equal validation loss needs whole trainings, so the profiles keep their policy."""
    out: dict = {"modality": modality, "batch_size": cfg.train.batch_size, "window": cfg.train.window, "steps": steps}
    out.update(_timed_variants(cfg, modality, {p: {"dtype_policy": p} for p in POLICIES}, steps=steps, batches=batches))
    for policy in POLICIES:
        r = out[policy]
        log(
            f"  training step {modality} {policy:14s}: {r['median_step_s']:.3f} s/step, evaluation loss "
            f"{r['evaluation_loss_before']:.4g} -> {r['evaluation_loss_after']:.4g}"
        )
    f32, bf16 = out["float32"], out["mixed_bfloat16"]
    out["speedup_mixed_bfloat16"] = f32["median_step_s"] / bf16["median_step_s"]
    out["initial_loss_relative_difference"] = abs(bf16["evaluation_loss_before"] / f32["evaluation_loss_before"] - 1)
    out["final_loss_relative_difference"] = abs(bf16["evaluation_loss_after"] / f32["evaluation_loss_after"] - 1)
    out["profiles_changed"] = False
    return out


# --------------------------------------------------------------------------------------------------------
# Training step and memory (one child process per modality)


# The child process of the training section (:mod:`paper_repro.bench.child`): one per modality.
CHILD_COMMAND = (sys.executable, "-m", "paper_repro.bench.child")


def training_step_figures(experiment: Path, modality: str, repeats: int) -> dict:
    """One optimizer step at the experiment's profile: samples/s and this process's peak RSS (run it in a
    process of its own, :mod:`paper_repro.bench.child`: the peak is the process's)."""
    cfg = load_experiment(experiment)
    model = build_experiment_model(cfg, modality)
    model.compile(optimizer=keras.optimizers.Adam(cfg.train.learning_rate), loss=pose_loss(cfg.train.rotation_weight))
    rng = np.random.default_rng(0)
    batch, steps = cfg.train.batch_size, cfg.train.window
    x = {k: tf.constant(v) for k, v in random_inputs(rng, modality, cfg, batch, steps).items()}
    y = tf.constant(rng.normal(0, 0.01, (batch, steps, 6)).astype(np.float32))
    t = timed(lambda: model.train_on_batch(x, y), warmup=1, repeats=repeats)
    macs = model_macs_per_pair(model)
    # VmHWM: this process's own peak (ru_maxrss would carry the parent's peak across fork and exec on Linux).
    status = Path("/proc/self/status").read_text()
    peak_kib = next(int(line.split()[1]) for line in status.splitlines() if line.startswith("VmHWM"))
    return {
        "modality": modality,
        "batch_size": batch,
        "window": steps,
        "samples_per_s": batch / t["median_s"],
        "frame_pairs_per_s": batch * steps / t["median_s"],
        "gflop_per_step": 3 * 2 * macs * batch * steps / 1e9,
        "peak_rss_gib": peak_kib / 2**20,
        "parameters": model.count_params(),
        **t,
    }


def bench_training(experiment: Path, modalities, *, repeats: int, timeout_s: float) -> list[dict]:
    rows = []
    for modality in modalities:
        cmd = [*CHILD_COMMAND, "--experiment", str(experiment), "--modality", modality, "--repeats", str(repeats)]
        start = time.perf_counter()
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired:
            rows.append({"modality": modality, "error": f"did not finish within {timeout_s:.0f} s"})
            log(f"  training {modality}: timed out after {timeout_s:.0f} s")
            continue
        if proc.returncode != 0:
            reason = "killed (out of memory?)" if proc.returncode < 0 else proc.stderr.strip().splitlines()[-1:]
            rows.append({"modality": modality, "error": f"exit {proc.returncode}: {reason}"})
            log(f"  training {modality}: failed, exit {proc.returncode}")
            continue
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        row["wall_s_with_build"] = time.perf_counter() - start
        rows.append(row)
        log(
            f"  training {modality:5s}: {row['samples_per_s']:.3f} samples/s "
            f"({row['frame_pairs_per_s']:.2f} frame pairs/s), peak RSS {row['peak_rss_gib']:.1f} GiB"
        )
    return rows
