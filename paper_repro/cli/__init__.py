"""The ``paper-repro`` command line: argparse subcommands, each parsing, calling one library function, writing.

One module per group of commands, each holding its commands' flags (``add_<command>``) and handlers:
:mod:`~paper_repro.cli.data` (download, inputs, synth, prepare, imu, imu-check), :mod:`~paper_repro.cli.train` (train,
model-summary), :mod:`~paper_repro.cli.predict` (predict, odometry, generalisation, unseen, baseline),
:mod:`~paper_repro.cli.report` (evaluate, evaluate-all, table2, figure5, check, curves, budget,
export-weights) and :mod:`~paper_repro.cli.bench`; :mod:`~paper_repro.cli.common` has the flag types and the
experiment flags.
This module assembles the parser and runs a command (:func:`main`, the ``paper-repro`` entry point).

Every :class:`~paper_repro.errors.PaperReproError` becomes one line on stderr and exit status 2.
Library modules are imported inside the handlers so that light commands never load TensorFlow.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable

from paper_repro import __version__
from paper_repro.cli.bench import add_bench
from paper_repro.cli.common import EXIT_USAGE, Parser, add_experiment_args, load_config, os_error_line
from paper_repro.cli.data import add_download, add_imu, add_imu_check, add_inputs, add_prepare, add_synth
from paper_repro.cli.predict import (
    add_baseline,
    add_calibrate,
    add_generalisation,
    add_odometry,
    add_predict,
    add_unseen,
)
from paper_repro.cli.report import (
    add_budget,
    add_check,
    add_curves,
    add_evaluate,
    add_evaluate_all,
    add_export_weights,
    add_figure5,
    add_table2,
)
from paper_repro.cli.train import add_model_summary, add_pretrain, add_train
from paper_repro.errors import PaperReproError
from paper_repro.log import configure_logging
from paper_repro.native_stderr import held_stderr

__all__ = ["COMMANDS", "EXIT_USAGE", "build_parser", "main", "tensorflow_commands"]


# --------------------------------------------------------------------------------------------------------
# config


def add_config(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print an experiment's resolved config (inheritance and --set applied)")
    add_experiment_args(p)
    p.set_defaults(run=_run_config)


def _run_config(args: argparse.Namespace) -> int:
    from paper_repro.config import dump_experiment

    sys.stdout.write(dump_experiment(load_config(args)))
    return 0


# --------------------------------------------------------------------------------------------------------

COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    add_evaluate,
    add_config,
    add_synth,
    add_pretrain,
    add_train,
    add_predict,
    add_odometry,
    add_calibrate,
    add_generalisation,
    add_export_weights,
    add_curves,
    add_budget,
    add_unseen,
    add_baseline,
    add_evaluate_all,
    add_table2,
    add_figure5,
    add_prepare,
    add_check,
    add_bench,
    add_download,
    add_inputs,
    add_imu,
    add_imu_check,
    add_model_summary,
]


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="paper-repro",
        description="Reproduction kit for 'SLAM for Robotic Navigation by Fusing RGB-D and Inertial Data in "
        "Recurrent and Convolutional Neural Networks'.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    verbosity = parser.add_mutually_exclusive_group()
    verbosity.add_argument(
        "--quiet", "-q", action="store_true", help="progress messages off (errors and command output stay)"
    )
    verbosity.add_argument("--verbose", "-v", action="store_true", help="debug messages too")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def tensorflow_commands(parser: argparse.ArgumentParser | None = None) -> frozenset[str]:
    """The commands that build or run a network, each marked where its parser is built
    (``set_defaults(tensorflow=True)``): TensorFlow is imported quietly before they start."""
    parser = parser or build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return frozenset(name for name, p in sub.choices.items() if p.get_default("tensorflow"))


def import_tensorflow_quietly() -> None:
    """Import TensorFlow without its C++ notes (a no-op once imported)."""
    if "tensorflow" in sys.modules or os.environ.get("TF_CPP_MIN_LOG_LEVEL") == "0":
        return
    # Import only: starting a device here would fix TensorFlow's device list before a "mirrored" training run
    # splits the CPU into logical devices (paper_repro.train.distribute), which must come first.
    with held_stderr():
        import tensorflow  # noqa: F401


def main(argv: list[str] | None = None) -> int:
    # TensorFlow's C++ notes (oneDNN, CPU features) would stand before the kit's own one-line errors and progress;
    # TF_CPP_MIN_LOG_LEVEL=0 in the environment brings them back (paper_repro/native_stderr.py).
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO)
    try:
        if getattr(args, "tensorflow", False):  # set where the command's parser is built
            import_tensorflow_quietly()
        return int(args.run(args) or 0)
    except PaperReproError as e:
        print(f"paper-repro {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:
        # Disk full, permission denied, a folder where a file should be: one line naming the path, no traceback.
        print(f"paper-repro {args.command}: error: {os_error_line(e)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"paper-repro {args.command}: interrupted", file=sys.stderr)
        return 130
