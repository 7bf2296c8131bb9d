"""What every bench section shares: the timing of a call, random network inputs, the progress line."""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from paper_repro.config import DTypePolicy, ExperimentConfig
from paper_repro.modalities import network_inputs
from paper_repro.models import imu_samples_per_step
from paper_repro.models.odometry import DEPTH_CHANNELS, IMU_CHANNELS, RGB_CHANNELS

POLICIES: tuple[DTypePolicy, ...] = ("float32", "mixed_bfloat16")


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def timed(fn: Callable[[], object], *, warmup: int, repeats: int) -> dict:
    """Median, min and max seconds of ``repeats`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times), "runs": repeats}


def fetched(fn: Callable[..., Any], *args: Any) -> Callable[[], object]:
    """A call of ``fn(*args)`` that waits for its tensor result (``.numpy()``), for :func:`timed`."""
    return lambda: fn(*args).numpy()


def random_inputs(rng: np.random.Generator, modality: str, cfg: ExperimentConfig, batch: int, steps: int) -> dict:
    h, w = cfg.data.image_height, cfg.data.image_width
    samples = imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz)
    out = {}
    inputs = network_inputs(modality)
    if "rgb" in inputs:  # two frames' levels
        out["rgb"] = rng.uniform(0, 255, (batch, steps, h, w, RGB_CHANNELS)).astype(np.float32)
    if "depth" in inputs:
        out["depth"] = rng.uniform(0.5, 5.0, (batch, steps, h, w, DEPTH_CHANNELS)).astype(np.float32)
    if "imu" in inputs:
        out["imu"] = rng.normal(0, 1, (batch, steps, samples, IMU_CHANNELS)).astype(np.float32)
    return out


def peak_dtype(policy: str) -> str:
    return "bfloat16" if policy == "mixed_bfloat16" else "float32"
