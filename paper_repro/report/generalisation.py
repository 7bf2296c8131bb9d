"""``paper-repro generalisation``: per-frame RPE of every trained network on its training, validation and test
sequences beside zero motion's -> ``results/<experiment>/generalisation.{json,md}``.

A network that beats zero motion on its training rooms and loses to it on new ones has memorised its rooms; one
that beats it on validation and test rooms measures motion. See :mod:`paper_repro.scoring.pair_rpe`.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from paper_repro.atomic import atomic_write_text, sha256_file
from paper_repro.config import ROLES, load_experiment
from paper_repro.errors import PaperReproError
from paper_repro.modalities import MODALITIES
from paper_repro.paths import results_dir
from paper_repro.predict import model_config_path, run_odometry
from paper_repro.scoring.gains import CALIBRATED_HEADER, calibrated_trajectory, calibration_path, read_model_calibration
from paper_repro.scoring.pair_rpe import generalisation_report
from paper_repro.scoring.shipped_weights import trained_model_path
from paper_repro.scoring.trajectory_errors import evaluate_trajectory
from paper_repro.tum.files import Trajectory, read_groundtruth, read_trajectory, write_trajectory
from paper_repro.user_files import (
    MODEL_CALIBRATION,
    MODEL_CONFIG,
    check_odometry_output,
    check_output,
    has_header_line,
    has_json_keys,
    sequence_inputs,
)

_logger = logging.getLogger(__name__)


def write_generalisation(cfg, splits, seeds, modalities=None, json_path: Path | None = None) -> tuple[Path, dict]:
    """Measure every trained (split, modality, seed) of ``cfg``; write the JSON and a markdown summary beside it."""
    reports = []
    for split in splits:
        for modality in modalities or MODALITIES:
            sources: dict = {}  # each sequence's inputs of this modality, built once for all its seeds
            for seed in seeds:
                if not trained_model_path(cfg, split, modality, seed).is_file():
                    if modalities:
                        raise PaperReproError(f"no trained {modality} model of split {split}, seed {seed}")
                    continue
                _logger.info(f"generalisation: {split} {modality} seed {seed}")
                reports.append(generalisation_report(cfg, split, modality, seed, sources=sources))
    if not reports:
        raise PaperReproError(f"no trained model under {cfg.train.runs_root}/{cfg.name}/; train first")
    record = {
        "experiment": cfg.name,
        "data_source": cfg.data.source,
        "metric": "per-frame RPE (RMSE over all frame pairs at data.frame_rate_hz) of the network and of zero motion",
        "reports": reports,
        "summary": summarise(reports),
    }
    path = Path(json_path) if json_path else results_dir(cfg) / "generalisation.json"
    atomic_write_text(path, json.dumps(record, indent=1) + "\n")
    atomic_write_text(path.with_suffix(".md"), format_generalisation(record) + "\n")
    return path, record


def summarise(reports: list[dict]) -> list[dict]:
    """Per (split, modality, role): median over seeds and sequences of the ratio RPE / zero motion's RPE."""
    groups: dict[tuple, dict[str, list[float]]] = {}
    for r in reports:
        for role in ROLES:
            for m in r["roles"].get(role, {}).values():
                g = groups.setdefault((r["split"], r["modality"], role), {"t": [], "r": []})
                g["t"].append(m["rpe_trans_m"] / m["zero_rpe_trans_m"])
                g["r"].append(m["rpe_rot_deg"] / m["zero_rpe_rot_deg"])
    return [
        {
            "split": split,
            "modality": modality,
            "role": role,
            "trans_ratio_median": float(np.median(g["t"])),
            "trans_ratio_max": float(np.max(g["t"])),
            "rot_ratio_median": float(np.median(g["r"])),
            "rot_ratio_max": float(np.max(g["r"])),
            "n": len(g["t"]),
        }
        for (split, modality, role), g in groups.items()
    ]


