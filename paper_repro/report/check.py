"""The reproduction check: every artifact of an experiment exists and parses, every reported number is
recomputable from the files it names, and the learned result beats the trivial one.

``check_experiment`` (:mod:`paper_repro.report.check_outputs`; after a full run, e.g. the smoke profile in CI):

1. metrics.json, table2.{md,csv,tex}, figure5.{png,pdf}, the point clouds, the resolved config and every
   trajectory exist and parse;
2. every metrics.json entry agrees with the ATE recomputed from its trajectory and ground truth files,
   whose sha256 must match;
3. the fused network's ATE (median over seeds) against zero motion's on every synthetic test sequence: a failure
   where it is not below only if ``check.require_fused_below_zero`` (a report line otherwise);
4. the OpenCV baseline's ATE is under ``check.opencv_max_ate_m`` (a bound justified in the config);
5. honest columns (:func:`check_network_columns`): every network Table II shows as learned has no classical
   input in the config beside it (:func:`paper_repro.methods.is_pure_network`), the seeds of each learned
   column give different trajectories, and the fused network's differ from the RGB-D network's of the same seed.

Both first check the splits (:func:`check_splits`: no test trajectory trains or validates) and, for synthetic data,
the texture pools (:func:`check_pools`: disjoint, no frame of a test sequence).

``check_committed`` (on a fresh clone, no data needed): the committed ``results/<experiment>/metrics.json``
is recomputable from the committed trajectory files and the ground-truth rows it names (a TUM trajectory, found by
:class:`~paper_repro.tum.trajectories.TrajectoryLookup`: a local mirror, the kit's copy or a fetched copy), and
checks 3-5 hold for it.
Each check prints one line; any failure raises :class:`CheckFailed`.
"""

from __future__ import annotations

import json
import logging
import tempfile
from pathlib import Path

import numpy as np

from paper_repro.atomic import sha256_file
from paper_repro.config import ExperimentConfig
from paper_repro.errors import ConfigError, PaperReproError
from paper_repro.methods import GROUP_LEARNED, LEARNED_TITLES, classical_inputs, read_network_config
from paper_repro.motion import motion_path, motion_trajectory
from paper_repro.paths import method_modality, results_dir, run_dir, shipped_run_dir, weights_dir
from paper_repro.report.metrics import rows_between, rows_sha256
from paper_repro.report.record import read_metrics
from paper_repro.report.table2 import build_rows, method_info, render_markdown
from paper_repro.scoring.gains import calibration_path
from paper_repro.scoring.shipped_weights import verify_manifest
from paper_repro.scoring.trajectory_errors import evaluate_trajectory
from paper_repro.texture_pools import TexturePoolError, check_texture_pools
from paper_repro.tum.files import TIMESTAMP_FORMAT, Trajectory, read_data_lines, read_groundtruth, read_trajectory
from paper_repro.tum.trajectories import TrajectoryLookup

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
            below = fused < zero
            text = f"fused ATE {fused:.4f} m {'<' if below else 'is not below'} zero motion's {zero:.4f} m"
            if cfg.check.require_fused_below_zero:
                require(below, f"{split}/{sequence}: {text} (check.require_fused_below_zero)")
                _logger.info("ok: %s", f"{split}/{sequence}: {text}")
            else:  # the paper's networks at a profile's size need not beat it: reported, not required
                _logger.info("report: %s", f"{split}/{sequence}: {text} (not required: check.require_fused_below_zero)")
        for name in ("flow_depth", "flow_depth_gyro"):
            ate = _median_ate(entries, split, sequence, name)
            if ate is not None:
                _logger.info("report: %s", f"{split}/{sequence}: classical baseline {name} ATE {ate:.4f} m")
        bound = cfg.check.opencv_max_ate_m
        require(opencv < bound, f"{split}/{sequence}: OpenCV baseline ATE {opencv:.4f} m exceeds the bound {bound} m")
        _logger.info("ok: %s", f"{split}/{sequence}: OpenCV baseline ATE {opencv:.4f} m < bound {bound} m")


# --------------------------------------------------------------------------------------------------------
# Honest columns: a learned column is the paper's network, learned

SAME_TRAJECTORY_TOL = 1e-6  # positions (m) and quaternion components closer than this everywhere: the same estimate


def network_config_path(cfg: ExperimentConfig, record: dict, split: str, modality: str, seed: int) -> Path:
    """The config of the network behind a trajectory: the ``config.toml`` beside the shipped model (where the
    experiment ships weights), else beside the trained one, else the resolved experiment config metrics.json names."""
    for folder in (shipped_run_dir(cfg, split, modality, seed), run_dir(cfg, split, modality, seed)):
        if (folder / "config.toml").is_file():
            return folder / "config.toml"
    return Path(record.get("config") or results_dir(cfg) / "config.toml")


