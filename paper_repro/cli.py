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
# imu


def _default_experiment() -> Path:
    """experiments/base.toml of the checkout this package runs from (the kit is installed editable)."""
    return Path(__file__).resolve().parents[1] / "experiments" / "base.toml"


def _imu_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--experiment",
        type=Path,
        help="experiment config for the [imu] values (and, without SEQUENCE_DIR, the sequences); "
        "default: experiments/base.toml",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set imu.position_cutoff_hz=6 (repeatable)",
    )


def _imu_sequence_dirs(args: argparse.Namespace, config) -> list[Path]:
    from paper_repro.tum.layout import sequence_dir

    if args.sequence_dirs:
        return list(args.sequence_dirs)
    return [sequence_dir(config.data.root, name) for name in config.sequence_names()]


def _add_imu(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "imu",
        help="synthesise imu.txt (100 Hz accelerometer + gyroscope, camera frame) from each groundtruth.txt",
        description="Fits smoothing splines to the ground truth within each gap-free stretch, differentiates them "
        "into specific force (gravity included) and angular rate in the camera frame, adds the configured bias "
        "and white Gaussian noise (seeded by --seed and the sequence name), and writes SEQUENCE_DIR/imu.txt. "
        "Values come from the [imu] section of the experiment; the flags override them. Without SEQUENCE_DIR "
        "every sequence of --experiment is done (found under data.root).",
    )
    p.add_argument("sequence_dirs", nargs="*", type=Path, metavar="SEQUENCE_DIR", help="TUM sequence folder")
    _imu_config_args(p)
    p.add_argument("--rate", type=float, help="samples per second (config imu.rate_hz; paper: 100)")
    p.add_argument("--sigma-acc", type=float, help="accelerometer noise, m/s^2 per sample (paper: 0.5)")
    p.add_argument("--sigma-gyro", type=float, help="gyroscope noise, rad/s per sample (paper: 0.5)")
    p.add_argument("--seed", type=int, help="noise seed (config imu.seed)")
    p.set_defaults(run=_run_imu)


def _run_imu(args: argparse.Namespace) -> int:
    import dataclasses
    import time

    from paper_repro.config import load_experiment
    from paper_repro.imu import write_sequence_imu

    if not args.sequence_dirs and args.experiment is None:
        raise PaperReproError("give SEQUENCE_DIR... or --experiment FILE (to do every sequence of the experiment)")
    config = load_experiment(args.experiment or _default_experiment(), args.overrides)
    flags = {"rate_hz": args.rate, "sigma_acc": args.sigma_acc, "sigma_gyro": args.sigma_gyro, "seed": args.seed}
    imu_config = dataclasses.replace(config.imu, **{k: v for k, v in flags.items() if v is not None})
    for folder in _imu_sequence_dirs(args, config):
        start = time.perf_counter()
        s = write_sequence_imu(folder, imu_config)
        print(
            f"{s.path}: {s.n_samples} samples, {s.covered_s:.1f} s of the ground truth's {s.span_s:.1f} s "
            f"in {s.n_runs} gap-free runs ({time.perf_counter() - start:.1f} s)"
        )
    return 0


def _add_imu_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "imu-check",
        help="compare synthesised specific force with the Kinect's real accelerometer.txt, per gravity candidate",
        description="For gravity along each world axis (+-x, +-y, +-z), synthesises the noise-free specific force "
        "of groundtruth.txt, low-passes it and the Kinect's accelerometer.txt to imu.check_bandwidth_hz, fits one "
        "rotation and a clock offset, and prints per-axis correlation and RMS difference.",
    )
    p.add_argument(
        "sequence_dirs",
        nargs="+",
        type=Path,
        metavar="SEQUENCE_DIR",
        help="holds groundtruth.txt and accelerometer.txt",
    )
    _imu_config_args(p)
    p.add_argument("--bandwidth", type=float, help="common low-pass in Hz (config imu.check_bandwidth_hz)")
    p.set_defaults(run=_run_imu_check)


def _run_imu_check(args: argparse.Namespace) -> int:
    import dataclasses

    import numpy as np

    from paper_repro.config import load_experiment
    from paper_repro.imu_check import compare_accelerometer, gravity_candidates
    from paper_repro.tum.files import read_accelerometer, read_groundtruth

    config = load_experiment(args.experiment or _default_experiment(), args.overrides).imu
    if args.bandwidth is not None:
        config = dataclasses.replace(config, check_bandwidth_hz=args.bandwidth)
    magnitude = float(np.linalg.norm(config.gravity_world))
    for folder in args.sequence_dirs:
        gt_path = folder / "groundtruth.txt"
        trajectory = read_groundtruth(gt_path)
        stamps, accel = read_accelerometer(folder / "accelerometer.txt")
        print(f"{folder}: synthesised vs real accelerometer, low-passed to {config.check_bandwidth_hz:g} Hz")
        print("gravity   corr_x  corr_y  corr_z   rms_x  rms_y  rms_z (m/s^2)  offset_s  scale")
        results = {}
        for name, g in gravity_candidates(magnitude).items():
            r = compare_accelerometer(trajectory, stamps, accel, config, g, source=str(gt_path))
            results[name] = r
            configured = " (configured)" if np.allclose(g, config.gravity_world) else ""
            print(
                f"{name:>7}  "
                + "  ".join(f"{c:6.4f}" for c in r.correlation)
                + "  "
                + " ".join(f"{v:6.4f}" for v in r.rms_mps2)
                + f"        {r.offset_s:+.3f}  {r.scale:.4f}{configured}"
            )
        best = min(results, key=lambda k: float(np.sum(results[k].rms_mps2 ** 2)))
        rotation = np.array2string(results[best].rotation_sensor_from_camera, precision=3, suppress_small=True)
        print(f"best fit: gravity {best} ({results[best].n_samples} samples); rotation sensor-from-camera:")
        print(rotation)
    return 0


# --------------------------------------------------------------------------------------------------------

COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_evaluate,
    _add_config,
    _add_imu,
    _add_imu_check,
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
