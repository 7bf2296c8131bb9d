"""Figure 5: per test sequence, the estimated trajectory against ground truth (left) and the scene
reconstructed from the depth maps and the estimated poses (right), as in the paper.

Left: ground truth in black, the estimate in blue after TUM's rigid alignment, and every associated pair
joined by a red segment (the longer the segment, the larger the error). Right: the coloured point cloud
of every k-th frame, back-projected with the aligned estimated poses and voxel-downsampled; the same
cloud is written as ``pointclouds/<sequence>.ply``.
"""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib
import numpy as np

from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.methods import config_mapping, method_group, method_title
from paper_repro.paths import method_name, results_dir, trajectory_dir
from paper_repro.report.point_cloud import backproject, voxel_downsample, write_ply
from paper_repro.report.record import read_metrics
from paper_repro.reproducible import save_figure
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error
from paper_repro.tum.associate import associate
from paper_repro.tum.files import Trajectory, read_frame_list, read_groundtruth, read_trajectory
from paper_repro.tum.images import load_depth, load_rgb
from paper_repro.tum.layout import sequence_camera, sequence_dir

matplotlib.use("Agg")  # before pyplot: the figure is written to files, never shown
import matplotlib.pyplot as plt  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection  # noqa: E402

_logger = logging.getLogger(__name__)


def _aligned_poses(gt: Trajectory, est: Trajectory, max_diff_s: float):
    ate = absolute_trajectory_error(gt, est, max_diff_s)
    return ate, ate.alignment.matrix @ est.poses


def reconstruct_sequence(folder: Path, est_stamps_s: np.ndarray, poses: np.ndarray, fig_cfg, camera):
    """Points (N, 3) and colours (N, 3) of every k-th estimated frame, voxel-downsampled."""
    rgb = read_frame_list(folder / "rgb.txt")
    depth = read_frame_list(folder / "depth.txt")
    frames = associate(rgb.timestamps_s, depth.timestamps_s, max_difference_s=0.02)
    # Estimated stamps are the RGB stamps of the frames the method used (written to the microsecond).
    match = associate(est_stamps_s, rgb.timestamps_s[frames[:, 0]], max_difference_s=1e-4)
    points, colours = [], []
    for i, j in match[:: fig_cfg.every_k_frames]:
        ri, di = frames[j]
        p, c = backproject(
            load_depth(folder / depth.files[di]),
            load_rgb(folder / rgb.files[ri]),
            camera,
            poses[i],
            pixel_step=fig_cfg.pixel_step,
            max_depth_m=fig_cfg.max_depth_m,
        )
        points.append(p)
        colours.append(c)
    if not points:
        raise PaperReproError(f"{folder}: no estimated pose matches a frame of rgb.txt; is it the right sequence?")
    return voxel_downsample(np.concatenate(points), np.concatenate(colours), fig_cfg.voxel_m)


def _set_equal_3d(ax, xyz: np.ndarray, percentile: float = 0.0) -> None:
    """Equal scales on all three axes around the points (ignoring ``percentile`` % outliers on each side)."""
    lo = np.percentile(xyz, percentile, axis=0)
    hi = np.percentile(xyz, 100 - percentile, axis=0)
    centre = (hi + lo) / 2
    radius = max(float((hi - lo).max()) / 2 * 1.05, 1e-3)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - radius, c + radius)
    ax.set_box_aspect((1, 1, 1))


