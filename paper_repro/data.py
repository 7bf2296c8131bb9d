"""Training and prediction samples from TUM-layout sequence folders, and their tf.data pipelines.

From a sequence folder (downloaded TUM data or the synthetic default, same layout):

1. associate ``rgb.txt`` with ``depth.txt`` (TUM's rules, ``data.max_diff_s``);
2. keep frames at ``data.frame_rate_hz`` (10 Hz, as the paper does) where the ground truth and the IMU
   cover them; a hole in the ground truth or the IMU breaks the chain of frames into segments;
3. for each pair of consecutive kept frames (i, i+1): the relative-pose target ``T_i^-1 T_{i+1}`` from the
   ground truth interpolated at the frame stamps (as a 6-vector, :func:`paper_repro.geometry.pose_to_vector`),
   and the IMU samples between the two frames (``imu.rate_hz / data.frame_rate_hz`` = 10 of them);
4. windows of ``train.window`` consecutive pairs inside one segment are the training samples.

Prediction (:func:`load_prediction_samples`) keeps every 10 Hz frame instead, ground truth or not (issue 14:
TUM scores an estimate of the whole sequence at the frames that have ground truth): the chain breaks only
where the image stream has a hole, a pair without ground truth has a NaN target (never trained on or scored),
and for the IMU networks short ground-truth gaps are bridged (:func:`paper_repro.imu.bridge_gaps`) and the
pairs still without IMU are marked (``pair_has_imu``) for another network to estimate.

Preprocessing follows DESIGN.md section 3: frames resized from 640x480 to the configured size (640x448 for
the paper), RGB kept as 0..255 (the model subtracts the training set's per-channel mean, which it stores),
depth in metres clipped to ``[0, data.depth_clip_m]``. Each frame is decoded and resized once, into an
on-disk cache keyed by the sequence's files and the preprocessing settings.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from paper_repro import geometry
from paper_repro.atomic import atomic_output_path, atomic_write_text
from paper_repro.errors import PaperReproError
from paper_repro.imu import imu_windows
from paper_repro.tum.associate import associate
from paper_repro.tum.files import (
    DEPTH_UNITS_PER_M,
    IMUData,
    load_depth,
    load_rgb,
    read_frame_list,
    read_groundtruth,
    read_imu,
)
from paper_repro.tum.layout import sequence_dir

# Bump when the cache's content or key changes: older caches are then rebuilt. 2: the key covers every frame file.
CACHE_VERSION = 2


@dataclasses.dataclass(frozen=True)
class Preprocessing:
    """How frames are turned into network inputs (part of the cache key)."""

    image_height: int
    image_width: int
    depth_clip_m: float

    @classmethod
    def from_config(cls, cfg) -> Preprocessing:
        return cls(cfg.data.image_height, cfg.data.image_width, cfg.data.depth_clip_m)


@dataclasses.dataclass(frozen=True)
class SequenceFrames:
    """The frames of a sequence kept at a given rate, in gap-free segments.

    frame_stamps_s: (F,) RGB stamps; rgb_files, depth_files: F paths relative to ``folder``;
    frame_poses: (F, 4, 4) ground truth interpolated at the stamps; frame_segment: (F,) segment ids.
    """

    name: str
    folder: Path
    frame_stamps_s: np.ndarray
    rgb_files: tuple[str, ...]
    depth_files: tuple[str, ...]
    frame_poses: np.ndarray
    frame_segment: np.ndarray

    @property
    def frame_has_groundtruth(self) -> np.ndarray:
        """(F,) bool: frames the ground truth covers (the others have NaN poses; prediction frames only)."""
        return np.isfinite(self.frame_poses).all(axis=(1, 2))


@dataclasses.dataclass(frozen=True)
class SequenceSamples(SequenceFrames):
    """The 10 Hz frames of one sequence (a :class:`SequenceFrames`) and its frame-pair samples.

    pair_first: (P,) index of the earlier frame of each pair; the later one is ``pair_first + 1``.
    pair_targets: (P, 6) float64 relative-pose targets ``[t (m), rotation (rad)]``.
    pair_imu: (P, S, 6) float32 IMU samples between the two frames ``[accel m/s^2, gyro rad/s]``.
    pair_segment: (P,) id of the gap-free chain each pair belongs to.
    """

    pair_first: np.ndarray
    pair_targets: np.ndarray
    pair_imu: np.ndarray
    pair_segment: np.ndarray

    @property
    def n_pairs(self) -> int:
        return len(self.pair_first)

    @property
    def pair_has_target(self) -> np.ndarray:
        """(P,) bool: pairs with a relative-pose target (both frames covered by the ground truth)."""
        return np.isfinite(self.pair_targets).all(axis=1)

    def window_starts(self, window: int, stride: int = 1) -> np.ndarray:
        """Indices of pairs that start a run of ``window`` consecutive pairs inside one segment, all with targets
        (and IMU samples), so a training window never straddles a gap nor holds a NaN."""
        if window < 1:
            raise ValueError(f"window must be >= 1. Received: {window}")
        p = self.n_pairs
        if p < window:
            return np.zeros(0, dtype=np.int64)
        starts = np.arange(p - window + 1)
        same_segment = self.pair_segment[starts] == self.pair_segment[starts + window - 1]
        contiguous = self.pair_first[starts + window - 1] - self.pair_first[starts] == window - 1
        bad = ~(self.pair_has_target & np.isfinite(self.pair_imu).all(axis=(1, 2)))
        bad_before = np.concatenate([[0], np.cumsum(bad)])
        clean = bad_before[starts + window] - bad_before[starts] == 0
        return starts[same_segment & contiguous & clean][::stride]

    def cover_windows(self, window: int, pairs: np.ndarray | None = None) -> list[tuple[int, int, int]]:
        """(start pair, length, new pairs) windows covering every pair (or every pair of the mask ``pairs``)
        exactly once, for prediction.

        Each segment (each run of consecutive masked pairs inside a segment) is cut into consecutive windows of
        ``window`` pairs; a segment's last window is moved back to end on the segment's last pair (it then
        overlaps the previous window, and only its last ``new`` pairs are used), so every window the model sees
        has the training length. A segment shorter than ``window`` is one shorter window.
        """
        keep = np.ones(self.n_pairs, dtype=bool) if pairs is None else np.asarray(pairs, dtype=bool)
        idx_all = np.flatnonzero(keep)
        if len(idx_all) == 0:
            return []
        breaks = (np.diff(idx_all) != 1) | (self.pair_segment[idx_all[1:]] != self.pair_segment[idx_all[:-1]])
        runs = np.concatenate([[0], np.cumsum(breaks)])
        out = []
        for run in np.unique(runs):
            idx = idx_all[runs == run]
            first, n = int(idx[0]), len(idx)
            if n <= window:
                out.append((first, n, n))
                continue
            done = 0
            while done < n:
                start = min(done, n - window)
                out.append((first + start, window, start + window - done))
                done = start + window
        return out


# --------------------------------------------------------------------------------------------------------
# Frames and samples


def select_frames(stamps_s: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Pick frames about ``1 / rate_hz`` apart from a faster stream.

    Walking forward from the first frame, each next frame is the one closest to one period after the
    previous pick. A step further than half a period from the period (a hole in the stream) starts a new
    segment. Returns (indices into ``stamps_s``, segment id per pick).
    """
    period = 1.0 / rate_hz
    if len(stamps_s) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    picks, segments = [0], [0]
    segment = 0
    i = 0
    while True:
        target = stamps_s[i] + period
        j = int(np.searchsorted(stamps_s, target))
        candidates = [k for k in (j - 1, j) if i < k < len(stamps_s)]
        if not candidates:
            break
        k = min(candidates, key=lambda c: abs(stamps_s[c] - target))
        if abs(stamps_s[k] - stamps_s[i] - period) > 0.5 * period:
            segment += 1
            k = max(candidates)  # resume after the hole
        picks.append(k)
        segments.append(segment)
        i = k
    return np.asarray(picks, dtype=np.int64), np.asarray(segments, dtype=np.int64)


