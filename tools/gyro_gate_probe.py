"""Choose the fused network's gyro gate (``model.prior_gyro_gate_deg``) on sequences never trained or tested on.

    python tools/gyro_gate_probe.py --experiment experiments/study.toml --out results/study/selection/gyro_gate \\
        --gates 0 4 6 8 10 15 sel_fr1_fast1 sel_fr1_fast2 sel_fr1_fast3 sel_fr2_fast1 sel_fr2_fast2 sel_fr3_fast1 \\
        val_fr1_desk2 val_fr2_coke

For each sequence its priors are solved as the networks get them (:func:`paper_repro.report.probe.probe_priors`)
and put through the gate at each ``--gates`` threshold (:func:`paper_repro.data.gyro_gate.sequence_gate`, the IMU
samples the fused network gets; 0 is no gate). Each gated prior is chained into a trajectory and scored
(:func:`paper_repro.budget.trajectory_scores`), and the flags are counted against the pairs whose prior is more
than ``--failed-mm`` off: caught failures and false alarms. The threshold with the least mean ATE over the
sequences is the one to adopt; ``gyro_gate.json`` holds every figure. ``--translation-gates`` adds a check of each
pair's translation against its neighbours' after the gyro gate at ``--after-deg`` (:func:`translation_outliers`,
not adopted) and writes ``gyro_gate_translation.json`` instead. The ``sel_*`` sequences are fast generated
motion in rooms of their own (``tools/gate_selection_sequences.py``); never point this at a test sequence.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from paper_repro import geometry
from paper_repro.bench.machine import machine_info
from paper_repro.budget import trajectory_scores, zero_motion_scores
from paper_repro.config import load_experiment
from paper_repro.data.gyro_gate import check_links, segment_links, sequence_gate
from paper_repro.report.probe import print_scores, probe_priors, probe_report, write_report
from paper_repro.tum.files import Trajectory, read_groundtruth
from paper_repro.tum.layout import sequence_dir


def translation_outliers(
    prior: np.ndarray, threshold_m: float, contiguous: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A check the gate could add, measured here and not adopted (selection README, "A gyro gate").

    (checked prior, flagged): each pair's translation against the mean of its two neighbours' (constant velocity
    across 0.1 s steps), the worst pair more than ``threshold_m`` from it flagged and its translation replaced by
    that mean, then the next worst, until none is; pairs at the end of a run of neighbours are never flagged (one
    neighbour says nothing about a change of velocity; an outlier there pulls its neighbour's check instead).
    Rotations are kept. ``threshold_m <= 0`` flags nothing."""
    prior = np.asarray(prior)
    n = len(prior)
    contiguous = check_links(contiguous, n)
    flagged = np.zeros(n, dtype=bool)
    out = prior.astype(np.float64)
    if threshold_m <= 0 or n < 3:
        return out.astype(prior.dtype), flagged
    inner = np.zeros(n, dtype=bool)
    inner[1:-1] = contiguous[:-1] & contiguous[1:]  # both neighbours in the same run
    t = out[:, :3]
    while True:
        mean = np.zeros_like(t)
        mean[1:-1] = 0.5 * (t[:-2] + t[2:])
        deviation = np.where(inner & ~flagged, np.linalg.norm(t - mean, axis=1), 0.0)
        i = int(np.argmax(deviation))
        if deviation[i] <= threshold_m:
            break
        t[i] = mean[i]
        flagged[i] = True
    return out.astype(prior.dtype), flagged


def _label(threshold: float) -> str:
    return "no gate" if threshold <= 0 else f"gate {threshold:g} deg"


def _translation_label(after_deg: float, threshold_mm: float) -> str:
    return f"{_label(after_deg)} + translation {threshold_mm:g} mm"


