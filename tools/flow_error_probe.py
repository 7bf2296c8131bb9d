"""Where the motion prior's error comes from: the flow, its resolution, the depth's resizing (issue 13).

    python tools/flow_error_probe.py --experiment experiments/study.toml \\
        --out results/study/selection/flow_error val_fr2_coke val_fr1_desk2

For each 10 Hz pair of each sequence the prior (:func:`paper_repro.data.prior.motions_from_flow`, the
experiment's ``[model] prior_*`` settings) is solved from one variant of its flow and depth, and the chained
trajectory scored like a network's, with the per-component gains of the per-pair motion on the true one
(:func:`paper_repro.calibration.fit_gains`). A variant ``SOURCE:HxW[:key=value...]``:

- ``SOURCE`` ``dis``: OpenCV's DIS flow on the full 640x480 frames (the experiment's preset), or ``rigid``: the
  flow the true motion gives the rendered depth (no occlusion, no flow error: what the resizing alone costs);
- ``HxW``: the size the flow is resized to (area) and the depth sampled at;
- ``finest=N`` DIS's finest pyramid level (default: the experiment's ``data.flow_finest_scale``), ``stride=N`` its
  patch stride, ``depth=nearest|exact|area`` how the depth is resized (default nearest, the frame cache's);
- ``grid=N``: instead of resizing, every N-th pixel of the full frame (from pixel N // 2), its flow and depth as
  they are, solved in the full frame's camera on that grid (``HxW`` must be the grid's, 480 / N x 640 / N): what
  a prior solved from the full-frame flow, not the network's resized one, would give;
- ``warp=N``: N more DIS passes, each against the second frame warped back by the rigid flow of the motion solved
  so far (the first frame's full depth), so DIS measures only what that motion leaves; the flow is the rigid flow
  plus that residual, each pass solved again (a ``dis`` variant without ``grid``); ``wfinest=N`` and ``wgd=N`` give
  the warp passes' DIS its own finest level and gradient-descent iterations (the variant's otherwise);
- ``patch=N``, ``gd=N``, ``vr=N``, ``alpha=X``, ``delta=X``, ``gamma=X``: DIS's patch size, gradient-descent
  iterations, variational-refinement iterations and weights (smoothness, colour constancy, gradient constancy).

Writes ``flow_error.json``. A diagnostic for choices made on validation sequences; never point it at a test one.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from paper_repro import data, geometry
from paper_repro.bench.machine import machine_info
from paper_repro.budget import trajectory_scores, zero_motion_scores
from paper_repro.calibration import fit_gains
from paper_repro.config import load_experiment
from paper_repro.data.flow import resize_flow, rigid_flow, warp_refined_flow
from paper_repro.data.prior import motions_from_flow, pose_from_full_flow, solver_settings
from paper_repro.report.probe import print_scores, probe_report, write_report
from paper_repro.tum.files import Trajectory, read_groundtruth
from paper_repro.tum.images import load_depth, load_rgb
from paper_repro.tum.layout import sequence_camera, sequence_dir

# Options that set one more of DIS's parameters (the preset's own otherwise): name -> (setter, type).
DIS_SETTERS = {
    "patch": ("setPatchSize", int),
    "gd": ("setGradientDescentIterations", int),
    "vr": ("setVariationalRefinementIterations", int),
    "alpha": ("setVariationalRefinementAlpha", float),
    "delta": ("setVariationalRefinementDelta", float),
    "gamma": ("setVariationalRefinementGamma", float),
}
DEPTH_RESIZE = {"nearest": cv2.INTER_NEAREST, "exact": cv2.INTER_NEAREST_EXACT, "area": cv2.INTER_AREA}


def parse_variant(text: str) -> dict:
    source, size, *options = text.split(":")
    if source not in ("dis", "rigid"):
        raise SystemExit(f"variant {text!r}: source must be dis or rigid")
    height, width = (int(v) for v in size.split("x"))
    out = {
        "source": source, "height": height, "width": width, "finest": None, "stride": None, "depth": "nearest",
        "grid": None, "warp": 0, "wfinest": None, "wgd": None,
    }  # fmt: skip
    for option in options:
        key, _, value = option.partition("=")
        if key in DIS_SETTERS:
            out.setdefault("dis", {})[key] = DIS_SETTERS[key][1](value)
            continue
        if key not in ("finest", "stride", "depth", "grid", "warp", "wfinest", "wgd"):
            raise SystemExit(f"variant {text!r}: unknown option {key!r}")
        out[key] = value if key == "depth" else int(value)
    if out["depth"] not in DEPTH_RESIZE:
        raise SystemExit(f"variant {text!r}: depth must be one of {', '.join(DEPTH_RESIZE)}")
    grid = out["grid"]
    if grid is not None and (grid < 1 or (height, width) != (-(-480 // grid), -(-640 // grid))):
        raise SystemExit(f"variant {text!r}: grid={grid} samples {-(-480 // grid)}x{-(-640 // grid)} pixels")
    if out["warp"] and (source != "dis" or grid is not None):
        raise SystemExit(f"variant {text!r}: warp is for dis variants without grid")
    return out


def calc_flow(dis, gray0: np.ndarray, gray1: np.ndarray) -> np.ndarray:
    return dis.calc(gray0, gray1, None)


def variant_dis(cfg, v: dict):
    """OpenCV's DIS object of a ``dis`` variant: the experiment's settings, then the variant's own."""
    pre = data.Preprocessing.from_config(cfg)
    if v["finest"] is not None:
        pre = dataclasses.replace(pre, flow_finest_scale=v["finest"])
    dis = pre.flow_computer().dis
    if v["stride"] is not None:
        dis.setPatchStride(v["stride"])
    for key, value in v.get("dis", {}).items():
        getattr(dis, DIS_SETTERS[key][0])(value)
    return dis


