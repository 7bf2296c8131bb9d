"""``evaluate-all``: ATE and RPE of every trajectory file of an experiment -> ``results/<experiment>/metrics.json``.

Trajectory files live at ``results/<experiment>/trajectories/<split>/<sequence>/<method>.txt``; a learned
method is named ``<modality>-seed<k>``, a baseline by its name (``opencv``, ``flow_depth``, ``flow_depth_gyro``,
``zero``); ``methods`` records what each is (:func:`paper_repro.methods.methods_record`). Each entry records the
data source (``tum`` or ``synthetic``), the trajectory file and its sha256, the ground truth used and its
sha256, so every number can be traced to, and recomputed from, the files it came from. The record's version and
reader are in :mod:`paper_repro.report.record`.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path
from typing import Any

from paper_repro.atomic import atomic_write_text, sha256_file
from paper_repro.config import ExperimentConfig, method_deviations, write_resolved
from paper_repro.errors import PaperReproError
from paper_repro.methods import config_mapping, methods_record
from paper_repro.paths import parse_method, results_dir, trajectory_dir
from paper_repro.report.record import METRICS_VERSION
from paper_repro.scoring.trajectory_errors import evaluate_trajectory
from paper_repro.tum.files import read_data_lines, read_groundtruth, read_trajectory
from paper_repro.tum.layout import SYNTH_METADATA, sequence_dir

_logger = logging.getLogger(__name__)


def rows_sha256(rows: list[str]) -> str:
    return hashlib.sha256("\n".join(rows).encode()).hexdigest()


def groundtruth_provenance(gt_path: Path) -> dict:
    """Where a sequence's ground truth comes from, so a result can be recomputed without the sequence.

    A synthetic sequence's ``groundtruth.txt`` holds rows copied verbatim from a real TUM trajectory
    (named in its ``synth.json``: ``tum:<id>`` or a path): recording it, the first and last stamps and the rows'
    sha256 lets anyone cut the same rows from that trajectory again (wherever
    :class:`~paper_repro.tum.trajectories.TrajectoryLookup` finds it). A TUM sequence's ground truth is its own file.
    """
    rows = read_data_lines(gt_path)
    meta = gt_path.parent / SYNTH_METADATA
    record = {"rows": len(rows), "rows_sha256": rows_sha256(rows)}
    if meta.is_file():
        source = json.loads(meta.read_text())["parameters"]["trajectory"]
        record.update({"source": source, "first_s": rows[0].split()[0], "last_s": rows[-1].split()[0]})
    else:
        record["source"] = str(gt_path)
    return record


def rows_between(source: Path, first_s: str, last_s: str) -> list[str]:
    """The data rows of ``source`` stamped from ``first_s`` to ``last_s`` inclusive (as synth copies them)."""
    return read_data_lines(source, between_s=(float(first_s), float(last_s)))


def groundtruth_record(gt_path: Path) -> dict:
    """The metrics.json fields naming a sequence's ground truth: its path, sha256 and provenance."""
    return {
        "groundtruth": str(gt_path),
        "groundtruth_sha256": sha256_file(gt_path),
        "groundtruth_provenance": groundtruth_provenance(gt_path),
    }


def evaluate_all(cfg: ExperimentConfig) -> Path:
    """Evaluate every trajectory of the experiment and write metrics.json (and the resolved config)."""
    out = results_dir(cfg)
    entries = []
    follows = {s.name: s.follows for s in cfg.synth.sequences} if cfg.data.source == "synthetic" else {}
    for split_name, split in cfg.splits.items():
        for sequence in split.test:
            folder = trajectory_dir(cfg, split_name, sequence)
            files = sorted(folder.glob("*.txt")) if folder.is_dir() else []
            if not files:
                continue
            gt_path = sequence_dir(cfg.data.root, sequence) / "groundtruth.txt"
            gt, gt_fields = read_groundtruth(gt_path), groundtruth_record(gt_path)  # once per sequence
            for path in files:
                method, seed = parse_method(path.stem)
                entry: dict[str, Any] = {
                    "split": split_name,
                    "sequence": sequence,
                    "method": method,
                    "seed": seed,
                    "data_source": cfg.data.source,
                }
                if follows.get(sequence):
                    entry["follows"] = follows[sequence]
                entry.update(
                    {
                        "trajectory": str(path),
                        "trajectory_sha256": sha256_file(path),
                        **gt_fields,
                        **evaluate_trajectory(gt, read_trajectory(path), cfg.evaluate.max_diff_s),
                    }
                )
                entries.append(entry)
                _logger.info(f"{split_name}/{sequence}/{path.stem}: ate_rmse_m {entry['ate_rmse_m']:.4f}")
    if not entries:
        raise PaperReproError(
            f"no trajectory files under {out / 'trajectories'}; run `make predict` and `make baselines` first"
        )
    write_resolved(cfg, out / "config.toml")
    record = {
        "version": METRICS_VERSION,
        "experiment": cfg.name,
        "data_source": cfg.data.source,
        "config": str(out / "config.toml"),
        "max_diff_s": cfg.evaluate.max_diff_s,
        "deviations": method_deviations(cfg),
        # what each method is: its title, its Table II group and its network's classical parts (paper_repro.methods)
        "methods": methods_record(dict.fromkeys(e["method"] for e in entries), config_mapping(cfg)),
        "entries": entries,
    }
    return atomic_write_text(out / "metrics.json", json.dumps(record, indent=2) + "\n")
