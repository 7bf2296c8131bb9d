"""Rendering, sensor effects and PNG encoding of a plan's frames, in this process or in forked workers.

Every random draw comes from ``np.random.default_rng([seed, stream, frame])``, so the output does not
depend on how frames are split across worker processes: the same seed gives the same bytes.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from paper_repro.atomic import naming_path
from paper_repro.config import SynthSensorConfig
from paper_repro.synth.plan import STREAM_DEPTH, STREAM_RGB, FramePlan
from paper_repro.synth.render import render_inverse_depth, render_rgb
from paper_repro.synth.scene import Scene
from paper_repro.synth.sensor import sensor_depth, sensor_rgb
from paper_repro.tum.files import TIMESTAMP_FORMAT, depth_to_png_units
from paper_repro.tum.sequences import Camera

# --------------------------------------------------------------------------------------------------------
# Rendering frames (in this process or in forked workers)


@dataclasses.dataclass(frozen=True)
class FrameJob:
    scene: Scene
    camera: Camera
    sensor: SynthSensorConfig
    mip_bias: float
    seed: int
    plan: FramePlan
    png_compression: int
    out_dir: Path | None  # None: encode only (benchmarks)


def _png_params(level: int, kind: str) -> list[int]:
    # Measured on rendered frames at level 1: colour with the SUB filter and run-length matching encodes ~30%
    # faster than OpenCV's default; depth (smooth, many zeros) is fastest and smallest unfiltered.
    if kind == "rgb":
        extra = [
            cv2.IMWRITE_PNG_FILTER,
            cv2.IMWRITE_PNG_FILTER_SUB,
            cv2.IMWRITE_PNG_STRATEGY,
            cv2.IMWRITE_PNG_STRATEGY_RLE,
        ]
    else:
        extra = [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]
    return [cv2.IMWRITE_PNG_COMPRESSION, level, *extra]


def frame_file(kind: str, stamp_s: float) -> str:
    """``rgb/<stamp>.png`` or ``depth/<stamp>.png``, TUM's file names (6 decimals)."""
    return f"{kind}/{TIMESTAMP_FORMAT.format(stamp_s)}.png"


def render_frame_pngs(job: FrameJob, index: int) -> tuple[bytes, bytes]:
    """Render colour frame ``index`` and depth frame ``index`` with sensor effects; return both PNGs."""
    rgb = render_rgb(job.scene, job.camera, job.plan.rgb_poses[index], job.mip_bias)
    rgb = sensor_rgb(rgb, np.random.default_rng([job.seed, STREAM_RGB, index]), job.sensor)
    inv_depth, _ = render_inverse_depth(job.scene, job.camera, job.plan.depth_poses[index], with_ids=False)
    depth_m = sensor_depth(inv_depth, np.random.default_rng([job.seed, STREAM_DEPTH, index]), job.sensor)
    # OpenCV writes BGR.
    ok_rgb, rgb_png = cv2.imencode(
        ".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), _png_params(job.png_compression, "rgb")
    )
    ok_depth, depth_png = cv2.imencode(".png", depth_to_png_units(depth_m), _png_params(job.png_compression, "depth"))
    if not (ok_rgb and ok_depth):
        raise OSError(f"PNG encoding failed for frame {index}")
    return rgb_png.tobytes(), depth_png.tobytes()


def _process_frame(job: FrameJob, index: int) -> None:
    rgb_png, depth_png = render_frame_pngs(job, index)
    if job.out_dir is not None:
        for path, png in (
            (job.out_dir / frame_file("rgb", job.plan.rgb_stamps_s[index]), rgb_png),
            (job.out_dir / frame_file("depth", job.plan.depth_stamps_s[index]), depth_png),
        ):
            with naming_path(path):  # a full disk names the frame (the output folder's name, atomic_directory)
                path.write_bytes(png)


_WORKER_JOB: FrameJob | None = None


def _init_worker(job: FrameJob) -> None:
    global _WORKER_JOB
    _WORKER_JOB = job


def _worker(index: int) -> int:
    assert _WORKER_JOB is not None
    _process_frame(_WORKER_JOB, index)
    return index


def render_frames(job: FrameJob, workers: int) -> None:
    """Render every frame of ``job`` with ``workers`` forked processes (threads where fork is unavailable).

    Each frame seeds its own generators, so the output does not depend on the workers. Forked workers
    inherit the scene (tens of MB of textures) for free. OpenCV's thread pool does not survive a fork (the
    children deadlock), so it is shut down (one thread) while the workers are started and work, then restored.
    """
    indices = range(len(job.plan))
    if workers <= 1:
        for i in indices:
            _process_frame(job, i)
        return
    if "fork" not in multiprocessing.get_all_start_methods():
        with ThreadPoolExecutor(workers) as executor:
            for _ in executor.map(lambda i: _process_frame(job, i), indices):
                pass
        return
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with multiprocessing.get_context("fork").Pool(workers, initializer=_init_worker, initargs=(job,)) as pool:
            for _ in pool.imap_unordered(_worker, indices, chunksize=2):
                pass
    finally:
        cv2.setNumThreads(threads)
