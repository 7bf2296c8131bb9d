"""How many exact-model steps the motion prior needs (``model.prior_iterations``): a validation probe (issue 13).

    python tools/prior_exact_probe.py --experiment experiments/study.toml --iterations 0 8 16 32 \\
        --out results/study/selection/motion_prior_exact val_fr1_desk2 val_fr2_coke

The networks' prior (:func:`paper_repro.data.prior.motions_from_flow`) fits the first-order (small-motion) flow of
a rigid scene, then refines it by ``iterations`` Gauss-Newton steps on the exact model. For each 10 Hz pair of each
sequence, the flow the networks see (DIS on the full 640x480 frames, resized: the frame cache's) and the first
frame's depth are solved with each number of steps, the experiment's other ``[model] prior_*`` settings, and
the chained trajectories scored like a network's, zero motion beside them, with the solve's time per pair. Writes
``prior_exact.json``. ``--flow-finest-scale N`` replaces the experiment's ``data.flow_finest_scale`` (the finest
pyramid level of DIS; the frame caches of that setting are built, and kept for training). A diagnostic for
choices made on validation sequences; never point it at a test sequence.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from paper_repro import data, geometry
from paper_repro.bench.machine import machine_info
from paper_repro.budget import trajectory_scores, zero_motion_scores
from paper_repro.config import load_experiment
from paper_repro.data.prior import motions_from_flow, solver_settings
from paper_repro.report.probe import print_scores, probe_report, write_report
from paper_repro.tum.files import DEPTH_UNITS_PER_M, Trajectory, read_groundtruth
from paper_repro.tum.layout import sequence_camera, sequence_dir


def run_sequence(cfg, name: str, iterations: list[int]) -> dict:
    folder = sequence_dir(cfg.data.root, name)
    frames = data.load_sequence_frames(folder, cfg, rate_hz=cfg.data.frame_rate_hz, name=name)
    cache = data.frame_cache_of(frames, cfg)
    h, w = cache.depth_units.shape[1:3]
    camera = sequence_camera(folder, name).resized(int(h), int(w))
    vector = np.array([camera.fx, camera.fy, camera.cx, camera.cy])
    depth = np.asarray(cache.depth_units, np.float32) / np.float32(DEPTH_UNITS_PER_M)
    flow = np.asarray(cache.flow)
    same = np.asarray(frames.frame_segment[1:]) == np.asarray(frames.frame_segment[:-1])
    gt = read_groundtruth(folder / "groundtruth.txt")
    stamps = frames.frame_stamps_s
    out: dict = {"frames": len(stamps), "size": [int(h), int(w)]}
    for n in iterations:
        start = time.perf_counter()
        motion = motions_from_flow(flow, depth[:-1], vector, **{**solver_settings(cfg.model), "iterations": n})
        per_pair_ms = (time.perf_counter() - start) / len(motion) * 1e3
        relative = geometry.vector_to_pose(motion, "rotvec")
        relative[~same] = np.eye(4)
        est = Trajectory.from_poses(stamps, geometry.integrate_relative(relative))
        out[f"{n} steps"] = {**trajectory_scores(gt, est), "solve_ms_per_pair": per_pair_ms}
    out["zero motion"] = zero_motion_scores(gt, stamps)
    return out


def _timing(scores: dict) -> str:
    return f", {scores['solve_ms_per_pair']:.1f} ms per pair" if "solve_ms_per_pair" in scores else ""


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--iterations", type=int, nargs="+", default=[0, 8, 16, 32])
    parser.add_argument("--flow-finest-scale", type=int, default=None, help="replaces data.flow_finest_scale")
    parser.add_argument("sequences", nargs="+")
    args = parser.parse_args(argv)
    overrides = [] if args.flow_finest_scale is None else [f"data.flow_finest_scale={args.flow_finest_scale}"]
    cfg = load_experiment(args.experiment, overrides)
    flow = {"preset": cfg.data.flow_preset, "finest_scale": cfg.data.flow_finest_scale}
    report = probe_report(args.experiment, cfg, machine_info(), flow=flow)
    for name in args.sequences:
        r = report["sequences"][name] = run_sequence(cfg, name, args.iterations)
        print_scores(name, r, 12, _timing)
    write_report(args.out, "prior_exact.json", report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
