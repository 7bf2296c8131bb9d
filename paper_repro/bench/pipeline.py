"""The input pipeline (tf.data, frame cache cold and warm) and the synthetic renderer's frames per second."""

from __future__ import annotations

import shutil
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from paper_repro import data
from paper_repro.bench.timing import log, timed
from paper_repro.config import ExperimentConfig
from paper_repro.data.pipeline import make_dataset
from paper_repro.modalities import network_inputs
from paper_repro.synth import load_texture_pool, render_benchmark
from paper_repro.tum.trajectories import TrajectoryLookup

# --------------------------------------------------------------------------------------------------------
# Input pipeline


def bench_pipeline(cfg: ExperimentConfig, modality: str, cache_dir: Path, *, batches: int) -> dict:
    """Samples/s from the tf.data pipeline at ``cfg``'s preprocessing, cold (cache built) and warm."""
    shutil.rmtree(cache_dir, ignore_errors=True)
    samples = data.load_split_samples(cfg, cfg.split(next(iter(cfg.splits))).train[:1])
    pre = data.Preprocessing.from_config(cfg)
    start = time.perf_counter()
    caches = [data.build_frame_cache(s, pre, cache_dir) for s in samples]
    cold_frames = sum(len(s.frame_stamps_s) for s in samples)
    cold_s = time.perf_counter() - start
    windows = data.training_windows(samples, cfg.train.window, 1)
    source = data.WindowSource(samples, caches, cfg.train.window, network_inputs(modality))
    batch = cfg.train.batch_size
    order = np.resize(np.arange(len(windows)), batches * batch)
    ds = make_dataset(source, windows, order, batch, cfg.train.prefetch)

    def drain():
        for _ in ds:
            pass

    t = timed(drain, warmup=1, repeats=3)
    warm = batches * batch / t["median_s"]
    # A window needs window + 1 frames; building the cache decodes each frame once.
    cold = cold_frames / cold_s / (cfg.train.window + 1) * cfg.train.window
    shutil.rmtree(cache_dir, ignore_errors=True)
    log(
        f"  pipeline ({modality}, {cfg.data.image_width}x{cfg.data.image_height}): warm {warm:.1f} samples/s, "
        f"cold (decode + resize {cold_frames / cold_s:.1f} frames/s) ~{cold:.1f} samples/s"
    )
    return {
        "modality": modality,
        "image": [cfg.data.image_width, cfg.data.image_height],
        "batch_size": batch,
        "window": cfg.train.window,
        "warm_samples_per_s": warm,
        "cold_frames_per_s": cold_frames / cold_s,
        "cold_samples_per_s_equivalent": cold,
        **{f"warm_{k}": v for k, v in t.items()},
    }


def with_data(paper_cfg: ExperimentConfig, demo_cfg: ExperimentConfig) -> ExperimentConfig:
    """The paper profile's preprocessing (640x448) on the demo's synthetic sequences (no TUM data here)."""
    data_cfg = replace(demo_cfg.data, image_height=paper_cfg.data.image_height, image_width=paper_cfg.data.image_width)
    return replace(demo_cfg, data=data_cfg, train=paper_cfg.train)


def bench_renderer(cfg: ExperimentConfig, *, frames: int, repeats: int, lookup: TrajectoryLookup | None = None) -> dict:
    """Median frames/s of ``repeats`` renders of ``frames`` frames (after one short warm-up render), along the
    first synthetic sequence's trajectory (found by ``lookup``)."""
    entry = cfg.synth.sequences[0]
    photos = load_texture_pool(cfg.synth, entry.role)
    trajectory = (lookup or TrajectoryLookup()).resolve(entry.trajectory).path

    def once(n: int) -> dict:
        return render_benchmark(trajectory, entry.camera, cfg.synth, photos, n, start_s=entry.start_s)

    once(max(2, frames // 10))
    runs = [once(frames) for _ in range(repeats)]
    result = dict(runs[0])
    result["frames_per_s"] = statistics.median(r["frames_per_s"] for r in runs)
    result["frames_per_s_runs"] = [r["frames_per_s"] for r in runs]
    log(f"  renderer: {result['frames_per_s']:.1f} frames/s at 640x480 with {result['workers']} workers")
    return result
