"""The reproduction check: every artifact of an experiment exists and parses, every reported number is
recomputable from the files it names, and the learned result beats the trivial one.

``check_experiment`` (:mod:`paper_repro.report.check_outputs`; after a full run, e.g. the smoke profile in CI):

1. metrics.json, table2.{md,csv,tex}, figure5.{png,pdf}, the point clouds, the resolved config and every
   trajectory exist and parse;
2. every metrics.json entry agrees with the ATE recomputed from its trajectory and ground truth files,
   whose sha256 must match;
3. on every synthetic test sequence the fused network's ATE (median over seeds) is below zero motion's;
4. the OpenCV baseline's ATE is under ``check.opencv_max_ate_m`` (a bound justified in the config).

Both first check the splits (:func:`check_splits`: no test trajectory trains or validates) and, for synthetic data,
the texture pools (:func:`check_pools`: disjoint, no frame of a test sequence).

``check_committed`` (on a fresh clone, no data needed): the committed ``results/<experiment>/metrics.json``
is recomputable from the committed trajectory files and the ground-truth rows it names in ``../shared``.
Each check prints one line; any failure raises :class:`CheckFailed`.
"""

from __future__ import annotations

import json
import logging
import tempfile
from pathlib import Path

import numpy as np

from paper_repro.atomic import sha256_file
from paper_repro.calibration import calibration_path
from paper_repro.config import ExperimentConfig
from paper_repro.errors import ConfigError, PaperReproError
from paper_repro.evaluate import evaluate_trajectory
from paper_repro.motion import motion_path, motion_trajectory
from paper_repro.paths import method_modality, results_dir, shipped_run_dir, weights_dir
from paper_repro.report.metrics import rows_between, rows_sha256
from paper_repro.report.record import read_metrics
from paper_repro.report.table2 import build_rows, render_markdown
from paper_repro.texture_pools import TexturePoolError, check_texture_pools
from paper_repro.tum.files import TIMESTAMP_FORMAT, Trajectory, read_data_lines, read_groundtruth, read_trajectory
from paper_repro.weights import verify_manifest

_logger = logging.getLogger(__name__)

RECOMPUTE_TOLERANCE_M = 1e-9  # the same files through the same code must give the same number


class CheckFailed(PaperReproError):
    """A reproduction check failed; the message says which artifact and what was expected."""


def require(condition: bool, message: str) -> None:
    if not condition:
        raise CheckFailed(message)


def recompute(entry: dict, gt: Trajectory) -> None:
    path = Path(entry["trajectory"])
    require(path.is_file(), f"{path}: the trajectory behind a metrics.json entry is missing")
    require(sha256_file(path) == entry["trajectory_sha256"], f"{path}: sha256 differs from metrics.json")
    again = evaluate_trajectory(gt, read_trajectory(path), entry["max_diff_s"])
    for key in ("ate_rmse_m", "rpe_trans_m", "rpe_rot_deg"):
        require(
            abs(again[key] - entry[key]) <= RECOMPUTE_TOLERANCE_M,
            f"{path}: {key} recomputes to {again[key]!r}, metrics.json says {entry[key]!r}",
        )
    require(again["n_pairs"] == entry["n_pairs"], f"{path}: n_pairs recomputes to {again['n_pairs']}")


def _median_ate(entries: list[dict], split: str, sequence: str, method: str) -> float | None:
    values = [e["ate_rmse_m"] for e in entries if (e["split"], e["sequence"], e["method"]) == (split, sequence, method)]
    return float(np.median(values)) if values else None