def _covered(query_s: np.ndarray, stamps_s: np.ndarray, max_gap_s: float) -> np.ndarray:
    """Which query times lie between two samples of ``stamps_s`` that are at most ``max_gap_s`` apart."""
    j = np.searchsorted(stamps_s, query_s, side="right")
    inside = (j > 0) & (j < len(stamps_s))
    jj = np.clip(j, 1, len(stamps_s) - 1)
    exact = np.isin(query_s, stamps_s)
    return exact | (inside & (stamps_s[jj] - stamps_s[jj - 1] <= max_gap_s))


def load_sequence_frames(
    folder: str | os.PathLike,
    cfg,
    *,
    rate_hz: float,
    imu: IMUData | None = None,
    name: str | None = None,
    groundtruth_required: bool = True,
) -> SequenceFrames:
    """Associate RGB with depth and pick frames at ``rate_hz``.

    With ``groundtruth_required`` (training) only the frames the ground truth (and ``imu``, if given) cover are
    kept, and a hole in either breaks the chain. Without it (prediction) every frame with colour and depth is
    kept, the chain breaks only at holes in the image stream, ``groundtruth.txt`` may be absent, and frames the
    ground truth does not cover get NaN poses.
    """
    folder = Path(folder)
    rgb = read_frame_list(folder / "rgb.txt")
    depth = read_frame_list(folder / "depth.txt")
    gt_path = folder / "groundtruth.txt"
    gt = read_groundtruth(gt_path) if groundtruth_required or gt_path.is_file() else None
    pairs = associate(rgb.timestamps_s, depth.timestamps_s, max_difference_s=cfg.data.max_diff_s)
    if len(pairs) == 0:
        raise PaperReproError(f"{folder}: no RGB frame has a depth frame within {cfg.data.max_diff_s} s")
    stamps = rgb.timestamps_s[pairs[:, 0]]
    if groundtruth_required:
        usable = _covered(stamps, gt.timestamps_s, cfg.imu.max_gap_s)
        if imu is not None:
            usable &= _covered(stamps, imu.timestamps_s, 1.5 / cfg.imu.rate_hz)
        pairs, stamps = pairs[usable], stamps[usable]
    picks, segments = select_frames(stamps, rate_hz)
    if len(picks) < 2:
        needs = f" (frames need ground truth{' and IMU' if imu is not None else ''} around their stamps)"
        raise PaperReproError(
            f"{folder}: only {len(picks)} usable frame(s) at {rate_hz:g} Hz{needs if groundtruth_required else ''}; "
            "expected at least 2"
        )
    frame_stamps = stamps[picks]
    poses = np.full((len(frame_stamps), 4, 4), np.nan)
    if gt is not None:
        covered = _covered(frame_stamps, gt.timestamps_s, cfg.imu.max_gap_s)
        if covered.any():
            poses[covered] = geometry.interpolate_poses(frame_stamps[covered], gt.timestamps_s, gt.poses)
    return SequenceFrames(
        name=name or folder.name,
        folder=folder,
        frame_stamps_s=frame_stamps,
        rgb_files=tuple(rgb.files[i] for i in pairs[picks, 0]),
        depth_files=tuple(depth.files[j] for j in pairs[picks, 1]),
        frame_poses=poses,
        frame_segment=segments,
    )


