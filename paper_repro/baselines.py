"""Baselines written as TUM trajectories beside the learned ones: OpenCV's dense RGB-D odometry, the flow-depth
least-squares solver with and without the gyro gate, and zero motion. None of them learns anything.

``opencv``: ``cv2.Odometry`` (RGB_DEPTH) frame to frame on the same 10 Hz frames the networks see
(``baseline.opencv_rate_hz`` selects another rate, e.g. 30 Hz = every frame), chained from the identity. A
pair OpenCV cannot register is taken as no motion and counted in the file's header.
``zero``: the identity at every frame stamp, the trajectory of a method that learned nothing.
``flow_depth``: each 10 Hz pair's motion solved by least squares from its DIS optical flow and the first frame's
depth (:mod:`paper_repro.data.prior`: reweighted first-order solve, Gauss-Newton steps on the exact rigid model,
warp passes of :func:`paper_repro.data.flow.warp_refined_flow`), chained from the identity: exactly the motion prior
the kit's networks once corrected, computed by the same code (the frame cache and
:func:`paper_repro.data.dataset.sequence_priors`) under the ``[baseline]`` settings (:func:`flow_depth_config`).
``flow_depth_gyro``: the same through the gyro gate (:func:`paper_repro.data.gyro_gate.sequence_gate`) with the
gyro of ``imu.txt``, as the fused network's prior went through it.

Both cover every frame with colour and depth (:func:`paper_repro.data.load_sequence_frames` without the
ground-truth requirement): OpenCV runs on the images straight through ground-truth gaps (issue 14).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import numpy as np

from paper_repro import data, geometry
from paper_repro.config import ExperimentConfig
from paper_repro.data.dataset import sequence_priors
from paper_repro.data.gyro_gate import sequence_gate
from paper_repro.data.prior import solver_settings
from paper_repro.errors import PaperReproError
from paper_repro.methods import BASELINE_TITLES, BASELINES
from paper_repro.paths import trajectory_dir
from paper_repro.rgbd_odometry import OdometryError, RGBDOdometry
from paper_repro.tum.files import Trajectory, write_trajectory
from paper_repro.tum.images import load_depth, load_rgb
from paper_repro.tum.layout import sequence_camera, sequence_dir

_logger = logging.getLogger(__name__)

__all__ = ["BASELINES", "flow_depth_config", "flow_depth_trajectory", "opencv_trajectory", "run_baseline"]


def _frames(cfg: ExperimentConfig, sequence: str, rate_hz: float):
    """Every frame of the sequence at ``rate_hz`` (at 10 Hz exactly the frames the networks estimate)."""
    folder = sequence_dir(cfg.data.root, sequence)
    f = data.load_sequence_frames(folder, cfg, rate_hz=rate_hz, name=sequence, groundtruth_required=False)
    data.check_frame_size(f)  # the camera's intrinsics are for TUM's 640x480 frames
    return folder, f.frame_stamps_s, f.rgb_files, f.depth_files, f.frame_segment, f.frame_has_groundtruth


def opencv_trajectory(cfg: ExperimentConfig, sequence: str, rate_hz: float) -> tuple[Trajectory, int, int]:
    """(trajectory, pairs registered, pairs that failed) of OpenCV RGB-D odometry over the sequence."""
    folder, stamps, rgb_files, depth_files, segments, _ = _frames(cfg, sequence, rate_hz)
    odometry = RGBDOdometry(sequence_camera(folder, sequence))
    rel = np.tile(np.eye(4), (len(stamps) - 1, 1, 1))
    failed = 0
    start = time.monotonic()
    previous = odometry.prepare(load_rgb(folder / rgb_files[0]), load_depth(folder / depth_files[0]))
    for k in range(1, len(stamps)):
        current = odometry.prepare(load_rgb(folder / rgb_files[k]), load_depth(folder / depth_files[k]))
        if segments[k] == segments[k - 1]:
            try:
                rel[k - 1] = odometry.relative_pose(previous, current)
            except OdometryError:
                failed += 1
        previous = current
        if k % 100 == 0:
            rate = k / (time.monotonic() - start)
            _logger.info(f"  opencv {sequence}: {k}/{len(stamps) - 1} pairs ({rate:.0f}/s)")
    return Trajectory.from_poses(stamps, geometry.integrate_relative(rel)), len(stamps) - 1 - failed, failed


def flow_depth_config(cfg: ExperimentConfig) -> ExperimentConfig:
    """``cfg`` with its frames, flow and motion prior as ``[baseline]`` sets them for the flow-depth baselines: the
    frame cache at the solve size with the DIS flow of each pair (and its warp-refined flow), the solver's settings
    in ``[model]``'s ``prior_*`` keys, the gate's in ``prior_gyro_gate_deg``. Nothing else changes."""
    b = cfg.baseline
    d = dataclasses.replace(
        cfg.data,
        image_height=b.flow_depth_image_height,
        image_width=b.flow_depth_image_width,
        rgb_input="flow",
        flow_preset=b.flow_preset,
        flow_finest_scale=b.flow_finest_scale,
        flow_gradient_iterations=b.flow_gradient_iterations,
        flow_refinement_iterations=b.flow_refinement_iterations,
    )
    m = dataclasses.replace(
        cfg.model,
        motion_prior="flow_depth",
        prior_min_depth_m=b.prior_min_depth_m,
        prior_border_px=b.prior_border_px,
        prior_reweights=b.prior_reweights,
        prior_residual_floor_px=b.prior_residual_floor_px,
        prior_iterations=b.prior_iterations,
        prior_warps=b.prior_warps,
        prior_warp_finest_scale=b.prior_warp_finest_scale,
        prior_gyro_gate_deg=b.gyro_gate_deg,
    )
    return dataclasses.replace(cfg, data=d, model=m)


def flow_depth_motions(cfg: ExperimentConfig, folder: Path, name: str, gyro: bool):
    """(samples, (P, 6) motion of each pair ``[t, rotation vector]``, (P,) flagged by the gate) of the sequence in
    ``folder`` under the flow-depth baseline's settings (``cfg`` as :func:`flow_depth_config` gives): every 10 Hz
    frame (:func:`paper_repro.data.load_prediction_samples`), solved as the networks' prior was (the frame cache,
    :func:`paper_repro.data.dataset.sequence_priors`), with ``gyro`` gated as the fused network's prior was (the
    IMU file's own samples judge a pair; one whose window was bridged over a ground-truth gap is never flagged)."""
    samples = data.load_prediction_samples(folder, cfg, name=name, with_imu=gyro)
    cache = data.frame_cache_of(samples, cfg)
    forward, _ = sequence_priors(samples, cache, solver_settings(cfg.model), cfg.data.cache_dir)
    flagged = np.zeros(len(forward), dtype=bool)
    if gyro:
        imu = np.where(samples.pair_imu_bridged[:, None, None], np.float32(np.nan), samples.pair_imu)
        gate = cfg.model.prior_gyro_gate_deg
        forward, flagged = sequence_gate(
            samples.frame_stamps_s, samples.frame_segment, samples.pair_first, imu, forward, gate
        )
    first = samples.pair_first
    return samples, forward[first].astype(np.float64), flagged[first]


