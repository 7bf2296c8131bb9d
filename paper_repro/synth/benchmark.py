"""Renderer throughput for ``make bench``: the frames of a plan rendered and encoded, nothing written."""

from __future__ import annotations

import os
import time

import numpy as np

from paper_repro.config import SynthConfig
from paper_repro.synth.frames import FrameJob, render_frames
from paper_repro.synth.plan import STREAM_STAMPS, plan_frames
from paper_repro.synth.scene import scene_for
from paper_repro.synth.textures import TexturePhotos
from paper_repro.tum.files import read_groundtruth
from paper_repro.tum.sequences import CAMERAS


def render_benchmark(
    trajectory_path: str | os.PathLike,
    camera: str,
    config: SynthConfig,
    photos: TexturePhotos,
    n_frames: int,
    *,
    start_s: float = 0.0,
    workers: int | None = None,
) -> dict:
    """Render and PNG-encode ``n_frames`` colour + depth frames (nothing written); timings for ``make bench``.

    Returns ``{"frames", "workers", "scene_s", "render_s", "frames_per_s"}``; ``frames_per_s`` counts the
    rendering, the sensor model and the PNG encoding of both images of every frame.
    """
    trajectory = read_groundtruth(trajectory_path)
    workers = config.workers if workers is None else workers
    started = time.perf_counter()
    plan = plan_frames(
        trajectory,
        start_s=start_s,
        duration_s=n_frames / config.rate_hz,
        rate_hz=config.rate_hz,
        sensor=config.sensor,
        max_gap_s=float("inf"),
        rng=np.random.default_rng([config.seed, STREAM_STAMPS]),
        source=trajectory_path,
    )
    scene = scene_for(plan.groundtruth, camera, config, photos.images, config.seed)
    scene_s = time.perf_counter() - started
    job = FrameJob(
        scene, CAMERAS[camera], config.sensor, config.scene.mip_bias, config.seed, plan, config.png_compression, None
    )
    started = time.perf_counter()
    render_frames(job, workers)
    render_s = time.perf_counter() - started
    return {
        "frames": len(plan),
        "workers": workers,
        "scene_s": scene_s,
        "render_s": render_s,
        "frames_per_s": len(plan) / render_s,
    }
