"""The on-disk cache of preprocessed frames: each frame decoded and resized once, memory-mapped after.

The cache of a sequence is keyed by its frame lists, every kept frame file's name, size and modification time,
and the preprocessing settings (:class:`Preprocessing`), so any change to them rebuilds it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
import multiprocessing
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from paper_repro.atomic import atomic_output_path, atomic_write_text
from paper_repro.config import ExperimentConfig
from paper_repro.data.samples import SequenceFrames, load_sequence_frames
from paper_repro.errors import PaperReproError, TUMFormatError
from paper_repro.tum.files import DEPTH_UNITS_PER_M
from paper_repro.tum.images import load_depth, load_rgb

_logger = logging.getLogger(__name__)

# Bump when the cache's content or key changes: older caches are then rebuilt. 2: the key covers every frame file.
CACHE_VERSION = 2
CACHE_RUN_FRAMES = 50  # frames per task of the cache's workers (each decodes one frame more, for its first pair)


@dataclasses.dataclass(frozen=True)
class Preprocessing:
    """How frames are turned into network inputs (part of the cache key)."""

    image_height: int
    image_width: int
    depth_clip_m: float

    @classmethod
    def from_config(cls, cfg: ExperimentConfig) -> Preprocessing:
        d = cfg.data
        return cls(d.image_height, d.image_width, d.depth_clip_m)

    def key_fields(self) -> dict:
        """The settings the cache key covers (the same keys the caches of frames had when the kit also cached
        optical flow, so those caches stay valid)."""
        return dataclasses.asdict(self)


# --------------------------------------------------------------------------------------------------------
# Preprocessed frame cache


def preprocess_rgb(rgb: np.ndarray, pre: Preprocessing) -> np.ndarray:
    """(480, 640, 3) uint8 -> (H, W, 3) uint8 (area interpolation, the right filter for shrinking)."""
    if rgb.shape[:2] == (pre.image_height, pre.image_width):
        return rgb
    return cv2.resize(rgb, (pre.image_width, pre.image_height), interpolation=cv2.INTER_AREA)


def preprocess_depth_units(depth_m: np.ndarray, pre: Preprocessing) -> np.ndarray:
    """(480, 640) metres -> (H, W) uint16 TUM units, clipped to ``depth_clip_m``.

    Nearest-neighbour resizing: averaging would blend valid depth with holes (0) across edges.
    """
    clipped = np.clip(depth_m, 0.0, pre.depth_clip_m)
    if clipped.shape != (pre.image_height, pre.image_width):
        clipped = cv2.resize(clipped, (pre.image_width, pre.image_height), interpolation=cv2.INTER_NEAREST)
    return np.rint(clipped * DEPTH_UNITS_PER_M).astype(np.uint16)


TUM_FRAME_SIZE = (480, 640)  # (height, width) of every TUM RGB-D frame, and of the kit's synthetic ones


def png_size(path: Path) -> tuple[int, int]:
    """(height, width) from a PNG's IHDR chunk, without decoding the image."""
    with open(path, "rb") as f:
        head = f.read(24)
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        raise PaperReproError(f"{path}: not a PNG file")
    return int.from_bytes(head[20:24], "big"), int.from_bytes(head[16:20], "big")


def check_frame_size(frames: SequenceFrames) -> None:
    """Raise a one-line error unless every kept colour and depth frame is 640x480 (TUM's size).

    The networks' preprocessing (resize to the profile's size) assumes TUM's 4:3 frames; another size would be
    silently stretched. Reads only the PNG headers.
    """
    for kind, files in (("colour", frames.rgb_files), ("depth", frames.depth_files)):
        for rel in files:
            path = frames.folder / rel
            height, width = png_size(path)
            if (height, width) != TUM_FRAME_SIZE:
                raise PaperReproError(
                    f"{path}: {kind} frame of {width}x{height} pixels; expected {TUM_FRAME_SIZE[1]}x"
                    f"{TUM_FRAME_SIZE[0]} as in TUM RGB-D (the networks were built for frames resized from that size)"
                )


def _cache_key(samples: SequenceFrames, pre: Preprocessing) -> str:
    """A digest of the preprocessing and of every input (:func:`frames_key`)."""
    return frames_key(samples, pre.key_fields())