def network_purity_problems(record: dict, configs: dict[tuple[str, str, int], tuple[Path, dict | None]]) -> list[str]:
    """What is wrong with the learned columns' networks: one line per network run that Table II shows under a
    learned name (:func:`paper_repro.report.table2.method_info`) whose config (``configs``: (split, modality, seed)
    -> (path, parsed config or None)) feeds it a classical part, or cannot be read."""
    info = method_info(record)
    problems = []
    for entry in record["entries"]:
        method, seed = entry["method"], entry["seed"]
        if seed is None or method not in LEARNED_TITLES or info[method]["group"] != GROUP_LEARNED:
            continue
        path, config = configs[(entry["split"], method, seed)]
        where = f"{entry['split']}/{entry['sequence']}/{method}-seed{seed}"
        if config is None:
            problems.append(f"{where}: shown as learned, but its network config {path} cannot be read")
            continue
        parts = classical_inputs(config, method)
        if parts:
            problems.append(
                f"{where}: shown as learned ({info[method]['title']}), but its network config {path} feeds it a "
                f"classical part: {'; '.join(parts)}"
            )
    return problems


def same_trajectory(a: Trajectory, b: Trajectory, tol: float = SAME_TRAJECTORY_TOL) -> bool:
    """Whether two estimates are pose for pose the same (same stamps, positions and orientations within ``tol``)."""
    if len(a) != len(b) or not np.array_equal(a.timestamps_s, b.timestamps_s):
        return False
    return bool(
        np.abs(a.positions_xyz_m - b.positions_xyz_m).max(initial=0.0) <= tol
        and np.abs(a.quats_xyzw - b.quats_xyzw).max(initial=0.0) <= tol
    )


def identical_learned_trajectories(record: dict, read=read_trajectory) -> list[str]:
    """One line per pair of learned-column trajectories that are pose for pose the same: two seeds of one network
    on one sequence, or the fused and the RGB-D network of one seed (a learned column that learned nothing of its
    own). ``read``: path -> :class:`Trajectory`."""
    info = method_info(record)
    learned = [
        e
        for e in record["entries"]
        if e["seed"] is not None and e["method"] in LEARNED_TITLES and info[e["method"]]["group"] == GROUP_LEARNED
    ]
    cache: dict[str, Trajectory] = {}

    def traj(e: dict) -> Trajectory:
        if e["trajectory"] not in cache:
            cache[e["trajectory"]] = read(e["trajectory"])
        return cache[e["trajectory"]]

    problems = []
    groups: dict[tuple, list[dict]] = {}
    for e in learned:
        groups.setdefault((e["split"], e["sequence"], e["method"]), []).append(e)
    for (split, sequence, method), runs in groups.items():
        for i, a in enumerate(runs):
            for b in runs[i + 1 :]:
                if same_trajectory(traj(a), traj(b)):
                    problems.append(
                        f"{split}/{sequence}: {method} seeds {a['seed']} and {b['seed']} give the same trajectory "
                        "pose for pose (the network's own weights change nothing)"
                    )
    by_seed = {(e["split"], e["sequence"], e["method"], e["seed"]): e for e in learned}
    for (split, sequence, method, seed), fused in by_seed.items():
        rgbd = by_seed.get((split, sequence, "rgbd", seed))
        if method == "fused" and rgbd is not None and same_trajectory(traj(fused), traj(rgbd)):
            problems.append(
                f"{split}/{sequence}: the fused and the RGB-D network of seed {seed} give the same trajectory pose "
                "for pose (the IMU changes nothing)"
            )
    return problems


def check_network_columns(cfg: ExperimentConfig, record: dict) -> None:
    """Check 5 (module doc): the learned columns are the paper's networks, and learned. A network shown as a
    deviation variant is reported, not failed."""
    info = method_info(record)
    configs = {}
    for e in record["entries"]:
        if e["seed"] is not None and e["method"] in LEARNED_TITLES:
            key = (e["split"], e["method"], e["seed"])
            if key not in configs:
                path = network_config_path(cfg, record, *key)
                configs[key] = (path, read_network_config(path))
    problems = network_purity_problems(record, configs) + identical_learned_trajectories(record)
    if problems:
        raise CheckFailed(f"{len(problems)} learned-column problem(s); the first: {problems[0]}")
    learned = sorted({m for m, i in info.items() if i["group"] == GROUP_LEARNED})
    variants = sorted(i["title"] for m, i in info.items() if m in LEARNED_TITLES and i["group"] != GROUP_LEARNED)
    _logger.info(
        "ok: %s",
        f"learned columns {', '.join(learned) or '(none)'}: the networks of all {len(configs)} runs read no classical "
        "input (their config.toml), no two seeds and no fused/RGB-D pair of one seed give the same trajectory",
    )
    if variants:
        _logger.info("report: %s", f"shown as deviation variants, not as learned: {'; '.join(variants)}")


