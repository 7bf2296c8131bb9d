"""The classical flow-depth baselines (``paper-repro baseline flow_depth | flow_depth_gyro``; no learning).

``flow_depth``: each 10 Hz pair's motion solved by least squares from its DIS optical flow and the first frame's
depth, chained from the identity. The flow is computed on the full 640x480 frames (:class:`FlowComputer`, the
``[baseline]`` preset and DIS settings), refined by ``baseline.prior_warps`` warp passes against the second frame
warped back by the motion solved so far (:func:`warp_refined_flow`), resized to ``flow_depth_image_height`` x
``flow_depth_image_width`` and kept in float16; the first frame's depth is resized (nearest) and clipped as every
method of the kit reads it (``data.depth_clip_m``), and the motion is solved there (:func:`motions_from_flow`:
reweighted first-order solve, then ``baseline.prior_iterations`` Gauss-Newton steps on the exact rigid model).
``flow_depth_gyro``: the same through the gyro gate (:func:`sequence_gate`) with the gyro of ``imu.txt``.

Every setting comes from ``[baseline]`` (:class:`FlowDepthSettings`); nothing here reads ``[model]``. The solved
motions of a sequence are kept under ``data.cache_dir`` (``flow_depth/``), keyed by the settings and every frame
file (:func:`paper_repro.data.frame_cache.frames_key`), and read back by the next run that solves the same.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from pathlib import Path

import numpy as np

from paper_repro import data, geometry
from paper_repro.atomic import atomic_output_path
from paper_repro.baselines.flow import FlowComputer, resize_flow, warp_refined_flow
from paper_repro.baselines.gyro_gate import sequence_gate
from paper_repro.baselines.least_squares import motions_from_flow, pose_from_full_flow
from paper_repro.config import ExperimentConfig
from paper_repro.data.frame_cache import FrameFiles, frames_key, logged_runs
from paper_repro.data.samples import SequenceFrames
from paper_repro.methods import BASELINE_TITLES
from paper_repro.tum.files import DEPTH_UNITS_PER_M, Trajectory
from paper_repro.tum.layout import sequence_camera, sequence_dir
from paper_repro.tum.sequences import Camera

_logger = logging.getLogger(__name__)

# Bump when what is kept changes under the same settings: older kept motions are then solved again.
MOTIONS_VERSION = 1


@dataclasses.dataclass(frozen=True)
class FlowDepthSettings:
    """How the flow-depth baselines solve a pair: ``[baseline]``'s keys, and ``data.depth_clip_m`` (the depth every
    method reads). Part of the key the solved motions are kept under."""

    image_height: int
    image_width: int
    depth_clip_m: float
    flow_preset: str
    flow_finest_scale: int | None
    flow_gradient_iterations: int | None
    flow_refinement_iterations: int | None
    min_depth_m: float
    border_px: int
    reweights: int
    residual_floor_px: float
    iterations: int
    warps: int
    warp_finest_scale: int | None

    @classmethod
    def from_config(cls, cfg: ExperimentConfig) -> FlowDepthSettings:
        b = cfg.baseline
        return cls(
            b.flow_depth_image_height,
            b.flow_depth_image_width,
            cfg.data.depth_clip_m,
            b.flow_preset,
            b.flow_finest_scale,
            b.flow_gradient_iterations,
            b.flow_refinement_iterations,
            b.prior_min_depth_m,
            b.prior_border_px,
            b.prior_reweights,
            b.prior_residual_floor_px,
            b.prior_iterations,
            b.prior_warps,
            b.prior_warp_finest_scale,
        )

    def solver(self) -> dict:
        """The keyword arguments of :func:`motions_from_flow`."""
        return {
            "border_px": self.border_px,
            "min_depth_m": self.min_depth_m,
            "residual_floor_px": self.residual_floor_px,
            "reweights": self.reweights,
            "iterations": self.iterations,
        }

    def flow_computer(self, finest_scale: int | None = None) -> FlowComputer:
        """DIS with the preset and settings, resizing to the solve size (``finest_scale``: in place of the
        settings' own, for the warp passes' ``warp_finest_scale``)."""
        return FlowComputer(
            self.flow_preset,
            self.image_height,
            self.image_width,
            finest_scale=self.flow_finest_scale if finest_scale is None else finest_scale,
            gradient_iterations=self.flow_gradient_iterations,
            refinement_iterations=self.flow_refinement_iterations,
        )

    def depth_preprocessing(self) -> data.Preprocessing:
        """The depth's resizing and clipping, as the frame cache does it for the networks."""
        return data.Preprocessing(self.image_height, self.image_width, self.depth_clip_m)


