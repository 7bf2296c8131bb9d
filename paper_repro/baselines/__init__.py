"""The baselines, written as TUM trajectories beside the learned ones; none of them learns anything.

- :mod:`~paper_repro.baselines.run`: ``paper-repro baseline NAME`` (OpenCV's dense RGB-D odometry and zero
  motion are there too);
- :mod:`~paper_repro.baselines.flow_depth`: the flow-depth least-squares solver, with and without the gyro gate,
  every setting from ``[baseline]``.
"""

from paper_repro.baselines.flow_depth import FlowDepthSettings, flow_depth_motions, flow_depth_trajectory
from paper_repro.baselines.run import BASELINES, opencv_trajectory, run_baseline, zero_trajectory

__all__ = [
    "BASELINES",
    "FlowDepthSettings",
    "flow_depth_motions",
    "flow_depth_trajectory",
    "opencv_trajectory",
    "run_baseline",
    "zero_trajectory",
]
