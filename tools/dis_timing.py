"""Time DIS's flow per 640x480 pair under settings of ``data.flow_*`` (issue 13), on one and on every core.

    python tools/dis_timing.py --experiment experiments/study.toml --sequence val_fr2_coke \\
        --out results/study/selection/flow_dis \\
        "" "data.flow_refinement_iterations=0,data.flow_gradient_iterations=50"

Each variant is a comma-separated list of config overrides (empty: the experiment's own), timed on the first
``--pairs`` 10 Hz pairs of the sequence after one warm-up pair, with OpenCV's thread pool at 1 and at the
machine's core count: the flow and its resizing to the network's size, as the frame cache computes them (no
decoding, no cache). Run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2

from paper_repro import data
from paper_repro.bench.machine import machine_info
from paper_repro.config import load_experiment
from paper_repro.report.probe import probe_report, write_report
from paper_repro.tum.images import load_rgb
from paper_repro.tum.layout import sequence_dir


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--sequence", required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--pairs", type=int, default=30)
    parser.add_argument("variants", nargs="+")
    args = parser.parse_args(argv)
    cfg = load_experiment(args.experiment)
    folder = sequence_dir(cfg.data.root, args.sequence)
    frames = data.load_sequence_frames(folder, cfg, rate_hz=cfg.data.frame_rate_hz, name=args.sequence)
    computer = data.Preprocessing.from_config(cfg).flow_computer()
    gray = [computer.gray(load_rgb(folder / f)) for f in frames.rgb_files[: args.pairs + 1]]
    report = probe_report(
        args.experiment,
        cfg,
        machine_info(),
        per_sequence=False,
        sequence=args.sequence,
        pairs=len(gray) - 1,
        variants={},
    )
    threads = cv2.getNumThreads()
    for variant in args.variants:
        overrides = [o for o in variant.split(",") if o]
        flow = data.Preprocessing.from_config(load_experiment(args.experiment, overrides)).flow_computer()
        row = {}
        for n in sorted({1, os.cpu_count() or 1}):
            cv2.setNumThreads(n)
            flow.from_gray(gray[0], gray[1])  # warm-up
            start = time.perf_counter()
            for a, b in zip(gray[:-1], gray[1:], strict=True):
                flow.from_gray(a, b)
            row[f"ms_per_pair_{n}_threads"] = round((time.perf_counter() - start) / (len(gray) - 1) * 1e3, 1)
        cv2.setNumThreads(threads)
        label = variant or "(the experiment's own)"
        report["variants"][label] = row
        print(f"{label}: {row}", flush=True)
    write_report(args.out, "dis_timing.json", report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
