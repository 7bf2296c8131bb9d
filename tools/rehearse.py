"""``make rehearse``: the paper profile end to end at full network size, on a local TUM mirror (issue 14).

Run from the repository root (the Makefile does)::

    python tools/rehearse.py run [--seconds 15] [--rate 30] [--stride 60] [--epochs 1] [--batch 1] [--set K=V]...

Stages, each run as a child process whose wall time and peak resident memory (``os.wait4``'s ``ru_maxrss``: the
largest single process of the stage, forked workers not summed) are recorded:

``mirror``
    Renders each of the paper's six TUM sequences (:data:`paper_repro.tum.sequences.PAPER_SEQUENCES`) with the
    kit's synthetic renderer (:mod:`paper_repro.synth`) along its REAL trajectory from ``../shared/tum``, a span
    of ``--seconds`` from the start in :data:`SPANS`, at the Kinect's 30 Hz, straight through the real
    ground-truth gaps (as the Kinect kept recording while the mocap lost the camera), and packs it as
    ``<mirror>/rgbd/dataset/freiburgN/rgbd_dataset_<name>.tgz`` in TUM's layout: ``rgb/``, ``depth/``,
    ``rgb.txt``, ``depth.txt``, ``groundtruth.txt`` (the real rows of the span, verbatim, gaps kept) and
    ``accelerometer.txt`` (noise-free specific force of the ground truth in the Kinect's axes, through the gaps
    like the Kinect's). A ``.json`` beside each archive records its parameters, sha256 and gap pattern.
``download``
    ``paper-repro download paper --mirror http://127.0.0.1:PORT`` from a python ``http.server`` serving the
    mirror in a background process on a free port (stopped when the stage ends). The mirror's digests are
    put in the data root's ``SHA256SUMS`` first, so the kit verifies every archive against them, as it does
    for pinned TUM archives.
``imu``, ``train-rgb`` ... ``train-fused``, ``predict``, ``baselines``, ``evaluate-all``, ``table2``, ``figure5``,
``check``
    The kit's own commands on ``experiments/paper.toml`` with the overrides of :func:`rehearsal_overrides`
    (outputs under ``data/<name>/`` and ``runs/<name>/``, one epoch, batch 1, windows every ``--stride`` pairs:
    a few optimizer steps per network; the networks keep the paper's size).

Outputs: everything goes to ``data/<name>/`` (mirror, downloaded sequences, caches, results, the live log
``rehearsal.log`` and ``stages.json``) and ``runs/<name>/`` (trained networks), both git-ignored. Only when every
stage has run is ``results/rehearsal/`` replaced, atomically, by ``README.md`` and ``rehearsal.json`` (per-stage
time and memory, parameters, machine, archives), ``rehearsal.log``, ``metrics.json``, ``table2.{md,csv,tex}`` and
``figure5.{png,pdf}``. A stage that fails stops the run with one line naming it and the log, and
``results/rehearsal/`` is left as it was; a reproduction check that fails is a result: it is reported
(``check_passed: false``) and the exit status is 1.

Resuming: finished stages are recorded in ``data/<name>/stages.json`` and skipped by the next run with the same
parameters (their figures kept); the failed stage runs again, and the kit resumes inside it (downloads resume,
trained networks are skipped), so its figures then cover the rest only: the records of its failed attempts are
kept beside them (an attempt killed outright leaves none). Other parameters on the same ``data/<name>/`` are
refused; ``--fresh`` deletes ``data/<name>/`` and ``runs/<name>/`` first. ``--from STAGE`` runs a stage and all
later ones again.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import gzip
import json
import math
import os
import platform
import resource
import select
import shutil
import subprocess
import sys
import tarfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # this checkout's paper_repro, whatever an editable install points to
    sys.path.insert(0, str(REPO))

from paper_repro.errors import PaperReproError  # noqa: E402

TOOL = Path(__file__).resolve()
SHARED = Path(os.environ.get("PAPER_REPRO_SHARED", REPO.parent / "shared"))
EXPERIMENT = Path("experiments/paper.toml")
RESULTS = Path("results/rehearsal")
TOOL_VERSION = 1  # bump when a change here changes the archives built for the same parameters

# Where each sequence's span starts, in seconds after its trajectory's first pose, and the real trajectory it is
# rendered along (relative to ../shared). fr2/desk from 15 s: its first 15 s span holds 15 of the real 27 gaps over
# 0.1 s, three of them longer than imu.bridge_max_gap_s (1.74, 1.92 and 2.22 s: handed to the rgbd network), the
# rest bridged. fr2/360_hemisphere from 50 s: its only two gaps (0.40 and 0.37 s at 59.1 and 59.5 s), so training
# windows meet gaps too. The other four trajectories have no gap over 0.1 s; 5 s skips the start, where the camera
# is often still.
SPANS: dict[str, tuple[str, float]] = {
    "freiburg1_room": ("tum/trajectories/fr1_room-groundtruth.txt", 5.0),
    "freiburg2_desk": ("tum/fr2_desk/groundtruth.txt", 15.0),
    "freiburg3_long_office_household": ("tum/trajectories/fr3_long_office_household-groundtruth.txt", 5.0),
    "freiburg1_360": ("tum/trajectories/fr1_360-groundtruth.txt", 5.0),
    "freiburg2_360_hemisphere": ("tum/trajectories/fr2_360_hemisphere-groundtruth.txt", 50.0),
    "freiburg2_360_kidnap": ("tum/trajectories/fr2_360_kidnap-groundtruth.txt", 5.0),
}
GAP_S = 0.1  # a ground-truth step longer than this is a gap (imu.max_gap_s, one 10 Hz frame interval)
ACCEL_RATE_HZ = 100.0  # accelerometer.txt sample rate (the Kinect's is ~500-1000 Hz; nothing in the kit reads it)
KINECT_FROM_CAMERA = (-1.0, -1.0, 1.0)  # diagonal: the Kinect accelerometer's axes (base.toml, imu-check)
TOP_NOTE = "(see synth.json)"  # what synth's rgb.txt / depth.txt headers say; the archive has no synth.json

# A plumbing check only (--tiny): small images and networks, so the whole chain runs in minutes on a CPU.
TINY_OVERRIDES = (
    "data.image_height=64",
    "data.image_width=80",
    'model.rgb_layers=[{name="conv1",kernel=5,stride=2,channels=8},{name="conv2",kernel=3,stride=2,channels=16},'
    '{name="conv6",kernel=3,stride=2,channels=16}]',
    'model.depth_layers=[{name="conv1",kernel=5,stride=2,channels=8},{name="conv2",kernel=3,stride=2,channels=16},'
    '{name="conv6",kernel=3,stride=2,channels=16}]',
    "model.imu_lstm_units=16",
    "model.imu_lstm_layers=1",
    "model.pose_lstm_units=32",
    "model.pose_lstm_layers=1",
    "figure5.pixel_step=4",
    "figure5.dpi=80",
)


class RehearsalError(PaperReproError):
    """The rehearsal cannot go on; the message says which stage or file and what to do."""


def _log(message: str) -> None:
    print(f"rehearse: {message}", file=sys.stderr, flush=True)


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _json(data) -> str:
    return json.dumps(data, indent=1) + "\n"


# --------------------------------------------------------------------------------------------------------
# The mirror: rendered sequences packed as TUM archives


def archive_path(mirror: Path, name: str) -> Path:
    """Where ``paper-repro download --mirror <url of mirror>`` fetches sequence ``name`` from."""
    from paper_repro.tum.sequences import get_sequence

    info = get_sequence(name)
    return mirror / "rgbd" / "dataset" / info.freiburg / f"{info.archive_folder}.tgz"


def record_path(archive: Path) -> Path:
    return archive.with_suffix(".json")


def groundtruth_gaps(stamps_s, first_s: float | None = None) -> list[list[float]]:
    """[[start, length], ...] of every step longer than :data:`GAP_S`; start relative to ``first_s``."""
    import numpy as np

    stamps_s = np.asarray(stamps_s, dtype=np.float64)
    t0 = float(stamps_s[0]) if first_s is None else first_s
    steps = np.diff(stamps_s)
    return [[round(float(stamps_s[k] - t0), 3), round(float(steps[k]), 3)] for k in np.flatnonzero(steps > GAP_S)]


def _span(trajectory: Path, start_s: float, seconds: float) -> tuple[float, float | None]:
    """(start, duration or None for 'to the end') of a span that fits the trajectory."""
    from paper_repro.tum.files import read_groundtruth

    stamps = read_groundtruth(trajectory).timestamps_s
    total = float(stamps[-1] - stamps[0])
    if start_s + 0.5 >= total:
        raise RehearsalError(f"{trajectory}: a span from {start_s} s does not fit its {total:.1f} s")
    return start_s, (seconds if start_s + seconds < total - 0.1 else None)


def _write_accelerometer(folder: Path, imu_config) -> int:
    """accelerometer.txt in TUM's format: noise-free specific force in the Kinect's axes over the whole span.

    Like the Kinect's, it runs through the ground truth's gaps: one smoothing spline is fitted across them
    (paper_repro.imu with ``max_gap_s`` unbounded; the rendered frames follow linear interpolation there). No end
    trim, so it covers every frame; the spline's end effect biases its first and last ~0.15 s.
    """
    import numpy as np

    from paper_repro.atomic import atomic_write_text
    from paper_repro.imu import TrajectoryTooShortError, ideal_imu
    from paper_repro.tum.files import read_groundtruth

    gt = folder / "groundtruth.txt"
    config = dataclasses.replace(imu_config, rate_hz=ACCEL_RATE_HZ, max_gap_s=math.inf, edge_trim_s=0.0)
    try:
        imu = ideal_imu(read_groundtruth(gt), config, str(gt))
        stamps, accel = imu.timestamps_s, imu.accel_mps2 * np.asarray(KINECT_FROM_CAMERA)
    except TrajectoryTooShortError:
        stamps, accel = np.zeros(0), np.zeros((0, 3))
    lines = [
        "# accelerometer data",
        "# file: synthetic (tools/rehearse.py): specific force of groundtruth.txt in the Kinect's axes, no noise, "
        "one smoothing spline across the ground truth's gaps",
        "# timestamp ax ay az",
    ]
    lines += [f"{t:.6f} {a[0]:.6f} {a[1]:.6f} {a[2]:.6f}" for t, a in zip(stamps, accel, strict=True)]
    atomic_write_text(folder / "accelerometer.txt", "\n".join(lines) + "\n")
    return len(stamps)


def _pack(folder: Path, top: str, archive: Path, mtime: int) -> None:
    """``folder``'s TUM files as ``top/...`` in a gzip tar; reproducible (sorted, fixed times and owners)."""
    from paper_repro.atomic import atomic_output_path

    def info(name: str, path: Path | None) -> tarfile.TarInfo:
        ti = tarfile.TarInfo(name)
        ti.mtime, ti.uid, ti.gid, ti.uname, ti.gname = mtime, 0, 0, "", ""
        if path is None:
            ti.type, ti.mode = tarfile.DIRTYPE, 0o755
        else:
            ti.size, ti.mode = path.stat().st_size, 0o644
        return ti

    files = ["accelerometer.txt", "depth.txt", "groundtruth.txt", "rgb.txt"]
    files += [f"{kind}/{p.name}" for kind in ("depth", "rgb") for p in sorted((folder / kind).iterdir())]
    with atomic_output_path(archive) as tmp, open(tmp, "wb") as raw:
        with (
            gzip.GzipFile(filename="", mode="wb", fileobj=raw, compresslevel=1, mtime=0) as gz,
            tarfile.open(fileobj=gz, mode="w|", format=tarfile.GNU_FORMAT) as tar,
        ):
            for name in (top, f"{top}/depth", f"{top}/rgb"):
                tar.addfile(info(name, None))
            for rel in sorted(files):
                with open(folder / rel, "rb") as f:
                    tar.addfile(info(f"{top}/{rel}", folder / rel), f)