def _pair_targets(frames: SequenceFrames, first: np.ndarray, rotation: str) -> np.ndarray:
    """(P, 6) targets of the pairs ``(first, first + 1)``; NaN where either frame lacks ground truth."""
    targets = np.full((len(first), 6), np.nan)
    ok = frames.frame_has_groundtruth[first] & frames.frame_has_groundtruth[first + 1]
    if ok.any():
        poses = frames.frame_poses
        rel = geometry.invert(poses[first[ok]]) @ poses[first[ok] + 1]
        targets[ok] = geometry.pose_to_vector(rel, rotation)
    return targets


def read_sequence_imu(folder: Path) -> IMUData:
    """``folder/imu.txt``, or a one-line error saying how to make it."""
    imu_path = folder / "imu.txt"
    if not imu_path.is_file():
        raise PaperReproError(
            f"{imu_path}: no IMU file; synthesise it from the ground truth first "
            f"(`paper-repro imu {folder}` or `make imu`)"
        )
    return read_imu(imu_path)


def load_sequence_samples(folder: str | os.PathLike, cfg, *, name: str | None = None) -> SequenceSamples:
    """Build the 10 Hz frames and pair samples of one sequence folder. See the module docstring."""
    folder = Path(folder)
    imu_path = folder / "imu.txt"
    imu = read_sequence_imu(folder)
    frames = load_sequence_frames(folder, cfg, rate_hz=cfg.data.frame_rate_hz, imu=imu, name=name)
    segments, stamps = frames.frame_segment, frames.frame_stamps_s
    samples_per_pair = round(cfg.imu.rate_hz / cfg.data.frame_rate_hz)
    first = np.flatnonzero(segments[1:] == segments[:-1])
    pair_imu = (
        imu_windows(imu, stamps[first], stamps[first + 1], samples_per_pair, source=str(imu_path))
        if len(first)
        else np.zeros((0, samples_per_pair, 6))
    ).astype(np.float32)
    return SequenceSamples(
        **{f.name: getattr(frames, f.name) for f in dataclasses.fields(SequenceFrames)},
        pair_first=first.astype(np.int64),
        pair_targets=_pair_targets(frames, first, cfg.train.rotation),
        pair_imu=pair_imu,
        pair_segment=segments[first],
    )


