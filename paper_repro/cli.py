"""The ``paper-repro`` command line: argparse subcommands, each parsing, calling one library function, writing.

Every :class:`~paper_repro.errors.PaperReproError` becomes one line on stderr and exit status 2.
Library modules are imported inside the handlers so that light commands never load TensorFlow.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

from paper_repro import __version__
from paper_repro.errors import PaperReproError

EXIT_USAGE = 2

_logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------------------
# Flag values: argparse types that refuse what no setting can mean (the message names the flag)


def _number(text: str, *, lo: float | None = None, strict: bool = False) -> float:
    import math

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


def non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer. Received: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0. Received: {text!r}")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors on one line (the kit's error style), exit status 2 as argparse has it."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _os_error_line(e: OSError) -> str:
    """An OSError as one line that names its path(s): 'PATH: reason' rather than Python's '[Errno n] ...'."""
    reason = e.strerror or str(e) or type(e).__name__
    if e.filename is not None and e.filename2 is not None:
        return f"{e.filename} -> {e.filename2}: {reason}"
    if e.filename is not None:
        return f"{e.filename}: {reason}"
    return " ".join(str(e).split()) or reason


# Commands that work without an experiment (imu, synth of one sequence) read their settings from the
# checkout's experiments/base.toml (the kit is installed editable).
DEFAULT_EXPERIMENT = Path(__file__).resolve().parents[1] / "experiments" / "base.toml"


def _add_experiment_args(
    p: argparse.ArgumentParser, *, required: bool = True, help: str = "experiment config, e.g. experiments/demo.toml"
) -> None:
    p.add_argument("--experiment", required=required, type=Path, help=help)
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set train.epochs=2 (repeatable)",
    )


def _load_config(args: argparse.Namespace):
    """The experiment of --experiment (experiments/base.toml where it is optional and not given)."""
    from paper_repro.config import load_experiment

    return load_experiment(args.experiment or DEFAULT_EXPERIMENT, args.overrides)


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
    p.add_argument("--max-diff", type=positive_float, default=0.02, help="association window in seconds (TUM: 0.02)")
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
# download


def _add_download(sub: argparse._SubParsersAction) -> None:
    from paper_repro.tum.sequences import TUM_HOST, TUM_MIRROR_HOST

    p = sub.add_parser(
        "download",
        help="download, verify and extract TUM RGB-D sequences (resumes, idempotent)",
        description="Fetch each sequence's archive (resuming a partial one), check its size, gzip tar "
        "structure and sha256 (recorded in ROOT/SHA256SUMS the first time), and extract it atomically "
        "into ROOT/<name>/. A sequence already there is left alone.",
    )
    p.add_argument(
        "sequences",
        nargs="+",
        metavar="SEQUENCE",
        help="freiburg1_room or fr1/room; 'paper' stands for the paper's six train and test sequences",
    )
    p.add_argument("--root", type=Path, default=Path("data/tum"), help="data root (default: data/tum)")
    p.add_argument(
        "--mirror",
        default=TUM_HOST,
        metavar="URL",
        help=f"host that replaces {TUM_HOST} in the archive URLs, e.g. {TUM_MIRROR_HOST}, a proxy or file:///copy",
    )
    p.add_argument("--keep-archive", action="store_true", help="keep the .tgz under ROOT/.downloads/")
    p.add_argument(
        "--timeout", type=positive_float, default=30.0, metavar="S", help="socket timeout in seconds (default 30)"
    )
    p.set_defaults(run=_run_download)


def _run_download(args: argparse.Namespace) -> int:
    from paper_repro.tum.download import download_sequence
    from paper_repro.tum.sequences import PAPER_SEQUENCES, get_sequence

    names = [n for name in args.sequences for n in (PAPER_SEQUENCES if name == "paper" else [name])]
    infos = [get_sequence(name) for name in dict.fromkeys(names)]
    failed = 0
    for info in infos:
        try:
            result = download_sequence(
                info,
                args.root,
                host=args.mirror,
                keep_archive=args.keep_archive,
                timeout_s=args.timeout,
                progress=sys.stderr,
            )
        except PaperReproError as e:
            # One line per sequence, then on to the next: one unreachable archive should not stop the others.
            print(f"paper-repro download: error: {' '.join(str(e).split())}", file=sys.stderr)
            failed += 1
            continue
        if result.already_complete:
            print(f"{info.name}: already complete in {result.folder}; nothing downloaded")
        else:
            print(
                f"{info.name}: downloaded {result.fetched_bytes / 1e6:.1f} MB, sha256 {result.sha256}, "
                f"extracted to {result.folder}"
            )
    return EXIT_USAGE if failed else 0