def build_archive(
    name: str,
    mirror: Path,
    *,
    seconds: float,
    rate_hz: float,
    start_s: float | None = None,
    trajectory: Path | None = None,
    experiment: Path = EXPERIMENT,
    overrides: Sequence[str] = (),
    synth_config=None,
    photos=None,
) -> dict:
    """Render sequence ``name`` along its real trajectory and pack it as its TUM archive under ``mirror``.

    Returns the archive's record (also written as the ``.json`` beside it, after the archive). An archive whose
    record holds the same parameters and whose bytes still match its sha256 is reused (``record["reused"]``).
    ``synth_config`` / ``photos`` default to the experiment's ``[synth]`` and its texture photos.
    """
    import numpy as np

    from paper_repro.atomic import atomic_write_text, sha256_file
    from paper_repro.config import config_to_dict, load_experiment
    from paper_repro.synth import RENDERER_VERSION, load_texture_photos, sequence_seed, synthesize_sequence
    from paper_repro.tum.files import read_data_lines, read_frame_list, read_groundtruth
    from paper_repro.tum.sequences import get_sequence

    info = get_sequence(name)
    default_trajectory, default_start = SPANS[info.name]
    trajectory = SHARED / default_trajectory if trajectory is None else Path(trajectory)
    start_s = default_start if start_s is None else float(start_s)
    cfg = load_experiment(experiment, overrides)
    synth = cfg.synth if synth_config is None else synth_config
    start_s, duration_s = _span(trajectory, start_s, seconds)
    seed = sequence_seed(synth.seed, info.name)
    render = {k: v for k, v in config_to_dict(synth).items() if k not in ("root", "workers", "sequences", "motions")}
    params = {
        "tool_version": TOOL_VERSION,
        "renderer_version": RENDERER_VERSION,
        "sequence": info.name,
        "trajectory": os.path.relpath(trajectory, REPO),
        "trajectory_sha256": sha256_file(trajectory),
        "camera": info.camera,
        "start_s": start_s,
        "duration_s": duration_s,
        "rate_hz": rate_hz,
        "seed": seed,
        "synth": render,
        "imu": config_to_dict(cfg.imu),
        "accelerometer_rate_hz": ACCEL_RATE_HZ,
    }
    params = json.loads(json.dumps(params))
    archive = archive_path(mirror, info.name)
    record_file = record_path(archive)
    with contextlib.suppress(OSError, ValueError):
        old = json.loads(record_file.read_text())
        if old["parameters"] == params and archive.is_file() and sha256_file(archive) == old["sha256"]:
            return {**old, "reused": True}

    started = time.perf_counter()
    work = mirror / ".render" / info.name  # scratch: a killed run's is deleted
    if work.exists():
        shutil.rmtree(work)
    if photos is None:
        photos = load_texture_photos(synth.textures)
    result = synthesize_sequence(
        trajectory,
        work,
        info.camera,
        dataclasses.replace(synth, max_gap_s=math.inf),  # render straight through the ground truth's gaps
        photos,
        start_s=start_s,
        duration_s=duration_s,
        rate_hz=rate_hz,
        seed=seed,
        force=True,
    )
    synth_json = json.loads((work / "synth.json").read_text())
    (work / "synth.json").unlink()  # not part of TUM's layout: its camera would override the registry's
    for listing in ("rgb.txt", "depth.txt"):
        path = work / listing
        note = f"(tools/rehearse.py mirror: see {record_file.name} beside the archive)"
        atomic_write_text(path, path.read_text().replace(TOP_NOTE, note))
    n_accel = _write_accelerometer(work, cfg.imu)
    gt = read_groundtruth(work / "groundtruth.txt")
    rgb = read_frame_list(work / "rgb.txt")
    rows = read_data_lines(work / "groundtruth.txt")
    source_rows = read_data_lines(trajectory, between_s=(float(gt.timestamps_s[0]), float(gt.timestamps_s[-1])))
    if rows != source_rows:
        raise RehearsalError(f"{work}/groundtruth.txt: its rows differ from {trajectory}'s over the same span")
    _pack(work, info.archive_folder, archive, int(rgb.timestamps_s[0]))
    shutil.rmtree(work)
    with contextlib.suppress(OSError):
        (mirror / ".render").rmdir()
    t_first = float(read_groundtruth(trajectory).timestamps_s[0])
    gaps = groundtruth_gaps(gt.timestamps_s, t_first)
    record = {
        "parameters": params,
        "archive": str(archive.relative_to(mirror)),
        "bytes": archive.stat().st_size,
        "sha256": sha256_file(archive),
        "frames": result.n_frames,
        "span_s": synth_json["span_s"],
        "span_from_trajectory_start_s": [
            round(float(rgb.timestamps_s[0]) - t_first, 3),
            round(float(rgb.timestamps_s[-1]) - t_first, 3),
        ],
        "rgb_largest_step_s": round(float(np.diff(rgb.timestamps_s).max()), 4),
        "groundtruth": {
            "rows": len(rows),
            "rows_verbatim_from": os.path.relpath(trajectory, REPO),
            "gaps_over_s": GAP_S,
            "n_gaps": len(gaps),
            "gap_total_s": round(sum(g[1] for g in gaps), 3),
            "longest_gap_s": max((g[1] for g in gaps), default=0.0),
            "gaps_from_trajectory_start_s": gaps,
        },
        "accelerometer_samples": n_accel,
        "build_s": round(time.perf_counter() - started, 1),
        "render_frames_per_s": round(result.frames_per_s, 2),
    }
    atomic_write_text(record_file, _json(record))  # last: a record means its archive is complete
    return {**record, "reused": False}


