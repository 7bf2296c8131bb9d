"""The learning commands: ``train`` (one modality's pose network per split and seed) and ``model-summary``
(Table I as built, with each model's parameter counts)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from paper_repro.cli.common import add_experiment_args, add_split_seed_args, load_config, splits_and_seeds

# --------------------------------------------------------------------------------------------------------
# train


def add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train one modality's pose network (rgb, depth, imu, rgbd, fused)")
    add_experiment_args(p)
    add_split_seed_args(p)
    p.add_argument("--modality", required=True, help="rgb | depth | imu | rgbd | fused")
    p.add_argument("--force", action="store_true", help="train again even if the run is complete")
    p.set_defaults(run=_run_train, tensorflow=True)


def _run_train(args: argparse.Namespace) -> int:
    from paper_repro.train import train_runs

    cfg = load_config(args)
    splits, seeds = splits_and_seeds(cfg, args)
    train_runs(cfg, splits, seeds, args.modality, force=args.force)
    return 0


# --------------------------------------------------------------------------------------------------------
# pretrain


def add_pretrain(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pretrain",
        help="pretrain the encoders of pretrain.modalities on the exact optical flow of the training sequences",
        description="Writes <modality>_encoder.weights.h5 and a MANIFEST.sha256 into pretrain.out_dir; "
        "train.pretrained_encoders starts the networks from them. Validation sequences only score; test "
        "sequences are never read. Resumes after a kill.",
    )
    add_experiment_args(p)
    p.add_argument("--modality", action="append", help="rgb | depth (default: pretrain.modalities)")
    p.add_argument("--force", action="store_true", help="pretrain again even if the encoder is there")
    p.set_defaults(run=_run_pretrain, tensorflow=True)


def _run_pretrain(args: argparse.Namespace) -> int:
    from paper_repro.pretrain.run import pretrain

    cfg = load_config(args)
    pretrain(cfg, args.modality, force=args.force)
    return 0


# --------------------------------------------------------------------------------------------------------
# model-summary


def add_model_summary(sub: argparse._SubParsersAction) -> None:
    from paper_repro.modalities import MODALITIES

    p = sub.add_parser(
        "model-summary",
        help="Table-I-style listing of the encoders and parameter counts of each model, from the built networks",
        description="Builds the experiment's networks at its configured input size and lists each encoder's "
        "layers (kernel, stride, feature size width x height, channels, parameters) and each model's parameter "
        "counts (encoders, pose LSTM, head, total). The paper profile's fused model allocates about 2.3 GB.",
    )
    add_experiment_args(p)
    p.add_argument("--modality", choices=MODALITIES, help="only this model (default: all of them)")
    p.add_argument("--json", type=Path, help="also write the summary to this JSON file")
    p.add_argument(
        "--force", action="store_true", help="replace an existing --json file that paper-repro did not write"
    )
    p.set_defaults(run=_run_model_summary, tensorflow=True)


def _run_model_summary(args: argparse.Namespace) -> int:
    from paper_repro.atomic import atomic_write_text
    from paper_repro.errors import ConfigError, ModelError
    from paper_repro.modalities import MODALITIES
    from paper_repro.models.summary import format_summary, model_summary

    config = load_config(args)
    if args.json:  # before building the networks
        from paper_repro.user_files import check_output, has_json_keys

        check_output(
            args.json,
            [args.experiment, config.path],
            has_json_keys("input", "encoders", "models"),
            force=args.force,
            what="listing of paper-repro model-summary",
        )
    try:
        summary = model_summary(config, (args.modality,) if args.modality else MODALITIES)
    except ModelError as e:  # the [model] section is inconsistent: name the experiment file
        raise ConfigError(args.experiment, str(e)) from None
    sys.stdout.write(format_summary(summary))
    if args.json:
        atomic_write_text(args.json, json.dumps(summary, indent=2) + "\n")
    return 0
