"""The motion prior with warp passes (``model.prior_warps``), through the kit's own frame cache: a validation probe.

    python tools/prior_warp_probe.py --experiment experiments/study.toml --warps 0 1 \\
        [--set model.prior_warp_finest_scale=1] --out results/study/selection/prior_warps val_fr1_desk2 val_fr2_coke

For each number of warp passes the experiment (with the ``--set`` overrides) is loaded with ``model.prior_warps``
set to it, each sequence's frame cache is built as training and prediction build it
(:func:`paper_repro.data.frame_cache_of`; timed, with ``data.cache_workers`` processes: the flow, and the refined
flow with warps) and its priors solved as the networks get them (:func:`paper_repro.data.dataset.sequence_priors`).
The chained trajectories are scored like a network's, with the per-component gains of the per-pair motion on the
true one, zero motion beside them. Writes ``prior_warps.json``. A diagnostic for choices made on validation
sequences; never point it at a test sequence.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from paper_repro import geometry
from paper_repro.bench.machine import machine_info
from paper_repro.budget import trajectory_scores, zero_motion_scores
from paper_repro.calibration import fit_gains
from paper_repro.config import load_experiment
from paper_repro.report.probe import print_scores, probe_priors, probe_report, write_report
from paper_repro.tum.files import Trajectory, read_groundtruth
from paper_repro.tum.layout import sequence_dir


def run_sequence(experiment: Path, name: str, warps: list[int], overrides: list[str]) -> dict:
    out: dict = {}
    for n in warps:
        cfg = load_experiment(experiment, (*overrides, f"model.prior_warps={n}"))
        probed = probe_priors(cfg, name)
        frames, motion, same = probed.frames, probed.motion, probed.same_segment
        relative = geometry.vector_to_pose(motion.astype(np.float64), "rotvec")
        relative[~same] = np.eye(4)
        est = Trajectory.from_poses(frames.frame_stamps_s, geometry.integrate_relative(relative))
        gt = read_groundtruth(sequence_dir(cfg.data.root, name) / "groundtruth.txt")
        true = geometry.pose_to_vector(geometry.relative_poses(frames.frame_poses), "rotvec")
        _, gains = fit_gains(motion[same].astype(np.float64), true[same], 0.0)
        out[f"{n} warps"] = {
            **trajectory_scores(gt, est),
            "gains_t_xyz_r_xyz": [round(float(g), 4) for g in gains],
            "cache_s": probed.cache_s,
            "cache_workers": cfg.data.cache_workers,
        }
        out["frames"] = len(frames.frame_stamps_s)
        out["zero motion"] = zero_motion_scores(gt, frames.frame_stamps_s)
    return out


def _extra(m: dict) -> str:
    return f", gains {m['gains_t_xyz_r_xyz']}, cache {m['cache_s']:.0f} s" if "cache_s" in m else ""


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--warps", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("sequences", nargs="+")
    args = parser.parse_args(argv)
    cfg = load_experiment(args.experiment)
    report = probe_report(args.experiment, cfg, machine_info(), warps=args.warps, overrides=args.overrides)
    for name in args.sequences:
        r = report["sequences"][name] = run_sequence(args.experiment, name, args.warps, args.overrides)
        print_scores(name, r, 12, _extra)
    write_report(args.out, "prior_warps.json", report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