@dataclasses.dataclass(frozen=True)
class PredictionSamples(SequenceSamples):
    """Every 10 Hz frame of a sequence (:func:`load_prediction_samples`), with what the ground truth and IMU cover.

    pair_has_imu: (P,) bool, pairs with a complete IMU window (``pair_imu`` is NaN elsewhere, and everywhere when
    the IMU was not asked for); pair_imu_bridged: (P,) bool, pairs whose window holds filled samples;
    imu_bridged_gaps_s / imu_long_gaps_s / imu_edges_s: the ground-truth gaps bridged / left without IMU, and the
    ends of fitted stretches filled (:class:`paper_repro.imu.BridgedIMU`).
    """

    pair_has_imu: np.ndarray
    pair_imu_bridged: np.ndarray
    imu_bridged_gaps_s: tuple[tuple[float, float], ...]
    imu_long_gaps_s: tuple[tuple[float, float], ...]
    imu_edges_s: tuple[tuple[float, float], ...]


def load_prediction_samples(
    folder: str | os.PathLike, cfg, *, name: str | None = None, with_imu: bool = False
) -> PredictionSamples:
    """The samples a network predicts on: every 10 Hz frame with colour and depth, ground truth or not.

    Targets are NaN for pairs without ground truth. With ``with_imu`` the IMU is read from ``imu.txt`` and filled
    where the motion is known (gaps up to ``imu.bridge_max_gap_s``, the trimmed ends; :func:`paper_repro.imu.
    bridge_gaps`); pairs that still have no complete IMU window are marked in ``pair_has_imu`` and hold NaN, never
    zeros.
    """
    from paper_repro.imu import BridgedIMU, bridge_gaps, bridge_rng, imu_window_indices, sequence_name

    folder = Path(folder)
    frames = load_sequence_frames(folder, cfg, rate_hz=cfg.data.frame_rate_hz, name=name, groundtruth_required=False)
    segments, stamps = frames.frame_segment, frames.frame_stamps_s
    samples_per_pair = round(cfg.imu.rate_hz / cfg.data.frame_rate_hz)
    first = np.flatnonzero(segments[1:] == segments[:-1])
    pair_imu = np.full((len(first), samples_per_pair, 6), np.nan, np.float32)
    has_imu = np.zeros(len(first), dtype=bool)
    bridged_pairs = np.zeros(len(first), dtype=bool)
    bridged = BridgedIMU(IMUData(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))), np.zeros(0, bool), (), (), ())
    if with_imu:
        imu = read_sequence_imu(folder)
        gt_path = folder / "groundtruth.txt"
        if gt_path.is_file():
            bridged = bridge_gaps(
                read_groundtruth(gt_path), imu, cfg.imu, bridge_rng(cfg.imu.seed, sequence_name(folder))
            )
        else:
            bridged = BridgedIMU(imu, np.zeros(len(imu), bool), (), (), ())
        index, has_imu = imu_window_indices(bridged.imu, stamps[first], stamps[first + 1], samples_per_pair)
        samples = np.hstack([bridged.imu.accel_mps2, bridged.imu.gyro_radps]).astype(np.float32)
        pair_imu[has_imu] = samples[index[has_imu]]
        bridged_pairs = has_imu & bridged.filled[index].any(axis=1) if len(bridged.imu) else bridged_pairs
    return PredictionSamples(
        **{f.name: getattr(frames, f.name) for f in dataclasses.fields(SequenceFrames)},
        pair_first=first.astype(np.int64),
        pair_targets=_pair_targets(frames, first, cfg.train.rotation),
        pair_imu=pair_imu,
        pair_segment=segments[first],
        pair_has_imu=has_imu,
        pair_imu_bridged=bridged_pairs,
        imu_bridged_gaps_s=bridged.bridged_gaps_s,
        imu_long_gaps_s=bridged.long_gaps_s,
        imu_edges_s=bridged.edges_s,
    )


