"""``check_experiment``: checks 1-5 of :mod:`paper_repro.report.check` on an experiment's outputs after a full run,
the artifacts included (OpenCV reads the figure, trimesh the point clouds).

Apart from :mod:`~paper_repro.report.check` so that ``check --committed`` (a fresh clone, no data) loads
neither.
"""

from __future__ import annotations

import csv
import logging
from pathlib import Path

import cv2
import trimesh

from paper_repro.config import ExperimentConfig, load_experiment
from paper_repro.paths import results_dir
from paper_repro.report.check import (
    CheckFailed,
    check_claims,
    check_network_columns,
    check_splits,
    recompute,
    require,
)
from paper_repro.report.record import read_metrics
from paper_repro.tum.files import Trajectory, read_groundtruth, read_trajectory
from paper_repro.tum.trajectories import TrajectoryLookup

_logger = logging.getLogger(__name__)


def check_artifacts(out: Path, record: dict) -> None:
    for name in ("table2.md", "table2.csv", "table2.tex", "figure5.png", "figure5.pdf", "config.toml"):
        require((out / name).is_file(), f"{out / name}: missing")
    require("Table II" in (out / "table2.md").read_text(), f"{out / 'table2.md'}: no Table II heading")
    with open(out / "table2.csv", newline="") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))  # "#": the notes above
    require(len(rows) >= 1 and "fused_median_m" in rows[0], f"{out / 'table2.csv'}: expected rows with fused_median_m")
    require(r"\begin{tabular}" in (out / "table2.tex").read_text(), f"{out / 'table2.tex'}: no tabular")
    image = cv2.imread(str(out / "figure5.png"))
    require(image is not None and min(image.shape[:2]) > 200, f"{out / 'figure5.png'}: not a readable figure")
    require((out / "figure5.pdf").read_bytes()[:5] == b"%PDF-", f"{out / 'figure5.pdf'}: not a PDF")
    load_experiment(out / "config.toml")
    clouds = sorted((out / "pointclouds").glob("*.ply"))
    require(len(clouds) >= 1, f"{out / 'pointclouds'}: no .ply point cloud")
    for ply in clouds:
        cloud = trimesh.load(ply)
        if not isinstance(cloud, trimesh.PointCloud | trimesh.Trimesh):
            raise CheckFailed(f"{ply}: not a point cloud (loads as {type(cloud).__name__})")
        require(len(cloud.vertices) > 100, f"{ply}: only {len(cloud.vertices)} points")
    for entry in record["entries"]:
        read_trajectory(entry["trajectory"])
    _logger.info(
        "ok: %s",
        f"artifacts in {out} exist and parse ({len(record['entries'])} trajectories, {len(clouds)} point clouds)",
    )


def check_experiment(cfg: ExperimentConfig, lookup: TrajectoryLookup | None = None) -> None:
    """Checks 1-5 of the module docstring on the experiment's outputs under results/ (``lookup``: where the split
    check finds the ``tum:<id>`` trajectories)."""
    check_splits(cfg, lookup)
    out = results_dir(cfg)
    record = read_metrics(out / "metrics.json")
    check_artifacts(out, record)
    groundtruths: dict[str, Trajectory] = {}  # one read per sequence, not per method
    for entry in record["entries"]:
        path = entry["groundtruth"]
        if path not in groundtruths:
            groundtruths[path] = read_groundtruth(path)
        recompute(entry, groundtruths[path])
    _logger.info("ok: %s", f"all {len(record['entries'])} metrics.json entries recompute from their trajectory files")
    check_claims(cfg, record)
    check_network_columns(cfg, record)
