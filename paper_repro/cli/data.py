"""The data commands: ``download`` (TUM archives), ``inputs`` (where the embedded default's TUM trajectories come
from; ``--fetch`` gets them from TUM's server), ``synth`` (rendered sequences), ``prepare`` (an experiment's
sequences and IMU), ``imu`` (imu.txt from ground truth) and ``imu-check`` (against the Kinect's accelerometer)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from paper_repro.cli.common import (
    EXIT_USAGE,
    add_experiment_args,
    load_config,
    non_negative_float,
    non_negative_int,
    positive_float,
    trajectory_lookup,
)
from paper_repro.errors import PaperReproError

if TYPE_CHECKING:
    from paper_repro.config import ExperimentConfig
    from paper_repro.synth import SynthResult
    from paper_repro.tum.trajectories import ResolvedTrajectory


# --------------------------------------------------------------------------------------------------------
# download


def add_download(sub: argparse._SubParsersAction) -> None:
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
# inputs


def add_inputs(sub: argparse._SubParsersAction) -> None:
    from paper_repro.tum.sequences import TUM_HOST, TUM_MIRROR_HOST
    from paper_repro.tum.trajectories import FETCHED_DIR, MIRROR_VARIABLE

    p = sub.add_parser(
        "inputs",
        help="where each real TUM trajectory of the embedded default comes from (--fetch: get them from TUM's server)",
        description="Resolve every tum:<id> trajectory of the experiments (default: every trajectory the kit pins) "
        f"as the synth stage does: {MIRROR_VARIABLE} (':'-separated folders; empty: none) or else ../shared/tum, "
        f"then the kit's copy paper_repro/inputs/tum_trajectories/, then {FETCHED_DIR}/; each checked against its "
        "sha256 pin. Prints one line per trajectory; exit status 2 when one is missing or differs. With --fetch, "
        f"first fetch them from TUM's server into {FETCHED_DIR}/ (resumable, sha256-checked; a verified copy there "
        "is kept).",
    )
    p.add_argument(
        "--experiment",
        action="append",
        type=Path,
        default=[],
        help="the trajectories of this experiment config only (repeatable)",
    )
    p.add_argument("--fetch", action="store_true", help=f"fetch them from TUM's server into {FETCHED_DIR}/ first")
    p.add_argument(
        "--mirror",
        default=TUM_HOST,
        metavar="URL",
        help=f"with --fetch: the host that replaces {TUM_HOST}, e.g. {TUM_MIRROR_HOST}, a proxy or file:///copy",
    )
    p.add_argument(
        "--timeout", type=positive_float, default=30.0, metavar="S", help="socket timeout in seconds (default 30)"
    )
    p.set_defaults(run=_run_inputs)


def _run_inputs(args: argparse.Namespace) -> int:
    from paper_repro.config import load_experiment
    from paper_repro.tum.trajectories import REFERENCE_PREFIX, fetch_trajectories, is_reference

    lookup = trajectory_lookup()
    if args.experiment:
        refs = [
            s.trajectory
            for path in args.experiment
            for s in load_experiment(path).synth.sequences
            if is_reference(s.trajectory)
        ]
    else:
        refs = [REFERENCE_PREFIX + key for key in lookup.pins]
    refs = list(dict.fromkeys(refs))
    if args.fetch:
        pins = [lookup.pin(r) for r in refs]
        for result in fetch_trajectories(pins, lookup.fetched_dir, host=args.mirror, timeout_s=args.timeout):
            done = f"fetched {result.fetched_bytes / 1e6:.2f} MB" if result.fetched_bytes else "already there"
            print(f"{result.id}: {done}, sha256 ok -> {result.path}")
    failed = 0
    for ref in refs:
        try:
            print_input(lookup.resolve(ref))
        except PaperReproError as e:
            print(f"paper-repro inputs: error: {e}", file=sys.stderr)
            failed += 1
    return EXIT_USAGE if failed else 0


# --------------------------------------------------------------------------------------------------------
# synth


def add_synth(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synth",
        help="render synthetic TUM-format RGB-D sequences along real ground-truth trajectories",
        description="With --experiment alone: render every entry of the config's synth.sequences into "
        "synth.root/<name>/. With --trajectory and --out: render one sequence (renderer settings from "
        "--experiment, default experiments/base.toml). An existing output made with the same parameters is "
        "reused; any other existing folder is refused unless --force replaces it.",
    )
    add_experiment_args(p, required=False, help="experiment config (synth section); default: experiments/base.toml")
    p.add_argument(
        "--trajectory",
        help="the TUM ground truth to render along: tum:<id> (e.g. tum:fr1_desk; see `paper-repro inputs`) or a path",
    )
    p.add_argument("--out", type=Path, help="output sequence folder")
    p.add_argument("--camera", choices=["fr1", "fr2", "fr3"], help="TUM camera whose intrinsics to use")
    p.add_argument(
        "--start", type=non_negative_float, default=0.0, help="seconds after the trajectory's first pose (default 0)"
    )
    p.add_argument("--duration", type=positive_float, help="seconds to render (default: to the trajectory's end)")
    p.add_argument("--rate", type=positive_float, help="frames per second (default: synth.rate_hz, 30)")
    p.add_argument("--seed", type=non_negative_int, help="seed of the room, textures and noise (default: synth.seed)")
    p.add_argument(
        "--texture-pool",
        choices=["train", "validation", "test"],
        default="test",
        help="one sequence: the synth.texture_pools pool its room is textured from (default: test, for sequences "
        "that evaluate; with --experiment alone each sequence takes the pool of its role)",
    )
    p.add_argument("--force", action="store_true", help="replace existing output folders")
    p.set_defaults(run=_run_synth)


def print_input(resolved: ResolvedTrajectory) -> None:
    """One line per input of the synth stage: where its trajectory came from, and its sha256 check."""
    print(resolved.describe())


def print_synth(name: str, result: SynthResult) -> None:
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

    from paper_repro.synth import (
        load_texture_pool,
        load_texture_pools,
        synth_inputs,
        synthesize_experiment,
        synthesize_sequence,
    )

    single = args.trajectory is not None or args.out is not None
    if single and (args.trajectory is None or args.out is None or args.camera is None):
        raise PaperReproError("one sequence needs --trajectory, --out and --camera")
    if not single and args.experiment is None:
        raise PaperReproError("expected --experiment FILE, or --trajectory, --out and --camera for one sequence")
    config = load_config(args).synth
    lookup = trajectory_lookup()
    started = time.perf_counter()
    if single:
        from paper_repro.user_files import refuse_replacing_inputs

        out = args.out.resolve()  # now: "--out ." may be the folder replaced (the working folder goes with it)
        source = lookup.resolve(args.trajectory)  # found and checked before anything is written
        print_input(source)
        refuse_replacing_inputs(out, [source.path, args.experiment])
        result = synthesize_sequence(
            source,
            out,
            args.camera,
            config,
            load_texture_pool(config, args.texture_pool),
            start_s=args.start,
            duration_s=args.duration,
            rate_hz=args.rate,
            seed=args.seed,
            force=args.force,
        )
        print_synth(out.name, result)
        return 0
    for source in synth_inputs(config, lookup):  # all found and checked before the first sequence is rendered
        print_input(source)
    results = synthesize_experiment(
        config, load_texture_pools(config), force=args.force, report=print_synth, lookup=lookup
    )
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
# prepare


def add_prepare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "prepare", help="the experiment's sequences (rendered if synthetic, downloaded if TUM) and their imu.txt"
    )
    add_experiment_args(p)
    p.set_defaults(run=_run_prepare)


def _run_prepare(args: argparse.Namespace) -> int:
    from paper_repro.data.prepare import prepare_experiment

    prepare_experiment(
        load_config(args),
        lookup=trajectory_lookup(),
        report_input=print_input,
        report_synth=print_synth,
        report_imu=lambda s: print(f"{s.path}: {s.n_samples} IMU samples"),
    )
    return 0


# --------------------------------------------------------------------------------------------------------
# imu / imu-check


def _imu_config_args(p: argparse.ArgumentParser) -> None:
    add_experiment_args(
        p,
        required=False,
        help="experiment config for the [imu] values (and, without SEQUENCE_DIR, the sequences); "
        "default: experiments/base.toml",
    )


def _imu_sequence_dirs(args: argparse.Namespace, config: ExperimentConfig) -> list[Path]:
    from paper_repro.tum.layout import sequence_dir

    if args.sequence_dirs:
        return list(args.sequence_dirs)
    return [sequence_dir(config.data.root, name) for name in config.sequence_names()]


def add_imu(sub: argparse._SubParsersAction) -> None:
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
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an imu.txt that paper-repro did not write (without its header: a real recording, say)",
    )
    p.set_defaults(run=_run_imu)


def _run_imu(args: argparse.Namespace) -> int:
    import dataclasses
    import time

    from paper_repro.imu import check_imu_output, write_sequence_imu

    if not args.sequence_dirs and args.experiment is None:
        raise PaperReproError("give SEQUENCE_DIR... or --experiment FILE (to do every sequence of the experiment)")
    config = load_config(args)
    flags = {"rate_hz": args.rate, "sigma_acc": args.sigma_acc, "sigma_gyro": args.sigma_gyro, "seed": args.seed}
    imu_config = dataclasses.replace(config.imu, **{k: v for k, v in flags.items() if v is not None})
    folders = _imu_sequence_dirs(args, config)
    if not args.force:  # every folder checked before any is written
        for folder in folders:
            check_imu_output(folder)
    for folder in folders:
        start = time.perf_counter()
        s = write_sequence_imu(folder, imu_config, force=args.force)
        print(
            f"{s.path}: {s.n_samples} samples, {s.covered_s:.1f} s of the ground truth's {s.span_s:.1f} s "
            f"in {s.n_runs} gap-free runs ({time.perf_counter() - start:.1f} s)"
        )
    return 0


def add_imu_check(sub: argparse._SubParsersAction) -> None:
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

    from paper_repro.imu.accelerometer_check import imu_check_lines

    config = load_config(args).imu
    if args.bandwidth is not None:
        config = dataclasses.replace(config, check_bandwidth_hz=args.bandwidth)
    for folder in args.sequence_dirs:
        for line in imu_check_lines(folder, config):
            print(line)
    return 0