def load_split_samples(cfg, names: Sequence[str]) -> list[SequenceSamples]:
    """Samples of each named sequence under ``cfg.data.root``."""
    return [load_sequence_samples(sequence_dir(cfg.data.root, n), cfg, name=n) for n in names]


# --------------------------------------------------------------------------------------------------------
# Preprocessed frame cache


def preprocess_rgb(rgb: np.ndarray, pre: Preprocessing) -> np.ndarray:
    """(480, 640, 3) uint8 -> (H, W, 3) uint8 (area interpolation, the right filter for shrinking)."""
    import cv2

    if rgb.shape[:2] == (pre.image_height, pre.image_width):
        return rgb
    return cv2.resize(rgb, (pre.image_width, pre.image_height), interpolation=cv2.INTER_AREA)


def preprocess_depth_units(depth_m: np.ndarray, pre: Preprocessing) -> np.ndarray:
    """(480, 640) metres -> (H, W) uint16 TUM units, clipped to ``depth_clip_m``.

    Nearest-neighbour resizing: averaging would blend valid depth with holes (0) across edges.
    """
    import cv2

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
    from paper_repro.errors import TUMFormatError

    h = hashlib.sha256()
    h.update(json.dumps([CACHE_VERSION, dataclasses.asdict(pre), str(samples.folder.resolve())]).encode())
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


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def build_frame_cache(samples: SequenceSamples, pre: Preprocessing, cache_dir: str | os.PathLike) -> FrameCache:
    """Decode and resize every kept frame once; reuse the cache when its key matches.

    Every frame must be TUM's 640x480 (:func:`check_frame_size`): another size would be stretched silently."""
    check_frame_size(samples)
    folder = Path(cache_dir) / f"{samples.name}-{_cache_key(samples, pre)}"
    rgb_path, depth_path = folder / "rgb.npy", folder / "depth.npy"
    if not (rgb_path.is_file() and depth_path.is_file()):
        folder.mkdir(parents=True, exist_ok=True)
        n = len(samples.frame_stamps_s)
        rgb = np.empty((n, pre.image_height, pre.image_width, 3), np.uint8)
        depth = np.empty((n, pre.image_height, pre.image_width), np.uint16)
        start = time.monotonic()
        for k, (rf, df) in enumerate(zip(samples.rgb_files, samples.depth_files, strict=True)):
            rgb[k] = preprocess_rgb(load_rgb(samples.folder / rf), pre)
            depth[k] = preprocess_depth_units(load_depth(samples.folder / df), pre)
            if (k + 1) % 200 == 0 or k + 1 == n:
                _log(f"  cache {samples.name}: {k + 1}/{n} frames ({(k + 1) / (time.monotonic() - start):.0f}/s)")
        for path, array in ((depth_path, depth), (rgb_path, rgb)):  # rgb last: its presence marks completion
            with atomic_output_path(path) as tmp:
                np.save(tmp, array)
        atomic_write_text(
            folder / "meta.json",
            json.dumps({"sequence": str(samples.folder), "frames": n, **dataclasses.asdict(pre)}, indent=2),
        )
    return FrameCache(np.load(rgb_path, mmap_mode="r"), np.load(depth_path, mmap_mode="r"), folder)


