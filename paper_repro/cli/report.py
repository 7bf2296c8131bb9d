"""The report commands: ``evaluate`` (one trajectory), ``evaluate-all``, ``table2``, ``figure5``, ``check``,
``curves``, ``budget`` and ``export-weights``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from paper_repro.cli.common import (
    add_experiment_args,
    experiment_command,
    load_config,
    positive_float,
    trajectory_lookup,
)

# --------------------------------------------------------------------------------------------------------
# evaluate


def add_evaluate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="ATE and RPE of an estimated TUM trajectory against ground truth",
        description="ATE RMSE on the TUM protocol (association within --max-diff seconds, rigid alignment "
        "without scale) and RPE per frame and per second.",
    )
    p.add_argument("groundtruth", type=Path, help="ground-truth trajectory (TUM format)")
    p.add_argument("estimate", type=Path, help="estimated trajectory (TUM format)")
    p.add_argument("--max-diff", type=positive_float, default=0.02, help="association window in seconds (TUM: 0.02)")
    p.add_argument("--json", type=Path, help="also write every metric to this JSON file")
    p.add_argument(
        "--force", action="store_true", help="replace an existing --json file that paper-repro did not write"
    )
    p.set_defaults(run=_run_evaluate)


EVALUATE_KEYS = ("groundtruth", "estimate", "ate_rmse_m")  # what every evaluate --json record holds


def _run_evaluate(args: argparse.Namespace) -> int:
    from paper_repro.atomic import atomic_write_text
    from paper_repro.scoring.trajectory_errors import evaluate_trajectory
    from paper_repro.tum.files import read_groundtruth, read_trajectory
    from paper_repro.user_files import check_output, has_json_keys

    if args.json:  # before any work: never one of the trajectories read, nor a file of someone else's
        check_output(
            args.json,
            [args.groundtruth, args.estimate],
            has_json_keys(*EVALUATE_KEYS),
            force=args.force,
            what="metrics of paper-repro evaluate",
        )
    metrics = evaluate_trajectory(read_groundtruth(args.groundtruth), read_trajectory(args.estimate), args.max_diff)
    for key in ("ate_rmse_m", "n_pairs", "rpe_trans_m", "rpe_rot_deg"):
        value = metrics[key]
        print(f"{key} {value:.6f}" if isinstance(value, float) else f"{key} {value}")
    if args.json:
        record = {"groundtruth": str(args.groundtruth), "estimate": str(args.estimate), **metrics}
        atomic_write_text(args.json, json.dumps(record, indent=2) + "\n")
    return 0


add_export_weights = experiment_command(
    "export-weights",
    "copy the experiment's trained networks into results/<experiment>/weights/ with a sha256 manifest",
    "paper_repro.scoring.shipped_weights:export_weights",
    tensorflow=True,
)
add_curves = experiment_command(
    "curves",
    "learning curves (train and validation loss per epoch) -> learning_curves.png",
    "paper_repro.report.curves:make_learning_curves",
)
add_budget = experiment_command(
    "budget",
    "the per-frame accuracy the [budget] ATE goals need, and where each method's ATE comes from -> budget.*",
    "paper_repro.report.budget:make_budget",
)


# --------------------------------------------------------------------------------------------------------
# evaluate-all / table2 / figure5


add_evaluate_all = experiment_command(
    "evaluate-all",
    "ATE and RPE of every trajectory of an experiment -> metrics.json",
    "paper_repro.report.metrics:evaluate_all",
)


def add_table2(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("table2", help="Table II from metrics.json -> table2.{md,csv,tex}")
    add_experiment_args(p)
    p.set_defaults(run=_run_table2)


def _run_table2(args: argparse.Namespace) -> int:
    from paper_repro.paths import results_dir
    from paper_repro.report.table2 import write_table2

    out = results_dir(load_config(args))
    paths = write_table2(out / "metrics.json", out)
    sys.stdout.write(paths[0].read_text())
    print("\n".join(f"wrote {p}" for p in paths))
    return 0


def add_figure5(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figure5", help="Figure 5: trajectories vs ground truth and reconstructions")
    add_experiment_args(p)
    p.set_defaults(run=_run_figure5)


def _run_figure5(args: argparse.Namespace) -> int:
    from paper_repro.report.figure5 import make_figure5

    for path in make_figure5(load_config(args)):
        print(f"wrote {path}")
    return 0


def add_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="reproduction check: artifacts parse, numbers recompute, fused beats zero motion")
    add_experiment_args(p)
    p.add_argument(
        "--committed",
        action="store_true",
        help="check the committed results/<experiment>/ only (no data needed): metrics.json recomputes from the "
        "committed trajectories and the ground-truth rows it names (TUM's trajectories, found as `paper-repro "
        "inputs` finds them), table2.md matches it",
    )
    p.set_defaults(run=_run_check)


def _run_check(args: argparse.Namespace) -> int:
    cfg = load_config(args)
    if args.committed:  # a fresh clone: no OpenCV or trimesh to load
        from paper_repro.report.check import check_committed

        check_committed(cfg, trajectory_lookup())
    else:
        from paper_repro.report.check_outputs import check_experiment

        check_experiment(cfg, trajectory_lookup())
    print(f"reproduction check of {cfg.name!r} passed")
    return 0