def run_sequence(cfg, name: str, variants: list[str]) -> dict:
    folder = sequence_dir(cfg.data.root, name)
    frames = data.load_sequence_frames(folder, cfg, rate_hz=cfg.data.frame_rate_hz, name=name)
    gray = [cv2.cvtColor(load_rgb(folder / f), cv2.COLOR_RGB2GRAY) for f in frames.rgb_files]
    depth = [np.clip(load_depth(folder / f), 0.0, cfg.data.depth_clip_m).astype(np.float32) for f in frames.depth_files]
    camera = sequence_camera(folder, name)
    same = np.asarray(frames.frame_segment[1:]) == np.asarray(frames.frame_segment[:-1])
    true_relative = geometry.relative_poses(frames.frame_poses)
    true_vectors = geometry.pose_to_vector(true_relative, "rotvec")
    gt = read_groundtruth(folder / "groundtruth.txt")
    out: dict = {"frames": len(gray)}
    for text in variants:
        v = parse_variant(text)
        h, w = v["height"], v["width"]
        dis = variant_dis(cfg, v) if v["source"] == "dis" else None
        warp_dis = None
        if v["warp"]:
            warp_dis = variant_dis(cfg, v)
            if v["wfinest"] is not None:
                warp_dis.setFinestScale(v["wfinest"])
            if v["wgd"] is not None:
                warp_dis.setGradientDescentIterations(v["wgd"])
        flows, depths = [], []
        small_camera = camera.resized(h, w)
        small_vector = np.array([small_camera.fx, small_camera.fy, small_camera.cx, small_camera.cy])
        g, o = (v["grid"], v["grid"] // 2) if v["grid"] is not None else (1, 0)
        start = time.perf_counter()
        for k in range(len(gray) - 1):
            if v["source"] == "dis":
                full = dis.calc(gray[k], gray[k + 1], None)
                if v["warp"]:
                    small_depth = cv2.resize(depth[k], (w, h), interpolation=DEPTH_RESIZE[v["depth"]])
                    solve = functools.partial(
                        pose_from_full_flow, depth_m=small_depth, camera=small_vector, **solver_settings(cfg.model)
                    )
                    calc = functools.partial(calc_flow, warp_dis)
                    full = warp_refined_flow(calc, gray[k], gray[k + 1], full, depth[k], camera, solve, v["warp"])
            else:
                full = rigid_flow(depth[k], true_relative[k], camera)
            if v["grid"] is None:
                flows.append(resize_flow(full, h, w))
                depths.append(cv2.resize(depth[k], (w, h), interpolation=DEPTH_RESIZE[v["depth"]]))
            else:  # pixel (i, j) of the grid is the full frame's (g i + o, g j + o): its flow in grid pixels
                flows.append(full[o::g, o::g] / np.float32(g))
                depths.append(depth[k][o::g, o::g])
        flow_ms = (time.perf_counter() - start) / len(flows) * 1e3
        if v["grid"] is None:
            small = camera.resized(h, w)
            vector = np.array([small.fx, small.fy, small.cx, small.cy])
        else:
            vector = np.array([camera.fx / g, camera.fy / g, (camera.cx - o) / g, (camera.cy - o) / g])
        start = time.perf_counter()
        motion = motions_from_flow(np.stack(flows), np.stack(depths), vector, **solver_settings(cfg.model))
        solve_ms = (time.perf_counter() - start) / len(motion) * 1e3
        relative = geometry.vector_to_pose(motion, "rotvec")
        relative[~same] = np.eye(4)
        est = Trajectory.from_poses(frames.frame_stamps_s, geometry.integrate_relative(relative))
        _, gains = fit_gains(motion[same], true_vectors[same], 0.0)
        out[text] = {
            **trajectory_scores(gt, est),
            "gains_t_xyz_r_xyz": [round(float(g), 4) for g in gains],
            "flow_ms_per_pair": flow_ms,
            "solve_ms_per_pair": solve_ms,
        }
    out["zero motion"] = zero_motion_scores(gt, frames.frame_stamps_s)
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--variants",
        nargs="+",
        default=[
            "dis:64x96:finest=1", "dis:64x96:finest=0", "dis:64x96:finest=0:stride=4", "dis:64x96:finest=0:depth=area",
            "dis:120x160:finest=0", "rigid:64x96", "rigid:64x96:depth=exact", "rigid:120x160",
        ],
    )  # fmt: skip
    parser.add_argument("sequences", nargs="+")
    args = parser.parse_args(argv)
    for text in args.variants:
        parse_variant(text)  # refuse a bad variant before any work
    cfg = load_experiment(args.experiment)
    report = probe_report(args.experiment, cfg, machine_info(), flow_preset=cfg.data.flow_preset)
    for name in args.sequences:
        r = report["sequences"][name] = run_sequence(cfg, name, args.variants)
        print_scores(name, r, 32, lambda m: f", gains {m['gains_t_xyz_r_xyz']}" if "gains_t_xyz_r_xyz" in m else "")
    write_report(args.out, "flow_error.json", report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