def _run_flows(
    files: FrameFiles, settings: FlowDepthSettings, camera: Camera, start: int, stop: int
) -> tuple[np.ndarray, np.ndarray]:
    """(flow, depth units) of frames ``start .. stop - 1``: the float16 ``(P, H, W, 2)`` flow of the pairs that end
    in them (``k - 1 -> k`` for ``k`` in ``max(start, 1) .. stop - 1``; frame ``start - 1`` is decoded again for the
    first), after the warp passes, at the solve size; and the ``(stop - start, H, W)`` uint16 depth of the frames.
    ``camera``: the sequence's full-frame camera."""
    s = settings
    pre = s.depth_preprocessing()
    h, w = s.image_height, s.image_width
    depth = np.empty((stop - start, h, w), np.uint16)
    first_pair = max(start, 1)
    flow = np.zeros((stop - first_pair, h, w, 2), np.float16)
    computer = s.flow_computer()
    warp_computer = s.flow_computer(s.warp_finest_scale) if s.warps else None
    small = camera.resized(h, w)
    small_camera = np.array([small.fx, small.fy, small.cx, small.cy])
    previous_gray = previous_depth_m = previous_units = None
    if start > 0:
        previous_gray = computer.gray(files.rgb(start - 1))
        previous_depth_m = files.depth_m(start - 1)
        previous_units = data.preprocess_depth_units(previous_depth_m, pre)
    for k in range(start, stop):
        gray = computer.gray(files.rgb(k))
        depth_m = files.depth_m(k)
        depth[k - start] = data.preprocess_depth_units(depth_m, pre)
        if previous_gray is not None:
            full_flow = computer.full(previous_gray, gray)
            if warp_computer is not None:
                assert previous_depth_m is not None and previous_units is not None
                clipped = np.clip(previous_depth_m, 0.0, s.depth_clip_m)
                small_depth_m = previous_units.astype(np.float32) * np.float32(1.0 / DEPTH_UNITS_PER_M)
                solve = functools.partial(pose_from_full_flow, depth_m=small_depth_m, camera=small_camera, **s.solver())
                full_flow = warp_refined_flow(
                    warp_computer.full, previous_gray, gray, full_flow, clipped, camera, solve, s.warps
                )
            flow[k - first_pair] = resize_flow(full_flow, h, w)
        previous_gray, previous_depth_m, previous_units = gray, depth_m, depth[k - start]
    return flow, depth


def _solved_motions(frames: SequenceFrames, settings: FlowDepthSettings, workers: int) -> np.ndarray:
    """``(F - 1, 6)`` float32: the motion of each consecutive pair of ``frames``, ``[t (m), rotation vector]``."""
    n = len(frames.frame_stamps_s)
    h, w = settings.image_height, settings.image_width
    camera = sequence_camera(frames.folder, frames.name)
    flow = np.zeros((max(n - 1, 0), h, w, 2), np.float16)
    depth = np.empty((n, h, w), np.uint16)
    compute = functools.partial(_run_flows, FrameFiles.of(frames), settings, camera)
    detail = f", {settings.warps} warp pass(es)"
    for a, (flow_run, depth_run) in logged_runs(compute, n, workers, f"flow_depth {frames.name}", detail):
        depth[a : a + len(depth_run)] = depth_run
        first_pair = max(a, 1) - 1
        flow[first_pair : first_pair + len(flow_run)] = flow_run
    small = camera.resized(h, w)
    vector = np.array([small.fx, small.fy, small.cx, small.cy])
    depth_m = depth.astype(np.float32) * np.float32(1.0 / DEPTH_UNITS_PER_M)
    return motions_from_flow(flow, depth_m[: len(flow)], vector, **settings.solver()).astype(np.float32)