def build_mirror(
    mirror: Path, *, seconds: float, rate_hz: float, starts: dict[str, float], overrides: Sequence[str] = ()
) -> list[dict]:
    from paper_repro.config import load_experiment
    from paper_repro.synth import load_texture_photos
    from paper_repro.tum.sequences import PAPER_SEQUENCES

    photos = load_texture_photos(load_experiment(EXPERIMENT, overrides).synth.textures)
    records = []
    for name in PAPER_SEQUENCES:
        record = build_archive(
            name, mirror, seconds=seconds, rate_hz=rate_hz, start_s=starts.get(name), overrides=overrides, photos=photos
        )
        g = record["groundtruth"]
        print(
            f"{record['archive']}: {'reused' if record['reused'] else 'built'}, {record['frames']} frames, "
            f"{record['bytes'] / 1e6:.1f} MB, ground truth {g['rows']} rows with {g['n_gaps']} gaps over {GAP_S} s "
            f"({g['gap_total_s']} s, longest {g['longest_gap_s']} s)",
            flush=True,
        )
        records.append(record)
    return records


# --------------------------------------------------------------------------------------------------------
# Serving it


def serve(folder: Path) -> None:
    """Serve ``folder`` over HTTP on 127.0.0.1 and a free port; print the port on the first line of stdout."""
    import functools
    import signal
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    handler = functools.partial(SimpleHTTPRequestHandler, directory=str(folder))
    with ThreadingHTTPServer(("127.0.0.1", 0), handler) as httpd:
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
        print(httpd.server_address[1], flush=True)
        httpd.serve_forever()


