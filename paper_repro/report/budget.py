"""The error budget of an experiment's test sequences -> ``budget.{json,md,png}`` (``make study-budget``).

For each test sequence in ``results/<experiment>/metrics.json`` that has an ATE goal (``[budget] goal_ate_m``):

- the per-frame accuracy the goal needs: ATE against per-frame RPE for independent Gaussian errors per pair
  (:func:`ate_curve`), rotation and translation errors separately, and where the median
  crosses the goal (an upper bound on a network's allowed error: its errors are biased, not independent);
- what the paper's IMU allows without learning: the gyro's own rotation between frames and the ATE of the
  true motion with those rotations;
- where each learned method stands: its per-frame RPE (from metrics.json), the gain of its motion on the true
  one, and the ATE its rotations alone and its translations alone cause
  (:func:`paper_repro.scoring.motion_scores.decompose`), median over seeds.

Every number is computed here from the trajectory files metrics.json lists and the sequence's ``imu.txt``; the
random draws come from ``[budget] seed``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import zlib
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy.spatial.transform import Rotation

from paper_repro.atomic import atomic_write_text
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.geometry import integrate_relative, relative_poses
from paper_repro.imu import IMU_FILE, chained_gyro, imu_samples_per_step, imu_window_indices
from paper_repro.paths import calibrated_method, results_dir
from paper_repro.report.record import read_metrics
from paper_repro.reproducible import save_figure
from paper_repro.scoring.motion_scores import decompose, groundtruth_at
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error, relative_pose_error
from paper_repro.tum.files import IMUData, Trajectory, read_groundtruth, read_imu, read_trajectory

log = logging.getLogger(__name__)

SQRT3 = math.sqrt(3.0)  # rms norm of a 3-vector of independent unit-variance components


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


LEARNED_ORDER = ("fused", "rgbd", "rgb", "depth", "imu")
# each network's calibrated trajectories too, where metrics.json has them (paper_repro.scoring.gains)
METHOD_ORDER = (*LEARNED_ORDER, *(calibrated_method(m) for m in LEARNED_ORDER))
DECOMPOSITION_FIELDS = (
    "ate_rmse_m",
    "ate_rotation_only_m",
    "ate_translation_only_m",
    "gain_translation",
    "gain_rotation",
)


def _curve_record(curve: ATECurve) -> dict:
    return {
        "rpe": curve.rpe.tolist(),
        "ate_median_m": curve.ate_median_m.tolist(),
        "ate_p10_m": curve.ate_low_m.tolist(),
        "ate_p90_m": curve.ate_high_m.tolist(),
        "draws": curve.draws,
    }


def _sequence_rng(seed: int, sequence: str) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(sequence.encode())])


def _median(values: list[float]) -> float:
    return float(np.median(values))


def sequence_budget(cfg: ExperimentConfig, entries: list[dict], sequence: str, goal_ate_m: float) -> dict:
    """The budget record of one test sequence from its metrics.json entries."""
    budget = cfg.budget
    zero = [e for e in entries if e["method"] == "zero"]
    if not zero:
        raise PaperReproError(f"{sequence}: metrics.json has no zero-motion entry to take the frame stamps from")
    gt = read_groundtruth(zero[0]["groundtruth"])
    reference = groundtruth_at(gt, read_trajectory(zero[0]["trajectory"]).timestamps_s)
    rng = _sequence_rng(budget.seed, sequence)
    rot_lo, rot_hi = budget.rotation_rpe_deg
    rot_grid = np.geomspace(rot_lo, rot_hi, budget.grid_points)
    trans_lo, trans_hi = budget.translation_rpe_m
    trans_grid = np.geomspace(trans_lo, trans_hi, budget.grid_points)
    log.info(
        "%s: ATE against per-frame error, %d x 2 grid points, %d draws each", sequence, len(rot_grid), budget.draws
    )
    rotation = ate_curve(gt, reference, "rotation", rot_grid, budget.draws, rng)
    translation = ate_curve(gt, reference, "translation", trans_grid, budget.draws, rng)
    record: dict = {
        "goal_ate_m": goal_ate_m,
        "frames": len(reference),
        "groundtruth": zero[0]["groundtruth"],
        "required_rpe_rot_deg": required_rpe(rotation, goal_ate_m),
        "required_rpe_trans_m": required_rpe(translation, goal_ate_m),
        "curves": {"rotation_deg": _curve_record(rotation), "translation_m": _curve_record(translation)},
        "zero_motion": {k: zero[0][k] for k in ("ate_rmse_m", "rpe_trans_m", "rpe_rot_deg")},
    }
    imu_path = Path(cfg.data.root) / sequence / IMU_FILE
    if imu_path.is_file():
        samples = imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz)
        rotations, pairs = gyro_relative_rotations(read_imu(imu_path), reference.timestamps_s, samples)
        with_gyro = with_rotations(reference, rotations, pairs)
        gyro_rot_deg = relative_pose_error(reference, with_gyro).rot_rmse_deg
        record["gyro"] = {
            "imu": str(imu_path),
            "pairs": len(pairs),
            "rpe_rot_deg": gyro_rot_deg,
            "ate_with_true_translation_m": absolute_trajectory_error(gt, with_gyro).ate_rmse_m,
        }
    methods: dict = {}
    for method in METHOD_ORDER:
        runs = [e for e in entries if e["method"] == method]
        if not runs:
            continue
        parts = [dataclasses.asdict(decompose(gt, read_trajectory(e["trajectory"]))) for e in runs]
        methods[method] = {
            "seeds": [e["seed"] for e in runs],
            "rpe_trans_m": _median([e["rpe_trans_m"] for e in runs]),
            "rpe_rot_deg": _median([e["rpe_rot_deg"] for e in runs]),
            **{field: _median([p[field] for p in parts]) for field in DECOMPOSITION_FIELDS},
            "gains_per_axis": np.median([p["gains_per_axis"] for p in parts], axis=0).tolist(),
        }
    record["methods"] = methods
    return record


def _fmt(value: float | None, scale: float = 1.0, digits: int = 2) -> str:
    return "-" if value is None else f"{value * scale:.{digits}f}"


def render_markdown(report: dict) -> str:
    lines = [
        f"# Error budget, experiment `{report['experiment']}` ({report['data_source']} data)",
        "",
        "What per-frame accuracy the ATE goal needs, what the paper's IMU gives without learning, and where the",
        "learned networks' ATE comes from. Made by `paper-repro budget` from the trajectories in metrics.json.",
        "",
        "- *needs*: the per-frame RPE (rms over pairs) at which independent Gaussian errors per pair reach the goal",
        f"  (median ATE of {report['draws']} draws; rotation and translation errors apart). A network's errors are",
        "  biased and correlated, so this is the most it may have, not enough by itself.",
        "- *gain*: least-squares gain of a network's per-pair motion on the true one (1 unbiased, 0 zero motion);",
        "  per translation axis of the camera too (x right, y down, z forward).",
        "- *ATE rot only / trans only*: the true motion with only the network's rotations, or only its translations.",
        "- *gyro*: the rotation between frames from the paper's synthetic gyro alone (sigma as configured), with the",
        "  true translation.",
        "",
    ]
    for sequence, rec in report["sequences"].items():
        zero = rec["zero_motion"]
        lines += [
            f"## {sequence} (goal ATE {rec['goal_ate_m']:.3f} m, {rec['frames']} frames)",
            "",
            f"Needs: rotation RPE <= {_fmt(rec['required_rpe_rot_deg'])} deg/frame, translation RPE <= "
            f"{_fmt(rec['required_rpe_trans_m'], 1e3, 1)} mm/frame. Zero motion: ATE {zero['ate_rmse_m']:.3f} m, "
            f"RPE {zero['rpe_trans_m'] * 1e3:.1f} mm / {zero['rpe_rot_deg']:.2f} deg.",
            "",
        ]
        if "gyro" in rec:
            g = rec["gyro"]
            lines += [
                f"Gyro alone: {g['rpe_rot_deg']:.2f} deg/frame; with the true translation, ATE "
                f"{g['ate_with_true_translation_m']:.3f} m.",
                "",
            ]
        lines += [
            "| method (median over seeds) | ATE (m) | RPE trans (mm) | RPE rot (deg) | gain trans | gain rot "
            "| gain tx / ty / tz | ATE rot only (m) | ATE trans only (m) |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for method, m in rec["methods"].items():
            lines.append(
                f"| {method} | {m['ate_rmse_m']:.3f} | {m['rpe_trans_m'] * 1e3:.1f} | {m['rpe_rot_deg']:.2f} | "
                f"{m['gain_translation']:.2f} | {m['gain_rotation']:.2f} | "
                f"{' / '.join(f'{g:.2f}' for g in m['gains_per_axis'][:3])} | {m['ate_rotation_only_m']:.3f} | "
                f"{m['ate_translation_only_m']:.3f} |"
            )
        lines.append("")
    return "\n".join(lines)


def render_figure(report: dict, path: Path) -> None:
    sequences = list(report["sequences"].items())
    fig = Figure(figsize=(4.0 * len(sequences), 6.4))
    axes = fig.subplots(2, len(sequences), squeeze=False)
    for j, (sequence, rec) in enumerate(sequences):
        for i, (kind, unit, scale, rpe_key, ate_key) in enumerate(
            (
                ("rotation_deg", "deg", 1.0, "rpe_rot_deg", "ate_rotation_only_m"),
                ("translation_m", "mm", 1e3, "rpe_trans_m", "ate_translation_only_m"),
            )
        ):
            ax = axes[i][j]
            c = rec["curves"][kind]
            x = np.asarray(c["rpe"]) * scale
            ax.fill_between(x, c["ate_p10_m"], c["ate_p90_m"], color="0.85", label="independent errors, p10-p90")
            ax.plot(x, c["ate_median_m"], color="k", linewidth=1.2, label="independent errors, median")
            ax.axhline(rec["goal_ate_m"], color="C3", linestyle="--", linewidth=1, label="goal")
            for k, (method, m) in enumerate(rec["methods"].items()):
                ax.plot(m[rpe_key] * scale, m[ate_key], "o", color=f"C{k}", label=method)
            if i == 0 and "gyro" in rec:
                g = rec["gyro"]
                ax.plot(g["rpe_rot_deg"], g["ate_with_true_translation_m"], "s", color="0.3", label="gyro alone")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(f"per-frame {kind.split('_')[0]} RPE ({unit})")
            ax.set_ylabel(f"ATE (m), {kind.split('_')[0]} error only")
            ax.set_title(sequence, fontsize=9)
            ax.grid(True, which="both", linewidth=0.3)
    axes[0][-1].legend(fontsize=6, loc="lower right")
    fig.suptitle(f"Error budget, `{report['experiment']}` ({report['data_source']} data)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110, format="png")


def make_budget(cfg: ExperimentConfig) -> Path:
    """``results/<experiment>/budget.{json,md,png}``; returns the JSON path."""
    out = results_dir(cfg)
    metrics = read_metrics(out / "metrics.json")
    goals = cfg.budget.goal_ate_m
    if not goals:
        raise PaperReproError(f"{cfg.path}: [budget] goal_ate_m is empty: no sequence to make a budget for")
    sequences = {}
    for sequence, goal in goals.items():
        entries = [e for e in metrics["entries"] if e["sequence"] == sequence]
        if not entries:
            raise PaperReproError(f"{out / 'metrics.json'}: no entries for {sequence} ([budget] goal_ate_m names it)")
        sequences[sequence] = sequence_budget(cfg, entries, sequence, goal)
    report = {
        "experiment": cfg.name,
        "data_source": metrics["data_source"],
        "metrics": str(out / "metrics.json"),
        "seed": cfg.budget.seed,
        "draws": cfg.budget.draws,
        "sequences": sequences,
    }
    atomic_write_text(out / "budget.json", json.dumps(report, indent=1) + "\n")
    atomic_write_text(out / "budget.md", render_markdown(report) + "\n")
    render_figure(report, out / "budget.png")
    return out / "budget.json"
