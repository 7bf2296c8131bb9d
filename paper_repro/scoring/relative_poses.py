"""Per-pair relative poses from a network over one sequence's windows (or streamed), and their integration.

The network runs under a dtype policy (:func:`inference_policy`, :func:`inference_model`): a Keras policy, or
``"bfloat16"`` with the weights cast once (:class:`~paper_repro.models.InferenceNetwork`).
"""

from __future__ import annotations

from collections import deque

import keras
import numpy as np
import tensorflow as tf

from paper_repro import geometry
from paper_repro.errors import PaperReproError
from paper_repro.models import (
    DTYPE_POLICIES,
    INFERENCE_POLICIES,
    InferenceNetwork,
    StreamingOdometry,
    with_dtype_policy,
)
from paper_repro.tum.files import Trajectory


def trajectory_from_relative(
    frame_stamps_s: np.ndarray, pair_first: np.ndarray, rel_vectors: np.ndarray, rotation: str
) -> Trajectory:
    """Integrate per-pair 6-vectors into a trajectory over all frames (identity across chain breaks)."""
    rel = np.tile(np.eye(4), (len(frame_stamps_s) - 1, 1, 1))
    rel[pair_first] = geometry.vector_to_pose(rel_vectors, rotation)
    return Trajectory.from_poses(frame_stamps_s, geometry.integrate_relative(rel))


def graph_call(model):
    """``model`` called for inference (``training=False``) through a TensorFlow graph, traced once per kind of
    input shape and kept on the model, so it goes with it.

    A Keras model called directly runs eagerly, layer by layer from Python: on the study's networks that is 3x
    slower than the traced graph for the same numbers (synth_fr2_desk, fused network: 0.92 s against 0.28 s, equal
    to the last bit, on a 2-core AMD EPYC with AVX2). An :class:`~paper_repro.models.InferenceNetwork` (or any
    other callable) traces its own and is returned as it is.
    """
    if not isinstance(model, keras.Model):
        return model
    traced = getattr(model, "_paper_repro_graph_call", None)
    if traced is None:
        fn = tf.function(lambda inputs: model(inputs, training=False), reduce_retracing=True)

        def traced(inputs, training=False):
            if training:
                raise ValueError("graph_call is for inference (training=False)")
            return fn(inputs)

        model._paper_repro_graph_call = traced
    return traced


def predict_relative(
    model, source, samples_index: int, window: int, batch_size: int, pairs: np.ndarray | None = None
) -> np.ndarray:
    """(P, 6) predicted relative-pose vectors for every pair of one sequence (or the pairs of the mask ``pairs``;
    the others are NaN)."""
    samples = source.samples[samples_index]
    out = np.full((samples.n_pairs, 6), np.nan)
    wanted = np.ones(samples.n_pairs, dtype=bool) if pairs is None else np.asarray(pairs, dtype=bool)
    call = graph_call(model)
    by_length: dict[int, list[tuple[int, int]]] = {}
    for start, length, new in samples.cover_windows(window, wanted):
        by_length.setdefault(length, []).append((start, new))
    for length, group in by_length.items():
        for b in range(0, len(group), batch_size):
            chunk = group[b : b + batch_size]
            arrays = [source.window_arrays(samples_index, start, length) for start, _ in chunk]
            inputs = {k: np.stack([a[k] for a in arrays]).astype(np.float32) for k in source.inputs}
            pred = np.asarray(call(inputs, training=False), dtype=np.float64)
            for (start, new), p in zip(chunk, pred, strict=True):
                out[start + length - new : start + length] = p[length - new :]
    if np.isnan(out[wanted]).any():
        raise AssertionError("cover_windows left pairs without a prediction")
    return out


def inference_policy(model, requested: str) -> str:
    """The dtype policy to predict under: ``requested``, or the model's own for ``"trained"``.

    A Keras policy (``float32``, ``mixed_bfloat16``, ``mixed_float16``) recomputes the same float32 weights
    under it; ``"bfloat16"`` casts them once into an :class:`~paper_repro.models.InferenceNetwork` with
    bfloat16 weights (:func:`inference_model`).
    """
    if requested == "trained":
        return model.dtype_policy.name
    if requested not in DTYPE_POLICIES + INFERENCE_POLICIES:
        raise PaperReproError(
            f'predict.dtype_policy must be "trained" or one of {", ".join(DTYPE_POLICIES + INFERENCE_POLICIES)}; '
            f"got {requested!r}"
        )
    return requested


def inference_model(model, policy: str):
    """``model`` to predict with under ``policy`` (from :func:`inference_policy`): the model itself under its own
    policy, a copy under another Keras policy, or, for ``"bfloat16"``, an
    :class:`~paper_repro.models.InferenceNetwork` holding the weights cast once (called like the model, the
    same windows, the same function in bfloat16 arithmetic)."""
    if policy in INFERENCE_POLICIES:
        return InferenceNetwork(model, policy)
    if policy != model.dtype_policy.name:
        return with_dtype_policy(model, policy)
    return model


def stream_relative(
    network, source, samples_index: int, window: int, pairs: np.ndarray | None = None, *, pipelined: bool = False
) -> np.ndarray:
    """:func:`predict_relative`'s result computed in the streaming mode, one frame pair per call.

    ``network`` is an :class:`~paper_repro.models.InferenceNetwork`. The state is reset at the first pair of each
    of prediction's windows (:meth:`~paper_repro.data.SequenceSamples.cover_windows`), so the poses are those of
    :func:`predict_relative` (to float32 rounding): a stream that resets every ``window`` pairs, except that
    a segment's last window, moved back to end on the segment's last pair, is streamed again from its start.
    ``pipelined``: the stream runs each pair's encoders beside the previous pair's pose LSTM
    (``StreamingOdometry(pipelined=True)``); the same poses, each one call later.
    """
    samples = source.samples[samples_index]
    out = np.full((samples.n_pairs, 6), np.nan)
    wanted = np.ones(samples.n_pairs, dtype=bool) if pairs is None else np.asarray(pairs, dtype=bool)
    stream = StreamingOdometry(network, pipelined=pipelined)
    owed: deque[int | None] = deque()  # the pairs whose poses the stream still owes, in order (None: not kept)
    for start, length, new in samples.cover_windows(window, wanted):
        arrays = source.window_arrays(samples_index, start, length)
        stream.reset()
        for t in range(length):
            owed.append(start + t if t >= length - new else None)
            pose = stream({k: np.asarray(arrays[k][t : t + 1], dtype=np.float32) for k in source.inputs})
            _keep(out, owed, pose)
    _keep(out, owed, stream.flush())
    if owed or np.isnan(out[wanted]).any():
        raise AssertionError("cover_windows left pairs without a prediction")
    return out


def _keep(out: np.ndarray, owed: deque[int | None], pose: np.ndarray | None) -> None:
    """A stream's pose (``None``: held back by a pipelined stream) belongs to the first pair still owed."""
    if pose is not None:
        index = owed.popleft()
        if index is not None:
            out[index] = pose[0]