@contextlib.contextmanager
def serve_mirror(folder: Path, log=None, timeout_s: float = 30.0) -> Iterator[str]:
    """A python http.server on ``folder`` in a background process; yields its URL, stops it on exit."""
    process = subprocess.Popen(
        [sys.executable, str(TOOL), "serve", str(folder)],
        stdout=subprocess.PIPE,
        stderr=log if log is not None else subprocess.DEVNULL,
        text=True,
        env=_child_env(),
    )
    try:
        ready, _, _ = select.select([process.stdout], [], [], timeout_s)
        line = process.stdout.readline() if ready else ""
        if not line.strip().isdigit():
            raise RehearsalError(
                f"the mirror's HTTP server (python http.server on {folder}) did not start within {timeout_s:g} s"
                + (f" (exit status {process.poll()})" if process.poll() is not None else "")
            )
        yield f"http://127.0.0.1:{int(line)}"
    finally:
        process.terminate()
        try:
            process.wait(10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        process.stdout.close()


# --------------------------------------------------------------------------------------------------------
# Running and measuring child processes


def _child_env() -> dict[str, str]:
    path = os.environ.get("PYTHONPATH", "")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(REPO), path) if p), "PYTHONUNBUFFERED": "1"}
    # TensorFlow otherwise reserves nearly all GPU memory at start, and the polled figure would say nothing.
    env.setdefault("TF_FORCE_GPU_ALLOW_GROWTH", "true")
    return env


