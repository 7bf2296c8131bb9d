"""The prediction commands: ``predict`` (trained networks over the test sequences), ``odometry`` (one network
over any TUM folder), ``generalisation``, ``unseen`` (against zero motion) and ``baseline``.

Each command imports its library module when it runs, not at start-up: most of them load TensorFlow, which
``paper-repro`` imports quietly first, and only for the commands that mark themselves so
(``set_defaults(tensorflow=True)``; :func:`paper_repro.cli.tensorflow_commands`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from paper_repro.cli.common import (
    add_cache_dir_arg,
    add_experiment_args,
    add_set_arg,
    add_split_seed_args,
    load_config,
    splits_and_seeds,
    user_cache_dir,
)
from paper_repro.errors import PaperReproError

# --------------------------------------------------------------------------------------------------------
# predict / odometry / generalisation / unseen


def add_predict(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("predict", help="run trained networks over test sequences and write TUM trajectories")
    add_experiment_args(p)
    add_split_seed_args(p)
    p.add_argument("--sequence", action="append", help="test sequence (repeatable; default: the split's test set)")
    p.add_argument(
        "--modality", action="append", help="modality (repeatable; default: every modality with a trained model)"
    )
    p.set_defaults(run=_run_predict, tensorflow=True)


def _run_predict(args: argparse.Namespace) -> int:
    from paper_repro.predict import predict_trained

    cfg = load_config(args)
    splits, seeds = splits_and_seeds(cfg, args)
    predict_trained(cfg, splits, seeds, sequences=args.sequence or (), modalities=args.modality or ())
    return 0


def add_odometry(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "odometry",
        help="run one trained network (a .keras file) over any TUM-layout folder and write its TUM trajectory",
        description="Settings come from the config.toml saved beside the model (or --experiment). The folder "
        "needs rgb.txt and depth.txt (every 10 Hz frame is estimated) and, for the imu and fused networks, imu.txt "
        "(plus groundtruth.txt to bridge its short gaps; longer ones need --fallback-model).",
    )
    p.add_argument(
        "--model", required=True, type=Path, help="a trained model.keras (runs/... or results/<profile>/weights/...)"
    )
    p.add_argument("--sequence", required=True, type=Path, help="a TUM-layout sequence folder")
    p.add_argument("--out", required=True, type=Path, help="the estimated trajectory to write (TUM format)")
    p.add_argument(
        "--fallback-model",
        type=Path,
        help="an rgbd network's .keras file: estimates the frame pairs an imu or fused network has no IMU for",
    )
    p.add_argument("--experiment", type=Path, help="the config the model was trained with (default: beside the model)")
    p.add_argument(
        "--calibrated",
        action="store_true",
        help="divide the per-pair motion by the gains of the calibration.json beside the model (a deviation; "
        "fitted on validation sequences by paper-repro calibrate)",
    )
    add_set_arg(p, "override a value of the config")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --out file that paper-repro odometry did not write (never one of the inputs)",
    )
    add_cache_dir_arg(p)
    p.set_defaults(run=_run_odometry, tensorflow=True)


def _run_odometry(args: argparse.Namespace) -> int:
    from paper_repro.user_files import check_odometry_output

    if not args.model.is_file():
        raise PaperReproError(f"{args.model}: no such model file (expected a trained model.keras)")
    # Before the network loads: --out is not an input, nor a file of someone else's (without --force)
    check_odometry_output(args.out, args.model, args.sequence, args.experiment, args.fallback_model, force=args.force)
    from paper_repro.predict import run_odometry

    run_odometry(
        args.model,
        args.sequence,
        args.out,
        config_file=args.experiment,
        overrides=tuple(args.overrides),
        fallback_model_file=args.fallback_model,
        calibrated=args.calibrated,
        force=args.force,
        cache_dir=args.cache_dir,
        default_cache_dir=user_cache_dir(),
    )
    return 0


def add_calibrate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="fit the per-pair gains of the networks of calibrate.modalities on each split's validation sequences",
        description="Writes calibration.json beside each model (runs/..., or the shipped copy); predict then writes "
        "each calibrated test trajectory beside the raw one as <modality>_cal. Test sequences are never read.",
    )
    add_experiment_args(p)
    add_split_seed_args(p)
    p.set_defaults(run=_run_calibrate, tensorflow=True)


def _run_calibrate(args: argparse.Namespace) -> int:
    from paper_repro.predict.calibrate import calibrate_trained

    cfg = load_config(args)
    splits, seeds = splits_and_seeds(cfg, args)
    calibrate_trained(cfg, splits, seeds)
    return 0


def add_generalisation(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "generalisation",
        help="per-frame RPE of trained networks on their training, validation and test sequences, vs zero motion",
    )
    add_experiment_args(p)
    add_split_seed_args(p)
    p.add_argument("--modality", action="append", help="modality (repeatable; default: every trained one)")
    p.add_argument(
        "--json", type=Path, help="write the report here (default: results/<experiment>/generalisation.json)"
    )
    p.add_argument(
        "--force", action="store_true", help="replace an existing --json file (or the .md beside it) not the kit's"
    )
    p.set_defaults(run=_run_generalisation, tensorflow=True)


def _run_generalisation(args: argparse.Namespace) -> int:
    from paper_repro.report.generalisation import format_generalisation, write_generalisation

    cfg = load_config(args)
    splits, seeds = splits_and_seeds(cfg, args)
    if args.json:  # before any network runs
        from paper_repro.user_files import check_output, has_header_line, has_json_keys

        for path, test, what in (
            (args.json, has_json_keys("experiment", "metric", "reports", "summary"), "generalisation record"),
            (args.json.with_suffix(".md"), has_header_line("# Per-frame RPE against zero motion"), "report heading"),
        ):
            check_output(path, [args.experiment, cfg.path], test, force=args.force, what=what)
    path, record = write_generalisation(cfg, splits, seeds, args.modality, args.json)
    print(format_generalisation(record))
    print(f"wrote {path}")
    return 0


def add_unseen(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "unseen",
        help="trained networks (model files) on a sequence nothing trained or tested on, against zero motion",
    )
    p.add_argument("--model", action="append", required=True, type=Path, help="a model.keras (repeatable)")
    p.add_argument("--sequence", required=True, type=Path, help="a TUM-layout folder with imu.txt")
    p.add_argument("--out", required=True, type=Path, help="folder for <sequence>.{json,md} and the trajectories")
    p.add_argument("--experiment", type=Path, help="the config the models were trained with (default: beside each)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace existing files in --out that paper-repro unseen did not write (never one of the inputs)",
    )
    add_cache_dir_arg(p)
    p.set_defaults(run=_run_unseen, tensorflow=True)


def _run_unseen(args: argparse.Namespace) -> int:
    from paper_repro.report.generalisation import unseen_report

    for model in args.model:
        if not model.is_file():
            raise PaperReproError(f"{model}: no such model file (expected a trained model.keras)")
    path, _ = unseen_report(  # its outputs are checked before any network runs
        args.model,
        args.sequence,
        args.out,
        config_file=args.experiment,
        force=args.force,
        cache_dir=args.cache_dir,
        default_cache_dir=user_cache_dir(),
    )
    print(path.with_suffix(".md").read_text())
    print(f"wrote {path}")
    return 0


# --------------------------------------------------------------------------------------------------------
# baseline


def add_baseline(sub: argparse._SubParsersAction) -> None:
    from paper_repro.methods import BASELINE_DESCRIPTIONS, BASELINES

    p = sub.add_parser(
        "baseline",
        help="classical baseline trajectories (no learning): OpenCV RGB-D odometry, flow-depth least squares "
        "with or without the gyro gate, or zero motion",
    )
    p.add_argument(
        "name",
        choices=BASELINES,
        help="which baseline: " + "; ".join(f"{n}: {BASELINE_DESCRIPTIONS[n]}" for n in BASELINES),
    )
    add_experiment_args(p)
    p.add_argument("--split", action="append", help="split name (repeatable; default: every split)")
    p.add_argument("--sequence", action="append", help="test sequence (repeatable; default: the split's test set)")
    p.set_defaults(run=_run_baseline)


def _run_baseline(args: argparse.Namespace) -> int:
    from paper_repro.baselines import run_baseline

    cfg = load_config(args)
    for split in args.split or list(cfg.splits):
        for sequence in args.sequence or cfg.split(split).test:
            run_baseline(cfg, args.name, split, sequence)
    return 0
