"""Window arrays cut from samples and frame caches, and the training-set statistics the model holds (numpy).

The tf.data pipeline over them is :mod:`paper_repro.data.pipeline`, kept apart so that loading samples and
caches (the baselines, prediction's set-up, tests) does not start TensorFlow.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from paper_repro import geometry
from paper_repro.atomic import atomic_output_path
from paper_repro.data.frame_cache import FrameCache
from paper_repro.data.gyro_gate import sequence_gate
from paper_repro.data.prior import check_solver_settings, motions_from_flow
from paper_repro.data.samples import PredictionSamples, SequenceSamples, pair_targets
from paper_repro.tum.files import DEPTH_UNITS_PER_M
from paper_repro.tum.layout import sequence_camera

# --------------------------------------------------------------------------------------------------------
# Window tensors

REVERSE_FLOW = "rgb_reverse"  # window_arrays' key of the flow from each pair's second frame back to its first
PRIOR = "prior"  # window_arrays' key of each pair's least-squares motion from its flow and depth (a motion prior)
REVERSE_PRIOR = "prior_reverse"  # the same for the pair played backwards (the time-reversal augmentation)

_logger = logging.getLogger(__name__)


# Bump when the solver's arithmetic changes under the same settings. 2: one file per direction, of the whole sequence.
PRIOR_CACHE_VERSION = 2


def _prior_cache_path(cache_dir, name: str, direction: str, arrays, camera: np.ndarray, solver: Mapping) -> Path:
    """Where one direction of a sequence's priors is kept: named by a digest of everything it is solved from."""
    key = [PRIOR_CACHE_VERSION, direction, dict(solver), camera.tolist()]
    h = hashlib.sha256(json.dumps(key, sort_keys=True).encode())
    for array in arrays:
        h.update(np.ascontiguousarray(array).data)  # the buffer itself, no bytes copy
    return Path(cache_dir) / "priors" / f"{name}-{direction}-{h.hexdigest()[:20]}.npy"


def _solved_priors(flow, depth_m, vector, solver, path: Path | None) -> np.ndarray:
    """``motions_from_flow`` of each pair as float32, read from ``path`` where it was kept, else kept there."""
    if path is not None and path.is_file():
        return np.load(path)
    motions = motions_from_flow(np.asarray(flow), depth_m, vector, **solver).astype(np.float32)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output_path(path) as tmp, open(tmp, "wb") as f:
            np.save(f, motions)
    return motions


def sequence_priors(
    samples: SequenceSamples, cache: FrameCache, solver: Mapping, cache_dir=None
) -> tuple[np.ndarray, np.ndarray | None]:
    """(forward, reverse): ``(F - 1, 6)`` float32, the least-squares motion of each consecutive pair of the cache's
    frames (:func:`paper_repro.data.prior.motions_from_flow`) from frame k's flow to k + 1 and k's depth, and of
    the pair played backwards from the reverse flow and frame k + 1's depth (None where the cache holds no reverse
    flow); the sequence's camera scaled to the cached size. With ``cache_dir``, each kept there (``priors/``)
    under a digest of its flow, the depth, camera and solver settings, and read back by every later run that
    solves the same. A cache cut from a whole sequence's (:meth:`FrameCache.span`: training's frames are a run of
    prediction's) has the whole sequence's priors solved and kept, then cut: each pair's motion depends on that
    pair alone, so training, validation and prediction share one solve."""
    if cache.whole is not None:
        forward, reverse = sequence_priors(samples, cache.whole, solver, cache_dir)  # a span shares whole's flows
        pairs = slice(cache.offset, cache.offset + len(cache.depth_units) - 1)
        return forward[pairs], None if reverse is None else reverse[pairs]
    if cache.flow is None:
        raise ValueError(f"{samples.name}: a motion prior is solved from the flow; the frame cache holds none")
    height, width = cache.depth_units.shape[1:3]
    camera = sequence_camera(Path(samples.folder), samples.name).resized(int(height), int(width))
    vector = np.array([camera.fx, camera.fy, camera.cx, camera.cy])
    depth = np.asarray(cache.depth_units, dtype=np.float32) * np.float32(1.0 / DEPTH_UNITS_PER_M)
    n = len(cache.flow)
    refined = cache.flow_prior is not None  # model.prior_warps: the refined flow, the reversed pair inverted
    directions = [("refined", cache.flow_prior, depth[:n]) if refined else ("forward", cache.flow, depth[:n])]
    if cache.flow_reverse is not None and not refined:
        directions.append(("reverse", cache.flow_reverse, depth[1 : n + 1]))
    solved = []
    for direction, flow, depth_m in directions:
        path = None
        if cache_dir is not None:
            path = _prior_cache_path(cache_dir, samples.name, direction, (flow, depth_m), vector, solver)
        solved.append(_solved_priors(flow, depth_m, vector, solver, path))
    if refined and cache.flow_reverse is not None:
        inverse = geometry.invert(geometry.vector_to_pose(solved[0].astype(np.float64), "rotvec"))
        solved.append(geometry.pose_to_vector(inverse, "rotvec").astype(np.float32))
    return solved[0], solved[1] if len(solved) > 1 else None


