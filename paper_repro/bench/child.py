"""The child process of the bench's training section: one optimizer step of one modality, its figures as JSON.

``python -m paper_repro.bench.child --experiment experiments/paper.toml --modality fused --repeats 3`` prints
:func:`~paper_repro.bench.training.training_step_figures` as one JSON line on stdout. The training section
(:func:`~paper_repro.bench.training.bench_training`) starts one per modality, so that each peak resident memory
is that modality's alone.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from paper_repro.arg_types import positive_int
from paper_repro.bench.training import training_step_figures
from paper_repro.modalities import MODALITIES


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m paper_repro.bench.child",
        description="One optimizer step of one modality at an experiment's profile (the bench's training "
        "section): samples/s, FLOPs and this process's peak resident memory, as one JSON line on stdout.",
    )
    p.add_argument("--experiment", required=True, type=Path, help="the profile, e.g. experiments/paper.toml")
    p.add_argument("--modality", required=True, choices=MODALITIES, help="the network to train")
    p.add_argument("--repeats", type=positive_int, default=3, help="timed steps after one warm-up (default 3)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    print(json.dumps(training_step_figures(args.experiment, args.modality, args.repeats)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