# --------------------------------------------------------------------------------------------------------
# Window tensors


@dataclasses.dataclass(frozen=True)
class WindowSource:
    """Everything needed to cut windows from a list of sequences (samples plus their frame caches)."""

    samples: list[SequenceSamples]
    caches: list[FrameCache]
    window: int
    inputs: tuple[str, ...]

    def window_arrays(self, seq: int, start: int, length: int | None = None) -> dict[str, np.ndarray]:
        """Inputs and target of ``length`` (default ``window``) pairs from pair ``start`` of sequence ``seq``.

        rgb: (T, H, W, 6) uint8, frames i and i+1 stacked on channels; depth: (T, H, W, 2) float32 metres;
        imu: (T, S, 6) float32; pose: (T, 6) float32 target.
        """
        t = self.window if length is None else length
        s, cache = self.samples[seq], self.caches[seq]
        first = s.pair_first[start : start + t]
        out: dict[str, np.ndarray] = {"pose": s.pair_targets[start : start + t].astype(np.float32)}
        if "rgb" in self.inputs:
            frames = np.asarray(cache.rgb[first[0] : first[-1] + 2])
            local = first - first[0]
            out["rgb"] = np.concatenate([frames[local], frames[local + 1]], axis=-1)
        if "depth" in self.inputs:
            frames = np.asarray(cache.depth_units[first[0] : first[-1] + 2]).astype(np.float32)
            frames *= np.float32(1.0 / DEPTH_UNITS_PER_M)
            local = first - first[0]
            out["depth"] = np.stack([frames[local], frames[local + 1]], axis=-1)
        if "imu" in self.inputs:
            out["imu"] = s.pair_imu[start : start + t]
        return out


# --------------------------------------------------------------------------------------------------------
# Augmentation

# Mirroring the image left-right is conjugation by M = diag(-1, 1, 1) in the camera frame (x right, y down,
# z forward): translation and specific force change the sign of x; rotation vectors, angular rates and Euler
# angles (each elementary rotation conjugates to itself) change the sign of y and z.
_FLIP_POSE_SIGNS = np.array([-1, 1, 1, 1, -1, -1], np.float32)
_FLIP_IMU_SIGNS = np.array([-1, 1, 1, 1, -1, -1], np.float32)


