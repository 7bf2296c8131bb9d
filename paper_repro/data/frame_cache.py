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
from paper_repro.data.flow import FlowComputer, resize_flow, warp_refined_flow
from paper_repro.data.prior import pose_from_full_flow, solver_settings
from paper_repro.data.samples import SequenceFrames, load_sequence_frames
from paper_repro.errors import PaperReproError, TUMFormatError
from paper_repro.tum.files import DEPTH_UNITS_PER_M
from paper_repro.tum.images import load_depth, load_rgb
from paper_repro.tum.layout import sequence_camera
from paper_repro.tum.sequences import Camera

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
    rgb_input: str = "frames"  # "flow": the cache also holds the flow of consecutive frames (data.flow)
    flow_preset: str = "medium"
    flow_finest_scale: int | None = None  # None: the preset's own
    flow_gradient_iterations: int | None = None  # None: the preset's own
    flow_refinement_iterations: int | None = None  # None: the preset's own
    # model.prior_warps > 0 (with the flow_depth prior): the cache also holds each pair's warp-refined flow
    # (paper_repro.data.flow.warp_refined_flow), solved on the way with the prior's solver settings.
    prior_warps: int = 0
    prior_solver: tuple[tuple[str, float], ...] = ()
    prior_warp_finest_scale: int | None = None  # DIS's finest level in the warp passes (None: flow_finest_scale)

    @classmethod
    def from_config(cls, cfg: ExperimentConfig) -> Preprocessing:
        d, m = cfg.data, cfg.model
        warps = m.prior_warps if d.rgb_input == "flow" and m.motion_prior == "flow_depth" else 0
        return cls(
            d.image_height,
            d.image_width,
            d.depth_clip_m,
            d.rgb_input,
            d.flow_preset,
            d.flow_finest_scale,
            d.flow_gradient_iterations,
            d.flow_refinement_iterations,
            warps,
            tuple(sorted(solver_settings(m).items())) if warps else (),
            m.prior_warp_finest_scale if warps else None,
        )

    def flow_computer(self) -> FlowComputer:
        """The flow of this preprocessing: DIS with its preset and settings, at the cached size."""
        return FlowComputer(
            self.flow_preset,
            self.image_height,
            self.image_width,
            finest_scale=self.flow_finest_scale,
            gradient_iterations=self.flow_gradient_iterations,
            refinement_iterations=self.flow_refinement_iterations,
        )

    def warp_flow_computer(self) -> FlowComputer:
        """The flow of the prior's warp passes: this preprocessing's, at ``prior_warp_finest_scale`` if set."""
        if self.prior_warp_finest_scale is None:
            return self.flow_computer()
        return dataclasses.replace(self, flow_finest_scale=self.prior_warp_finest_scale).flow_computer()

    def key_fields(self) -> dict:
        """The settings the cache key covers: the flow's only where the cache holds flow, so caches of frames keep
        the keys they had before flow existed, and each of DIS's settings only where it is set, so caches of the
        preset's own keep theirs."""
        fields = dataclasses.asdict(self)
        if self.rgb_input != "flow":
            del fields["rgb_input"], fields["flow_preset"]
        for name in ("flow_finest_scale", "flow_gradient_iterations", "flow_refinement_iterations"):
            if self.rgb_input != "flow" or fields[name] is None:
                del fields[name]
        if not self.prior_warps:  # caches without the refined flow keep the keys they had before it existed
            del fields["prior_warps"], fields["prior_solver"], fields["prior_warp_finest_scale"]
        return fields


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

    rgb: (F, H, W, 3) uint8. depth_units: (F, H, W) uint16, 5000 per metre. flow: (F - 1, H, W, 2) float16, the
    optical flow from frame k to frame k + 1 in pixels of the (H, W) frame (:mod:`paper_repro.data.flow`), and
    flow_reverse the same from frame k + 1 back to frame k (for the time-reversal augmentation); both None unless
    ``data.rgb_input = "flow"``, and flow_reverse also None where the cache was built without it (only training
    reads it). flow_prior: the same pairs' warp-refined flow the motion prior is solved from (``model.prior_warps``;
    :func:`paper_repro.data.flow.warp_refined_flow`), None without it. A cache cut from another (:meth:`span`)
    keeps that one as ``whole`` and its first frame's index there as ``offset``, so what is solved per pair (the
    motion prior) is solved, and kept, once for the whole sequence.
    """

    rgb: np.ndarray
    depth_units: np.ndarray
    folder: Path
    flow: np.ndarray | None = None
    flow_reverse: np.ndarray | None = None
    flow_prior: np.ndarray | None = None
    whole: FrameCache | None = dataclasses.field(default=None, compare=False, repr=False)
    offset: int = 0

    def span(self, start: int, stop: int) -> FrameCache:
        """Frames ``start .. stop - 1`` and the flow between them, still memory-mapped (slices, not copies)."""
        pairs = slice(start, max(stop - 1, start))
        return FrameCache(
            self.rgb[start:stop],
            self.depth_units[start:stop],
            self.folder,
            None if self.flow is None else self.flow[pairs],
            None if self.flow_reverse is None else self.flow_reverse[pairs],
            None if self.flow_prior is None else self.flow_prior[pairs],
            whole=self if self.whole is None else self.whole,
            offset=self.offset + start,
        )


@dataclasses.dataclass(frozen=True)
class _CacheJob:
    """What a worker needs to preprocess a run of frames (inherited through fork, not pickled)."""

    folder: Path
    rgb_files: tuple[str, ...]
    depth_files: tuple[str, ...]
    pre: Preprocessing
    reverse: bool = True  # also the flow back from each pair's second frame to its first
    camera: Camera | None = None  # the sequence's full-frame camera (pre.prior_warps only)


_WORKER_COMPUTE: Callable[[int, int], Any] | None = None


def _init_worker(compute: Callable[[int, int], Any]) -> None:
    global _WORKER_COMPUTE
    _WORKER_COMPUTE = compute


def _preprocess_run(job: _CacheJob, start: int, stop: int) -> tuple[np.ndarray, ...]:
    """Frames ``start .. stop - 1`` resized (rgb, depth units) and, where the cache holds flow, the flow of the
    pairs that end in them (``k - 1 -> k`` and back, for ``k`` in ``max(start, 1) .. stop - 1``; frame
    ``start - 1`` is decoded again for the first), then their warp-refined flow (``pre.prior_warps``). Arrays of
    zero pairs without flow; the reverse flow of zero pairs unless ``job.reverse``, the refined of zero pairs
    without warps."""
    pre = job.pre
    n = stop - start
    rgb = np.empty((n, pre.image_height, pre.image_width, 3), np.uint8)
    depth = np.empty((n, pre.image_height, pre.image_width), np.uint16)
    with_flow = pre.rgb_input == "flow"
    first_pair = max(start, 1)
    n_pairs = stop - first_pair if with_flow else 0
    flow = np.zeros((n_pairs, pre.image_height, pre.image_width, 2), np.float16)
    reverse = np.zeros_like(flow) if job.reverse else np.zeros((0, *flow.shape[1:]), np.float16)
    warps = pre.prior_warps if with_flow else 0
    refined = np.zeros_like(flow) if warps else np.zeros((0, *flow.shape[1:]), np.float16)
    computer = pre.flow_computer() if with_flow else None
    warp_computer = pre.warp_flow_computer() if warps else None
    if warps:  # the prior's solve at the cached size, as sequence_priors solves it
        assert job.camera is not None
        small = job.camera.resized(pre.image_height, pre.image_width)
        small_camera = np.array([small.fx, small.fy, small.cx, small.cy])
        solver: dict = dict(pre.prior_solver)
    previous_gray = previous_depth_m = previous_units = None
    if computer is not None and start > 0:
        previous_gray = computer.gray(load_rgb(job.folder / job.rgb_files[start - 1]))
        if warps:
            previous_depth_m = load_depth(job.folder / job.depth_files[start - 1])
            previous_units = preprocess_depth_units(previous_depth_m, pre)
    for k in range(start, stop):
        full = load_rgb(job.folder / job.rgb_files[k])
        rgb[k - start] = preprocess_rgb(full, pre)
        depth_m = load_depth(job.folder / job.depth_files[k])
        depth[k - start] = preprocess_depth_units(depth_m, pre)
        if computer is not None:
            gray = computer.gray(full)
            if previous_gray is not None:
                full_flow = computer.full(previous_gray, gray)
                flow[k - first_pair] = resize_flow(full_flow, pre.image_height, pre.image_width)
                if job.reverse:
                    reverse[k - first_pair] = computer.from_gray(gray, previous_gray)
                if warps:
                    assert warp_computer is not None and previous_depth_m is not None and previous_units is not None
                    clipped = np.clip(previous_depth_m, 0.0, pre.depth_clip_m)
                    small_depth_m = previous_units.astype(np.float32) * np.float32(1.0 / DEPTH_UNITS_PER_M)
                    solve = functools.partial(pose_from_full_flow, depth_m=small_depth_m, camera=small_camera, **solver)
                    better = warp_refined_flow(
                        warp_computer.full, previous_gray, gray, full_flow, clipped, job.camera, solve, warps
                    )
                    refined[k - first_pair] = resize_flow(better, pre.image_height, pre.image_width)
            previous_gray, previous_depth_m, previous_units = gray, depth_m, depth[k - start]
    return rgb, depth, flow, reverse, refined


def _worker_run(run: tuple[int, int]) -> tuple[int, Any]:
    assert _WORKER_COMPUTE is not None
    return run[0], _WORKER_COMPUTE(*run)


def computed_runs(compute: Callable[[int, int], Any], n: int, workers: int, run_frames: int = CACHE_RUN_FRAMES):
    """Yield ``(start, compute(start, stop))`` for consecutive runs of ``run_frames`` frames covering ``0 .. n - 1``,
    in order; with ``workers`` > 1 computed by that many forked processes (``compute`` is inherited through the
    fork, not pickled; its values must not depend on the process: DIS flow, for one, is deterministic whatever
    OpenCV's thread count). OpenCV's thread pool does not survive a fork, so it is shut down (one thread) while the
    workers run, then restored, as in :func:`paper_repro.synth.frames.render_frames`."""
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


def build_frame_cache(
    samples: SequenceFrames, pre: Preprocessing, cache_dir: str | os.PathLike, workers: int = 1, *, reverse: bool = True
) -> FrameCache:
    """Decode and resize every kept frame once (with ``workers`` processes); reuse the cache when its key matches.

    Where the cache holds flow, ``reverse`` also computes the flow back from each pair's second frame to its first
    (the time-reversal augmentation's; about half the flow's time). A cache built without it is rebuilt when it is
    asked for; one built with it keeps it (:attr:`FrameCache.flow_reverse`) whatever ``reverse`` says.
    Every frame must be TUM's 640x480 (:func:`check_frame_size`): another size would be stretched silently."""
    check_frame_size(samples)
    folder = Path(cache_dir) / f"{samples.name}-{_cache_key(samples, pre)}"
    rgb_path, depth_path = folder / "rgb.npy", folder / "depth.npy"
    flow_path, reverse_path = folder / "flow.npy", folder / "flow_reverse.npy"
    refined_path = folder / "flow_prior.npy"
    with_flow = pre.rgb_input == "flow"
    with_reverse = with_flow and reverse
    with_refined = with_flow and pre.prior_warps > 0
    flow_ready = not with_flow or (flow_path.is_file() and (reverse_path.is_file() or not reverse))
    flow_ready = flow_ready and (refined_path.is_file() or not with_refined)
    if not (rgb_path.is_file() and depth_path.is_file() and flow_ready):
        folder.mkdir(parents=True, exist_ok=True)
        n = len(samples.frame_stamps_s)
        rgb = np.empty((n, pre.image_height, pre.image_width, 3), np.uint8)
        depth = np.empty((n, pre.image_height, pre.image_width), np.uint16)
        flow_shape = (max(n - 1, 0), pre.image_height, pre.image_width, 2)
        flow = np.zeros(flow_shape, np.float16) if with_flow else None
        back = np.zeros(flow_shape, np.float16) if with_reverse else None
        refined = np.zeros(flow_shape, np.float16) if with_refined else None
        camera = sequence_camera(samples.folder, samples.name) if with_refined else None
        job = _CacheJob(samples.folder, tuple(samples.rgb_files), tuple(samples.depth_files), pre, with_reverse, camera)
        start, done, logged = time.monotonic(), 0, 0
        compute = functools.partial(_preprocess_run, job)
        for a, (rgb_run, depth_run, flow_run, reverse_run, refined_run) in computed_runs(compute, n, workers):
            rgb[a : a + len(rgb_run)], depth[a : a + len(rgb_run)] = rgb_run, depth_run
            if flow is not None and len(flow_run):
                first_pair = max(a, 1) - 1
                flow[first_pair : first_pair + len(flow_run)] = flow_run
                if back is not None:
                    back[first_pair : first_pair + len(flow_run)] = reverse_run
                if refined is not None:
                    refined[first_pair : first_pair + len(flow_run)] = refined_run
            done += len(rgb_run)
            if done - logged >= 200 or done == n:
                logged = done
                _logger.info(
                    f"  cache {samples.name}: {done}/{n} frames ({done / (time.monotonic() - start):.0f}/s"
                    + (f", {workers} processes" if workers > 1 else "")
                    + ")"
                    + (", with their optical flow" + (" both ways" if with_reverse else "") if with_flow else "")
                    + (f" and {pre.prior_warps} warp pass(es) for the prior" if with_refined else "")
                )
        outputs: list[tuple[Path, np.ndarray]] = [(depth_path, depth)]
        if flow is not None:
            outputs.append((flow_path, flow))
        if back is not None:
            outputs.append((reverse_path, back))
        if refined is not None:
            outputs.append((refined_path, refined))
        outputs.append((rgb_path, rgb))
        for path, array in outputs:  # rgb last: its presence marks completion
            with atomic_output_path(path) as tmp:
                np.save(tmp, array)
        atomic_write_text(
            folder / "meta.json",
            json.dumps(
                {"sequence": str(samples.folder), "frames": n, "flow_reverse": with_reverse, **pre.key_fields()},
                indent=2,
            ),
        )
    return FrameCache(
        np.load(rgb_path, mmap_mode="r"),
        np.load(depth_path, mmap_mode="r"),
        folder,
        np.load(flow_path, mmap_mode="r") if with_flow else None,
        np.load(reverse_path, mmap_mode="r") if with_flow and reverse_path.is_file() else None,
        np.load(refined_path, mmap_mode="r") if with_refined else None,
    )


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


def frame_cache_of(frames: SequenceFrames, cfg: ExperimentConfig, *, reverse: bool = False) -> FrameCache:
    """The cache of exactly ``frames``, with ``cfg``'s preprocessing, cache folder and ``data.cache_workers``
    (prediction's frames are every 10 Hz frame already); the reverse flow only with ``reverse`` (training's
    sequences: the time-reversal augmentation reads it; validation and prediction do not)."""
    pre = Preprocessing.from_config(cfg)
    return build_frame_cache(frames, pre, cfg.data.cache_dir, cfg.data.cache_workers, reverse=reverse)


def training_frame_cache(frames: SequenceFrames, cfg: ExperimentConfig, *, reverse: bool = True) -> FrameCache:
    """The cache of ``frames``, cut from the cache of every 10 Hz frame of its sequence where it is a run of them.

    Training keeps only the frames the ground truth and the IMU cover (:func:`~paper_repro.data.
    load_sequence_samples`); prediction keeps every 10 Hz frame (:func:`~paper_repro.data.load_prediction_samples`).
    Where the training frames are a run of consecutive prediction frames (no hole in the ground truth or the IMU
    that moves the 10 Hz picks), both read one cache, so each frame is decoded, and each flow computed, once per
    sequence. The flow of a pair depends only on its two frames, so the cut holds the same values a cache of
    ``frames`` alone would. Otherwise ``frames`` get a cache of their own. ``reverse``: as
    :func:`frame_cache_of` (validation sequences pass False).
    """
    try:
        every = load_sequence_frames(
            frames.folder, cfg, rate_hz=cfg.data.frame_rate_hz, name=frames.name, groundtruth_required=False
        )
    except PaperReproError:  # the frame lists are read again; a failure here is reported by the own cache below
        return frame_cache_of(frames, cfg, reverse=reverse)
    start = frames_offset(frames, every)
    if start is None:
        return frame_cache_of(frames, cfg, reverse=reverse)
    return frame_cache_of(every, cfg, reverse=reverse).span(start, start + len(frames.rgb_files))
