"""Trajectory metrics on the TUM RGB-D protocol (Sturm et al. 2012).

ATE: associate estimate and ground truth stamps (TUM ``associate.py``, 0.02 s), align the estimated
positions to the ground truth with a rigid transform without scale (Horn / Umeyama; evo does the math),
report the RMSE of the remaining translational differences.

RPE: on the same associated pairs, the error of the relative motion over a fixed step, either one frame
(``*_per_frame``, the default ``rpe_trans_m`` / ``rpe_rot_deg``) or one second (``*_per_s``), as the RMSE
of translation (metres) and rotation angle (degrees). RPE needs no alignment.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from evo.core.geometry import GeometryException, umeyama_alignment

from paper_repro.errors import PaperReproError
from paper_repro.geometry import invert, rotation_angle_rad
from paper_repro.tum.associate import associate
from paper_repro.tum.files import Trajectory

MIN_PAIRS = 3  # a rigid alignment in 3-D needs three non-collinear points


@dataclasses.dataclass(frozen=True)
class Alignment:
    """The rigid transform that maps estimated positions onto ground truth: ``p_gt ~ R p_est + t``."""

    rotation: np.ndarray  # (3, 3)
    translation_m: np.ndarray  # (3,)

    def apply(self, positions_xyz_m: np.ndarray) -> np.ndarray:
        return positions_xyz_m @ self.rotation.T + self.translation_m

    @property
    def matrix(self) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation_m
        return m


@dataclasses.dataclass(frozen=True)
class ATEResult:
    ate_rmse_m: float
    ate_mean_m: float
    ate_median_m: float
    ate_max_m: float
    n_pairs: int
    pairs: np.ndarray  # (K, 2) indices [gt, est]
    alignment: Alignment
    gt_positions_xyz_m: np.ndarray  # (K, 3) associated ground truth
    est_positions_aligned_xyz_m: np.ndarray  # (K, 3) associated estimate after alignment
    errors_m: np.ndarray  # (K,)


def associate_trajectories(gt: Trajectory, est: Trajectory, max_diff_s: float = 0.02) -> np.ndarray:
    """(K, 2) index pairs [gt, est] associated on TUM's rules; raises if fewer than three."""
    pairs = associate(gt.timestamps_s, est.timestamps_s, max_difference_s=max_diff_s)
    if len(pairs) < MIN_PAIRS:
        raise PaperReproError(
            f"only {len(pairs)} of {len(est)} estimated poses have a ground-truth pose within {max_diff_s} s "
            f"(estimate spans {_span(est)}, ground truth spans {_span(gt)}); expected at least {MIN_PAIRS}"
        )
    return pairs


def _span(traj: Trajectory) -> str:
    if len(traj) == 0:
        return "nothing"
    return f"{traj.timestamps_s[0]:.3f}..{traj.timestamps_s[-1]:.3f} s"


def _kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation and translation with ``target ~ R source + t``, valid for degenerate sets."""
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    u, _, vt = np.linalg.svd((target - mu_t).T @ (source - mu_s))
    s = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s[2, 2] = -1
    rotation = u @ s @ vt
    return rotation, mu_t - rotation @ mu_s


def absolute_trajectory_error(gt: Trajectory, est: Trajectory, max_diff_s: float = 0.02) -> ATEResult:
    """ATE on TUM's protocol. See the module docstring."""
    pairs = associate_trajectories(gt, est, max_diff_s)
    gt_xyz = gt.positions_xyz_m[pairs[:, 0]]
    est_xyz = est.positions_xyz_m[pairs[:, 1]]
    try:
        rotation, translation, _ = umeyama_alignment(est_xyz.T, gt_xyz.T, with_scale=False)
    except GeometryException:
        # evo refuses degenerate point sets (a zero-motion estimate, a straight line). Any rotation from
        # the SVD solution is then one of the equally good rigid fits, so the RMSE is still well defined.
        rotation, translation = _kabsch(est_xyz, gt_xyz)
    alignment = Alignment(np.asarray(rotation), np.asarray(translation).reshape(3))
    aligned = alignment.apply(est_xyz)
    errors = np.linalg.norm(aligned - gt_xyz, axis=1)
    return ATEResult(
        ate_rmse_m=float(np.sqrt(np.mean(errors**2))),
        ate_mean_m=float(errors.mean()),
        ate_median_m=float(np.median(errors)),
        ate_max_m=float(errors.max()),
        n_pairs=len(pairs),
        pairs=pairs,
        alignment=alignment,
        gt_positions_xyz_m=gt_xyz,
        est_positions_aligned_xyz_m=aligned,
        errors_m=errors,
    )