def augment_window(
    arrays: dict[str, np.ndarray], rng: np.random.Generator, aug, rotation: str
) -> dict[str, np.ndarray]:
    """One training window (:meth:`WindowSource.window_arrays`) augmented; ``aug`` is a ``train.augment`` config.

    - reverse (``aug.reverse_prob``): the window played backwards: pairs in reverse order, the two frames of
      each pair swapped, each motion inverted (``T^-1``), IMU samples in reverse order with the gyroscope negated
      (the specific force of a time-reversed motion is the same, its angular rate the opposite);
    - flip (``aug.flip_prob``): mirrored left-right, with the target and IMU mirrored to match (exact for a
      principal point at the image centre; TUM's are within 7 px of it at 640x480);
    - photometric (RGB only): per-window gain, per-channel gain and contrast, per-pixel noise; uint8 out.
    Depth keeps its values (a metric measurement). Returns new arrays; the input is not modified.
    """
    out = dict(arrays)
    if aug.reverse_prob > 0 and rng.random() < aug.reverse_prob:
        motion = geometry.invert(geometry.vector_to_pose(out["pose"][::-1].astype(np.float64), rotation))
        out["pose"] = geometry.pose_to_vector(motion, rotation).astype(np.float32)
        if "rgb" in out:
            rgb = out["rgb"][::-1]
            out["rgb"] = np.concatenate([rgb[..., 3:], rgb[..., :3]], axis=-1)
        if "depth" in out:
            out["depth"] = out["depth"][::-1, ..., ::-1]
        if "imu" in out:
            imu = out["imu"][::-1, ::-1].copy()
            imu[..., 3:] *= -1.0
            out["imu"] = imu
    if aug.flip_prob > 0 and rng.random() < aug.flip_prob:
        out["pose"] = out["pose"] * _FLIP_POSE_SIGNS
        for key in ("rgb", "depth"):
            if key in out:
                out[key] = out[key][:, :, ::-1]
        if "imu" in out:
            out["imu"] = out["imu"] * _FLIP_IMU_SIGNS
    if "rgb" in out and (aug.brightness or aug.contrast or aug.color or aug.noise_sigma):
        rgb = out["rgb"].astype(np.float32)
        mean = rgb.mean()
        contrast = 1.0 + rng.uniform(-aug.contrast, aug.contrast)
        gain = (1.0 + rng.uniform(-aug.brightness, aug.brightness)) * (1.0 + rng.uniform(-aug.color, aug.color, 3))
        rgb = (rgb - mean) * np.float32(contrast) + np.float32(mean)
        rgb *= np.tile(gain, 2).astype(np.float32)
        if aug.noise_sigma:
            rgb += rng.normal(0.0, aug.noise_sigma, rgb.shape).astype(np.float32)
        out["rgb"] = np.clip(np.rint(rgb), 0, 255).astype(np.uint8)
    for key in ("rgb", "depth", "imu", "pose"):
        if key in out:
            out[key] = np.ascontiguousarray(out[key])
    return out


def training_windows(samples: Sequence[SequenceSamples], window: int, stride: int) -> np.ndarray:
    """(N, 2) [sequence index, start pair] of every training window."""
    rows = [
        np.stack([np.full(len(w), k), w], axis=1)
        for k, s in enumerate(samples)
        if len(w := s.window_starts(window, stride))
    ]
    if not rows:
        longest = max((int(np.bincount(s.pair_segment).max()) for s in samples if s.n_pairs), default=0)
        raise PaperReproError(
            f"no training window of {window} consecutive frame pairs: the longest gap-free run has {longest} "
            f"pairs; shorten train.window or use longer sequences"
        )
    return np.concatenate(rows).astype(np.int64)


