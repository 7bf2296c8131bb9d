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

Modules: :mod:`~.run` (``predict`` over trained runs, ``odometry`` on any folder), :mod:`~.calibrate` (the gains of
each network fitted on the validation sequences). Running a network over a sequence is
:mod:`paper_repro.scoring.sequence_estimate`, below both this package and :mod:`paper_repro.train`.
"""

from paper_repro.predict.run import (
    PredictResult,
    load_model_file,
    model_config_path,
    predict,
    predict_trained,
    run_odometry,
)

__all__ = [
    "PredictResult",
    "load_model_file",
    "model_config_path",
    "predict",
    "predict_trained",
    "run_odometry",
]
