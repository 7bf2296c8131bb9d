"""Frame pairs with exact optical flow for pretraining the encoders (pure numpy; no files, no TensorFlow).

The renderer knows every frame's depth and pose, so the flow between two frames of a training sequence is
exact where the first frame has depth: :func:`paper_repro.geometry.rigid_flow` of the first frame's depth under
the motion between the two ground-truth poses. FlowNetS learns flow from two stacked frames (FlyingChairs);
DeepVO starts its CNN from FlowNetS. Here the same Table I encoder learns the flow of pairs ``k`` frames apart
(``frame_steps``) at the networks' input size, with a FlowNetS-style decoder (:mod:`paper_repro.pretrain.flow_net`).

Targets are kept at the decoder's output strides only (``(h / s, w / s, 3)``: ``[u, v, valid]``, ``u, v`` in
pixels of the full input size; a cell is the mean of its valid pixels, valid where any pixel is), so a few
hundred MB hold tens of thousands of pairs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from paper_repro import geometry
from paper_repro.geometry import rigid_flow


@dataclasses.dataclass(frozen=True)
class FlowPairs:
    """Pairs of frames of one or more sequences and their exact flow.

    rgb: (F, H, W, 3) uint8 frames; depth_m: (F, H, W) float16 metres (0 = none), every sequence's frames one
    after another. first, second: (N,) int32 frame indices of each pair. targets: one (N, H / s, W / s, 3)
    float16 array per stride ``s`` of ``strides``, ``[u, v, valid]`` (the flow from ``first`` to ``second``).
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    first: np.ndarray
    second: np.ndarray
    strides: tuple[int, ...]
    targets: tuple[np.ndarray, ...]

    @property
    def n_pairs(self) -> int:
        return len(self.first)


def pool_flow(flow: np.ndarray, valid: np.ndarray, stride: int) -> np.ndarray:
    """(H / s, W / s, 3) float32 ``[u, v, valid]``: the mean flow of each s x s cell's valid pixels; (H, W, 2)
    flow and (H, W) bool valid in; H and W must be multiples of ``stride``."""
    h, w = valid.shape
    if h % stride or w % stride:
        raise ValueError(f"the frame size {h}x{w} is not a multiple of the stride {stride}")
    m = valid.astype(np.float32).reshape(h // stride, stride, w // stride, stride)
    f = flow.astype(np.float32).reshape(h // stride, stride, w // stride, stride, 2)
    count = m.sum(axis=(1, 3))
    total = (f * m[..., None]).sum(axis=(1, 3))
    mean = total / np.maximum(count, 1.0)[..., None]
    return np.concatenate([mean, (count > 0)[..., None].astype(np.float32)], axis=-1)


def pair_flow(depth_m: np.ndarray, relative: np.ndarray, camera) -> tuple[np.ndarray, np.ndarray]:
    """(flow (H, W, 2), valid (H, W) bool) of the first frame's pixels under ``relative`` (4 x 4, the second camera
    in the first's frame); valid where there is depth and the pixel lands inside the second frame."""
    h, w = depth_m.shape
    flow = rigid_flow(depth_m, relative, camera)
    u = np.arange(w, dtype=np.float32)[None, :] + flow[..., 0]
    v = np.arange(h, dtype=np.float32)[:, None] + flow[..., 1]
    inside = (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    return flow, (depth_m > 0) & inside


def sequence_pairs(
    poses: np.ndarray, segment: np.ndarray, frame_steps: Sequence[int], both_ways: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(first, second) frame indices of every pair ``k`` apart, for ``k`` in ``frame_steps``, inside one segment
    with ground truth at both ends; ``both_ways`` adds each pair reversed (the flow back)."""
    has_gt = np.isfinite(poses).all(axis=(1, 2))
    firsts, seconds = [], []
    n = len(poses)
    for k in frame_steps:
        a = np.arange(max(n - k, 0))
        ok = (segment[a] == segment[a + k]) & has_gt[a] & has_gt[a + k]
        firsts.append(a[ok])
        seconds.append(a[ok] + k)
    first = np.concatenate(firsts) if firsts else np.zeros(0, np.int64)
    second = np.concatenate(seconds) if seconds else np.zeros(0, np.int64)
    if both_ways:
        first, second = np.concatenate([first, second]), np.concatenate([second, first])
    return first.astype(np.int64), second.astype(np.int64)


def build_flow_pairs(
    sequences: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, object]],
    *,
    frame_steps: Sequence[int],
    strides: Sequence[int],
    both_ways: bool,
) -> FlowPairs:
    """Every pair of every sequence with its flow targets.

    sequences: one ``(rgb (F, H, W, 3) uint8, depth_m (F, H, W) float, poses (F, 4, 4), segment (F,), camera)``
    per sequence, ``camera`` the pinhole (``fx, fy, cx, cy``) at the frames' size (H x W).
    """
    if not sequences:
        raise ValueError("no sequences to pretrain on")
    rgb_parts, depth_parts, firsts, seconds = [], [], [], []
    targets: list[list[np.ndarray]] = [[] for _ in strides]
    offset = 0
    for rgb, depth_m, poses, segment, camera in sequences:
        first, second = sequence_pairs(poses, segment, frame_steps, both_ways)
        depth32 = np.asarray(depth_m, np.float32)
        relatives = geometry.invert(poses[first]) @ poses[second] if len(first) else np.zeros((0, 4, 4))
        for a, relative in zip(first, relatives, strict=True):
            flow, valid = pair_flow(depth32[a], relative, camera)
            for i, s in enumerate(strides):
                targets[i].append(pool_flow(flow, valid, s).astype(np.float16))
        rgb_parts.append(np.asarray(rgb, np.uint8))
        depth_parts.append(depth32.astype(np.float16))
        firsts.append(first + offset)
        seconds.append(second + offset)
        offset += len(rgb)
    return FlowPairs(
        rgb=np.concatenate(rgb_parts),
        depth_m=np.concatenate(depth_parts),
        first=np.concatenate(firsts).astype(np.int32),
        second=np.concatenate(seconds).astype(np.int32),
        strides=tuple(int(s) for s in strides),
        targets=tuple(np.stack(t) if t else np.zeros((0, 1, 1, 3), np.float16) for t in targets),
    )


def zero_flow_epe_px(pairs: FlowPairs) -> float:
    """The mean end-point error (pixels) of predicting no motion on the finest target: the scale to beat."""
    t = pairs.targets[int(np.argmin(pairs.strides))].astype(np.float32)
    valid = t[..., 2] > 0
    return float(np.sqrt(t[..., 0] ** 2 + t[..., 1] ** 2)[valid].mean()) if valid.any() else float("nan")
