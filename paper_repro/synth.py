"""Synthetic TUM-format RGB-D sequences rendered along real TUM ground-truth trajectories (the embedded default).

The sequence writer around the pure scene (:mod:`paper_repro.scene`) and renderer
(:mod:`paper_repro.render`). For a trajectory, a span and a camera it

1. lays colour stamps on a ``rate_hz`` grid (with ~1 ms jitter) and depth stamps a few ms after each, as
   TUM's Kinect recordings have them (always within the 0.02 s association window);
2. interpolates the ground truth at every stamp (linear position, slerp rotation), so each colour and each
   depth frame is rendered at its own pose;
3. builds a room with furniture around the span's camera path, all drawn from the seed;
4. renders, applies the Kinect-like sensor model and writes, in TUM's layout::

       rgb/<stamp>.png     640x480 8-bit RGB
       depth/<stamp>.png   640x480 uint16, 5000 per metre, 0 = no measurement
       rgb.txt depth.txt   TUM frame lists
       groundtruth.txt     the input trajectory's rows over the rendered span
       synth.json          camera intrinsics, seed, source, span, renderer config, scene summary

The folder is written under a temporary name and renamed when complete, so an interrupted run leaves
nothing that looks finished. An existing folder whose ``synth.json`` records the same parameters is
reused; any other existing folder is refused unless ``force`` replaces it.

The camera is an ideal pinhole with the named TUM camera's intrinsics and *no lens distortion* (real
fr1 and fr2 images are distorted; their coefficients are in :data:`paper_repro.tum.sequences.CAMERAS`).
Every random draw comes from ``np.random.default_rng([seed, stream, frame])``, so the output does not
depend on how frames are split across worker processes: the same seed gives the same bytes.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import re
import sys
import time
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from paper_repro.atomic import (
    atomic_directory,
    atomic_write_text,
    output_lock,
    remove_stale_temporaries,
    sha256_file,
)
from paper_repro.config import SynthConfig, SynthSensorConfig, config_to_dict
from paper_repro.errors import PaperReproError
from paper_repro.scene import Scene, build_scene
from paper_repro.tum.files import (
    DEPTH_UNITS_PER_M,
    TIMESTAMP_FORMAT,
    FrameList,
    Trajectory,
    depth_to_png_units,
    read_data_lines,
    read_groundtruth,
    write_frame_list,
)
from paper_repro.tum.layout import SYNTH_METADATA
from paper_repro.tum.sequences import CAMERAS, Camera

# Bump when a change to the scene, renderer or sensor model changes the output for the same parameters:
# existing folders of an older version are then no longer reused.
RENDERER_VERSION = 2  # 2: flat grey instead of NaN texels for textures below one noise octave
# Seconds: 1e11 s is the year 5138, so larger stamps are nanoseconds or microseconds; %.6f of such a float64 would
# not resolve 30 Hz frames.
MAX_STAMP_S = 1e11
ASSOCIATION_WINDOW_S = 0.02  # TUM's associate.py default: every depth frame must be this close to its colour frame
STREAM_SCENE, STREAM_STAMPS, STREAM_RGB, STREAM_DEPTH = range(4)


class SynthError(PaperReproError):
    """A synthetic sequence cannot be made as asked (bad span, gaps, existing output, no textures)."""


@dataclasses.dataclass(frozen=True)
class TexturePhotos:
    """Real colour frames used as textures: ``names`` relative to the folder searched, (H, W, 3) uint8 RGB."""

    names: tuple[str, ...]
    images: tuple[np.ndarray, ...]


def load_texture_photos(root: str | os.PathLike) -> TexturePhotos:
    """Every ``<root>/*/rgb/*.png``, sorted by name (the order feeds the seeded draws)."""
    from paper_repro.tum.files import load_rgb

    root = Path(root)
    paths = sorted(root.glob("*/rgb/*.png"))
    return TexturePhotos(tuple(p.relative_to(root).as_posix() for p in paths), tuple(load_rgb(p) for p in paths))


def sequence_seed(seed: int, name: str) -> int:
    """The seed of sequence ``name`` in an experiment with ``synth.seed = seed``: different rooms per name."""
    return int(np.random.SeedSequence([seed, zlib.crc32(name.encode("utf-8"))]).generate_state(1)[0])


# --------------------------------------------------------------------------------------------------------
# Frame plan


@dataclasses.dataclass(frozen=True)
class FramePlan:
    """Stamps (N,) in seconds and camera-to-world poses (N, 4, 4) of the colour and depth frames."""

    rgb_stamps_s: np.ndarray
    depth_stamps_s: np.ndarray
    rgb_poses: np.ndarray
    depth_poses: np.ndarray
    groundtruth: Trajectory  # the input rows over the span (one row beyond each end, for interpolation)

    def __len__(self) -> int:
        return len(self.rgb_stamps_s)


def plan_frames(
    trajectory: Trajectory,
    *,
    start_s: float,
    duration_s: float | None,
    rate_hz: float,
    sensor: SynthSensorConfig,
    max_gap_s: float,
    rng: np.random.Generator,
    source: str | os.PathLike = "trajectory",
) -> FramePlan:
    """Colour and depth stamps over ``[t0 + start_s, t0 + start_s + duration_s]`` and their poses.

    ``t0`` is the trajectory's first stamp; ``duration_s=None`` runs to its end. Raises :class:`SynthError`
    naming ``source`` when the span leaves the trajectory or holds a gap longer than ``max_gap_s``.
    """
    from paper_repro.geometry import interpolate_poses

    if rate_hz <= 0:
        raise SynthError(f"rate must be positive. Received: {rate_hz}")
    jitter = sensor.stamp_jitter_s
    off_lo, off_hi = sensor.depth_offset_s
    limit = min(ASSOCIATION_WINDOW_S, 0.5 / rate_hz)
    if not 0 <= off_lo <= off_hi or off_hi + 2 * jitter >= limit:
        raise SynthError(
            f"synth.sensor.depth_offset_s {list(sensor.depth_offset_s)} with stamp_jitter_s {jitter} would put "
            f"depth frames {off_hi + 2 * jitter:.4f} s from their colour frames; at {rate_hz:g} Hz it must stay "
            f"below {limit:.4f} s so that every pair associates unambiguously within {ASSOCIATION_WINDOW_S} s"
        )
    stamps = trajectory.timestamps_s
    t_first, t_last = float(stamps[0]), float(stamps[-1])
    if t_last > MAX_STAMP_S:
        raise SynthError(
            f"{source}: stamps up to {t_last:.6g}; expected seconds (TUM's Unix time, ~1.3e9). Stamps in nanoseconds "
            "or microseconds would collapse to identical frame stamps and file names; convert them to seconds"
        )
    begin = t_first + start_s + jitter
    if start_s < 0 or begin >= t_last:
        raise SynthError(
            f"{source}: --start {start_s} s is outside the trajectory, which spans {t_last - t_first:.2f} s"
        )
    tail = jitter + off_hi  # the last depth frame may lie this far after the last grid point
    room = t_last - tail - begin
    n = int(np.floor(room * rate_hz + 1e-9)) + 1 if duration_s is None else int(round(duration_s * rate_hz))
    if n < 2 or (n - 1) / rate_hz > room + 1e-9:
        raise SynthError(
            f"{source}: the span from {start_s} s lasting {duration_s if duration_s is not None else 'to the end'} "
            f"s does not fit the trajectory, which spans {t_last - t_first:.2f} s (need at least 2 frames)"
        )
    grid = begin + np.arange(n) / rate_hz
    rgb = np.round(grid + rng.uniform(-jitter, jitter, n), 6)
    depth = np.round(rgb + rng.uniform(off_lo, off_hi, n), 6)

    lo = max(int(np.searchsorted(stamps, rgb[0], side="right")) - 1, 0)
    hi = min(int(np.searchsorted(stamps, depth[-1], side="left")), len(stamps) - 1)
    rows = np.arange(lo, hi + 1)
    gaps = np.diff(stamps[rows])
    if gaps.size and gaps.max() > max_gap_s:
        k = int(np.argmax(gaps))
        raise SynthError(
            f"{source}: the ground truth has a {gaps[k]:.3f} s gap after {stamps[rows[k]]:.4f} "
            f"({stamps[rows[k]] - t_first:.2f} s after its first pose), inside the requested span "
            f"{rgb[0] - t_first:.2f}-{depth[-1] - t_first:.2f} s; expected gaps of at most {max_gap_s} s "
            "(synth.max_gap_s): choose --start/--duration where the trajectory is gap-free"
        )
    poses = trajectory.poses
    return FramePlan(
        rgb_stamps_s=rgb,
        depth_stamps_s=depth,
        rgb_poses=interpolate_poses(rgb, stamps, poses),
        depth_poses=interpolate_poses(depth, stamps, poses),
        groundtruth=trajectory.slice(rows),
    )


# --------------------------------------------------------------------------------------------------------
# Rendering frames (in this process or in forked workers)


@dataclasses.dataclass(frozen=True)
class _Job:
    scene: Scene
    camera: Camera
    sensor: SynthSensorConfig
    mip_bias: float
    seed: int
    plan: FramePlan
    png_compression: int
    out_dir: Path | None  # None: encode only (benchmarks)


def _png_params(level: int, kind: str) -> list[int]:
    import cv2

    # Measured on rendered frames at level 1: colour with the SUB filter and run-length matching encodes ~30%
    # faster than OpenCV's default; depth (smooth, many zeros) is fastest and smallest unfiltered.
    if kind == "rgb":
        extra = [
            cv2.IMWRITE_PNG_FILTER,
            cv2.IMWRITE_PNG_FILTER_SUB,
            cv2.IMWRITE_PNG_STRATEGY,
            cv2.IMWRITE_PNG_STRATEGY_RLE,
        ]
    else:
        extra = [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]
    return [cv2.IMWRITE_PNG_COMPRESSION, level, *extra]


def frame_file(kind: str, stamp_s: float) -> str:
    """``rgb/<stamp>.png`` or ``depth/<stamp>.png``, TUM's file names (6 decimals)."""
    return f"{kind}/{TIMESTAMP_FORMAT.format(stamp_s)}.png"


def render_frame_pngs(job: _Job, index: int) -> tuple[bytes, bytes]:
    """Render colour frame ``index`` and depth frame ``index`` with sensor effects; return both PNGs."""
    import cv2

    from paper_repro.render import render_inverse_depth, render_rgb, sensor_depth, sensor_rgb

    rgb = render_rgb(job.scene, job.camera, job.plan.rgb_poses[index], job.mip_bias)
    rgb = sensor_rgb(rgb, np.random.default_rng([job.seed, STREAM_RGB, index]), job.sensor)
    inv_depth, _ = render_inverse_depth(job.scene, job.camera, job.plan.depth_poses[index], with_ids=False)
    depth_m = sensor_depth(inv_depth, np.random.default_rng([job.seed, STREAM_DEPTH, index]), job.sensor)
    # OpenCV writes BGR.
    ok_rgb, rgb_png = cv2.imencode(
        ".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), _png_params(job.png_compression, "rgb")
    )
    ok_depth, depth_png = cv2.imencode(".png", depth_to_png_units(depth_m), _png_params(job.png_compression, "depth"))
    if not (ok_rgb and ok_depth):
        raise OSError(f"PNG encoding failed for frame {index}")
    return rgb_png.tobytes(), depth_png.tobytes()


def _process_frame(job: _Job, index: int) -> None:
    rgb_png, depth_png = render_frame_pngs(job, index)
    if job.out_dir is not None:
        (job.out_dir / frame_file("rgb", job.plan.rgb_stamps_s[index])).write_bytes(rgb_png)
        (job.out_dir / frame_file("depth", job.plan.depth_stamps_s[index])).write_bytes(depth_png)


_WORKER_JOB: _Job | None = None


def _init_worker(job: _Job) -> None:
    global _WORKER_JOB
    _WORKER_JOB = job


def _worker(index: int) -> int:
    assert _WORKER_JOB is not None
    _process_frame(_WORKER_JOB, index)
    return index


def _run_frames(job: _Job, workers: int) -> None:
    """Render every frame of ``job`` with ``workers`` forked processes (threads where fork is unavailable).

    Each frame seeds its own generators, so the output does not depend on the workers. Forked workers
    inherit the scene (tens of MB of textures) for free. OpenCV's thread pool does not survive a fork (the
    children deadlock), so it is shut down (one thread) while the workers are started and work, then restored.
    """
    import cv2

    indices = range(len(job.plan))
    if workers <= 1:
        for i in indices:
            _process_frame(job, i)
        return
    if "fork" not in multiprocessing.get_all_start_methods():
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(workers) as threads:
            for _ in threads.map(lambda i: _process_frame(job, i), indices):
                pass
        return
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with multiprocessing.get_context("fork").Pool(workers, initializer=_init_worker, initargs=(job,)) as pool:
            for _ in pool.imap_unordered(_worker, indices, chunksize=2):
                pass
    finally:
        cv2.setNumThreads(threads)


# --------------------------------------------------------------------------------------------------------
# Sequences


@dataclasses.dataclass(frozen=True)
class SynthResult:
    out_dir: Path
    n_frames: int
    seconds: float  # wall time: scene building, rendering, encoding and writing (0 when reused)
    render_seconds: float  # the frames alone
    workers: int
    reused: bool

    @property
    def frames_per_s(self) -> float:
        return self.n_frames / self.render_seconds if self.render_seconds > 0 else float("nan")


def _parameters(
    trajectory_path: Path,
    camera: str,
    start_s: float,
    duration_s: float | None,
    rate_hz: float,
    seed: int,
    config: SynthConfig,
    photos: TexturePhotos,
) -> dict:
    """Everything that determines the output's bytes (``workers`` does not)."""
    return {
        "renderer_version": RENDERER_VERSION,
        "trajectory": trajectory_path.as_posix(),
        "trajectory_sha256": sha256_file(trajectory_path),
        "camera": camera,
        "start_s": start_s,
        "duration_s": duration_s,
        "rate_hz": rate_hz,
        "seed": seed,
        "max_gap_s": config.max_gap_s,
        "png_compression": config.png_compression,
        "scene": config_to_dict(config.scene),
        "sensor": config_to_dict(config.sensor),
        "textures": list(photos.names),
    }


GENERATOR = "paper_repro synth"
# What a synthetic sequence folder may hold: what synth writes, imu.txt (paper-repro imu / prepare) and the
# hidden temporaries of atomic writes. --force replaces only such folders.
SEQUENCE_ENTRIES = frozenset({"rgb", "depth", "rgb.txt", "depth.txt", "groundtruth.txt", "imu.txt", SYNTH_METADATA})


def _read_metadata(out_dir: Path) -> dict | None:
    """The folder's synth.json when synth wrote it (its ``generator`` says so), else None."""
    try:
        metadata = json.loads((out_dir / SYNTH_METADATA).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return metadata if isinstance(metadata, dict) and metadata.get("generator") == GENERATOR else None


def _foreign_entry(out_dir: Path) -> str | None:
    """The first entry of a synthetic sequence folder that synth and imu do not write, None when there is none."""
    for entry in sorted(out_dir.iterdir()):
        if entry.name not in SEQUENCE_ENTRIES and not re.fullmatch(r"\..+\.part(\.\w+)?", entry.name):
            return entry.name
    return None


def _copy_groundtruth_rows(source: Path, target: Path, stamps_s: np.ndarray) -> None:
    """Copy the data rows of ``source`` stamped within ``stamps_s``'s range verbatim, under TUM's header."""
    rows = read_data_lines(source, between_s=(float(stamps_s[0]), float(stamps_s[-1])))
    header = [
        "# ground truth trajectory",
        f"# file: '{source.as_posix()}' (its rows over the span rendered by paper_repro synth)",
        "# timestamp tx ty tz qx qy qz qw",
    ]
    atomic_write_text(target, "\n".join(header + rows) + "\n")


def synthesize_sequence(
    trajectory_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    camera: str,
    config: SynthConfig,
    photos: TexturePhotos,
    *,
    start_s: float = 0.0,
    duration_s: float | None = None,
    rate_hz: float | None = None,
    seed: int | None = None,
    force: bool = False,
) -> SynthResult:
    """Render one TUM-format sequence along ``trajectory_path`` into ``out_dir``.

    ``rate_hz`` and ``seed`` default to ``config.rate_hz`` and ``config.seed``. An existing ``out_dir``
    made with the same parameters is reused; another existing folder raises :class:`SynthError` unless
    ``force`` replaces it (atomically, after the new one is complete).
    """
    trajectory_path, out_dir = Path(trajectory_path), Path(out_dir)
    if camera not in CAMERAS:
        raise SynthError(f"unknown camera {camera!r}; expected one of: {', '.join(sorted(CAMERAS))}")
    rate_hz = config.rate_hz if rate_hz is None else float(rate_hz)
    seed = config.seed if seed is None else int(seed)
    if config.scene.photo_fraction > 0 and not photos.images:
        raise SynthError(
            f"no texture photos: expected TUM colour frames at {config.textures}/*/rgb/*.png (synth.textures), "
            "or set synth.scene.photo_fraction = 0 for procedural textures only"
        )
    trajectory = read_groundtruth(trajectory_path)
    params = _parameters(trajectory_path, camera, start_s, duration_s, rate_hz, seed, config, photos)
    params = json.loads(json.dumps(params))  # compare as the file stores it (lists, not tuples)
    with output_lock(out_dir, note=lambda text: print(text, file=sys.stderr, flush=True)):
        remove_stale_temporaries(out_dir)  # of a run that was killed
        return _synthesize_locked(
            trajectory,
            trajectory_path,
            out_dir,
            camera,
            config,
            photos,
            params,
            start_s,
            duration_s,
            rate_hz,
            seed,
            force,
        )


def _synthesize_locked(
    trajectory: Trajectory,
    trajectory_path: Path,
    out_dir: Path,
    camera: str,
    config: SynthConfig,
    photos: TexturePhotos,
    params: dict,
    start_s: float,
    duration_s: float | None,
    rate_hz: float,
    seed: int,
    force: bool,
) -> SynthResult:
    if out_dir.exists() or out_dir.is_symlink():
        existing = _read_metadata(out_dir) if out_dir.is_dir() else None
        if existing is None:
            # Not the kit's: never deleted, --force or not
            raise SynthError(
                f"{out_dir} already exists and is not a synthetic sequence (no {SYNTH_METADATA} written by "
                "paper_repro synth); move it away or choose another output folder (--force replaces only "
                "synthetic sequences)"
            )
        if existing.get("parameters") == params and not force:
            return SynthResult(out_dir, existing["n_frames"], 0.0, 0.0, 0, reused=True)
        if not force:
            raise SynthError(f"{out_dir} already exists and was made with other parameters; pass --force to replace it")
        foreign = _foreign_entry(out_dir)
        if foreign is not None:
            raise SynthError(
                f"{out_dir / foreign}: not written by paper_repro synth; --force would delete it with the synthetic "
                f"sequence {out_dir}: move it away first"
            )

    started = time.perf_counter()
    plan = plan_frames(
        trajectory,
        start_s=start_s,
        duration_s=duration_s,
        rate_hz=rate_hz,
        sensor=config.sensor,
        max_gap_s=config.max_gap_s,
        rng=np.random.default_rng([seed, STREAM_STAMPS]),
        source=trajectory_path,
    )
    intrinsics = CAMERAS[camera]
    scene = scene_for(plan.groundtruth, camera, config, photos.images, seed)
    with atomic_directory(out_dir, overwrite=force) as tmp:
        (tmp / "rgb").mkdir()
        (tmp / "depth").mkdir()
        job = _Job(scene, intrinsics, config.sensor, config.scene.mip_bias, seed, plan, config.png_compression, tmp)
        render_started = time.perf_counter()
        _run_frames(job, config.workers)
        render_seconds = time.perf_counter() - render_started
        note = "file: synthetic, rendered by paper_repro synth (see synth.json)"
        rgb_files = tuple(frame_file("rgb", t) for t in plan.rgb_stamps_s)
        depth_files = tuple(frame_file("depth", t) for t in plan.depth_stamps_s)
        write_frame_list(tmp / "rgb.txt", FrameList(plan.rgb_stamps_s, rgb_files), ["color images", note])
        write_frame_list(tmp / "depth.txt", FrameList(plan.depth_stamps_s, depth_files), ["depth maps", note])
        _copy_groundtruth_rows(trajectory_path, tmp / "groundtruth.txt", plan.groundtruth.timestamps_s)
        metadata = {
            "generator": "paper_repro synth",
            "parameters": params,
            "camera": {
                "name": camera,
                "fx": intrinsics.fx,
                "fy": intrinsics.fy,
                "cx": intrinsics.cx,
                "cy": intrinsics.cy,
                "width": intrinsics.width,
                "height": intrinsics.height,
                "distortion": [0.0] * 5,
                "note": "ideal pinhole without lens distortion; real TUM fr1/fr2 images are distorted "
                f"(OpenCV k1 k2 p1 p2 k3 = {list(intrinsics.distortion)})",
            },
            "depth_units_per_m": DEPTH_UNITS_PER_M,
            "n_frames": len(plan),
            "span_s": [round(float(plan.rgb_stamps_s[0]), 6), round(float(plan.depth_stamps_s[-1]), 6)],
            "scene": scene.describe(),
        }
        # Written last: a folder with synth.json is complete.
        atomic_write_text(tmp / SYNTH_METADATA, json.dumps(metadata, indent=1) + "\n")
    return SynthResult(
        out_dir, len(plan), time.perf_counter() - started, render_seconds, max(config.workers, 1), reused=False
    )


def synthesize_experiment(
    config: SynthConfig,
    photos: TexturePhotos,
    *,
    force: bool = False,
    report: Callable[[str, SynthResult], None] | None = None,
) -> list[SynthResult]:
    """Render every entry of ``config.sequences`` into ``config.root/<name>/`` (seed per name, see
    :func:`sequence_seed`); ``report(name, result)`` is called after each."""
    if not config.sequences:
        raise SynthError("the experiment lists no synthetic sequences (synth.sequences is empty)")
    results = []
    for entry in config.sequences:
        result = synthesize_sequence(
            entry.trajectory,
            Path(config.root) / entry.name,
            entry.camera,
            config,
            photos,
            start_s=entry.start_s,
            duration_s=entry.duration_s,
            seed=sequence_seed(config.seed, entry.name),
            force=force,
        )
        results.append(result)
        if report is not None:
            report(entry.name, result)
    return results


def render_benchmark(
    trajectory_path: str | os.PathLike,
    camera: str,
    config: SynthConfig,
    photos: TexturePhotos,
    n_frames: int,
    *,
    start_s: float = 0.0,
    workers: int | None = None,
) -> dict:
    """Render and PNG-encode ``n_frames`` colour + depth frames (nothing written); timings for ``make bench``.

    Returns ``{"frames", "workers", "scene_s", "render_s", "frames_per_s"}``; ``frames_per_s`` counts the
    rendering, the sensor model and the PNG encoding of both images of every frame.
    """
    trajectory = read_groundtruth(trajectory_path)
    workers = config.workers if workers is None else workers
    started = time.perf_counter()
    plan = plan_frames(
        trajectory,
        start_s=start_s,
        duration_s=n_frames / config.rate_hz,
        rate_hz=config.rate_hz,
        sensor=config.sensor,
        max_gap_s=float("inf"),
        rng=np.random.default_rng([config.seed, STREAM_STAMPS]),
        source=trajectory_path,
    )
    scene = scene_for(plan.groundtruth, camera, config, photos.images, config.seed)
    scene_s = time.perf_counter() - started
    job = _Job(
        scene, CAMERAS[camera], config.sensor, config.scene.mip_bias, config.seed, plan, config.png_compression, None
    )
    started = time.perf_counter()
    _run_frames(job, workers)
    render_s = time.perf_counter() - started
    return {
        "frames": len(plan),
        "workers": workers,
        "scene_s": scene_s,
        "render_s": render_s,
        "frames_per_s": len(plan) / render_s,
    }


def scene_for(
    trajectory: Trajectory, camera: str, config: SynthConfig, photos: Sequence[np.ndarray], seed: int
) -> Scene:
    """The scene :func:`synthesize_sequence` would build around the whole of ``trajectory`` (for tests, tools)."""
    poses = trajectory.poses
    return build_scene(
        poses[:, :3, 3],
        poses[:, :3, :3],
        CAMERAS[camera],
        photos,
        config.scene,
        np.random.default_rng([seed, STREAM_SCENE]),
    )
