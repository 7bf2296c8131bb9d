"""``paper-repro bench``: the speed and memory figures of :mod:`paper_repro.bench` -> results/bench.json."""

from __future__ import annotations

import argparse
from pathlib import Path

from paper_repro.cli.common import add_set_arg, trajectory_lookup


def add_bench(sub: argparse._SubParsersAction) -> None:
    from paper_repro.bench import SECTIONS

    p = sub.add_parser("bench", help="speed and memory figures (inference, training, input pipeline, renderer)")
    p.add_argument("--paper", type=Path, default=Path("experiments/paper.toml"), help="the paper profile")
    p.add_argument("--demo", type=Path, default=Path("experiments/demo.toml"), help="the demo profile (data, bf16 ATE)")
    p.add_argument("--out", type=Path, default=Path("results/bench.json"))
    p.add_argument("--quick", action="store_true", help="fewer repeats (for a first look)")
    p.add_argument(
        "--sections",
        nargs="+",
        choices=SECTIONS,
        help="measure only these (the other sections of an existing --out file are kept); default: all",
    )
    p.add_argument("--window", type=int, default=7, help="pairs per call of the windowed section (default 7)")
    p.add_argument(
        "--small",
        action="store_true",
        help="small probes and one repeat (tests; with --set for a tiny network): not the machine's figures",
    )
    add_set_arg(p, "override a value of both")
    p.set_defaults(run=_run_bench, tensorflow=True)


def _run_bench(args: argparse.Namespace) -> int:
    from paper_repro.bench import SECTIONS
    from paper_repro.bench.run import run_bench
    from paper_repro.bench.table import format_table
    from paper_repro.user_files import check_output_file, refuse_overwriting_inputs

    check_output_file(args.out)
    refuse_overwriting_inputs(args.out, [args.paper, args.demo])
    record = run_bench(
        args.paper,
        args.demo,
        args.out,
        quick=args.quick,
        sections=tuple(args.sections or SECTIONS),
        overrides=tuple(args.overrides),
        small=args.small,
        window=args.window,
        lookup=trajectory_lookup(),
    )
    print(format_table(record))
    print(f"wrote {args.out}")
    return 0