# --------------------------------------------------------------------------------------------------------
# train / predict


def _add_split_seed_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--split", action="append", help="split name (repeatable; default: every split of the experiment)")
    p.add_argument(
        "--seed", type=non_negative_int, action="append", help="training seed (repeatable; default: train.seeds)"
    )


def _splits_and_seeds(cfg, args: argparse.Namespace) -> tuple[list[str], list[int]]:
    splits = args.split or list(cfg.splits)
    for name in splits:
        cfg.split(name)  # a clear error for an unknown split before any work starts
    return splits, args.seed or list(cfg.train.seeds)


def _add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train one modality's pose network (rgb, depth, imu, rgbd, fused)")
    _add_experiment_args(p)
    _add_split_seed_args(p)
    p.add_argument("--modality", required=True, help="rgb | depth | imu | rgbd | fused")
    p.add_argument("--force", action="store_true", help="train again even if the run is complete")
    p.set_defaults(run=_run_train)


def _run_train(args: argparse.Namespace) -> int:
    from paper_repro.modalities import check_modality
    from paper_repro.train import train

    cfg = _load_config(args)
    check_modality(args.modality)
    splits, seeds = _splits_and_seeds(cfg, args)
    for split in splits:
        for seed in seeds:
            train(cfg, split, args.modality, seed=seed, force=args.force)
    return 0


def _add_predict(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("predict", help="run trained networks over test sequences and write TUM trajectories")
    _add_experiment_args(p)
    _add_split_seed_args(p)
    p.add_argument("--sequence", action="append", help="test sequence (repeatable; default: the split's test set)")
    p.add_argument(
        "--modality", action="append", help="modality (repeatable; default: every modality with a trained model)"
    )
    p.set_defaults(run=_run_predict)


def _run_predict(args: argparse.Namespace) -> int:
    from paper_repro.modalities import MODALITIES, check_modality
    from paper_repro.predict import predict
    from paper_repro.weights import trained_model_path

    cfg = _load_config(args)
    splits, seeds = _splits_and_seeds(cfg, args)
    for m in args.modality or []:
        check_modality(m)
    done = 0
    for split in splits:
        for sequence in args.sequence or cfg.split(split).test:
            for seed in seeds:
                for modality in args.modality or MODALITIES:
                    if not args.modality and not trained_model_path(cfg, split, modality, seed).is_file():
                        continue
                    predict(cfg, split, sequence, modality, seed=seed)
                    done += 1
    if done == 0:
        raise PaperReproError(f"no trained model found under {cfg.train.runs_root}/{cfg.name}/; train first")
    return 0


def _add_odometry(sub: argparse._SubParsersAction) -> None:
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
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="override a value")
    p.set_defaults(run=_run_odometry)


def _run_odometry(args: argparse.Namespace) -> int:
    from paper_repro.predict import run_odometry

    run_odometry(
        args.model,
        args.sequence,
        args.out,
        config_file=args.experiment,
        overrides=tuple(args.overrides),
        fallback_model_file=args.fallback_model,
    )
    return 0


def _add_generalisation(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "generalisation",
        help="per-frame RPE of trained networks on their training, validation and test sequences, vs zero motion",
    )
    _add_experiment_args(p)
    _add_split_seed_args(p)
    p.add_argument("--modality", action="append", help="modality (repeatable; default: every trained one)")
    p.add_argument(
        "--json", type=Path, help="write the report here (default: results/<experiment>/generalisation.json)"
    )
    p.set_defaults(run=_run_generalisation)


def _run_generalisation(args: argparse.Namespace) -> int:
    from paper_repro.report.generalisation import format_generalisation, write_generalisation

    cfg = _load_config(args)
    splits, seeds = _splits_and_seeds(cfg, args)
    path, record = write_generalisation(cfg, splits, seeds, args.modality, args.json)
    print(format_generalisation(record))
    print(f"wrote {path}")
    return 0


def _add_unseen(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "unseen",
        help="trained networks (model files) on a sequence nothing trained or tested on, against zero motion",
    )
    p.add_argument("--model", action="append", required=True, type=Path, help="a model.keras (repeatable)")
    p.add_argument("--sequence", required=True, type=Path, help="a TUM-layout folder with imu.txt")
    p.add_argument("--out", required=True, type=Path, help="folder for <sequence>.{json,md} and the trajectories")
    p.add_argument("--experiment", type=Path, help="the config the models were trained with (default: beside each)")
    p.set_defaults(run=_run_unseen)


