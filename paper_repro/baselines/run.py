"""``paper-repro baseline NAME``: one baseline's trajectory of a test sequence, written beside the networks'.

``opencv``: ``cv2.Odometry`` (RGB_DEPTH) frame to frame on the same 10 Hz frames the networks see
(``baseline.opencv_rate_hz`` selects another rate, e.g. 30 Hz = every frame), chained from the identity. A
pair OpenCV cannot register is taken as no motion and counted in the file's header.
``zero``: the identity at every frame stamp, the trajectory of a method that learned nothing.
``flow_depth``, ``flow_depth_gyro``: :mod:`paper_repro.baselines.flow_depth`.

Every baseline covers every frame with colour and depth (:func:`paper_repro.data.load_sequence_frames` without the
ground-truth requirement): OpenCV runs on the images straight through ground-truth gaps (issue 14).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from paper_repro import data, geometry
from paper_repro.baselines.flow_depth import flow_depth_header, flow_depth_trajectory
from paper_repro.baselines.opencv_rgbd import OdometryError, RGBDOdometry
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.methods import BASELINE_TITLES, BASELINES
from paper_repro.paths import trajectory_dir
from paper_repro.tum.files import Trajectory, write_trajectory
from paper_repro.tum.images import load_depth, load_rgb
from paper_repro.tum.layout import sequence_camera, sequence_dir

_logger = logging.getLogger(__name__)

__all__ = ["BASELINES", "opencv_trajectory", "run_baseline", "zero_trajectory"]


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
        header = flow_depth_header(cfg, name, sequence, flagged, len(traj) - 1)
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