class _GPUMemory:
    """The most GPU memory in use (MiB, summed over GPUs) while the block runs, polled with nvidia-smi; None
    without nvidia-smi. With TF_FORCE_GPU_ALLOW_GROWTH TensorFlow's pool grows as needed and never shrinks, so
    its peak is the pool's final size."""

    def __init__(self, interval_s: float = 0.5):
        import threading

        self.interval_s, self.peak_mib = interval_s, None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True) if shutil.which("nvidia-smi") else None

    def _poll(self) -> None:
        query = ["nvidia-smi", "--query-gpu=memory.used", "--format=csv,noheader,nounits"]
        while not self._stop.is_set():
            with contextlib.suppress(OSError, ValueError, subprocess.SubprocessError):
                out = subprocess.run(query, capture_output=True, text=True, timeout=10, check=True).stdout
                used = sum(float(x) for x in out.split())
                self.peak_mib = used if self.peak_mib is None else max(self.peak_mib, used)
            self._stop.wait(self.interval_s)

    def __enter__(self):
        if self._thread is not None:
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join()


def run_measured(argv: Sequence[str], log=None) -> dict:
    """Run ``argv``, copying its output to ``log`` and stderr; its wall time, peak RSS (MiB) and exit status.

    The peak RSS is ``os.wait4``'s ``ru_maxrss`` of the child: its largest single process (descendants it waited
    for included), never below this process's RSS when it forked (Linux counts the image before ``exec``).
    """
    started = time.perf_counter()
    process = subprocess.Popen(
        list(argv), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=_child_env(), cwd=Path.cwd()
    )
    tail: list[str] = []
    try:
        with _GPUMemory() as gpu:
            for raw in iter(process.stdout.readline, b""):
                line = raw.decode("utf-8", "replace")
                sys.stderr.write(line)
                if log is not None:
                    log.write(line)
                    log.flush()
                tail = (tail + [line.rstrip()])[-5:]
            _, status, usage = os.wait4(process.pid, 0)
    except BaseException:
        process.kill()
        process.wait()
        raise
    finally:
        process.stdout.close()
    process.returncode = os.waitstatus_to_exitcode(status)
    result = {
        "argv": [str(a) for a in argv],
        "rc": process.returncode,
        "wall_s": round(time.perf_counter() - started, 2),
        "peak_rss_mib": round(usage.ru_maxrss / 1024, 1),  # Linux: KiB
        "cpu_s": round(usage.ru_utime + usage.ru_stime, 1),
        "tail": tail,
    }
    if gpu.peak_mib is not None:
        result["peak_gpu_mib"] = round(gpu.peak_mib)
    return result


# --------------------------------------------------------------------------------------------------------
# The rehearsal


FAILED = "failed_attempts"  # stages.json: the records of failed attempts, per stage, until the stage passes
STAGES = (
    "mirror",
    "download",
    "imu",
    "train-rgb",
    "train-depth",
    "train-imu",
    "train-rgbd",
    "train-fused",
    "predict",
    "baselines",
    "evaluate-all",
    "table2",
    "figure5",
    "check",
)


def rehearsal_overrides(name: str, work: Path, args: argparse.Namespace) -> list[str]:
    """What the rehearsal changes in experiments/paper.toml: where things go and how long training runs."""
    sets = [
        f'name="{name}"',
        f'data.root="{work / "tum"}"',
        f'data.cache_dir="{work / "cache"}"',
        'train.runs_root="runs"',
        f'predict.results_root="{work / "results"}"',
        f"train.epochs={args.epochs}",
        f"train.batch_size={args.batch}",
        f"train.window_stride={args.stride}",
    ]
    return [*sets, *(TINY_OVERRIDES if args.tiny else ()), *args.overrides]


def _stage_commands(stage: str, cli: list[str], exp: list[str], args, work: Path, url: str | None) -> list[list[str]]:
    if stage == "mirror":
        starts = [x for name, s in args.starts.items() for x in ("--start", f"{name}={s}")]
        sets = [x for s in args.overrides for x in ("--set", s)]
        return [
            [sys.executable, str(TOOL), "mirror", "--out", str(work / "mirror"), "--seconds", str(args.seconds),
             "--rate", str(args.rate), *starts, *sets]
        ]  # fmt: skip
    if stage == "download":
        return [[*cli, "download", "paper", "--root", str(work / "tum"), "--mirror", str(url)]]
    if stage.startswith("train-"):
        return [[*cli, "train", *exp, "--modality", stage.removeprefix("train-")]]
    if stage == "baselines":
        return [[*cli, "baseline", "opencv", *exp], [*cli, "baseline", "zero", *exp]]
    return [[*cli, stage, *exp]]


def _machine() -> dict:
    info = {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()}
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
    with contextlib.suppress(OSError, ValueError, IndexError):
        mem = {ln.split(":")[0]: ln.split()[1] for ln in Path("/proc/meminfo").read_text().splitlines()}
        info["memory_gib"] = round(int(mem["MemTotal"]) / 2**20, 1)
    info["load_average_at_start"] = [round(x, 2) for x in os.getloadavg()]
    if shutil.which("nvidia-smi"):
        out = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, check=False).stdout
        info["gpus"] = out.strip().splitlines()
    else:
        info["gpus"] = []
    return info


