"""The on-disk cache of preprocessed frames: each frame decoded and resized once, memory-mapped after.

The cache of a sequence is keyed by its frame lists, every kept frame file's name, size and modification time,
and the preprocessing settings (:class:`Preprocessing`), so any change to them rebuilds it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
from pathlib import Path

import cv2
import numpy as np

from paper_repro.atomic import atomic_output_path, atomic_write_text
from paper_repro.config import ExperimentConfig
from paper_repro.data.flow import FlowComputer
from paper_repro.data.samples import SequenceFrames, SequenceSamples
from paper_repro.errors import PaperReproError, TUMFormatError
from paper_repro.tum.files import DEPTH_UNITS_PER_M
from paper_repro.tum.images import load_depth, load_rgb

_logger = logging.getLogger(__name__)

# Bump when the cache's content or key changes: older caches are then rebuilt. 2: the key covers every frame file.
CACHE_VERSION = 2


@dataclasses.dataclass(frozen=True)
class Preprocessing:
    """How frames are turned into network inputs (part of the cache key)."""

    image_height: int
    image_width: int
    depth_clip_m: float
    rgb_input: str = "frames"  # "flow": the cache also holds the flow of consecutive frames (data.flow)
    flow_preset: str = "medium"

    @classmethod
    def from_config(cls, cfg: ExperimentConfig) -> Preprocessing:
        d = cfg.data
        return cls(d.image_height, d.image_width, d.depth_clip_m, d.rgb_input, d.flow_preset)

    def key_fields(self) -> dict:
        """The settings the cache key covers: the flow's only where the cache holds flow, so caches of frames keep
        the keys they had before flow existed."""
        fields = dataclasses.asdict(self)
        if self.rgb_input != "flow":
            del fields["rgb_input"], fields["flow_preset"]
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


def _cache_key(samples: SequenceSamples, pre: Preprocessing) -> str:
    """A digest of the preprocessing and of every input: the frame lists and each kept frame file's name, size
    and modification time, so that a frame replaced in place (same name) gives a new key."""
    h = hashlib.sha256()
    h.update(json.dumps([CACHE_VERSION, pre.key_fields(), str(samples.folder.resolve())]).encode())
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
    ``data.rgb_input = "flow"``.
    """

    rgb: np.ndarray
    depth_units: np.ndarray
    folder: Path
    flow: np.ndarray | None = None
    flow_reverse: np.ndarray | None = None


def build_frame_cache(samples: SequenceSamples, pre: Preprocessing, cache_dir: str | os.PathLike) -> FrameCache:
    """Decode and resize every kept frame once; reuse the cache when its key matches.

    Every frame must be TUM's 640x480 (:func:`check_frame_size`): another size would be stretched silently."""
    check_frame_size(samples)
    folder = Path(cache_dir) / f"{samples.name}-{_cache_key(samples, pre)}"
    rgb_path, depth_path = folder / "rgb.npy", folder / "depth.npy"
    flow_path, reverse_path = folder / "flow.npy", folder / "flow_reverse.npy"
    with_flow = pre.rgb_input == "flow"
    flow_ready = not with_flow or (flow_path.is_file() and reverse_path.is_file())
    if not (rgb_path.is_file() and depth_path.is_file() and flow_ready):
        folder.mkdir(parents=True, exist_ok=True)
        n = len(samples.frame_stamps_s)
        rgb = np.empty((n, pre.image_height, pre.image_width, 3), np.uint8)
        depth = np.empty((n, pre.image_height, pre.image_width), np.uint16)
        flow_shape = (max(n - 1, 0), pre.image_height, pre.image_width, 2)
        flow = np.zeros(flow_shape, np.float16) if with_flow else None
        reverse = np.zeros(flow_shape, np.float16) if with_flow else None
        computer = FlowComputer(pre.flow_preset, pre.image_height, pre.image_width) if with_flow else None
        previous_gray = None
        start = time.monotonic()
        for k, (rf, df) in enumerate(zip(samples.rgb_files, samples.depth_files, strict=True)):
            full = load_rgb(samples.folder / rf)
            rgb[k] = preprocess_rgb(full, pre)
            depth[k] = preprocess_depth_units(load_depth(samples.folder / df), pre)
            if computer is not None and flow is not None and reverse is not None:
                gray = computer.gray(full)
                if previous_gray is not None:
                    flow[k - 1] = computer.from_gray(previous_gray, gray)
                    reverse[k - 1] = computer.from_gray(gray, previous_gray)
                previous_gray = gray
            if (k + 1) % 200 == 0 or k + 1 == n:
                _logger.info(
                    f"  cache {samples.name}: {k + 1}/{n} frames ({(k + 1) / (time.monotonic() - start):.0f}/s)"
                    + (", with their optical flow" if with_flow else "")
                )
        outputs: list[tuple[Path, np.ndarray]] = [(depth_path, depth)]
        if flow is not None and reverse is not None:
            outputs += [(flow_path, flow), (reverse_path, reverse)]
        outputs.append((rgb_path, rgb))
        for path, array in outputs:  # rgb last: its presence marks completion
            with atomic_output_path(path) as tmp:
                np.save(tmp, array)
        atomic_write_text(
            folder / "meta.json",
            json.dumps({"sequence": str(samples.folder), "frames": n, **pre.key_fields()}, indent=2),
        )
    return FrameCache(
        np.load(rgb_path, mmap_mode="r"),
        np.load(depth_path, mmap_mode="r"),
        folder,
        np.load(flow_path, mmap_mode="r") if with_flow else None,
        np.load(reverse_path, mmap_mode="r") if with_flow else None,
    )
