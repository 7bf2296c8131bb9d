"""The error budget of a test sequence: how accurate per frame an odometer must be to reach an ATE goal.

Pure functions on trajectories (no files). Used by :mod:`paper_repro.report.budget` (``make study-budget``) to
say what limits the learned networks, in the terms the issue's goal is set in (ATE over a whole sequence)
and the terms a network is trained in (its error per frame pair).

- :func:`perturbed_trajectory`: the ground truth at the kit's estimate stamps, its relative motions perturbed
  by independent Gaussian errors per frame pair (rotation: a rotation vector of ``rotation_sigma_rad`` per
  axis; translation: ``translation_sigma_m`` per axis), integrated again.
- :func:`ate_curve`: the median ATE (and its spread over draws) of such trajectories as a function of their
  per-frame RPE, over a grid of RPE values; :func:`required_rpe` reads off where the median crosses a goal.
  Independent errors are the kind that integrates best (a random walk); a network's errors are biased and
  correlated (shrunk toward zero motion), so the RPE a curve allows is an upper bound on what a network
  may have, not a sufficient condition.
- :func:`gyro_relative_rotations`: the rotation between frames from the gyroscope alone (the samples the
  networks get, rectangle rule): the paper's IMU without any learning, a reference for what rotation it holds.
- :func:`with_rotations`: the ground-truth trajectory with its per-frame rotations replaced (e.g. by the
  gyro's), translations kept, so its ATE is what the rotation estimate alone costs.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial.transform import Rotation

from paper_repro.evaluate import absolute_trajectory_error, evaluate_trajectory, relative_pose_error
from paper_repro.geometry import (
    integrate_relative,
    interpolate_poses,
    pose_to_vector,
    relative_poses,
)
from paper_repro.imu import chained_gyro, imu_window_indices
from paper_repro.tum.files import IMUData, Trajectory

SQRT3 = math.sqrt(3.0)  # rms norm of a 3-vector of independent unit-variance components


def groundtruth_at(gt: Trajectory, timestamps_s: np.ndarray) -> Trajectory:
    """The ground truth interpolated at ``timestamps_s`` (only the stamps inside its span are kept)."""
    stamps = np.asarray(timestamps_s, dtype=np.float64)
    stamps = stamps[(stamps >= gt.timestamps_s[0]) & (stamps <= gt.timestamps_s[-1])]
    return Trajectory.from_poses(stamps, interpolate_poses(stamps, gt.timestamps_s, gt.poses))


def perturbed_trajectory(
    reference: Trajectory, rotation_sigma_rad: float, translation_sigma_m: float, rng: np.random.Generator
) -> Trajectory:
    """``reference``'s relative motions with independent Gaussian errors per pair, integrated from its first pose."""
    poses = reference.poses
    rel = relative_poses(poses)
    n = len(rel)
    noise = np.tile(np.eye(4), (n, 1, 1))
    noise[:, :3, :3] = Rotation.from_rotvec(rng.normal(0.0, rotation_sigma_rad, (n, 3))).as_matrix()
    noise[:, :3, 3] = rng.normal(0.0, translation_sigma_m, (n, 3))
    return Trajectory.from_poses(reference.timestamps_s, integrate_relative(rel @ noise, poses[0]))


@dataclasses.dataclass(frozen=True)
class ATECurve:
    """ATE against per-frame RPE for one kind of error (``"rotation"``: deg; ``"translation"``: m).

    rpe: (K,) the per-frame RPE (rms over pairs, median over draws) of each grid point, in the kind's unit.
    ate_median_m, ate_low_m, ate_high_m: (K,) median and 10th / 90th percentile ATE RMSE over the draws.
    """

    kind: str
    rpe: np.ndarray
    ate_median_m: np.ndarray
    ate_low_m: np.ndarray
    ate_high_m: np.ndarray
    draws: int