def check_claims(cfg: ExperimentConfig, record: dict) -> None:
    entries = record["entries"]
    keys = list(dict.fromkeys((e["split"], e["sequence"]) for e in entries))
    for split, sequence in keys:
        fused = _median_ate(entries, split, sequence, "fused")
        zero = _median_ate(entries, split, sequence, "zero")
        opencv = _median_ate(entries, split, sequence, "opencv")
        if fused is None or zero is None or opencv is None:
            raise CheckFailed(f"{split}/{sequence}: metrics.json lacks fused, zero or opencv")
        if record["data_source"] == "synthetic":
            require(
                fused < zero, f"{split}/{sequence}: fused ATE {fused:.4f} m is not below zero motion's {zero:.4f} m"
            )
            _logger.info("ok: %s", f"{split}/{sequence}: fused ATE {fused:.4f} m < zero motion {zero:.4f} m")
        bound = cfg.check.opencv_max_ate_m
        require(opencv < bound, f"{split}/{sequence}: OpenCV baseline ATE {opencv:.4f} m exceeds the bound {bound} m")
        _logger.info("ok: %s", f"{split}/{sequence}: OpenCV baseline ATE {opencv:.4f} m < bound {bound} m")


def _synthetic_rows(cfg: ExperimentConfig, name: str) -> set[str]:
    """The real ground-truth rows a synthetic sequence is rendered along (its span of its trajectory file)."""
    entry = next((s for s in cfg.synth.sequences if s.name == name), None)
    if entry is None:
        raise CheckFailed(f"sequence {name!r} of the splits is not in synth.sequences")
    generated = {motion_path(cfg.synth.root, m.name).resolve(): m for m in cfg.synth.motions}
    motion = generated.get(Path(entry.trajectory).resolve())
    if motion is not None:  # a generated motion: its rows are recomputed, the file need not be there (CI)
        stamps = motion_trajectory(motion).timestamps_s
        t0 = float(stamps[0])
        end = float("inf") if entry.duration_s is None else t0 + entry.start_s + entry.duration_s
        keep = (stamps >= t0 + entry.start_s) & (stamps <= end)
        return {TIMESTAMP_FORMAT.format(t) for t in stamps[keep]}
    rows = read_data_lines(entry.trajectory)
    t0 = float(rows[0].split()[0])
    end = float("inf") if entry.duration_s is None else t0 + entry.start_s + entry.duration_s
    # Rows are compared by their stamps: a TUM stamp belongs to one recording, so a shared stamp is a shared span.
    return {row.split()[0] for row in read_data_lines(entry.trajectory, between_s=(t0 + entry.start_s, end))}


def check_splits(cfg: ExperimentConfig) -> None:
    """No test sequence, nor any span of its trajectory, is used for training or validation in any split.

    TUM data: the names must be disjoint. Synthetic data: no ground-truth stamp of a test sequence's span may
    appear in the span of a training or validation sequence (rows carry TUM's absolute stamps, so a renamed
    copy or an overlapping excerpt of the same trajectory is caught too). Validation is disjoint from training.
    """
    tests = {n for s in cfg.splits.values() for n in s.test}
    for split_name, split in cfg.splits.items():
        require(
            not set(split.validation) & set(split.train),
            f"split {split_name}: {sorted(set(split.validation) & set(split.train))} both train and validate",
        )
    used = {n for s in cfg.splits.values() for n in (*s.train, *s.validation)}
    require(not tests & used, f"test sequence(s) {sorted(tests & used)} also train or validate a network")
    if cfg.data.source == "synthetic":
        test_rows = {n: _synthetic_rows(cfg, n) for n in sorted(tests)}
        for other in sorted(used):
            rows = _synthetic_rows(cfg, other)
            for test, trows in test_rows.items():
                shared = rows & trows
                require(
                    not shared,
                    f"{other} (training or validation) is rendered along {len(shared)} ground-truth rows of test "
                    f"sequence {test}'s trajectory span: a test trajectory must never be trained or validated on",
                )
    _logger.info(
        "ok: %s",
        f"splits: {len(tests)} test sequence(s) share no sequence"
        + (" and no ground-truth row" if cfg.data.source == "synthetic" else "")
        + f" with the {len(used)} training and validation sequence(s)",
    )
    if cfg.data.source == "synthetic":
        check_pools(cfg)


