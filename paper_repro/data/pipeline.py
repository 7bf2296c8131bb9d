"""The tf.data edge: batches of training windows (:class:`~paper_repro.data.dataset.WindowSource`) in a fixed order.

Imported by training and the bench only (``paper_repro.data`` does not re-export it), so reading samples does
not import TensorFlow.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import tensorflow as tf

from paper_repro.data.dataset import WindowSource


def make_dataset(
    source: WindowSource,
    windows: np.ndarray,
    order: np.ndarray,
    batch_size: int,
    prefetch: int,
    *,
    augment: Callable[[dict[str, np.ndarray], int], dict[str, np.ndarray]] | None = None,
    keys: np.ndarray | None = None,
    frame_step: Callable[[int], int] | None = None,
):
    """A tf.data pipeline of (inputs dict, pose target) batches in the given order.

    The order is fixed up front (see :func:`epoch_orders`), so the pipeline itself draws nothing random;
    frames are gathered from the memory-mapped cache by a parallel, order-preserving map. ``augment(arrays,
    key)`` transforms each window, with ``keys[k]`` (default ``k``) the key of the k-th window of ``order``:
    the caller derives its random draws from that key, so they do not depend on threads or on resuming.
    ``frame_step(key)`` likewise picks the window's frame step (``WindowSource.window_arrays``); a window without
    room for it takes step 1.
    """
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
        step = 1 if frame_step is None else frame_step(int(key))
        if step != 1 and not source.can_step(int(seq), int(start), t, step):
            step = 1
        arrays = source.window_arrays(int(seq), int(start), t, step)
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