def ate_curve(
    gt: Trajectory, reference: Trajectory, kind: str, rpe_grid: np.ndarray, draws: int, rng: np.random.Generator
) -> ATECurve:
    """ATE of ``draws`` perturbed copies of ``reference`` per RPE in ``rpe_grid`` (deg or m), scored on ``gt``."""
    if kind not in ("rotation", "translation"):
        raise ValueError(f"kind must be 'rotation' or 'translation'. Received: {kind!r}")
    grid = np.asarray(rpe_grid, dtype=np.float64)
    rpe, median, low, high = [], [], [], []
    for value in grid:
        sigma = value / SQRT3
        rot_sigma = math.radians(sigma) if kind == "rotation" else 0.0
        trans_sigma = sigma if kind == "translation" else 0.0
        ates, rpes = [], []
        for _ in range(draws):
            est = perturbed_trajectory(reference, rot_sigma, trans_sigma, rng)
            ates.append(absolute_trajectory_error(gt, est).ate_rmse_m)
            # Against the reference at the same stamps, so the association is exact: the error that was put in.
            measured = relative_pose_error(reference, est)
            rpes.append(measured.rot_rmse_deg if kind == "rotation" else measured.trans_rmse_m)
        rpe.append(float(np.median(rpes)))
        median.append(float(np.median(ates)))
        low.append(float(np.percentile(ates, 10)))
        high.append(float(np.percentile(ates, 90)))
    return ATECurve(kind, np.array(rpe), np.array(median), np.array(low), np.array(high), draws)


def required_rpe(curve: ATECurve, goal_ate_m: float) -> float | None:
    """The per-frame RPE at which the curve's median ATE reaches ``goal_ate_m`` (log-log interpolation).

    None when even the grid's smallest RPE misses the goal; the grid's largest when every point meets it
    (the bound is then at least that).
    """
    ate = curve.ate_median_m
    meets = ate <= goal_ate_m
    if not meets[0]:
        return None
    if meets.all():
        return float(curve.rpe[-1])
    k = int(np.argmin(meets)) - 1  # last point meeting the goal before the first that misses it
    x0, x1 = np.log(curve.rpe[k]), np.log(curve.rpe[k + 1])
    y0, y1 = np.log(ate[k]), np.log(ate[k + 1])
    fraction = (np.log(goal_ate_m) - y0) / (y1 - y0) if y1 != y0 else 0.0
    return float(np.exp(x0 + fraction * (x1 - x0)))


def gyro_relative_rotations(
    imu: IMUData, timestamps_s: np.ndarray, samples_per_step: int
) -> tuple[Rotation, np.ndarray]:
    """Rotation between consecutive stamps from the gyro alone: the ``samples_per_step`` samples the networks get
    for each frame interval (:func:`paper_repro.imu.imu_window_indices`), chained with the rectangle rule.

    Returns the (M,) rotations and the (M,) indices ``i`` of the pairs the IMU covers (pairs it does not, e.g.
    across a ground-truth gap, are left out).
    """
    stamps = np.asarray(timestamps_s, dtype=np.float64)
    indices, covered = imu_window_indices(imu, stamps[:-1], stamps[1:], samples_per_step)
    pairs = np.flatnonzero(covered)
    dt = (stamps[pairs + 1] - stamps[pairs]) / samples_per_step
    return chained_gyro(imu.gyro_radps[indices[pairs]], dt), pairs


def with_rotations(reference: Trajectory, rotations: Rotation, pairs: np.ndarray) -> Trajectory:
    """``reference`` with the rotation of each relative motion ``pairs[k]`` replaced by ``rotations[k]``.

    Pairs not listed keep their true motion; translations are the true ones throughout.
    """
    rel = relative_poses(reference.poses)
    rel[np.asarray(pairs, dtype=int), :3, :3] = rotations.as_matrix()
    return Trajectory.from_poses(reference.timestamps_s, integrate_relative(rel, reference.poses[0]))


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
    """ATE and per-frame RPE of ``est`` on ``gt`` (:func:`paper_repro.evaluate.evaluate_trajectory`), with the
    :func:`decompose` figures beside them unless ``decomposed`` is false: one record of the validation tools."""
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