def check_pools(cfg: ExperimentConfig) -> None:
    """The texture pools of training, validation and test rooms share no image (id, scene or decoded pixels) and
    hold no frame of a test sequence (paper_repro.texture_pools.check_texture_pools)."""
    try:
        summary = check_texture_pools(cfg)
    except (TexturePoolError, ConfigError) as e:
        raise CheckFailed(str(e)) from None
    _logger.info("ok: %s", summary)


def _groundtruth_from_provenance(entry: dict, scratch: Path) -> Trajectory:
    prov = entry["groundtruth_provenance"]
    source = Path(prov["source"])  # relative to the repository root, e.g. ../shared/tum/fr2_desk/groundtruth.txt
    require(source.is_file(), f"{source}: the ground truth behind a committed result is not available")
    if "first_s" in prov:
        rows = rows_between(source, prov["first_s"], prov["last_s"])
    else:
        rows = read_data_lines(source)
    require(rows_sha256(rows) == prov["rows_sha256"], f"{source}: its rows differ from those the result was made with")
    scratch.write_text("\n".join(rows) + "\n")
    return read_groundtruth(scratch)


def _check_shipped_weights(cfg: ExperimentConfig, record: dict) -> None:
    """Shipped weights (if the experiment has them) match their manifest, and every learned trajectory names the
    sha256 of a shipped model of its split, modality and seed in its header: the trajectories came from them."""
    folder = weights_dir(cfg)
    if not folder.is_dir():
        return
    n = verify_manifest(folder)
    learned = [e for e in record["entries"] if e["seed"] is not None]
    for entry in learned:
        run = shipped_run_dir(cfg, entry["split"], method_modality(entry["method"]), entry["seed"])
        model = run / "model.keras"
        require(model.is_file(), f"{entry['trajectory']}: no shipped model {model}")
        digest = sha256_file(model)
        header = "".join(
            line for line in Path(entry["trajectory"]).read_text().splitlines()[:8] if line.startswith("#")
        )
        require(
            digest in header, f"{entry['trajectory']}: its header does not name the shipped model's sha256 {digest}"
        )
        if entry["method"] != method_modality(entry["method"]):  # calibrated: by the gains shipped beside it
            calibration = calibration_path(model)
            require(calibration.is_file(), f"{entry['trajectory']}: no shipped calibration {calibration}")
            cal_digest = sha256_file(calibration)
            require(
                cal_digest in header,
                f"{entry['trajectory']}: its header does not name the shipped calibration's sha256 {cal_digest}",
            )
    _logger.info(
        "ok: %s",
        f"{folder}: {n} files match MANIFEST.sha256; all {len(learned)} learned trajectories name a shipped model",
    )


def check_committed(cfg: ExperimentConfig) -> None:
    """The committed results of ``cfg`` recompute from committed trajectories and the ground truth they name."""
    check_splits(cfg)
    out = results_dir(cfg)
    record = read_metrics(out / "metrics.json")
    groundtruths: dict[str, Trajectory] = {}  # one cut from ../shared per sequence, not per method
    with tempfile.TemporaryDirectory() as tmp:
        for entry in record["entries"]:
            key = json.dumps(entry["groundtruth_provenance"], sort_keys=True)
            if key not in groundtruths:
                groundtruths[key] = _groundtruth_from_provenance(entry, Path(tmp) / f"gt{len(groundtruths)}.txt")
            recompute(entry, groundtruths[key])
    _check_shipped_weights(cfg, record)
    table = (out / "table2.md").read_text()
    rebuilt = render_markdown(record, build_rows(record), str(out / "metrics.json"))
    require(table == rebuilt, f"{out / 'table2.md'}: differs from the table metrics.json gives (run make table2)")
    _logger.info(
        "ok: %s",
        f"committed {out / 'metrics.json'}: all {len(record['entries'])} entries recompute from the committed "
        "trajectories and the ground truth rows in ../shared; table2.md is exactly the table it gives",
    )
    check_claims(cfg, record)
