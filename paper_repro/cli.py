"""The ``paper-repro`` command line: argparse subcommands, each parsing, calling one library function, writing.

Every :class:`~paper_repro.errors.PaperReproError` becomes one line on stderr and exit status 2.
Library modules are imported inside the handlers so that light commands never load TensorFlow.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

from paper_repro import __version__
from paper_repro.errors import PaperReproError

EXIT_USAGE = 2


def _add_experiment_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--experiment", required=True, type=Path, help="experiment config, e.g. experiments/demo.toml")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set train.epochs=2 (repeatable)",
    )


def _load_config(args: argparse.Namespace):
    from paper_repro.config import load_experiment

    return load_experiment(args.experiment, args.overrides)


# --------------------------------------------------------------------------------------------------------
# evaluate


def _add_evaluate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="ATE and RPE of an estimated TUM trajectory against ground truth",
        description="ATE RMSE on the TUM protocol (association within --max-diff seconds, rigid alignment "
        "without scale) and RPE per frame and per second.",
    )
    p.add_argument("groundtruth", type=Path, help="ground-truth trajectory (TUM format)")
    p.add_argument("estimate", type=Path, help="estimated trajectory (TUM format)")
    p.add_argument("--max-diff", type=float, default=0.02, help="association window in seconds (TUM: 0.02)")
    p.add_argument("--json", type=Path, help="also write every metric to this JSON file")
    p.set_defaults(run=_run_evaluate)


def _run_evaluate(args: argparse.Namespace) -> int:
    from paper_repro.atomic import atomic_write_text
    from paper_repro.evaluate import evaluate_trajectory
    from paper_repro.tum.files import read_groundtruth, read_trajectory

    metrics = evaluate_trajectory(read_groundtruth(args.groundtruth), read_trajectory(args.estimate), args.max_diff)
    for key in ("ate_rmse_m", "n_pairs", "rpe_trans_m", "rpe_rot_deg"):
        value = metrics[key]
        print(f"{key} {value:.6f}" if isinstance(value, float) else f"{key} {value}")
    if args.json:
        record = {"groundtruth": str(args.groundtruth), "estimate": str(args.estimate), **metrics}
        atomic_write_text(args.json, json.dumps(record, indent=2) + "\n")
    return 0


# --------------------------------------------------------------------------------------------------------
# config


def _add_config(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print an experiment's resolved config (inheritance and --set applied)")
    _add_experiment_args(p)
    p.set_defaults(run=_run_config)


def _run_config(args: argparse.Namespace) -> int:
    from paper_repro.config import dump_experiment

    sys.stdout.write(dump_experiment(_load_config(args)))
    return 0


# --------------------------------------------------------------------------------------------------------
# model-summary


def _add_model_summary(sub: argparse._SubParsersAction) -> None:
    from paper_repro.modalities import MODALITIES

    p = sub.add_parser(
        "model-summary",
        help="Table-I-style listing of the encoders and parameter counts of each model, from the built networks",
        description="Builds the experiment's networks at its configured input size and lists each encoder's "
        "layers (kernel, stride, feature size width x height, channels, parameters) and each model's parameter "
        "counts (encoders, pose LSTM, head, total). The paper profile's fused model allocates about 2.3 GB.",
    )
    _add_experiment_args(p)
    p.add_argument("--modality", choices=MODALITIES, help="only this model (default: all of them)")
    p.add_argument("--json", type=Path, help="also write the summary to this JSON file")
    p.set_defaults(run=_run_model_summary)


def _run_model_summary(args: argparse.Namespace) -> int:
    from paper_repro.atomic import atomic_write_text
    from paper_repro.errors import ConfigError, ModelError
    from paper_repro.modalities import MODALITIES
    from paper_repro.models.summary import format_summary, model_summary

    config = _load_config(args)
    try:
        summary = model_summary(config, (args.modality,) if args.modality else MODALITIES)
    except ModelError as e:  # the [model] section is inconsistent: name the experiment file
        raise ConfigError(args.experiment, str(e)) from None
    sys.stdout.write(format_summary(summary))
    if args.json:
        atomic_write_text(args.json, json.dumps(summary, indent=2) + "\n")
    return 0


# --------------------------------------------------------------------------------------------------------

COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_evaluate,
    _add_config,
    _add_model_summary,
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="paper-repro",
        description="Reproduction kit for 'SLAM for Robotic Navigation by Fusing RGB-D and Inertial Data in "
        "Recurrent and Convolutional Neural Networks'.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except PaperReproError as e:
        print(f"paper-repro {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"paper-repro {args.command}: interrupted", file=sys.stderr)
        return 130
