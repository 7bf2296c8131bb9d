"""Window arrays cut from samples and frame caches, and the training-set statistics the model holds (numpy).

The tf.data pipeline over them is :mod:`paper_repro.data.pipeline`, kept apart so that loading samples and
caches (the baselines, prediction's set-up, tests) does not start TensorFlow.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from paper_repro.data.frame_cache import FrameCache
from paper_repro.data.samples import SequenceSamples, pair_targets
from paper_repro.tum.files import DEPTH_UNITS_PER_M

# --------------------------------------------------------------------------------------------------------
# Window tensors


@dataclasses.dataclass(frozen=True)
class WindowSource:
    """Everything needed to cut windows from a list of sequences (samples plus their frame caches)."""

    samples: list[SequenceSamples]
    caches: Sequence[FrameCache | None]  # None for a sequence whose inputs read no frames (IMU only)
    window: int
    inputs: tuple[str, ...]
    rotation: str = "rotvec"  # the targets' rotation parameterisation (train.rotation), for frame steps' targets

    def _cache(self, seq: int) -> FrameCache:
        cache = self.caches[seq]
        if cache is None:
            raise ValueError(f"sequence {seq}: the inputs {self.inputs} read frames, but it has no frame cache")
        return cache

    def window_arrays(self, seq: int, start: int, length: int | None = None, step: int = 1) -> dict[str, np.ndarray]:
        """Inputs and target of ``length`` (default ``window``) pairs from pair ``start`` of sequence ``seq``.

        rgb: (T, H, W, 6) uint8, frames i and i+step stacked on channels; depth: (T, H, W, 2) float32 metres;
        imu: (T, S, 6) float32; pose: (T, 6) float32 target. With ``step`` > 1 (``train.augment.frame_steps``)
        each pair spans ``step`` consecutive pairs (:meth:`can_step` says where), its target the motion between its
        two frames, and its IMU the span's ``step * S`` samples condensed to ``S`` (:func:`condense_imu`).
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
            frames = np.asarray(self._cache(seq).rgb[first[0] : first[-1] + step + 1])
            out["rgb"] = np.concatenate([frames[local], frames[local + step]], axis=-1)
        if "depth" in self.inputs:
            frames = np.asarray(self._cache(seq).depth_units[first[0] : first[-1] + step + 1]).astype(np.float32)
            frames *= np.float32(1.0 / DEPTH_UNITS_PER_M)
            out["depth"] = np.stack([frames[local], frames[local + step]], axis=-1)
        if "imu" in self.inputs:
            imu = s.pair_imu[start : start + t * step]
            out["imu"] = imu if step == 1 else condense_imu(imu.reshape(t, step, *imu.shape[1:]))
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
