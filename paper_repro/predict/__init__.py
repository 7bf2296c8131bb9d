"""Running a trained pose network over a whole test sequence and writing its trajectory.

The estimate covers every 10 Hz frame with colour and depth (issue 14: TUM scores an estimate of the whole
sequence at the frames that have ground truth; ground truth enters only the targets and the scoring). The
sequence's frame pairs are cut into windows of the training length that cover every pair exactly once
(:meth:`paper_repro.data.SequenceSamples.cover_windows`); the predicted relative poses are integrated from the
identity at the first frame (no ground truth enters the estimate) and written as a TUM trajectory at the frame
stamps to ``results/<experiment>/trajectories/<split>/<sequence>/<method>.txt``. The visual networks run
straight through ground-truth gaps; only where the image stream itself breaks does the estimate hold its pose.

The IMU networks (imu, fused) where the ground truth, hence the synthesised IMU, has a gap: gaps up to
``imu.bridge_max_gap_s`` get IMU synthesised from the motion interpolated across them
(:func:`paper_repro.imu.bridge_gaps`); the pairs still without IMU are handed to the split's rgbd network
(``fallback_model``). What was bridged and handed over is written to a sidecar ``<method>.coverage.json`` and
summarised in the trajectory's header.

Modules: :mod:`~.relative` (a network's per-pair poses over windows or streamed, under a dtype policy),
:mod:`~.sequence` (one sequence's estimate, fallback and coverage record), :mod:`~.run` (``predict`` over
trained runs, ``odometry`` on any folder).
"""

from paper_repro.predict.relative import (
    inference_model,
    inference_policy,
    predict_relative,
    stream_relative,
    trajectory_from_relative,
)
from paper_repro.predict.run import (
    PredictResult,
    load_model_file,
    model_config_path,
    predict,
    predict_trained,
    run_odometry,
)
from paper_repro.predict.sequence import (
    SequencePrediction,
    coverage_path,
    pairs_without_imu,
    predict_sequence,
    predicted_trajectory,
    prediction_source,
    sequence_source,
    write_prediction,
)

__all__ = [
    "PredictResult",
    "SequencePrediction",
    "coverage_path",
    "inference_model",
    "inference_policy",
    "load_model_file",
    "model_config_path",
    "pairs_without_imu",
    "predict",
    "predict_relative",
    "predict_sequence",
    "predict_trained",
    "predicted_trajectory",
    "prediction_source",
    "run_odometry",
    "sequence_source",
    "stream_relative",
    "trajectory_from_relative",
    "write_prediction",
]