def _run_unseen(args: argparse.Namespace) -> int:
    from paper_repro.report.generalisation import unseen_report

    path, _ = unseen_report(args.model, args.sequence, args.out, config_file=args.experiment)
    print(path.with_suffix(".md").read_text())
    print(f"wrote {path}")
    return 0


def _experiment_command(name: str, help: str, target: str) -> Callable[[argparse._SubParsersAction], None]:
    """A subcommand that takes only --experiment/--set, calls ``module:function(cfg)`` and prints the path it wrote."""
    module, function = target.split(":")

    def run(args: argparse.Namespace) -> int:
        import importlib

        print(f"wrote {getattr(importlib.import_module(module), function)(_load_config(args))}")
        return 0

    def add(sub: argparse._SubParsersAction) -> None:
        p = sub.add_parser(name, help=help)
        _add_experiment_args(p)
        p.set_defaults(run=run)

    return add


_add_export_weights = _experiment_command(
    "export-weights",
    "copy the experiment's trained networks into results/<experiment>/weights/ with a sha256 manifest",
    "paper_repro.weights:export_weights",
)
_add_curves = _experiment_command(
    "curves",
    "learning curves (train and validation loss per epoch) -> learning_curves.png",
    "paper_repro.report.curves:make_learning_curves",
)


# --------------------------------------------------------------------------------------------------------
# baseline