@dataclasses.dataclass(frozen=True)
class WindowSource:
    """Everything needed to cut windows from a list of sequences (samples plus their frame caches)."""

    samples: list[SequenceSamples]
    caches: Sequence[FrameCache | None]  # None for a sequence whose inputs read no frames (IMU only)
    window: int
    inputs: tuple[str, ...]
    rotation: str = "rotvec"  # the targets' rotation parameterisation (train.rotation), for frame steps' targets
    # With "prior" in the inputs (model.motion_prior): the solver's settings; the priors are solved once, here, and
    # kept under prior_cache_dir (data.cache_dir) for the next run that solves the same, if it is given.
    prior_solver: Mapping | None = None
    prior_cache_dir: str | os.PathLike | None = None
    # With "imu" in the inputs too (the fused network): model.prior_gyro_gate_deg, the gyro gate on each pair's
    # prior (paper_repro.data.gyro_gate); 0 leaves the priors as solved.
    prior_gyro_gate_deg: float = 0.0
    _priors: list = dataclasses.field(default_factory=list, init=False, repr=False, compare=False)

    def __post_init__(self):
        if PRIOR not in self.inputs:
            return
        try:
            solver = check_solver_settings(self.prior_solver)
        except ValueError as error:
            raise ValueError(f"the inputs {self.inputs} hold a motion prior: {error}") from None
        start = time.perf_counter()
        priors = [sequence_priors(s, self._cache(i), solver, self.prior_cache_dir) for i, s in enumerate(self.samples)]
        pairs = sum(len(f) for f, _ in priors)
        _logger.info(f"solved the motion prior of {pairs} frame pairs in {time.perf_counter() - start:.1f} s")
        if self.prior_gyro_gate_deg > 0 and "imu" in self.inputs:
            priors = [self._gated(s, *p) for s, p in zip(self.samples, priors, strict=True)]
        object.__setattr__(self, "_priors", priors)

    def _gated(self, s: SequenceSamples, forward: np.ndarray, reverse: np.ndarray | None):
        """A sequence's (forward, reverse) priors through the gyro gate; a flagged pair's reverse is its inverse.
        Only the IMU file's own samples judge a prior: a prediction pair whose window holds samples filled across
        a ground-truth gap (``pair_imu_bridged``, an interpolated motion) is never flagged."""
        imu = s.pair_imu
        if isinstance(s, PredictionSamples) and s.pair_imu_bridged.any():  # training samples are never bridged
            imu = np.where(s.pair_imu_bridged[:, None, None], np.float32(np.nan), imu)
        gated, flagged = sequence_gate(
            s.frame_stamps_s, s.frame_segment, s.pair_first, imu, forward, self.prior_gyro_gate_deg
        )
        if flagged.any():
            _logger.info(
                f"{s.name}: the gyro gate ({self.prior_gyro_gate_deg:g} deg) replaced the prior of "
                f"{int(flagged.sum())} of {len(flagged)} frame pairs"
            )
            if reverse is not None:
                reverse = reverse.copy()
                inverse = geometry.invert(geometry.vector_to_pose(gated[flagged].astype(np.float64), "rotvec"))
                reverse[flagged] = geometry.pose_to_vector(inverse, "rotvec")
        return gated, reverse

    def _cache(self, seq: int) -> FrameCache:
        cache = self.caches[seq]
        if cache is None:
            raise ValueError(f"sequence {seq}: the inputs {self.inputs} read frames, but it has no frame cache")
        return cache

    def _no_reverse(self, seq: int) -> ValueError:
        return ValueError(
            f"{self.samples[seq].name}: the windows ask for the reverse flow (the time-reversal augmentation), "
            "but its frame cache was built without it (build_frame_cache(..., reverse=True) computes it)"
        )

    def window_arrays(
        self, seq: int, start: int, length: int | None = None, step: int = 1, *, reverse_flow: bool = True
    ) -> dict[str, np.ndarray]:
        """Inputs and target of ``length`` (default ``window``) pairs from pair ``start`` of sequence ``seq``.

        rgb: (T, H, W, 6) uint8, frames i and i+step stacked on channels (from a cache that holds flow,
        ``data.rgb_input = "flow"``: (T, H, W, 2) float32, the optical flow from frame i to i+1,
        :attr:`FrameCache.flow`, and under ``"rgb_reverse"`` the flow back from i+1 to i, which the time-reversal
        augmentation swaps in); depth: (T, H, W, 2) float32 metres;
        imu: (T, S, 6) float32; prior (with ``"prior"`` in the inputs): (T, 6) float32, each pair's least-squares
        motion (:func:`sequence_priors`), and under ``"prior_reverse"`` the reversed pair's; pose: (T, 6) float32
        target. With ``step`` > 1 (``train.augment.frame_steps``)
        each pair spans ``step`` consecutive pairs (:meth:`can_step` says where), its target the motion between its
        two frames, and its IMU the span's ``step * S`` samples condensed to ``S`` (:func:`condense_imu`).
        ``reverse_flow=False`` leaves out ``"rgb_reverse"`` and ``"prior_reverse"`` (prediction: only the
        augmentation reads them).
        """
        t = self.window if length is None else length
        s = self.samples[seq]
        if step != 1:
            if not self.can_step(seq, start, t, step):
                raise ValueError(f"sequence {seq}: no {t * step} consecutive pairs with targets from pair {start}")
        first = s.pair_first[start + step * np.arange(t)]  # each pair's earlier frame
        pose = s.pair_targets[start : start + t] if step == 1 else pair_targets(s, first, self.rotation, step)
        out: dict[str, np.ndarray] = {"pose": pose.astype(np.float32)}
        local = first - first[0]
        if "rgb" in self.inputs:
            cache = self._cache(seq)
            if cache.flow is not None:  # data.rgb_input = "flow"
                if step != 1:
                    raise ValueError(f"sequence {seq}: the cache holds the flow of consecutive frames; step {step}")
                span = slice(first[0], first[-1] + 1)
                out["rgb"] = np.asarray(cache.flow[span], dtype=np.float32)[local]
                if reverse_flow:
                    if cache.flow_reverse is None:
                        raise self._no_reverse(seq)
                    out[REVERSE_FLOW] = np.asarray(cache.flow_reverse[span], dtype=np.float32)[local]
            else:
                frames = np.asarray(cache.rgb[first[0] : first[-1] + step + 1])
                out["rgb"] = np.concatenate([frames[local], frames[local + step]], axis=-1)
        if "depth" in self.inputs:
            frames = np.asarray(self._cache(seq).depth_units[first[0] : first[-1] + step + 1]).astype(np.float32)
            frames *= np.float32(1.0 / DEPTH_UNITS_PER_M)
            out["depth"] = np.stack([frames[local], frames[local + step]], axis=-1)
        if "imu" in self.inputs:
            imu = s.pair_imu[start : start + t * step]
            out["imu"] = imu if step == 1 else condense_imu(imu.reshape(t, step, *imu.shape[1:]))
        if PRIOR in self.inputs:
            if step != 1:
                raise ValueError(f"sequence {seq}: the motion prior is solved for consecutive frames; step {step}")
            forward, reverse = self._priors[seq]
            out[PRIOR] = forward[first]
            if reverse_flow:
                if reverse is None:  # the cache holds no reverse flow
                    raise self._no_reverse(seq)
                out[REVERSE_PRIOR] = reverse[first]
        return out

    def can_step(self, seq: int, start: int, length: int, step: int) -> bool:
        """Whether the ``length * step`` pairs from ``start`` are consecutive, in one segment, all with targets."""
        s = self.samples[seq]
        n = length * step
        if start + n > s.n_pairs:
            return False
        pairs = slice(start, start + n)
        return bool(
            s.pair_segment[start] == s.pair_segment[start + n - 1]
            and s.pair_first[start + n - 1] - s.pair_first[start] == n - 1
            and s.pair_has_target[pairs].all()
            and ("imu" not in self.inputs or np.isfinite(s.pair_imu[pairs]).all())
        )


def condense_imu(imu: np.ndarray) -> np.ndarray:
    """The IMU input of a pair that spans ``k`` consecutive pairs: (T, k, S, 6) -> (T, S, 6) float32.

    The span's ``k * S`` samples, in time order, fall into ``S`` groups of ``k``. Each group gives the mean of its
    accelerometer samples (gravity keeps its size, m/s^2) and the sum of its gyroscope samples: the IMU encoder's
    map from samples to rotation (sum x sample period) then holds for every ``k``, with the summed noise a real
    k-times-longer span has. ``k = 1`` returns the samples unchanged.
    """
    t, k, s, c = imu.shape
    groups = imu.reshape(t, s, k, c)  # the k*S samples in time order, in S groups of k
    return np.concatenate([groups[..., :3].mean(axis=2), groups[..., 3:].sum(axis=2)], axis=-1).astype(np.float32)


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