def _synthetic_rows(cfg: ExperimentConfig, name: str, lookup: TrajectoryLookup) -> set[str]:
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
    path = lookup.resolve(entry.trajectory).path
    rows = read_data_lines(path)
    t0 = float(rows[0].split()[0])
    end = float("inf") if entry.duration_s is None else t0 + entry.start_s + entry.duration_s
    # Rows are compared by their stamps: a TUM stamp belongs to one recording, so a shared stamp is a shared span.
    return {row.split()[0] for row in read_data_lines(path, between_s=(t0 + entry.start_s, end))}


def check_splits(cfg: ExperimentConfig, lookup: TrajectoryLookup | None = None) -> None:
    """No test sequence, nor any span of its trajectory, is used for training or validation in any split.

    TUM data: the names must be disjoint. Synthetic data: no ground-truth stamp of a test sequence's span may
    appear in the span of a training or validation sequence (rows carry TUM's absolute stamps, so a renamed
    copy or an overlapping excerpt of the same trajectory is caught too). Validation is disjoint from training.
    ``lookup`` finds the ``tum:<id>`` trajectories (default :class:`TrajectoryLookup`'s order).
    """
    lookup = lookup or TrajectoryLookup()
    tests = {n for s in cfg.splits.values() for n in s.test}
    for split_name, split in cfg.splits.items():
        require(
            not set(split.validation) & set(split.train),
            f"split {split_name}: {sorted(set(split.validation) & set(split.train))} both train and validate",
        )
    used = {n for s in cfg.splits.values() for n in (*s.train, *s.validation)}
    require(not tests & used, f"test sequence(s) {sorted(tests & used)} also train or validate a network")
    if cfg.data.source == "synthetic":
        test_rows = {n: _synthetic_rows(cfg, n, lookup) for n in sorted(tests)}
        for other in sorted(used):
            rows = _synthetic_rows(cfg, other, lookup)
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
        check_pools(cfg, lookup)


def check_pools(cfg: ExperimentConfig, lookup: TrajectoryLookup | None = None) -> None:
    """The texture pools of training, validation and test rooms share no image (id, scene or decoded pixels) and
    hold no frame of a test sequence (paper_repro.texture_pools.check_texture_pools)."""
    try:
        summary = check_texture_pools(cfg, lookup)
    except (TexturePoolError, ConfigError) as e:
        raise CheckFailed(str(e)) from None
    _logger.info("ok: %s", summary)


def _groundtruth_from_provenance(entry: dict, scratch: Path, lookup: TrajectoryLookup | None = None) -> Trajectory:
    lookup = lookup or TrajectoryLookup()
    prov = entry["groundtruth_provenance"]
    # "tum:fr2_desk", or a path relative to the repository root: ../shared/tum/fr2_desk/groundtruth.txt in results
    # recorded before references (read as the reference it was), data/tum/... for TUM data
    named = prov["source"]
    ref = lookup.reference_for(named)
    if ref is None:
        require(Path(named).is_file(), f"{named}: the ground truth behind a committed result is not available")
    source = Path(named) if ref is None else lookup.resolve(ref).path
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


def check_committed(cfg: ExperimentConfig, lookup: TrajectoryLookup | None = None) -> None:
    """The committed results of ``cfg`` recompute from committed trajectories and the ground truth they name (the
    TUM trajectories found by ``lookup``, default :class:`TrajectoryLookup`'s order)."""
    lookup = lookup or TrajectoryLookup()
    check_splits(cfg, lookup)
    out = results_dir(cfg)
    record = read_metrics(out / "metrics.json")
    groundtruths: dict[str, Trajectory] = {}  # one cut per sequence, not per method
    with tempfile.TemporaryDirectory() as tmp:
        for entry in record["entries"]:
            key = json.dumps(entry["groundtruth_provenance"], sort_keys=True)
            if key not in groundtruths:
                scratch = Path(tmp) / f"gt{len(groundtruths)}.txt"
                groundtruths[key] = _groundtruth_from_provenance(entry, scratch, lookup)
            recompute(entry, groundtruths[key])
    _check_shipped_weights(cfg, record)
    table = (out / "table2.md").read_text()
    rebuilt = render_markdown(record, build_rows(record), str(out / "metrics.json"))
    require(table == rebuilt, f"{out / 'table2.md'}: differs from the table metrics.json gives (run make table2)")
    _logger.info(
        "ok: %s",
        f"committed {out / 'metrics.json'}: all {len(record['entries'])} entries recompute from the committed "
        "trajectories and the ground-truth rows they name; table2.md is exactly the table it gives",
    )
    check_claims(cfg, record)
    check_network_columns(cfg, record)