def pairs_in_frames(
    frame_stamps_s: np.ndarray, sample_stamps_s: np.ndarray, pair_first: np.ndarray, tolerance_s: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """(first, ok): the sample pairs (frames ``pair_first`` and ``pair_first + 1`` of ``sample_stamps_s``) as
    indices into ``frame_stamps_s``, for those of them (``ok``) whose two frames are consecutive frames there."""
    stamps = np.asarray(frame_stamps_s, dtype=np.float64)
    a = np.asarray(sample_stamps_s, dtype=np.float64)[pair_first]
    b = np.asarray(sample_stamps_s, dtype=np.float64)[np.asarray(pair_first) + 1]
    first = np.searchsorted(stamps, a - tolerance_s)
    ok = first < len(stamps) - 1
    ok[ok] &= np.abs(stamps[first[ok]] - a[ok]) <= tolerance_s
    ok[ok] &= np.abs(stamps[first[ok] + 1] - b[ok]) <= tolerance_s
    return first[ok], ok


def run_sequence(
    cfg, name: str, gates: list[float], failed_mm: float, translation_gates: list[float], after_deg: float
) -> dict:
    probed = probe_priors(cfg, name)
    frames, s, same = probed.frames, probed.samples, probed.same_segment
    gt = read_groundtruth(sequence_dir(cfg.data.root, name) / "groundtruth.txt")
    true = geometry.relative_poses(frames.frame_poses)

    def error_mm(relative: np.ndarray) -> np.ndarray:  # each pair's translation error against the truth
        return 1e3 * np.linalg.norm((geometry.invert(true) @ relative)[:, :3, 3], axis=1)

    failed = same & (error_mm(geometry.vector_to_pose(probed.motion.astype(np.float64), "rotvec")) > failed_mm)

    def scores(motion: np.ndarray, flagged: np.ndarray) -> dict:  # the gated prior chained, scored, its flags
        relative = geometry.vector_to_pose(motion.astype(np.float64), "rotvec")
        relative[~same] = np.eye(4)
        est = Trajectory.from_poses(frames.frame_stamps_s, geometry.integrate_relative(relative))
        return {
            **trajectory_scores(gt, est, decomposed=False),
            "flagged": int(flagged.sum()),
            "flagged_failed": int((flagged & failed).sum()),
            "flagged_good": int((flagged & ~failed).sum()),
            "failed_after_gate": int((same & (error_mm(relative) > failed_mm)).sum()),
        }

    out: dict = {"pairs": int(same.sum()), "failed_pairs": int(failed.sum())}
    first, ok = pairs_in_frames(frames.frame_stamps_s, s.frame_stamps_s, s.pair_first)

    def gated(threshold_deg: float) -> tuple[np.ndarray, np.ndarray]:
        return sequence_gate(
            frames.frame_stamps_s, frames.frame_segment, first, s.pair_imu[ok], probed.motion, threshold_deg
        )

    for threshold in gates:
        out[_label(threshold)] = scores(*gated(threshold))
    # The translation check on top of the gyro gate at after_deg: each threshold in mm.
    after, _ = gated(after_deg)
    links = segment_links(frames.frame_segment, len(after))
    for threshold_mm in translation_gates:
        out[_translation_label(after_deg, threshold_mm)] = scores(
            *translation_outliers(after, threshold_mm / 1e3, links)
        )
    out["zero motion"] = zero_motion_scores(gt, frames.frame_stamps_s)
    return out


def _extra(m: dict) -> str:
    if "flagged" not in m:
        return ""
    return (
        f"; flagged {m['flagged']} ({m['flagged_failed']} failed, {m['flagged_good']} good), "
        f"{m['failed_after_gate']} failed after"
    )


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--gates", type=float, nargs="+", default=[0.0, 4.0, 6.0, 8.0, 10.0, 15.0])
    parser.add_argument("--failed-mm", type=float, default=50.0, help="a prior this far off counts as failed")
    parser.add_argument(
        "--translation-gates", type=float, nargs="*", default=[], help="mm: the translation check after --after-deg"
    )
    parser.add_argument("--after-deg", type=float, default=4.0, help="the gyro gate the translation check follows")
    parser.add_argument("sequences", nargs="+")
    args = parser.parse_args(argv)
    cfg = load_experiment(args.experiment)
    report = probe_report(args.experiment, cfg, machine_info(), gates=args.gates, failed_mm=args.failed_mm)
    for name in args.sequences:
        r = report["sequences"][name] = run_sequence(
            cfg, name, args.gates, args.failed_mm, args.translation_gates, args.after_deg
        )
        print(f"{name}: {r['pairs']} pairs, {r['failed_pairs']} failed", flush=True)
        print_scores(name, r, 36, _extra)
    labels = [_label(g) for g in args.gates]
    labels += [_translation_label(args.after_deg, t) for t in args.translation_gates]
    mean = {
        label: float(np.mean([report["sequences"][n][label]["ate_rmse_m"] for n in args.sequences])) for label in labels
    }
    report["mean_ate_rmse_m"] = mean
    report["least_mean_ate"] = min(mean, key=mean.get)
    for label, ate in mean.items():
        print(f"mean ATE over {len(args.sequences)} sequences, {label}: {ate:.4f} m", flush=True)
    filename = "gyro_gate_translation.json" if args.translation_gates else "gyro_gate.json"
    print(f"least mean ATE: {report['least_mean_ate']}; wrote {write_report(args.out, filename, report)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
