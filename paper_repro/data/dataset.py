"""The tf.data edge: window tensors cut from samples and frame caches, batched in a fixed order.

TensorFlow is imported only when a pipeline is built, so loading samples and caches (the baselines,
prediction's set-up, tests) does not start it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from paper_repro.data.frame_cache import FrameCache
from paper_repro.data.samples import SequenceSamples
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

    def _cache(self, seq: int) -> FrameCache:
        cache = self.caches[seq]
        if cache is None:
            raise ValueError(f"sequence {seq}: the inputs {self.inputs} read frames, but it has no frame cache")
        return cache

    def window_arrays(self, seq: int, start: int, length: int | None = None) -> dict[str, np.ndarray]:
        """Inputs and target of ``length`` (default ``window``) pairs from pair ``start`` of sequence ``seq``.

        rgb: (T, H, W, 6) uint8, frames i and i+1 stacked on channels; depth: (T, H, W, 2) float32 metres;
        imu: (T, S, 6) float32; pose: (T, 6) float32 target.
        """
        t = self.window if length is None else length
        s = self.samples[seq]
        first = s.pair_first[start : start + t]
        out: dict[str, np.ndarray] = {"pose": s.pair_targets[start : start + t].astype(np.float32)}
        if "rgb" in self.inputs:
            frames = np.asarray(self._cache(seq).rgb[first[0] : first[-1] + 2])
            local = first - first[0]
            out["rgb"] = np.concatenate([frames[local], frames[local + 1]], axis=-1)
        if "depth" in self.inputs:
            frames = np.asarray(self._cache(seq).depth_units[first[0] : first[-1] + 2]).astype(np.float32)
            frames *= np.float32(1.0 / DEPTH_UNITS_PER_M)
            local = first - first[0]
            out["depth"] = np.stack([frames[local], frames[local + 1]], axis=-1)
        if "imu" in self.inputs:
            out["imu"] = s.pair_imu[start : start + t]
        return out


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