def format_generalisation(record: dict) -> str:
    lines = [
        f"# Per-frame RPE against zero motion, experiment `{record['experiment']}` ({record['data_source']} data)",
        "",
        "Ratio = the network's per-frame RPE / zero motion's on the same frame pairs (below 1: it measures motion).",
        "Median [max] over seeds and the role's sequences.",
        "",
        "| split | modality | train trans | train rot | validation trans | validation rot | test trans | test rot |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    table: dict[tuple, dict] = {}
    for s in record["summary"]:
        table.setdefault((s["split"], s["modality"]), {})[s["role"]] = s
    for (split, modality), roles in table.items():
        cells = []
        for role in ROLES:
            s = roles.get(role)
            for key in ("trans", "rot"):
                cells.append("–" if s is None else f"{s[key + '_ratio_median']:.2f} [{s[key + '_ratio_max']:.2f}]")
        lines.append(f"| {split} | {modality} | " + " | ".join(cells) + " |")
    lines += ["", "Per sequence (mm and degrees per frame; zero motion in brackets):", ""]
    for r in record["reports"]:
        for role in ROLES:
            for name, m in r["roles"].get(role, {}).items():
                lines.append(
                    f"- {r['split']} {r['modality']} seed {r['seed']} {role} {name}: "
                    f"{m['rpe_trans_m'] * 1000:.1f} mm [{m['zero_rpe_trans_m'] * 1000:.1f}], "
                    f"{m['rpe_rot_deg']:.2f} deg [{m['zero_rpe_rot_deg']:.2f}]"
                )
    return "\n".join(lines)


UNSEEN_HEADING = "# Shipped networks on an unseen sequence"  # the first line of <sequence>.md
ZERO_HEADER = "zero motion on the same frames"  # the header of zero.txt


def _unseen_outputs(model_files: list[Path], folder: Path, out_dir: Path) -> list[dict]:
    """Per model: its tag (``<split>-<modality>-seed<k>``), trajectory, calibrated trajectory and fallback."""
    outputs: list[dict] = []
    seen: dict[str, Path] = {}
    for model in map(Path, model_files):
        run = model.parent  # .../<split>/<modality>/seed<k>/model.keras
        tag = f"{run.parent.parent.name}-{run.parent.name}-{run.name}"
        if tag in seen:
            raise PaperReproError(
                f"{model}: its trajectory {tag}.txt would replace that of {seen[tag]} (both are {tag}); "
                "run them into separate --out folders"
            )
        seen[tag] = model
        fallback = run.parent.parent / "rgbd" / run.name / "model.keras"
        outputs.append(
            {
                "model": model,
                "tag": tag,
                "trajectory": out_dir / folder.name / f"{tag}.txt",
                "calibrated": out_dir / folder.name / f"{tag}-cal.txt",
                "fallback": fallback if fallback.is_file() and run.parent.name in ("imu", "fused") else None,
            }
        )
    return outputs


def check_unseen_outputs(
    model_files: list[Path],
    folder: Path,
    out_dir: Path,
    *,
    config_file: Path | None = None,
    force: bool = False,
) -> None:
    """Refuse, before any network runs, an output of :func:`unseen_report` that is one of its inputs (the sequence's
    files, the models and the config and calibration beside each) or an existing file it did not write (unless
    ``force``): the one output rule of :mod:`paper_repro.user_files`, one line, exit 2."""
    folder, out_dir = Path(folder), Path(out_dir)
    outputs = _unseen_outputs(model_files, folder, out_dir)
    inputs: list[Path | None] = [config_file, *sequence_inputs(folder)]
    for o in outputs:
        for model in (o["model"], o["fallback"]):
            if model is not None:
                inputs += [model, model.parent / MODEL_CONFIG, model.parent / MODEL_CALIBRATION]
    for o in outputs:
        check_odometry_output(o["trajectory"], o["model"], folder, config_file, o["fallback"], force=force)
        check_output(
            o["calibrated"], inputs, has_header_line(CALIBRATED_HEADER), force=force, what="calibration header"
        )
    for path, test, what in (
        (out_dir / folder.name / "zero.txt", has_header_line(ZERO_HEADER), "zero-motion header"),
        (out_dir / f"{folder.name}.json", has_json_keys("sequence", "models", "zero"), "unseen record"),
        (out_dir / f"{folder.name}.md", has_header_line(UNSEEN_HEADING), "unseen report heading"),
    ):
        check_output(path, inputs, test, force=force, what=what)


def _unseen_row(tag: str, path: Path, est: Trajectory, gt: Trajectory, max_diff_s: float, **first: str) -> dict:
    """One row of the unseen record: ``first`` (the model, its calibration), the tag, the trajectory file and the
    ATE and RPE of ``est`` against ``gt``, in that order."""
    return {**first, "tag": tag, "trajectory": str(path), **evaluate_trajectory(gt, est, max_diff_s)}


def unseen_report(
    model_files: list[Path],
    folder: Path,
    out_dir: Path,
    config_file: Path | None = None,
    *,
    force: bool = False,
    cache_dir: Path | None = None,
    default_cache_dir: Path | None = None,
) -> tuple[Path, dict]:
    """Shipped networks on a sequence the kit never trained, validated or tested on: ATE and per-frame RPE of each,
    beside zero motion on the same frames -> ``out_dir/<sequence>.{json,md}`` and the trajectories beside them.

    ``config_file``: the experiment the models were trained with (default: the ``config.toml`` beside each). An
    imu or fused network hands the pairs without IMU to the rgbd network of its run's split and seed, when shipped
    beside it (``<split>/rgbd/seed<k>/``), as ``predict`` does. Every output is checked first
    (:func:`check_unseen_outputs`); ``cache_dir``, ``default_cache_dir``: where the frame caches go
    (:func:`~paper_repro.predict.run_odometry`).
    """
    folder, out_dir = Path(folder), Path(out_dir)
    if not model_files:
        raise PaperReproError("no model given")
    check_unseen_outputs(model_files, folder, out_dir, config_file=config_file, force=force)
    # The TUM association window of the experiment the models come from (evaluate.max_diff_s).
    max_diff_s = load_experiment(config_file or model_config_path(model_files[0])).evaluate.max_diff_s
    gt = read_groundtruth(folder / "groundtruth.txt")
    rows, stamps = [], None
    for o in _unseen_outputs(model_files, folder, out_dir):
        model, tag, est_path = o["model"], o["tag"], o["trajectory"]
        run_odometry(
            model,
            folder,
            est_path,
            config_file=config_file,
            fallback_model_file=o["fallback"],
            calibrated=False,
            force=force,
            cache_dir=cache_dir,
            default_cache_dir=default_cache_dir,
        )
        est = read_trajectory(est_path)
        stamps = est.timestamps_s
        rows.append(_unseen_row(tag, est_path, est, gt, max_diff_s, model=str(model)))
        if calibration_path(model).is_file():  # and calibrated by the gains fitted on its validation sequences
            cal_file = calibration_path(model)
            calibration, line = read_model_calibration(model, sha256_file(model), "")
            cal_est = calibrated_trajectory(est, calibration.gains)
            cal_path = write_trajectory(o["calibrated"], cal_est, header=[f"{est_path.name}: {line}"])
            extra = {"model": str(model), "calibration": str(cal_file)}
            rows.append(_unseen_row(f"{tag}-cal", cal_path, cal_est, gt, max_diff_s, **extra))
    if stamps is None:  # unreachable: model_files is not empty
        raise PaperReproError("no model given")
    zero = Trajectory.from_poses(stamps, np.tile(np.eye(4), (len(stamps), 1, 1)))
    zero_path = write_trajectory(out_dir / folder.name / "zero.txt", zero, header=[ZERO_HEADER])
    zero_row = _unseen_row("zero", zero_path, zero, gt, max_diff_s)
    record = {"sequence": str(folder), "models": rows, "zero": zero_row}
    path = atomic_write_text(out_dir / f"{folder.name}.json", json.dumps(record, indent=1) + "\n")
    lines = [
        f"{UNSEEN_HEADING}: {folder.name}",
        "",
        "| network | ATE RMSE (m) | RPE per frame (mm) | RPE per frame (deg) |",
        "|---|---:|---:|---:|",
    ]
    for r in [*rows, zero_row]:
        lines.append(f"| {r['tag']} | {r['ate_rmse_m']:.3f} | {r['rpe_trans_m'] * 1000:.1f} | {r['rpe_rot_deg']:.2f} |")
    atomic_write_text(out_dir / f"{folder.name}.md", "\n".join(lines) + "\n")
    return path, record