def frames_key(samples: SequenceFrames, fields: dict) -> str:
    """A digest of ``fields`` (what is computed from the frames) and of every input: the frame lists and each kept
    frame file's name, size and modification time, so that a frame replaced in place (same name) gives a new key."""
    h = hashlib.sha256()
    h.update(json.dumps([CACHE_VERSION, fields, str(samples.folder.resolve())]).encode())
    for rel in ("rgb.txt", "depth.txt", *samples.rgb_files, *samples.depth_files):
        path = samples.folder / rel
        try:
            st = path.stat()
        except FileNotFoundError:
            raise TUMFormatError(path, "frame file not found (listed in rgb.txt or depth.txt)") from None
        h.update(f"{rel}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class FrameCache:
    """Preprocessed frames of one sequence, memory-mapped from the cache.

    rgb: (F, H, W, 3) uint8. depth_units: (F, H, W) uint16, 5000 per metre.
    """

    rgb: np.ndarray
    depth_units: np.ndarray
    folder: Path

    def span(self, start: int, stop: int) -> FrameCache:
        """Frames ``start .. stop - 1``, still memory-mapped (slices, not copies)."""
        return FrameCache(self.rgb[start:stop], self.depth_units[start:stop], self.folder)


@dataclasses.dataclass(frozen=True)
class FrameFiles:
    """The frame files of a sequence, what a worker needs to decode a run of them (inherited through fork, not
    pickled): the frame cache's and the flow-depth baselines' (:mod:`paper_repro.baselines.flow_depth`)."""

    folder: Path
    rgb_files: tuple[str, ...]
    depth_files: tuple[str, ...]

    @classmethod
    def of(cls, frames: SequenceFrames) -> FrameFiles:
        return cls(frames.folder, tuple(frames.rgb_files), tuple(frames.depth_files))

    def rgb(self, k: int) -> np.ndarray:
        """Colour frame ``k``, decoded (:func:`~paper_repro.tum.images.load_rgb`)."""
        return load_rgb(self.folder / self.rgb_files[k])

    def depth_m(self, k: int) -> np.ndarray:
        """Depth frame ``k`` in metres (:func:`~paper_repro.tum.images.load_depth`)."""
        return load_depth(self.folder / self.depth_files[k])


_WORKER_COMPUTE: Callable[[int, int], Any] | None = None


def _init_worker(compute: Callable[[int, int], Any]) -> None:
    global _WORKER_COMPUTE
    _WORKER_COMPUTE = compute


def _preprocess_run(files: FrameFiles, pre: Preprocessing, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames ``start .. stop - 1`` resized: (rgb, depth units)."""
    n = stop - start
    rgb = np.empty((n, pre.image_height, pre.image_width, 3), np.uint8)
    depth = np.empty((n, pre.image_height, pre.image_width), np.uint16)
    for k in range(start, stop):
        rgb[k - start] = preprocess_rgb(files.rgb(k), pre)
        depth[k - start] = preprocess_depth_units(files.depth_m(k), pre)
    return rgb, depth


def _worker_run(run: tuple[int, int]) -> tuple[int, Any]:
    assert _WORKER_COMPUTE is not None
    return run[0], _WORKER_COMPUTE(*run)


def computed_runs(compute: Callable[[int, int], Any], n: int, workers: int, run_frames: int | None = None):
    """Yield ``(start, compute(start, stop))`` for consecutive runs of ``run_frames`` frames (None:
    :data:`CACHE_RUN_FRAMES`) covering ``0 .. n - 1``,
    in order; with ``workers`` > 1 computed by that many forked processes (``compute`` is inherited through the
    fork, not pickled; its values must not depend on the process: DIS flow, for one, is deterministic whatever
    OpenCV's thread count). OpenCV's thread pool does not survive a fork, so it is shut down (one thread) while the
    workers run, then restored, as in :func:`paper_repro.synth.frames.render_frames`."""
    run_frames = CACHE_RUN_FRAMES if run_frames is None else run_frames
    runs = [(a, min(a + run_frames, n)) for a in range(0, n, run_frames)]
    if workers <= 1 or len(runs) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        for run in runs:
            yield run[0], compute(*run)
        return
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        ctx = multiprocessing.get_context("fork")
        with ctx.Pool(min(workers, len(runs)), initializer=_init_worker, initargs=(compute,)) as pool:
            yield from pool.imap(_worker_run, runs)
    finally:
        cv2.setNumThreads(threads)


def logged_runs(compute: Callable[[int, int], Any], n: int, workers: int, label: str, detail: str = ""):
    """:func:`computed_runs` (runs of :data:`CACHE_RUN_FRAMES` frames), logging the progress every 200 frames and at
    the end: ``  <label>: <done>/<n> frames (<rate>/s[, <workers> processes]<detail>)``."""
    start, logged, run_frames = time.monotonic(), 0, CACHE_RUN_FRAMES
    for a, value in computed_runs(compute, n, workers, run_frames):
        yield a, value
        done = min(a + run_frames, n)  # the runs come in order
        if done - logged >= 200 or done == n:
            logged = done
            _logger.info(
                f"  {label}: {done}/{n} frames ({done / (time.monotonic() - start):.0f}/s"
                + (f", {workers} processes" if workers > 1 else "")
                + f"{detail})"
            )


def build_frame_cache(
    samples: SequenceFrames, pre: Preprocessing, cache_dir: str | os.PathLike, workers: int = 1
) -> FrameCache:
    """Decode and resize every kept frame once (with ``workers`` processes); reuse the cache when its key matches.

    Every frame must be TUM's 640x480 (:func:`check_frame_size`): another size would be stretched silently."""
    check_frame_size(samples)
    folder = Path(cache_dir) / f"{samples.name}-{_cache_key(samples, pre)}"
    rgb_path, depth_path = folder / "rgb.npy", folder / "depth.npy"
    if not (rgb_path.is_file() and depth_path.is_file()):
        # The folder appears with its first array (atomic_output_path makes it): a frame refused while decoding
        # (an 8-bit depth PNG, a 320x240 frame) leaves no empty cache folder behind
        n = len(samples.frame_stamps_s)
        rgb = np.empty((n, pre.image_height, pre.image_width, 3), np.uint8)
        depth = np.empty((n, pre.image_height, pre.image_width), np.uint16)
        compute = functools.partial(_preprocess_run, FrameFiles.of(samples), pre)
        for a, (rgb_run, depth_run) in logged_runs(compute, n, workers, f"cache {samples.name}"):
            rgb[a : a + len(rgb_run)], depth[a : a + len(rgb_run)] = rgb_run, depth_run
        for path, array in ((depth_path, depth), (rgb_path, rgb)):  # rgb last: its presence marks completion
            with atomic_output_path(path) as tmp:
                np.save(tmp, array)
        atomic_write_text(
            folder / "meta.json",
            json.dumps({"sequence": str(samples.folder), "frames": n, **pre.key_fields()}, indent=2),
        )
    return FrameCache(np.load(rgb_path, mmap_mode="r"), np.load(depth_path, mmap_mode="r"), folder)


def frames_offset(frames: SequenceFrames, within: SequenceFrames) -> int | None:
    """The index in ``within`` where ``frames``' frame list starts, if it is a run of consecutive frames of
    ``within`` (the same colour and depth files, in order); None otherwise."""
    n = len(frames.rgb_files)
    if n == 0 or frames.rgb_files[0] not in within.rgb_files:
        return None
    start = within.rgb_files.index(frames.rgb_files[0])
    stop = start + n
    if within.rgb_files[start:stop] != frames.rgb_files or within.depth_files[start:stop] != frames.depth_files:
        return None
    return start


def frame_cache_of(frames: SequenceFrames, cfg: ExperimentConfig) -> FrameCache:
    """The cache of exactly ``frames``, with ``cfg``'s preprocessing, cache folder and ``data.cache_workers``
    (prediction's frames are every 10 Hz frame already)."""
    return build_frame_cache(frames, Preprocessing.from_config(cfg), cfg.data.cache_dir, cfg.data.cache_workers)


def training_frame_cache(frames: SequenceFrames, cfg: ExperimentConfig) -> FrameCache:
    """The cache of ``frames``, cut from the cache of every 10 Hz frame of its sequence where it is a run of them.

    Training keeps only the frames the ground truth and the IMU cover (:func:`~paper_repro.data.
    load_sequence_samples`); prediction keeps every 10 Hz frame (:func:`~paper_repro.data.load_prediction_samples`).
    Where the training frames are a run of consecutive prediction frames (no hole in the ground truth or the IMU
    that moves the 10 Hz picks), both read one cache, so each frame is decoded once per sequence; the cut holds the
    same values a cache of ``frames`` alone would. Otherwise ``frames`` get a cache of their own.
    """
    try:
        every = load_sequence_frames(
            frames.folder, cfg, rate_hz=cfg.data.frame_rate_hz, name=frames.name, groundtruth_required=False
        )
    except PaperReproError:  # the frame lists are read again; a failure here is reported by the own cache below
        return frame_cache_of(frames, cfg)
    start = frames_offset(frames, every)
    if start is None:
        return frame_cache_of(frames, cfg)
    return frame_cache_of(every, cfg).span(start, start + len(frames.rgb_files))