def flow_depth_trajectory(cfg: ExperimentConfig, sequence: str, gyro: bool = False) -> tuple[Trajectory, int]:
    """(trajectory, pairs the gyro gate replaced) of the flow-depth baseline over the sequence (``gyro``: through
    the gate), under ``cfg.baseline``'s settings; identity across breaks in the image stream."""
    ccfg = flow_depth_config(cfg)
    folder = sequence_dir(cfg.data.root, sequence)
    start = time.monotonic()
    samples, motion, flagged = flow_depth_motions(ccfg, folder, sequence, gyro)
    rel = np.tile(np.eye(4), (len(samples.frame_stamps_s) - 1, 1, 1))
    rel[samples.pair_first] = geometry.vector_to_pose(motion, "rotvec")
    _logger.info(f"  flow_depth {sequence}: {len(motion)} pairs in {time.monotonic() - start:.1f} s")
    return Trajectory.from_poses(samples.frame_stamps_s, geometry.integrate_relative(rel)), int(flagged.sum())


def _flow_depth_header(cfg: ExperimentConfig, name: str, sequence: str, flagged: int, pairs: int) -> list[str]:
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


def zero_trajectory(cfg: ExperimentConfig, sequence: str) -> Trajectory:
    _, stamps, _, _, _, _ = _frames(cfg, sequence, cfg.data.frame_rate_hz)
    return Trajectory.from_poses(stamps, np.tile(np.eye(4), (len(stamps), 1, 1)))


def run_baseline(cfg: ExperimentConfig, name: str, split: str, sequence: str) -> Path:
    """Write ``results/<experiment>/trajectories/<split>/<sequence>/<name>.txt``."""
    if name not in BASELINES:
        raise PaperReproError(f"unknown baseline {name!r}; expected one of: {', '.join(BASELINES)}")
    if sequence not in cfg.split(split).test:
        raise PaperReproError(f"sequence {sequence!r} is not a test sequence of split {split!r}")
    path = trajectory_dir(cfg, split, sequence) / f"{name}.txt"
    rate = cfg.baseline.opencv_rate_hz if name == "opencv" else cfg.data.frame_rate_hz
    _, stamps, _, _, segments, has_gt = _frames(cfg, sequence, rate)
    coverage = (
        f"{len(stamps)} frames, every one estimated; {int((~has_gt).sum())} without ground truth (estimated through "
        f"the gaps, not scored); {int((segments[1:] != segments[:-1]).sum())} breaks in the image stream (pose held)"
    )
    if name == "zero":
        traj = zero_trajectory(cfg, sequence)
        header = [f"{BASELINE_TITLES[name]} baseline on {sequence}: the identity at every 10 Hz frame stamp"]
    elif name in ("flow_depth", "flow_depth_gyro"):
        traj, flagged = flow_depth_trajectory(cfg, sequence, gyro=name == "flow_depth_gyro")
        header = _flow_depth_header(cfg, name, sequence, flagged, len(traj) - 1)
    else:
        traj, ok, failed = opencv_trajectory(cfg, sequence, rate)
        header = [
            f"{BASELINE_TITLES[name]}: OpenCV {__import__('cv2').__version__} dense RGB-D odometry (cv2.Odometry, "
            f"RGB_DEPTH) on {sequence}, frame to frame at {rate:g} Hz, no learning",
            f"{ok} pairs registered, {failed} failed (taken as no motion)",
        ]
    write_trajectory(path, traj, header=[*header, coverage, f"experiment {cfg.name}, data source {cfg.data.source}"])
    _logger.info(f"wrote {path} ({len(traj)} poses)")
    return path
