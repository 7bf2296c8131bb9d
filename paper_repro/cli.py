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
# synth

DEFAULT_EXPERIMENT = Path(__file__).resolve().parents[1] / "experiments" / "base.toml"


def _add_synth(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synth",
        help="render synthetic TUM-format RGB-D sequences along real ground-truth trajectories",
        description="With --experiment alone: render every entry of the config's synth.sequences into "
        "synth.root/<name>/. With --trajectory and --out: render one sequence (renderer settings from "
        "--experiment, default experiments/base.toml). An existing output made with the same parameters is "
        "reused; any other existing folder is refused unless --force replaces it.",
    )
    p.add_argument("--experiment", type=Path, help="experiment config (synth section)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set synth.workers=1 (repeatable)",
    )
    p.add_argument("--trajectory", type=Path, help="a TUM groundtruth.txt to render along")
    p.add_argument("--out", type=Path, help="output sequence folder")
    p.add_argument("--camera", choices=["fr1", "fr2", "fr3"], help="TUM camera whose intrinsics to use")
    p.add_argument("--start", type=float, default=0.0, help="seconds after the trajectory's first pose (default 0)")
    p.add_argument("--duration", type=float, help="seconds to render (default: to the trajectory's end)")
    p.add_argument("--rate", type=float, help="frames per second (default: synth.rate_hz, 30)")
    p.add_argument("--seed", type=int, help="seed of the room, textures and noise (default: synth.seed)")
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

    from paper_repro.config import load_experiment
    from paper_repro.errors import PaperReproError
    from paper_repro.synth import load_texture_photos, synthesize_experiment, synthesize_sequence

    single = args.trajectory is not None or args.out is not None
    if single and (args.trajectory is None or args.out is None or args.camera is None):
        raise PaperReproError("one sequence needs --trajectory, --out and --camera")
    if not single and args.experiment is None:
        raise PaperReproError("expected --experiment FILE, or --trajectory, --out and --camera for one sequence")
    config = load_experiment(args.experiment or DEFAULT_EXPERIMENT, args.overrides).synth
    started = time.perf_counter()
    photos = load_texture_photos(config.textures)
    if single:
        result = synthesize_sequence(
            args.trajectory,
            args.out,
            args.camera,
            config,
            photos,
            start_s=args.start,
            duration_s=args.duration,
            rate_hz=args.rate,
            seed=args.seed,
            force=args.force,
        )
        _print_synth(args.out.name, result)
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

COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_evaluate,
    _add_config,
    _add_synth,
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