@dataclasses.dataclass(frozen=True)
class RPEResult:
    trans_rmse_m: float
    rot_rmse_deg: float
    n_pairs: int


def relative_pose_error(
    gt: Trajectory, est: Trajectory, *, delta_s: float | None = None, max_diff_s: float = 0.02
) -> RPEResult:
    """RPE over one associated frame (``delta_s=None``) or over ``delta_s`` seconds."""
    pairs = associate_trajectories(gt, est, max_diff_s)
    gt_poses = gt.poses[pairs[:, 0]]
    est_poses = est.poses[pairs[:, 1]]
    stamps = est.timestamps_s[pairs[:, 1]]
    if delta_s is None:
        i = np.arange(len(pairs) - 1)
        j = i + 1
    else:
        # For each stamp, the associated stamp closest to delta_s later (TUM evaluate_rpe's rule).
        target = stamps + delta_s
        j = np.clip(np.searchsorted(stamps, target), 1, len(stamps) - 1)
        left_closer = np.abs(stamps[j - 1] - target) < np.abs(stamps[j] - target)
        j = np.where(left_closer, j - 1, j)
        i = np.arange(len(stamps))
        keep = (target <= stamps[-1]) & (j > i)
        i, j = i[keep], j[keep]
    if len(i) == 0:
        raise PaperReproError(
            f"the trajectory spans {stamps[-1] - stamps[0]:.3f} s, too short for an RPE over {delta_s} s"
        )
    gt_rel = invert(gt_poses[i]) @ gt_poses[j]
    est_rel = invert(est_poses[i]) @ est_poses[j]
    err = invert(gt_rel) @ est_rel
    trans = np.linalg.norm(err[:, :3, 3], axis=1)
    rot = np.degrees(rotation_angle_rad(err))
    return RPEResult(float(np.sqrt(np.mean(trans**2))), float(np.sqrt(np.mean(rot**2))), len(i))


def evaluate_trajectory(gt: Trajectory, est: Trajectory, max_diff_s: float = 0.02) -> dict[str, float | int]:
    """ATE and RPE (per frame and per second) as a flat dictionary of named, unit-suffixed numbers."""
    ate = absolute_trajectory_error(gt, est, max_diff_s)
    per_frame = relative_pose_error(gt, est, max_diff_s=max_diff_s)
    metrics: dict[str, float | int] = {
        "ate_rmse_m": ate.ate_rmse_m,
        "ate_mean_m": ate.ate_mean_m,
        "ate_median_m": ate.ate_median_m,
        "ate_max_m": ate.ate_max_m,
        "n_pairs": ate.n_pairs,
        "n_estimated": len(est),
        "rpe_trans_m": per_frame.trans_rmse_m,
        "rpe_rot_deg": per_frame.rot_rmse_deg,
        "max_diff_s": max_diff_s,
    }
    duration = est.timestamps_s[ate.pairs[-1, 1]] - est.timestamps_s[ate.pairs[0, 1]]
    if duration >= 1.0:
        per_second = relative_pose_error(gt, est, delta_s=1.0, max_diff_s=max_diff_s)
        metrics["rpe_trans_m_per_s"] = per_second.trans_rmse_m
        metrics["rpe_rot_deg_per_s"] = per_second.rot_rmse_deg
    return metrics
