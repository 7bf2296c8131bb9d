"""What every command module shares: flag types, the one-line usage errors, the experiment flags and loading."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from paper_repro.arg_types import non_negative_int as non_negative_int
from paper_repro.arg_types import positive_int as positive_int
from paper_repro.config import ExperimentConfig, load_experiment

if TYPE_CHECKING:
    from paper_repro.tum.trajectories import TrajectoryLookup

EXIT_USAGE = 2


# --------------------------------------------------------------------------------------------------------
# Flag values: argparse types that refuse what no setting can mean (the message names the flag)


def _number(text: str, *, lo: float | None = None, strict: bool = False) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number. Received: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number. Received: {text!r}")
    if lo is not None and (value <= lo if strict else value < lo):
        raise argparse.ArgumentTypeError(f"expected a number {'>' if strict else '>='} {lo:g}. Received: {text!r}")
    return value


def positive_float(text: str) -> float:
    return _number(text, lo=0.0, strict=True)


def non_negative_float(text: str) -> float:
    return _number(text, lo=0.0)


class Parser(argparse.ArgumentParser):
    """argparse with usage errors on one line (the kit's error style), exit status 2 as argparse has it."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def os_error_line(e: OSError) -> str:
    """An OSError as one line that names its path(s): 'PATH: reason' rather than Python's '[Errno n] ...'."""
    reason = e.strerror or str(e) or type(e).__name__
    if e.filename is not None and e.filename2 is not None:
        return f"{e.filename} -> {e.filename2}: {reason}"
    if e.filename is not None:
        return f"{e.filename}: {reason}"
    return " ".join(str(e).split()) or reason


# Commands that work without an experiment (imu, synth of one sequence) read their settings from the
# checkout's experiments/base.toml (the kit is installed editable).
DEFAULT_EXPERIMENT = Path(__file__).resolve().parents[2] / "experiments" / "base.toml"


def add_set_arg(p: argparse.ArgumentParser, help: str = "override a config value, e.g. --set train.epochs=2") -> None:
    """``--set KEY=VALUE`` (repeatable) into ``args.overrides``: a config value overridden in TOML syntax
    (:func:`paper_repro.config.parse_override`)."""
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=f"{help} (repeatable)"
    )


def add_experiment_args(
    p: argparse.ArgumentParser, *, required: bool = True, help: str = "experiment config, e.g. experiments/demo.toml"
) -> None:
    p.add_argument("--experiment", required=required, type=Path, help=help)
    add_set_arg(p)


def user_cache_dir() -> Path:
    """Where ``odometry`` and ``unseen`` keep their frame caches when the model's config gives a relative
    ``data.cache_dir``: ``$XDG_CACHE_HOME/paper-repro``, else ``~/.cache/paper-repro`` (the XDG base-directory
    convention), never under the folder the command is run from."""
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base and Path(base).is_absolute() else Path.home() / ".cache") / "paper-repro"


def add_cache_dir_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cache-dir",
        type=Path,
        help="folder for the preprocessed-frame cache (default: the config's data.cache_dir if absolute, else "
        "$XDG_CACHE_HOME/paper-repro or ~/.cache/paper-repro, not under the current folder; "
        "--set data.cache_dir=... wins over both)",
    )


def load_config(args: argparse.Namespace) -> ExperimentConfig:
    """The experiment of --experiment (experiments/base.toml where it is optional and not given)."""
    return load_experiment(args.experiment or DEFAULT_EXPERIMENT, args.overrides)


def trajectory_lookup() -> TrajectoryLookup:
    """Where this command looks up ``tum:<id>`` trajectories: ``PAPER_REPRO_TUM_MIRROR`` (the one place the
    environment is read) or ../shared/tum, then the kit's copy, then data/inputs/tum (paper_repro.tum.trajectories)."""
    from paper_repro.tum.trajectories import TrajectoryLookup

    return TrajectoryLookup.from_environment(os.environ)


# --------------------------------------------------------------------------------------------------------
# --split / --seed, and the commands that take only --experiment


def add_split_seed_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--split", action="append", help="split name (repeatable; default: every split of the experiment)")
    p.add_argument(
        "--seed", type=non_negative_int, action="append", help="training seed (repeatable; default: train.seeds)"
    )


def splits_and_seeds(cfg: ExperimentConfig, args: argparse.Namespace) -> tuple[list[str], list[int]]:
    splits = args.split or list(cfg.splits)
    for name in splits:
        cfg.split(name)  # a clear error for an unknown split before any work starts
    return splits, args.seed or list(cfg.train.seeds)


def experiment_command(
    name: str, help: str, target: str, *, tensorflow: bool = False
) -> Callable[[argparse._SubParsersAction], None]:
    """A subcommand that takes only --experiment/--set, calls ``module:function(cfg)`` and prints the path it wrote;
    ``tensorflow``: it loads networks (TensorFlow is imported quietly first, :func:`paper_repro.cli.main`)."""
    module, function = target.split(":")

    def run(args: argparse.Namespace) -> int:
        import importlib

        print(f"wrote {getattr(importlib.import_module(module), function)(load_config(args))}")
        return 0

    def add(sub: argparse._SubParsersAction) -> None:
        p = sub.add_parser(name, help=help)
        add_experiment_args(p)
        p.set_defaults(run=run, tensorflow=tensorflow)

    return add