def _add_baseline(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("baseline", help="baseline trajectories: OpenCV RGB-D odometry or zero motion")
    p.add_argument("name", choices=("opencv", "zero"), help="which baseline")
    _add_experiment_args(p)
    p.add_argument("--split", action="append", help="split name (repeatable; default: every split)")
    p.add_argument("--sequence", action="append", help="test sequence (repeatable; default: the split's test set)")
    p.set_defaults(run=_run_baseline)


def _run_baseline(args: argparse.Namespace) -> int:
    from paper_repro.baselines import run_baseline

    cfg = _load_config(args)
    for split in args.split or list(cfg.splits):
        for sequence in args.sequence or cfg.split(split).test:
            run_baseline(cfg, args.name, split, sequence)
    return 0


# --------------------------------------------------------------------------------------------------------
# evaluate-all / table2 / figure5


_add_evaluate_all = _experiment_command(
    "evaluate-all",
    "ATE and RPE of every trajectory of an experiment -> metrics.json",
    "paper_repro.report.metrics:evaluate_all",
)


def _add_table2(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("table2", help="Table II from metrics.json -> table2.{md,csv,tex}")
    _add_experiment_args(p)
    p.set_defaults(run=_run_table2)


def _run_table2(args: argparse.Namespace) -> int:
    from paper_repro.paths import results_dir
    from paper_repro.report.table2 import write_table2

    out = results_dir(_load_config(args))
    paths = write_table2(out / "metrics.json", out)
    sys.stdout.write(paths[0].read_text())
    print("\n".join(f"wrote {p}" for p in paths))
    return 0


def _add_figure5(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figure5", help="Figure 5: trajectories vs ground truth and reconstructions")
    _add_experiment_args(p)
    p.set_defaults(run=_run_figure5)


def _run_figure5(args: argparse.Namespace) -> int:
    from paper_repro.report.figure5 import make_figure5

    for path in make_figure5(_load_config(args)):
        print(f"wrote {path}")
    return 0


# imu


def _imu_config_args(p: argparse.ArgumentParser) -> None:
    _add_experiment_args(
        p,
        required=False,
        help="experiment config for the [imu] values (and, without SEQUENCE_DIR, the sequences); "
        "default: experiments/base.toml",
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
    p.add_argument("--rate", type=positive_float, help="samples per second (config imu.rate_hz; paper: 100)")
    p.add_argument("--sigma-acc", type=non_negative_float, help="accelerometer noise, m/s^2 per sample (paper: 0.5)")
    p.add_argument("--sigma-gyro", type=non_negative_float, help="gyroscope noise, rad/s per sample (paper: 0.5)")
    p.add_argument("--seed", type=non_negative_int, help="noise seed (config imu.seed)")
    p.set_defaults(run=_run_imu)


def _run_imu(args: argparse.Namespace) -> int:
    import dataclasses
    import time

    from paper_repro.imu import write_sequence_imu

    if not args.sequence_dirs and args.experiment is None:
        raise PaperReproError("give SEQUENCE_DIR... or --experiment FILE (to do every sequence of the experiment)")
    config = _load_config(args)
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
    p.add_argument("--bandwidth", type=positive_float, help="common low-pass in Hz (config imu.check_bandwidth_hz)")
    p.set_defaults(run=_run_imu_check)


def _run_imu_check(args: argparse.Namespace) -> int:
    import dataclasses

    import numpy as np

    from paper_repro.imu_check import compare_accelerometer, gravity_candidates
    from paper_repro.tum.files import read_accelerometer, read_groundtruth

    config = _load_config(args).imu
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
# synth


def _add_synth(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synth",
        help="render synthetic TUM-format RGB-D sequences along real ground-truth trajectories",
        description="With --experiment alone: render every entry of the config's synth.sequences into "
        "synth.root/<name>/. With --trajectory and --out: render one sequence (renderer settings from "
        "--experiment, default experiments/base.toml). An existing output made with the same parameters is "
        "reused; any other existing folder is refused unless --force replaces it.",
    )
    _add_experiment_args(p, required=False, help="experiment config (synth section); default: experiments/base.toml")
    p.add_argument("--trajectory", type=Path, help="a TUM groundtruth.txt to render along")
    p.add_argument("--out", type=Path, help="output sequence folder")
    p.add_argument("--camera", choices=["fr1", "fr2", "fr3"], help="TUM camera whose intrinsics to use")
    p.add_argument(
        "--start", type=non_negative_float, default=0.0, help="seconds after the trajectory's first pose (default 0)"
    )
    p.add_argument("--duration", type=positive_float, help="seconds to render (default: to the trajectory's end)")
    p.add_argument("--rate", type=positive_float, help="frames per second (default: synth.rate_hz, 30)")
    p.add_argument("--seed", type=non_negative_int, help="seed of the room, textures and noise (default: synth.seed)")
    p.add_argument("--force", action="store_true", help="replace existing output folders")
    p.set_defaults(run=_run_synth)


def _print_synth(name: str, result) -> None:
    if result.reused:
        print(f"{name}: up to date ({result.n_frames} frames) in {result.out_dir}")
    else:
        print(
            f"{name}: {result.n_frames} frames in {result.seconds:.1f} s "
            f"({result.frames_per_s:.1f} frames/s rendered, encoded and written with {result.workers} workers) "
            f"-> {result.out_dir}"
        )


def _run_synth(args: argparse.Namespace) -> int:
    import time

    from paper_repro.errors import PaperReproError
    from paper_repro.synth import load_texture_photos, synthesize_experiment, synthesize_sequence

    single = args.trajectory is not None or args.out is not None
    if single and (args.trajectory is None or args.out is None or args.camera is None):
        raise PaperReproError("one sequence needs --trajectory, --out and --camera")
    if not single and args.experiment is None:
        raise PaperReproError("expected --experiment FILE, or --trajectory, --out and --camera for one sequence")
    config = _load_config(args).synth
    started = time.perf_counter()
    photos = load_texture_photos(config.textures)
    if single:
        out = args.out.resolve()  # now: "--out ." may be the folder replaced (the working folder goes with it)
        result = synthesize_sequence(
            args.trajectory,
            out,
            args.camera,
            config,
            photos,
            start_s=args.start,
            duration_s=args.duration,
            rate_hz=args.rate,
            seed=args.seed,
            force=args.force,
        )
        _print_synth(out.name, result)
        return 0
    results = synthesize_experiment(config, photos, force=args.force, report=_print_synth)
    made = [r for r in results if not r.reused]
    if made:
        frames = sum(r.n_frames for r in made)
        render_s = sum(r.render_seconds for r in made)
        print(
            f"synth: {frames} frames in {time.perf_counter() - started:.1f} s "
            f"({frames / render_s:.1f} frames/s rendering, sensor model, PNG encoding and writing) under {config.root}"
        )
    return 0


# --------------------------------------------------------------------------------------------------------
# prepare / check


def _add_prepare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "prepare", help="the experiment's sequences (rendered if synthetic, downloaded if TUM) and their imu.txt"
    )
    _add_experiment_args(p)
    p.set_defaults(run=_run_prepare)


def _run_prepare(args: argparse.Namespace) -> int:
    from paper_repro.imu import write_sequence_imu
    from paper_repro.tum.layout import sequence_dir

    cfg = _load_config(args)
    names = cfg.sequence_names()
    if cfg.data.source == "synthetic":
        from paper_repro.synth import load_texture_photos, synthesize_experiment

        rendered = {s.name for s in cfg.synth.sequences}
        missing = [n for n in names if n not in rendered]
        if missing or Path(cfg.synth.root).resolve() != Path(cfg.data.root).resolve():
            raise PaperReproError(
                f"{args.experiment}: synthetic data must be rendered where it is read (synth.root = data.root) and "
                f"every split's sequence must be in synth.sequences; missing: {', '.join(missing) or 'none'}"
            )
        from paper_repro.motion import write_motions

        for path in write_motions(cfg.synth):
            _logger.info(f"{path}: generated motion")
        synthesize_experiment(cfg.synth, load_texture_photos(cfg.synth.textures), report=_print_synth)
    elif cfg.data.source == "tum":
        from paper_repro.tum.download import download_sequence
        from paper_repro.tum.sequences import get_sequence

        for name in names:
            download_sequence(get_sequence(name), cfg.data.root, progress=sys.stderr)
    else:
        raise PaperReproError(
            f"{args.experiment}: data.source must be 'synthetic' or 'tum'. Received: {cfg.data.source!r}"
        )
    for name in names:
        s = write_sequence_imu(sequence_dir(cfg.data.root, name), cfg.imu)
        print(f"{s.path}: {s.n_samples} IMU samples")
    return 0


def _add_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="reproduction check: artifacts parse, numbers recompute, fused beats zero motion")
    _add_experiment_args(p)
    p.add_argument(
        "--committed",
        action="store_true",
        help="check the committed results/<experiment>/ only (no data needed): metrics.json recomputes from the "
        "committed trajectories and the ground truth in ../shared, table2.md matches it",
    )
    p.set_defaults(run=_run_check)


def _run_check(args: argparse.Namespace) -> int:
    from paper_repro.report.check import check_committed, check_experiment

    cfg = _load_config(args)
    (check_committed if args.committed else check_experiment)(cfg)
    print(f"reproduction check of {cfg.name!r} passed")
    return 0


# --------------------------------------------------------------------------------------------------------
# bench


def _add_bench(sub: argparse._SubParsersAction) -> None:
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
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="override a value of both"
    )
    p.set_defaults(run=_run_bench)


def _run_bench(args: argparse.Namespace) -> int:
    from paper_repro.bench import SECTIONS, format_table, run_bench

    record = run_bench(
        args.paper,
        args.demo,
        args.out,
        quick=args.quick,
        sections=tuple(args.sections or SECTIONS),
        overrides=tuple(args.overrides),
        small=args.small,
        window=args.window,
    )
    print(format_table(record))
    print(f"wrote {args.out}")
    return 0


# --------------------------------------------------------------------------------------------------------

COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_evaluate,
    _add_config,
    _add_synth,
    _add_train,
    _add_predict,
    _add_odometry,
    _add_generalisation,
    _add_export_weights,
    _add_curves,
    _add_unseen,
    _add_baseline,
    _add_evaluate_all,
    _add_table2,
    _add_figure5,
    _add_prepare,
    _add_check,
    _add_bench,
    _add_download,
    _add_imu,
    _add_imu_check,
    _add_model_summary,
]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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


# The commands that build or run a network: TensorFlow is imported (quietly) before they start.
TENSORFLOW_COMMANDS = frozenset(
    {"train", "predict", "odometry", "generalisation", "unseen", "model-summary", "bench", "export-weights"}
)


def main(argv: list[str] | None = None) -> int:
    import os

    from paper_repro.log import configure_logging
    from paper_repro.native_stderr import import_tensorflow_quietly

    # TensorFlow's C++ notes (oneDNN, CPU features) would stand before the kit's own one-line errors and progress;
    # TF_CPP_MIN_LOG_LEVEL=0 in the environment brings them back (paper_repro/native_stderr.py).
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO)
    try:
        if args.command in TENSORFLOW_COMMANDS:
            import_tensorflow_quietly()
        return int(args.run(args) or 0)
    except PaperReproError as e:
        print(f"paper-repro {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:
        # Disk full, permission denied, a folder where a file should be: one line naming the path, no traceback.
        print(f"paper-repro {args.command}: error: {_os_error_line(e)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"paper-repro {args.command}: interrupted", file=sys.stderr)
        return 130
