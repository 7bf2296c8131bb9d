"""Time one sequence's frame cache built with and without the reverse flow (issue 13, the study's budget).

    python tools/cache_timing.py --experiment experiments/study.toml --sequence synth_fr2_desk \\
        --out results/study/timing

Builds the cache of every 10 Hz frame of the sequence (:func:`paper_repro.data.build_frame_cache`, the
experiment's preprocessing and ``data.cache_workers``) into fresh folders under ``--scratch``, once with the flow
only (what validation, test and odometry caches hold) and once with the flow back too (training's, for the
time-reversal augmentation). Writes ``cache_reverse_flow.json``. Run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from paper_repro import data
from paper_repro.bench.machine import machine_info
from paper_repro.config import load_experiment
from paper_repro.report.probe import probe_report, write_report
from paper_repro.tum.layout import sequence_dir


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    parser.add_argument("--sequence", required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--scratch", type=Path, default=Path("runs/cache_timing"), help="emptied, then filled")
    args = parser.parse_args(argv)
    cfg = load_experiment(args.experiment)
    frames = data.load_prediction_samples(sequence_dir(cfg.data.root, args.sequence), cfg, name=args.sequence)
    pre = data.Preprocessing.from_config(cfg)
    report = probe_report(
        args.experiment,
        cfg,
        machine_info(),
        per_sequence=False,
        sequence=args.sequence,
        frames=len(frames.frame_stamps_s),
        workers=cfg.data.cache_workers,
    )
    for reverse in (False, True):
        folder = args.scratch / f"reverse_{reverse}"
        shutil.rmtree(folder, ignore_errors=True)
        start = time.perf_counter()
        data.build_frame_cache(frames, pre, folder, cfg.data.cache_workers, reverse=reverse)
        report[f"build_s_reverse_{str(reverse).lower()}"] = round(time.perf_counter() - start, 1)
        print(f"{args.sequence}, reverse flow {reverse}: {report[f'build_s_reverse_{str(reverse).lower()}']} s")
    shutil.rmtree(args.scratch, ignore_errors=True)
    write_report(args.out, "cache_reverse_flow.json", report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