def epoch_orders(n_windows: int, batch_size: int, seed: int, epochs: range, shuffle: bool) -> np.ndarray:
    """Window indices for the given epochs, one seeded permutation per epoch, whole batches only.

    The order of epoch ``e`` depends only on (seed, e), so a run resumed at epoch k sees exactly the
    batches an uninterrupted run sees from epoch k on.
    """
    steps = n_windows // batch_size
    if steps == 0:
        raise PaperReproError(
            f"train.batch_size {batch_size} exceeds the {n_windows} training windows; lower the batch size"
        )
    parts = []
    for e in epochs:
        order = np.random.default_rng([seed, e]).permutation(n_windows) if shuffle else np.arange(n_windows)
        parts.append(order[: steps * batch_size])
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def make_dataset(
    source: WindowSource,
    windows: np.ndarray,
    order: np.ndarray,
    batch_size: int,
    prefetch: int,
    *,
    augment: Callable[[dict[str, np.ndarray], int], dict[str, np.ndarray]] | None = None,
    keys: np.ndarray | None = None,
):
    """A tf.data pipeline of (inputs dict, pose target) batches in the given order.

    The order is fixed up front (see :func:`epoch_orders`), so the pipeline itself draws nothing random;
    frames are gathered from the memory-mapped cache by a parallel, order-preserving map. ``augment(arrays,
    key)`` transforms each window, with ``keys[k]`` (default ``k``) the key of the k-th window of ``order``:
    the caller derives its random draws from that key, so they do not depend on threads or on resuming.
    """
    import tensorflow as tf

    t = source.window
    probe = source.window_arrays(int(windows[0, 0]), int(windows[0, 1]))
    names = [k for k in ("rgb", "depth", "imu") if k in source.inputs] + ["pose"]
    dtypes = [tf.as_dtype(probe[k].dtype) for k in names]
    shapes = [probe[k].shape for k in names]
    keys = np.arange(len(order), dtype=np.int64) if keys is None else np.asarray(keys, np.int64)
    if len(keys) != len(order):
        raise ValueError(f"keys must have one entry per window of order. Received: {len(keys)} for {len(order)}")

    def fetch(i, key):
        seq, start = windows[int(i)]
        arrays = source.window_arrays(int(seq), int(start), t)
        if augment is not None:
            arrays = augment(arrays, int(key))
        return [arrays[k] for k in names]

    def load(i, key):
        values = tf.numpy_function(fetch, [i, key], dtypes, stateful=False)
        for v, shape in zip(values, shapes, strict=True):
            v.set_shape(shape)
        features = {k: v for k, v in zip(names[:-1], values[:-1], strict=True)}
        if "rgb" in features:
            features["rgb"] = tf.cast(features["rgb"], tf.float32)
        return features, values[-1]

    ds = tf.data.Dataset.from_tensor_slices((order.astype(np.int64), keys))
    ds = ds.map(load, num_parallel_calls=tf.data.AUTOTUNE, deterministic=True)
    ds = ds.batch(batch_size, drop_remainder=True).prefetch(prefetch)
    options = tf.data.Options()
    options.experimental_distribute.auto_shard_policy = tf.data.experimental.AutoShardPolicy.DATA
    options.deterministic = True
    return ds.with_options(options)


def input_statistics(samples: Sequence[SequenceSamples], caches: Sequence[FrameCache]) -> dict[str, np.ndarray]:
    """Training-set statistics the model holds: per-channel RGB mean (0..255), IMU mean / std per channel,
    and the mean / std of each pose-target component (the head predicts standardised motion)."""
    total = np.zeros(3)
    count = 0
    for cache in caches:
        for chunk in range(0, len(cache.rgb), 64):
            block = np.asarray(cache.rgb[chunk : chunk + 64], dtype=np.float64)
            total += block.sum(axis=(0, 1, 2))
            count += block.shape[0] * block.shape[1] * block.shape[2]
    # Only pairs that can be trained on: a pair without a target (NaN) or without IMU never enters the statistics.
    usable = [s.pair_has_target & np.isfinite(s.pair_imu).all(axis=(1, 2)) for s in samples]
    imu = np.concatenate([s.pair_imu[u].reshape(-1, 6) for s, u in zip(samples, usable, strict=True)])
    targets = np.concatenate([s.pair_targets[u] for s, u in zip(samples, usable, strict=True)])
    return {
        "rgb_mean": (total / max(count, 1)).astype(np.float32),
        "imu_mean": imu.mean(axis=0).astype(np.float32),
        "imu_std": np.maximum(imu.std(axis=0), 1e-6).astype(np.float32),
        "pose_mean": targets.mean(axis=0).astype(np.float32),
        "pose_std": np.maximum(targets.std(axis=0), 1e-6).astype(np.float32),
    }