def sequence_motions(frames: SequenceFrames, cfg: ExperimentConfig) -> np.ndarray:
    """:func:`_solved_motions` of ``frames`` under ``cfg``'s ``[baseline]`` settings (``data.cache_workers``
    processes), read from ``data.cache_dir`` where a run solved the same, else solved and kept there."""
    settings = FlowDepthSettings.from_config(cfg)
    key = frames_key(frames, {"flow_depth_motions": MOTIONS_VERSION, **dataclasses.asdict(settings)})
    path = Path(cfg.data.cache_dir) / "flow_depth" / f"{frames.name}-{key}.npy"
    if path.is_file():
        return np.load(path)
    motions = _solved_motions(frames, settings, cfg.data.cache_workers)
    with atomic_output_path(path) as tmp, open(tmp, "wb") as f:
        np.save(f, motions)
    return motions


def flow_depth_motions(cfg: ExperimentConfig, folder: Path, name: str, gyro: bool):
    """(samples, (P, 6) motion of each pair ``[t, rotation vector]``, (P,) flagged by the gate) of the sequence in
    ``folder``: every 10 Hz frame (:func:`paper_repro.data.load_prediction_samples`), solved
    (:func:`sequence_motions`), with ``gyro`` through the gate at ``baseline.gyro_gate_deg`` (the IMU file's own
    samples judge a pair; one whose window was bridged over a ground-truth gap is never flagged)."""
    samples = data.load_prediction_samples(folder, cfg, name=name, with_imu=gyro)
    forward = sequence_motions(samples, cfg)
    flagged = np.zeros(len(forward), dtype=bool)
    if gyro:
        imu = np.where(samples.pair_imu_bridged[:, None, None], np.float32(np.nan), samples.pair_imu)
        forward, flagged = sequence_gate(
            samples.frame_stamps_s, samples.frame_segment, samples.pair_first, imu, forward, cfg.baseline.gyro_gate_deg
        )
    first = samples.pair_first
    return samples, forward[first].astype(np.float64), flagged[first]


def flow_depth_trajectory(cfg: ExperimentConfig, sequence: str, gyro: bool = False) -> tuple[Trajectory, int]:
    """(trajectory, pairs the gyro gate replaced) of the flow-depth baseline over the sequence (``gyro``: through
    the gate), under ``cfg.baseline``'s settings; identity across breaks in the image stream."""
    folder = sequence_dir(cfg.data.root, sequence)
    start = time.monotonic()
    samples, motion, flagged = flow_depth_motions(cfg, folder, sequence, gyro)
    rel = np.tile(np.eye(4), (len(samples.frame_stamps_s) - 1, 1, 1))
    rel[samples.pair_first] = geometry.vector_to_pose(motion, "rotvec")
    _logger.info(f"  flow_depth {sequence}: {len(motion)} pairs in {time.monotonic() - start:.1f} s")
    return Trajectory.from_poses(samples.frame_stamps_s, geometry.integrate_relative(rel)), int(flagged.sum())


def flow_depth_header(cfg: ExperimentConfig, name: str, sequence: str, flagged: int, pairs: int) -> list[str]:
    """The trajectory header of the baseline ``name`` ("flow_depth" or "flow_depth_gyro"): every setting."""
    b = cfg.baseline

    def preset(value):
        return "the preset's" if value is None else f"{value}"

    lines = [
        f"{BASELINE_TITLES[name]} on {sequence}, no learning: each 10 Hz pair's motion solved by reweighted least "
        f"squares ({b.prior_reweights} reweights, residual floor {b.prior_residual_floor_px:g} px, depth over "
        f"{b.prior_min_depth_m:g} m, border {b.prior_border_px} px) from its OpenCV {__import__('cv2').__version__} "
        f"DIS optical flow (preset {b.flow_preset}, finest scale {preset(b.flow_finest_scale)}, gradient iterations "
        f"{preset(b.flow_gradient_iterations)}, refinement iterations {preset(b.flow_refinement_iterations)}) on the "
        f"full frames, resized to {b.flow_depth_image_height}x{b.flow_depth_image_width}, and the first frame's depth",
        f"then {b.prior_iterations} Gauss-Newton steps on the exact rigid model and {b.prior_warps} warp passes (DIS "
        f"finest scale {'as above' if b.prior_warp_finest_scale is None else b.prior_warp_finest_scale}); "
        "chained from the identity ([baseline] settings)",
    ]
    if name == "flow_depth_gyro":
        lines.append(
            f"gyro gate {b.gyro_gate_deg:g} deg (imu.txt): a pair whose motion turns more than that from the gyro's "
            f"rotation takes the gyro's rotation and its neighbours' translation; {flagged} of {pairs} pairs replaced"
        )
    return lines