def median_seed(cfg: ExperimentConfig, split: str, sequence: str, method: str) -> int:
    """The seed whose ATE is the median of ``method``'s seeds in metrics.json (the lower one of an even count), so
    the figure shows a typical run, not the best; the first configured seed when there is no metrics.json."""
    path = results_dir(cfg) / "metrics.json"
    if not path.is_file():
        return cfg.train.seeds[0]
    entries = [
        e
        for e in read_metrics(path)["entries"]
        if (e["split"], e["sequence"], e["method"]) == (split, sequence, method) and e.get("seed") is not None
    ]
    if not entries:
        return cfg.train.seeds[0]
    ranked = sorted(entries, key=lambda e: e["ate_rmse_m"])
    return int(ranked[(len(ranked) - 1) // 2]["seed"])


def make_figure5(cfg: ExperimentConfig) -> list[Path]:
    """Draw Figure 5 for the experiment's test sequences; returns the PNG, PDF and PLY paths."""
    fig_cfg = cfg.figure5
    rows = [(split, seq) for split, s in cfg.splits.items() for seq in s.test]
    out = results_dir(cfg)
    fig = plt.figure(figsize=(11, 4.6 * len(rows)))
    written = []
    rng = np.random.default_rng(fig_cfg.seed)
    # What the figure shows, by the name Table II gives it: the paper's network only where it is exactly that
    title = method_title(fig_cfg.method, config_mapping(cfg))
    group = method_group(fig_cfg.method, config_mapping(cfg)).split(" (")[0]
    for k, (split, sequence) in enumerate(rows):
        seed = median_seed(cfg, split, sequence, fig_cfg.method)
        path = trajectory_dir(cfg, split, sequence) / f"{method_name(fig_cfg.method, seed)}.txt"
        if not path.is_file():
            raise PaperReproError(f"{path}: not found; run `make predict` first (Figure 5 shows {fig_cfg.method})")
        folder = sequence_dir(cfg.data.root, sequence)
        gt = read_groundtruth(folder / "groundtruth.txt")
        est = read_trajectory(path)
        ate, poses = _aligned_poses(gt, est, cfg.evaluate.max_diff_s)
        _logger.info(f"figure 5: {sequence}: reconstructing from {len(est)} estimated poses")
        points, colours = reconstruct_sequence(
            folder, est.timestamps_s, poses, fig_cfg, sequence_camera(folder, sequence)
        )
        ply = out / "pointclouds" / f"{sequence}.ply"
        written.append(write_ply(ply, points, colours))

        label = f"{sequence} ({cfg.data.source}), {title}, {group}, seed {seed}" + (
            f" (median of {len(cfg.train.seeds)} seeds)" if len(cfg.train.seeds) > 1 else ""
        )
        ax = fig.add_subplot(len(rows), 2, 2 * k + 1, projection="3d")
        g, e = ate.gt_positions_xyz_m, ate.est_positions_aligned_xyz_m
        ax.add_collection3d(Line3DCollection(np.stack([g, e], axis=1), colors="red", linewidths=0.5, alpha=0.6))
        ax.plot(
            *gt.positions_xyz_m[(gt.timestamps_s >= est.timestamps_s[0]) & (gt.timestamps_s <= est.timestamps_s[-1])].T,
            color="black",
            linewidth=1.2,
            label="ground truth",
        )
        ax.plot(*e.T, color="tab:blue", linewidth=1.6, label=f"estimate: {title}", zorder=5)
        _set_equal_3d(ax, np.vstack([g, e]))
        ax.set_title(f"{label}\nATE RMSE {ate.ate_rmse_m:.3f} m over {ate.n_pairs} poses", fontsize=10)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.legend(loc="upper left", fontsize=8)

        ax2 = fig.add_subplot(len(rows), 2, 2 * k + 2, projection="3d")
        show = rng.permutation(len(points))[: fig_cfg.max_plot_points]
        ax2.scatter(
            *points[show].T,
            c=colours[show] / 255.0,
            s=fig_cfg.point_size,
            linewidths=0,
            depthshade=False,
            rasterized=True,
        )
        _set_equal_3d(ax2, points[show], percentile=2.0)
        ax2.view_init(elev=fig_cfg.view_elevation_deg, azim=fig_cfg.view_azimuth_deg)
        ax2.set_title(
            f"reconstruction from the estimated poses\n{len(points):,} points ({fig_cfg.voxel_m * 100:g} cm voxels)",
            fontsize=10,
        )
        ax2.set_axis_off()
    fig.suptitle(
        f"Figure 5 (experiment {cfg.name}, {cfg.data.source} data): estimate vs ground truth, reconstruction",
        fontsize=12,
    )
    fig.tight_layout()
    for suffix in ("png", "pdf"):
        target = out / f"figure5.{suffix}"
        save_figure(fig, target, dpi=fig_cfg.dpi, format=suffix)  # no CreationDate in the PDF: same bytes
        written.append(target)
    plt.close(fig)
    return written
