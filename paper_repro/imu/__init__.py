"""The IMU the paper simulates from ground truth, and what the kit does with it.

- :mod:`~paper_repro.imu.synthesis`: smoothing-spline fits of the gap-free stretches of a trajectory, and the
  specific force and body rate sampled from them with seeded noise (the model, its gaps and its errors are
  described there);
- :mod:`~paper_repro.imu.bridge`: prediction only, the samples a file lacks across short ground-truth gaps;
- :mod:`~paper_repro.imu.windows`: the samples of each frame interval, and strapdown integration for checks;
- :mod:`~paper_repro.imu.sequence`: a sequence folder's ``groundtruth.txt`` -> ``imu.txt``.
"""

from paper_repro.imu.bridge import BRIDGE_STREAM, BridgedIMU, bridge_gaps, bridge_rng
from paper_repro.imu.sequence import (
    GROUNDTRUTH_FILE,
    IMU_FILE,
    TUM_ARCHIVE_PREFIX,
    SequenceIMUSummary,
    check_imu_output,
    sequence_name,
    write_sequence_imu,
)
from paper_repro.imu.synthesis import (
    MIN_SEGMENT_POSES,
    SmoothSegment,
    TrajectoryTooShortError,
    add_noise,
    fit_segment,
    fit_trajectory,
    gap_free_segments,
    ideal_imu,
    segment_sample_times,
    sequence_rng,
    synthesize_imu,
)
from paper_repro.imu.windows import (
    IMUWindowError,
    chained_gyro,
    imu_covers,
    imu_samples_per_step,
    imu_window,
    imu_window_indices,
    imu_windows,
    integrate_imu,
)

__all__ = [
    "BRIDGE_STREAM",
    "GROUNDTRUTH_FILE",
    "IMU_FILE",
    "MIN_SEGMENT_POSES",
    "TUM_ARCHIVE_PREFIX",
    "BridgedIMU",
    "IMUWindowError",
    "SequenceIMUSummary",
    "SmoothSegment",
    "TrajectoryTooShortError",
    "add_noise",
    "bridge_gaps",
    "bridge_rng",
    "chained_gyro",
    "fit_segment",
    "fit_trajectory",
    "gap_free_segments",
    "ideal_imu",
    "imu_covers",
    "imu_window",
    "imu_window_indices",
    "imu_samples_per_step",
    "imu_windows",
    "integrate_imu",
    "segment_sample_times",
    "sequence_name",
    "sequence_rng",
    "synthesize_imu",
    "check_imu_output",
    "write_sequence_imu",
]