def _git() -> dict:
    def git(*a: str) -> str:
        return subprocess.run(["git", *a], capture_output=True, text=True, cwd=REPO, check=False).stdout.strip()

    return {"commit": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


def _du_gib(path: Path) -> float:
    total = sum(p.stat().st_size for p in path.rglob("*") if p.is_file() and not p.is_symlink()) if path.exists() else 0
    return round(total / 2**30, 2)


def _remove_fresh(work: Path, runs: Path) -> None:
    for folder in (work, runs):
        if not folder.exists():
            continue
        if folder == work and not (folder / "params.json").is_file() and any(folder.iterdir()):
            raise RehearsalError(f"{folder}: not a rehearsal folder (no params.json); --fresh deletes only those")
        _log(f"--fresh: deleting {folder}")
        shutil.rmtree(folder)


def _read_json(path: Path, default):
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return default
    except ValueError as e:
        raise RehearsalError(f"{path}: not valid JSON ({e}); delete it to start the rehearsal afresh") from None


def run(args: argparse.Namespace) -> int:
    from paper_repro.atomic import atomic_directory, atomic_write_text
    from paper_repro.config import load_experiment

    name = args.name or ("rehearsal-tiny" if args.tiny else "rehearsal")
    work, runs = Path("data") / name, Path("runs") / name
    results = Path(args.results) if args.results else (work / "report" if args.tiny else RESULTS)
    if args.fresh:
        _remove_fresh(work, runs)
    work.mkdir(parents=True, exist_ok=True)
    overrides = rehearsal_overrides(name, work, args)
    load_experiment(EXPERIMENT, overrides)  # a bad --set fails now, not after the mirror is built
    params = {
        "tool_version": TOOL_VERSION,
        "experiment": str(EXPERIMENT),
        "seconds": args.seconds,
        "rate_hz": args.rate,
        "starts_s": {n: args.starts.get(n, s) for n, (_, s) in SPANS.items()},
        "overrides": overrides,
        "tiny": args.tiny,
    }
    stamp = work / "params.json"
    saved = _read_json(stamp, None)
    if saved is not None and saved != params:
        differ = sorted(k for k in set(saved) | set(params) if saved.get(k) != params.get(k))
        raise RehearsalError(
            f"{work} holds a rehearsal with other parameters ({', '.join(differ)} differ from {stamp}); "
            f"add --fresh (make rehearse REHEARSE_ARGS=--fresh) to delete {work} and {runs}, or choose --name"
        )
    atomic_write_text(stamp, _json(params))

    stages_file = work / "stages.json"
    done: dict = _read_json(stages_file, {})
    if args.from_stage:
        for stage in STAGES[STAGES.index(args.from_stage) :]:
            done.pop(stage, None)
    cli = [sys.executable, "-m", "paper_repro"]
    exp = ["--experiment", str(EXPERIMENT), *[x for s in overrides for x in ("--set", s)]]
    log_path = work / "rehearsal.log"
    invocation = {
        "started": _now(),
        "argv": sys.argv,
        "machine": _machine(),
        "git": _git(),
        "orchestrator_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }
    free_gib = shutil.disk_usage(work).free / 2**30
    if not args.tiny and free_gib < 40:
        _log(f"warning: {free_gib:.0f} GiB free under {work}; a full-size rehearsal writes about 35 GiB")
    check_failed = None
    records = dict(done)  # this run's figures, the failed check's included
    with open(log_path, "a", encoding="utf-8") as log:
        log.write(f"\n=== rehearsal {name} started {invocation['started']}: {' '.join(sys.argv)}\n")
        rerun = False
        for stage in STAGES:
            if stage in done and not rerun:
                _log(f"{stage}: done in an earlier run ({done[stage]['wall_s']} s); skipped")
                continue
            rerun = True  # every later stage depends on this one
            _log(f"{stage}: starting")
            log.write(f"--- {stage} {_now()}\n")
            log.flush()
            record = _run_stage(stage, cli, exp, args, work, log, overrides)
            record["invocation_started"] = invocation["started"]
            records[stage] = record
            bad = next((c for c in record["commands"] if c["rc"] != 0), None)
            if bad is not None and stage != "check":
                done.setdefault(FAILED, {}).setdefault(stage, []).append(record)
                atomic_write_text(stages_file, _json(done))
                raise RehearsalError(
                    f"stage {stage} failed (exit status {bad['rc']}: {bad['argv'][:80]}...); its output is in "
                    f"{log_path}; run the same command again to resume from this stage"
                )
            if bad is not None:  # the check ran and said no: a result, reported; the stage is run again next time
                check_failed = bad["tail"]
            else:
                record["earlier_failed_attempts"] = done.get(FAILED, {}).pop(stage, [])
                done[stage] = record
                atomic_write_text(stages_file, _json(done))
            _log(f"{stage}: {record['wall_s']} s, peak RSS {record['peak_rss_mib']:.0f} MiB")
        stages = [{"stage": s, **records[s]} for s in STAGES]

    out = Path(load_experiment(EXPERIMENT, overrides).predict.results_root) / name
    report = {
        "what": "make rehearse (tools/rehearse.py): the paper profile end to end, its data fetched by `paper-repro "
        "download` from a local TUM mirror on 127.0.0.1 whose archives were rendered by paper_repro synth along the "
        "real trajectories of the six paper sequences, keeping their real ground-truth gaps. Synthetic images: the "
        "'TUM RGB-D' in table2.md names the data path, not the images",
        "full_size": not args.tiny,
        "check_passed": check_failed is None,
        "check_failure": check_failed,
        "parameters": params,
        "invocation": invocation,
        "finished": _now(),
        "stages": stages,
        "total_wall_s": round(sum(s["wall_s"] for s in stages), 1),
        "peak_rss_mib": max(s["peak_rss_mib"] for s in stages),
        "memory_note": "peak_rss_mib: ru_maxrss from os.wait4 of each command, i.e. its largest single process (the "
        "renderer's forked workers are not summed; a child's figure is never below the orchestrator's RSS when it "
        "was started, orchestrator_rss_mib); a stage's figure is the largest of its commands. peak_gpu_mib (with "
        "nvidia-smi only): the most GPU memory in use, polled every 0.5 s, TensorFlow run with "
        "TF_FORCE_GPU_ALLOW_GROWTH=true so that its pool grows only as needed",
        "commands_note": "$SETS stands for the --set overrides of parameters.overrides",
        "disk_gib": {str(work): _du_gib(work), str(runs): _du_gib(runs)},
        "archives": [json.loads(p.read_text()) for p in sorted((work / "mirror").rglob("*.json"))],
        "coverage": _coverage(out),
    }
    with atomic_directory(results, overwrite=True) as tmp:
        for file in ("metrics.json", "table2.md", "table2.csv", "table2.tex", "figure5.png", "figure5.pdf"):
            shutil.copy2(out / file, tmp / file)
        shutil.copy2(log_path, tmp / "rehearsal.log")
        (tmp / "rehearsal.json").write_text(_json(report))
        (tmp / "README.md").write_text(_readme(report))
    print((results / "table2.md").read_text())
    summary = f"{report['total_wall_s']} s of stages, peak RSS {report['peak_rss_mib']:.0f} MiB; wrote {results}/"
    if check_failed is not None:
        _log(f"finished, but the reproduction check failed: {' / '.join(check_failed[-2:])}; {summary}")
        return 1
    _log(f"finished: {summary}")
    return 0


def _run_stage(stage: str, cli, exp, args, work: Path, log, overrides: Sequence[str]) -> dict:
    """Run one stage's commands (the download's with the mirror served); its record."""
    from paper_repro.tum.download import CHECKSUMS_FILE, read_checksums, record_checksum

    commands, started = [], time.perf_counter()
    with contextlib.ExitStack() as stack:
        url = None
        if stage == "download":
            # The mirror's digests go where a user pins archives: the kit checks every download against them.
            checksums = work / "tum" / CHECKSUMS_FILE
            for record_file in sorted((work / "mirror").rglob("*.json")):
                record = json.loads(record_file.read_text())
                archive = Path(record["archive"]).name
                known = read_checksums(checksums).get(archive)
                if known is not None and known != record["sha256"]:
                    raise RehearsalError(
                        f"{checksums} lists {archive} with sha256 {known}, the mirror's is {record['sha256']}; "
                        "rerun with --fresh"
                    )
                record_checksum(checksums, archive, record["sha256"])
            url = stack.enter_context(serve_mirror(work / "mirror", log))
            log.write(f"mirror served at {url}\n")
        sets = " ".join(x for s in overrides for x in ("--set", s))
        for argv in _stage_commands(stage, cli, exp, args, work, url):
            shown = " ".join(argv)
            log.write(f"$ {shown}\n")
            log.flush()
            result = run_measured(argv, log)
            result["argv"] = shown.replace(sets, "$SETS") if sets else shown
            commands.append(result)
            if result["rc"] != 0:
                break
    record = {
        "wall_s": round(time.perf_counter() - started, 2),
        "peak_rss_mib": max(c["peak_rss_mib"] for c in commands),
        "cpu_s": round(sum(c["cpu_s"] for c in commands), 1),
        "finished": _now(),
        "commands": [{k: v for k, v in c.items() if k != "tail" or c["rc"] != 0} for c in commands],
    }
    gpu = [c["peak_gpu_mib"] for c in commands if "peak_gpu_mib" in c]
    if gpu:
        record["peak_gpu_mib"] = max(gpu)
    return record


def _coverage(out: Path) -> list[dict]:
    """Per learned trajectory: frames, frames without ground truth, IMU pairs bridged and handed over."""
    rows = []
    for path in sorted((out / "trajectories").glob("*/*/*.coverage.json")):
        c = json.loads(path.read_text())
        imu = c.get("imu") or {}
        rows.append(
            {
                "trajectory": str(path.relative_to(out)).removesuffix(".coverage.json"),
                "frames": c.get("frames"),
                "frames_without_groundtruth": c.get("frames_without_groundtruth"),
                "pairs": c.get("pairs"),
                **({"pairs_bridged": imu.get("pairs_bridged"), "pairs_handed_over": imu.get("pairs_handed_over")}
                   if imu else {}),
            }
        )  # fmt: skip
    return rows


def _readme(report: dict) -> str:
    p = report["parameters"]
    lines = [
        "# make rehearse: the paper profile on a local TUM mirror" + ("" if report["full_size"] else " (--tiny)"),
        "",
        "Written by `tools/rehearse.py` (REPRODUCE.md, `make rehearse`); do not edit. The archives were rendered by",
        "the kit's synthetic renderer along the real trajectories of the six paper sequences, with their real",
        "ground-truth gaps, served on 127.0.0.1 and fetched by `paper-repro download`. The images are synthetic:",
        "`table2.md`'s 'TUM RGB-D' names the data path, not the images, and its numbers come from networks trained",
        "for a few optimizer steps. They are no result about the paper; the figures worth reading are the stages'.",
        "",
        f"Span {p['seconds']:g} s per sequence at {p['rate_hz']:g} Hz; check passed: {report['check_passed']}; "
        f"machine: {report['invocation']['machine'].get('cpu', '?')}, {report['invocation']['machine']['cpu_count']} "
        f"cores, {report['invocation']['machine'].get('memory_gib', '?')} GiB, GPUs: "
        f"{', '.join(report['invocation']['machine']['gpus']) or 'none'}.",
        "",
        "| stage | wall (s) | peak RSS (MiB) | peak GPU memory (MiB) | CPU (s) |",
        "|---|---:|---:|---:|---:|",
    ]
    for s in report["stages"]:
        gpu = s.get("peak_gpu_mib", "-")
        lines.append(f"| {s['stage']} | {s['wall_s']:.1f} | {s['peak_rss_mib']:.0f} | {gpu} | {s['cpu_s']:.1f} |")
    lines += [f"| total | {report['total_wall_s']:.1f} | {report['peak_rss_mib']:.0f} | | |", ""]
    lines.append("Files: `rehearsal.json` (every figure, parameter and archive), `rehearsal.log`, `metrics.json`,")
    lines.append("`table2.{md,csv,tex}`, `figure5.{png,pdf}`.")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------------------
# Command line


def _start(text: str) -> tuple[str, float]:
    from paper_repro.tum.sequences import get_sequence

    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return get_sequence(name).name, float(value)
    except (ValueError, PaperReproError):
        raise argparse.ArgumentTypeError(
            f"expected SEQUENCE=SECONDS with a TUM sequence name, e.g. fr2/desk=40. Received: {text!r}"
        ) from None


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a positive number. Received: {text!r}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer. Received: {text!r}")
    return value


def _span_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=_positive, default=15.0, help="span rendered of each sequence (default 15)")
    p.add_argument("--rate", type=_positive, default=30.0, help="frames per second rendered (default 30, the Kinect's)")
    p.add_argument(
        "--start",
        dest="starts",
        type=_start,
        action="append",
        default=[],
        metavar="SEQUENCE=SECONDS",
        help="where a sequence's span starts (default: the SPANS table of tools/rehearse.py)",
    )
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="another config override"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tools/rehearse.py", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="the whole rehearsal (what make rehearse runs)")
    _span_args(p)
    p.add_argument("--stride", type=_positive_int, default=60, help="train.window_stride: windows every N pairs (60)")
    p.add_argument("--epochs", type=_positive_int, default=1, help="train.epochs (default 1)")
    p.add_argument("--batch", type=_positive_int, default=1, help="train.batch_size (default 1)")
    p.add_argument(
        "--name", help="experiment name: data/NAME/, runs/NAME/ (default rehearsal; rehearsal-tiny with --tiny)"
    )
    p.add_argument("--results", help="where the report goes (default results/rehearsal; data/NAME/report with --tiny)")
    p.add_argument("--from", dest="from_stage", choices=STAGES, help="run this stage and every later one again")
    p.add_argument("--fresh", action="store_true", help="delete data/NAME/ and runs/NAME/ first")
    p.add_argument("--tiny", action="store_true", help="plumbing check: small images and networks (not the rehearsal)")
    p = sub.add_parser("mirror", help="build the mirror's archives only")
    p.add_argument("--out", type=Path, required=True, help="mirror folder (holds rgbd/dataset/freiburgN/*.tgz)")
    _span_args(p)
    p = sub.add_parser("serve", help="serve a folder over HTTP on 127.0.0.1 and a free port (prints the port)")
    p.add_argument("folder", type=Path)
    args = parser.parse_args(argv)
    if args.command in ("run", "mirror"):
        args.starts = dict(args.starts)
    for key in ("results", "out", "folder"):  # paths given on the command line are from the caller's folder
        if getattr(args, key, None):
            setattr(args, key, Path(getattr(args, key)).resolve())
    try:
        if args.command == "serve":
            serve(args.folder)
            return 0
        os.chdir(REPO)  # the configs' relative paths (../shared, data/, runs/) are from the repository root
        if args.command == "mirror":
            build_mirror(
                args.out, seconds=args.seconds, rate_hz=args.rate, starts=args.starts, overrides=args.overrides
            )
            return 0
        return run(args)
    except PaperReproError as e:
        print(f"rehearse: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rehearse: interrupted; run the same command again to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
