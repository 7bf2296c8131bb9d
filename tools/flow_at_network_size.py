"""What the flow input holds: the motion solved from each pair's optical flow and depth at the networks' size.

    python tools/flow_at_network_size.py --experiment experiments/study.toml \\
        --out results/study/selection/flow_input val_fr2_coke val_fr1_desk2

For each 10 Hz pair, the flow the RGB branch sees under ``data.rgb_input = "flow"`` (DIS on the full 640x480
frames, resized: :class:`paper_repro.data.flow.FlowComputer`) and, for comparison, DIS on the resized frames
themselves, are turned into a motion with no learning: the first-order (small-motion) flow of a rigid scene is
linear in the motion given each pixel's depth (the first frame's, resized as the networks get it), so a
least-squares fit over every pixel with depth, reweighted against outliers, gives the pair's motion
(:func:`paper_repro.data.prior.motion_from_flow`, the ``[model]`` ``prior_*`` settings; the same solver is
the networks' prior under ``model.motion_prior = "flow_depth"``). The chained
trajectory is scored like a network's (:func:`paper_repro.evaluate.evaluate_trajectory`,
:func:`paper_repro.budget.decompose`), with zero motion beside it. Writes ``flow_least_squares.json``. A diagnostic
for choices made on validation sequences (issue 13); never point it at a test sequence.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from paper_repro import data, geometry
from paper_repro.bench.machine import machine_info
from paper_repro.budget import trajectory_scores, zero_motion_scores
from paper_repro.config import load_experiment
from paper_repro.data.frame_cache import DEPTH_UNITS_PER_M
from paper_repro.data.prior import motion_from_flow, solver_settings
from paper_repro.report.probe import print_scores, probe_report, write_report
from paper_repro.tum.files import Trajectory, read_groundtruth
from paper_repro.tum.images import load_depth, load_rgb
from paper_repro.tum.layout import sequence_camera, sequence_dir


def run_sequence(cfg, name: str) -> dict:
    folder = sequence_dir(cfg.data.root, name)
    frames = data.load_sequence_frames(folder, cfg, rate_hz=cfg.data.frame_rate_hz, name=name)
    h, w = cfg.data.image_height, cfg.data.image_width
    pre = data.Preprocessing.from_config(cfg)
    camera = sequence_camera(folder, name).resized(h, w)
    computer = data.Preprocessing.from_config(cfg).flow_computer()  # the cached size: h x w
    full = [computer.gray(load_rgb(folder / f)) for f in frames.rgb_files]
    small = [cv2.resize(g, (w, h), interpolation=cv2.INTER_AREA) for g in full]
    depth = [
        data.preprocess_depth_units(load_depth(folder / f), pre).astype(np.float32) / DEPTH_UNITS_PER_M
        for f in frames.depth_files
    ]
    gt = read_groundtruth(folder / "groundtruth.txt")
    stamps = frames.frame_stamps_s
    out: dict = {
        "frames": len(stamps),
        "size": [h, w],
        "flow_preset": cfg.data.flow_preset,
        "flow_finest_scale": cfg.data.flow_finest_scale,
    }
    for label, grays in (("flow of the full frames (the flow input)", full), ("flow of the resized frames", small)):
        relative = np.tile(np.eye(4), (len(stamps) - 1, 1, 1))
        for k in range(1, len(stamps)):
            if frames.frame_segment[k] != frames.frame_segment[k - 1]:
                continue
            flow = computer.from_gray(grays[k - 1], grays[k])
            cam = np.array([camera.fx, camera.fy, camera.cx, camera.cy])
            motion = motion_from_flow(flow, depth[k - 1], cam, **solver_settings(cfg.model))
            relative[k - 1] = geometry.vector_to_pose(motion[None], "rotvec")[0]
        out[label] = trajectory_scores(gt, Trajectory.from_poses(stamps, geometry.integrate_relative(relative)))
    out["zero motion"] = zero_motion_scores(gt, stamps)
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("sequences", nargs="+")
    args = parser.parse_args(argv)
    cfg = load_experiment(args.experiment)
    report = probe_report(args.experiment, cfg, machine_info())
    for name in args.sequences:
        r = report["sequences"][name] = run_sequence(cfg, name)
        print_scores(name, r, 42)
    write_report(args.out, "flow_least_squares.json", report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
