"""Scores of an estimated trajectory against the ground truth, beyond ATE and RPE: where its ATE comes from.

Pure functions on trajectories (no files), used by the reports (:mod:`paper_repro.report.budget`), the
calibration (:mod:`paper_repro.predict.calibrate`) and the validation tools.

- :func:`decompose`: the gain of the estimated per-pair motion on the true one, and the ATE its rotations alone
  and its translations alone cause (:class:`MotionDecomposition`);
- :func:`paired_motions`: an estimate and the ground truth at its stamps, with both per-pair motions;
- :func:`fitted_translation_scale`, :func:`with_translation_scale`: the constant correction of a shrunk
  translation, and the estimate so corrected;
- :func:`trajectory_scores`, :func:`zero_motion_scores`, :func:`score_line`: one record (and its line) of the
  validation tools.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from paper_repro.geometry import (
    integrate_relative,
    interpolate_poses,
    pose_to_vector,
    relative_poses,
)
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error, evaluate_trajectory
from paper_repro.tum.files import Trajectory


def groundtruth_at(gt: Trajectory, timestamps_s: np.ndarray) -> Trajectory:
    """The ground truth interpolated at ``timestamps_s`` (only the stamps inside its span are kept)."""
    stamps = np.asarray(timestamps_s, dtype=np.float64)
    stamps = stamps[(stamps >= gt.timestamps_s[0]) & (stamps <= gt.timestamps_s[-1])]
    return Trajectory.from_poses(stamps, interpolate_poses(stamps, gt.timestamps_s, gt.poses))


@dataclasses.dataclass(frozen=True)
class MotionDecomposition:
    """Where an estimate's ATE comes from, against the ground truth at its own stamps.

    gain_translation, gain_rotation: least-squares gain of the estimated per-pair motion on the true one
    (``sum(est . true) / sum(true . true)`` over the translation or rotation-vector components): 1 for an
    unbiased estimate, 0 for zero motion, below 1 for one shrunk toward zero motion.
    gains_per_axis: the same gain per component ``[tx ty tz r1 r2 r3]`` (camera axes: x right, y down, z forward).
    ate_rotation_only_m: ATE of the true motions with the estimate's rotations (its translation error removed).
    ate_translation_only_m: ATE of the true motions with the estimate's translations (its rotation error removed).
    """

    ate_rmse_m: float
    ate_rotation_only_m: float
    ate_translation_only_m: float
    gain_translation: float
    gain_rotation: float
    gains_per_axis: tuple[float, ...]


def paired_motions(gt: Trajectory, est: Trajectory) -> tuple[Trajectory, Trajectory, np.ndarray, np.ndarray]:
    """``est`` cut to the ground truth's span, the ground truth at its stamps, and both per-pair motions (4x4)."""
    inside = (est.timestamps_s >= gt.timestamps_s[0]) & (est.timestamps_s <= gt.timestamps_s[-1])
    est = est.slice(inside)
    reference = groundtruth_at(gt, est.timestamps_s)
    return est, reference, relative_poses(est.poses), relative_poses(reference.poses)


def decompose(gt: Trajectory, est: Trajectory) -> MotionDecomposition:
    """:class:`MotionDecomposition` of ``est`` (its poses inside the ground truth's span) scored on ``gt``."""
    est, reference, est_rel, true_rel = paired_motions(gt, est)
    est_vec, true_vec = pose_to_vector(est_rel), pose_to_vector(true_rel)

    def gain(columns: slice) -> float:
        return float(np.sum(est_vec[:, columns] * true_vec[:, columns]) / np.sum(true_vec[:, columns] ** 2))

    def ate_of(rel: np.ndarray) -> float:
        poses = integrate_relative(rel, reference.poses[0])
        return absolute_trajectory_error(gt, Trajectory.from_poses(reference.timestamps_s, poses)).ate_rmse_m

    rotation_only = true_rel.copy()
    rotation_only[:, :3, :3] = est_rel[:, :3, :3]
    translation_only = true_rel.copy()
    translation_only[:, :3, 3] = est_rel[:, :3, 3]
    return MotionDecomposition(
        ate_rmse_m=absolute_trajectory_error(gt, est).ate_rmse_m,
        ate_rotation_only_m=ate_of(rotation_only),
        ate_translation_only_m=ate_of(translation_only),
        gain_translation=gain(slice(0, 3)),
        gain_rotation=gain(slice(3, 6)),
        gains_per_axis=tuple(gain(slice(i, i + 1)) for i in range(6)),
    )


def with_translation_scale(est: Trajectory, scale: float) -> Trajectory:
    """``est`` with every per-pair translation multiplied by ``scale`` and its rotations kept, integrated again from
    its first pose: what a constant correction of a shrunk translation would give."""
    rel = relative_poses(est.poses)
    rel[:, :3, 3] *= scale
    return Trajectory.from_poses(est.timestamps_s, integrate_relative(rel, est.poses[0]))


def fitted_translation_scale(gt: Trajectory, est: Trajectory) -> float:
    """The least-squares scale of ``est``'s per-pair translations onto the true ones at its stamps inside the ground
    truth: ``sum(est . true) / sum(est . est)``, the ``s`` minimising ``sum |s est - true|^2``. 1 for the true motion,
    2 for the true motion halved; unlike :attr:`MotionDecomposition.gain_translation` (the regression of the estimate
    on the truth), it is the correction an estimate needs."""
    _, _, est_rel, true_rel = paired_motions(gt, est)
    est_t, true_t = est_rel[:, :3, 3], true_rel[:, :3, 3]
    return float(np.sum(est_t * true_t) / np.sum(est_t**2))


SCORE_KEYS = ("ate_rmse_m", "rpe_trans_m", "rpe_rot_deg")


def trajectory_scores(gt: Trajectory, est: Trajectory, *, decomposed: bool = True) -> dict:
    """ATE and per-frame RPE of ``est`` on ``gt`` (:func:`paper_repro.scoring.trajectory_errors.evaluate_trajectory`),
    with the :func:`decompose` figures beside them unless ``decomposed`` is false: one record of the validation
    tools."""
    metrics = evaluate_trajectory(gt, est)
    out = {k: metrics[k] for k in SCORE_KEYS}
    if decomposed:
        out.update({k: v for k, v in dataclasses.asdict(decompose(gt, est)).items() if k != "ate_rmse_m"})
    return out


def zero_motion_scores(gt: Trajectory, timestamps_s: np.ndarray) -> dict:
    """:func:`trajectory_scores` (not decomposed) of zero motion at ``timestamps_s``: the validation tools' floor."""
    zero = Trajectory.from_poses(timestamps_s, np.tile(np.eye(4), (len(timestamps_s), 1, 1)))
    return trajectory_scores(gt, zero, decomposed=False)


def score_line(scores: dict) -> str:
    """One line of a :func:`trajectory_scores` record: ATE, per-frame RPE, and the translation gain if it has one."""
    gain = f", translation gain {scores['gain_translation']:.2f}" if "gain_translation" in scores else ""
    return (
        f"ATE {scores['ate_rmse_m']:.3f} m, RPE {scores['rpe_trans_m'] * 1e3:.1f} mm "
        f"/ {scores['rpe_rot_deg']:.2f} deg{gain}"
    )
