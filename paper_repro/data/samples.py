"""Training and prediction samples from TUM-layout sequence folders: frames, pair targets and IMU windows.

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

Preprocessing follows REPRODUCE.md section 2 (*Design choices*): frames resized from 640x480 to the configured
size (640x448 for the paper), RGB kept as 0..255 (the model subtracts the training set's per-channel mean, which
it stores), depth in metres clipped to ``[0, data.depth_clip_m]``. Each frame is decoded and resized once, into
an on-disk cache keyed by the sequence's files and the preprocessing settings (:mod:`paper_repro.data.frame_cache`).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from paper_repro import geometry
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.imu import BridgedIMU, bridge_gaps, bridge_rng, imu_window_indices, imu_windows, sequence_name
from paper_repro.tum.associate import associate
from paper_repro.tum.files import IMUData, read_frame_list, read_groundtruth, read_imu
from paper_repro.tum.layout import sequence_dir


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
    previous pick (of two equally close, the earlier, as TUM's association breaks ties). A step further than
    half a period from the period (a hole in the stream) starts a new segment. Returns (indices into
    ``stamps_s``, segment id per pick).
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
    cfg: ExperimentConfig,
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
        if gt is None:  # read above whenever it is required
            raise PaperReproError(f"{gt_path}: ground truth required but not read")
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


def pair_targets(frames: SequenceFrames, first: np.ndarray, rotation: str, step: int = 1) -> np.ndarray:
    """(P, 6) targets of the pairs ``(first, first + step)``, the motion ``T_i^-1 T_{i+step}`` between the two
    frames' ground-truth poses; NaN where either frame lacks ground truth."""
    targets = np.full((len(first), 6), np.nan)
    ok = frames.frame_has_groundtruth[first] & frames.frame_has_groundtruth[first + step]
    if ok.any():
        poses = frames.frame_poses
        rel = geometry.invert(poses[first[ok]]) @ poses[first[ok] + step]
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


def load_sequence_samples(
    folder: str | os.PathLike, cfg: ExperimentConfig, *, name: str | None = None
) -> SequenceSamples:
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
        pair_targets=pair_targets(frames, first, cfg.train.rotation),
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
    folder: str | os.PathLike, cfg: ExperimentConfig, *, name: str | None = None, with_imu: bool = False
) -> PredictionSamples:
    """The samples a network predicts on: every 10 Hz frame with colour and depth, ground truth or not.

    Targets are NaN for pairs without ground truth. With ``with_imu`` the IMU is read from ``imu.txt`` and filled
    where the motion is known (gaps up to ``imu.bridge_max_gap_s``, the trimmed ends; :func:`paper_repro.imu.
    bridge_gaps`); pairs that still have no complete IMU window are marked in ``pair_has_imu`` and hold NaN, never
    zeros.
    """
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
        pair_targets=pair_targets(frames, first, cfg.train.rotation),
        pair_imu=pair_imu,
        pair_segment=segments[first],
        pair_has_imu=has_imu,
        pair_imu_bridged=bridged_pairs,
        imu_bridged_gaps_s=bridged.bridged_gaps_s,
        imu_long_gaps_s=bridged.long_gaps_s,
        imu_edges_s=bridged.edges_s,
    )


def load_split_samples(cfg: ExperimentConfig, names: Sequence[str]) -> list[SequenceSamples]:
    """Samples of each named sequence under ``cfg.data.root``."""
    return [load_sequence_samples(sequence_dir(cfg.data.root, n), cfg, name=n) for n in names]
