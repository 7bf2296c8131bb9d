"""Writing one synthetic TUM-format sequence, and reusing or refusing an existing folder.

For a trajectory, a span and a camera, :func:`synthesize_sequence` plans the frames
(:mod:`~paper_repro.synth.plan`), builds the room (:mod:`~paper_repro.synth.scene`), renders them with the
sensor model (:mod:`~paper_repro.synth.frames`) and writes, in TUM's layout::

    rgb/<stamp>.png     640x480 8-bit RGB
    depth/<stamp>.png   640x480 uint16, 5000 per metre, 0 = no measurement
    rgb.txt depth.txt   TUM frame lists
    groundtruth.txt     the input trajectory's rows over the rendered span, verbatim
    synth.json          camera intrinsics, seed, source, span, renderer config, texture pool, scene summary

The folder is written under a temporary name and renamed when complete, so an interrupted run leaves
nothing that looks finished. An existing folder whose ``synth.json`` records the same parameters is
reused; any other existing folder is refused unless ``force`` replaces it.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import re
import time
from pathlib import Path

import numpy as np

from paper_repro.atomic import (
    atomic_directory,
    atomic_write_text,
    output_lock,
    remove_stale_temporaries,
)
from paper_repro.config import SynthConfig, config_to_dict
from paper_repro.synth.frames import FrameJob, frame_file, render_frames
from paper_repro.synth.plan import STREAM_STAMPS, FramePlan, SynthError, plan_frames
from paper_repro.synth.scene import Scene, scene_for
from paper_repro.synth.textures import TexturePhotos
from paper_repro.tum.files import (
    DEPTH_UNITS_PER_M,
    FrameList,
    Trajectory,
    read_data_lines,
    read_groundtruth,
    write_frame_list,
)
from paper_repro.tum.layout import SYNTH_METADATA
from paper_repro.tum.sequences import CAMERAS
from paper_repro.tum.trajectories import ResolvedTrajectory, TrajectoryLookup

_logger = logging.getLogger(__name__)

# Bump when a change to the scene, renderer or sensor model changes the output for the same parameters:
# existing folders of an older version are then no longer reused.
RENDERER_VERSION = 2  # 2: flat grey instead of NaN texels for textures below one noise octave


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
    source: ResolvedTrajectory,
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
        "trajectory": source.ref,  # "tum:fr1_360" (wherever the lookup found it) or the path given
        "trajectory_sha256": source.sha256,  # of its text
        "camera": camera,
        "start_s": start_s,
        "duration_s": duration_s,
        "rate_hz": rate_hz,
        "seed": seed,
        "max_gap_s": config.max_gap_s,
        "png_compression": config.png_compression,
        "scene": config_to_dict(config.scene),
        "sensor": config_to_dict(config.sensor),
        "texture_pool": photos.describe(),  # the pool's name and its images' ids and pixel sha256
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


def _copy_groundtruth_rows(source: ResolvedTrajectory, target: Path, stamps_s: np.ndarray) -> None:
    """Copy the data rows of ``source`` stamped within ``stamps_s``'s range verbatim, under TUM's header."""
    rows = read_data_lines(source.path, between_s=(float(stamps_s[0]), float(stamps_s[-1])))
    header = [
        "# ground truth trajectory",
        f"# file: '{source.ref}' (its rows over the span rendered by paper_repro synth)",
        "# timestamp tx ty tz qx qy qz qw",
    ]
    atomic_write_text(target, "\n".join(header + rows) + "\n")


def synthesize_sequence(
    trajectory: str | os.PathLike | ResolvedTrajectory,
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
    lookup: TrajectoryLookup | None = None,
) -> SynthResult:
    """Render one TUM-format sequence along ``trajectory`` into ``out_dir``.

    ``trajectory``: a ``tum:<id>`` reference (found by ``lookup``, default :class:`TrajectoryLookup`'s order), a
    path, or either already resolved. ``rate_hz`` and ``seed`` default to ``config.rate_hz`` and ``config.seed``.
    An existing ``out_dir`` made with the same parameters is reused; another existing folder raises
    :class:`SynthError` unless ``force`` replaces it (atomically, after the new one is complete).
    """
    out_dir = Path(out_dir)
    if camera not in CAMERAS:
        raise SynthError(f"unknown camera {camera!r}; expected one of: {', '.join(sorted(CAMERAS))}")
    rate_hz = config.rate_hz if rate_hz is None else float(rate_hz)
    seed = config.seed if seed is None else int(seed)
    if config.scene.photo_fraction > 0 and not photos.images:
        where = (
            f"synth.texture_pools.{photos.pool} is empty; list images in it (e.g. 'skimage:astronaut')"
            if photos.pool
            else f"expected TUM colour frames at {config.textures}/*/rgb/*.png (synth.textures)"
        )
        raise SynthError(
            f"no texture photos: {where}, or set synth.scene.photo_fraction = 0 for procedural textures only"
        )
    source = (
        trajectory if isinstance(trajectory, ResolvedTrajectory) else (lookup or TrajectoryLookup()).resolve(trajectory)
    )
    poses = read_groundtruth(source.path)
    params = _parameters(source, camera, start_s, duration_s, rate_hz, seed, config, photos)
    params = json.loads(json.dumps(params))  # compare as the file stores it (lists, not tuples)
    with output_lock(out_dir, note=_logger.info):
        remove_stale_temporaries(out_dir)  # of a run that was killed
        return _synthesize_locked(
            poses,
            source,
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
    source: ResolvedTrajectory,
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
    reused = _existing_folder(out_dir, params, force)
    if reused is not None:
        return reused

    started = time.perf_counter()
    plan = plan_frames(
        trajectory,
        start_s=start_s,
        duration_s=duration_s,
        rate_hz=rate_hz,
        sensor=config.sensor,
        max_gap_s=config.max_gap_s,
        rng=np.random.default_rng([seed, STREAM_STAMPS]),
        source=source.label,
    )
    intrinsics = CAMERAS[camera]
    scene = scene_for(plan.groundtruth, camera, config, photos.images, seed)
    with atomic_directory(out_dir, overwrite=force) as tmp:
        (tmp / "rgb").mkdir()
        (tmp / "depth").mkdir()
        job = FrameJob(scene, intrinsics, config.sensor, config.scene.mip_bias, seed, plan, config.png_compression, tmp)
        render_started = time.perf_counter()
        render_frames(job, config.workers)
        render_seconds = time.perf_counter() - render_started
        note = "file: synthetic, rendered by paper_repro synth (see synth.json)"
        rgb_files = tuple(frame_file("rgb", t) for t in plan.rgb_stamps_s)
        depth_files = tuple(frame_file("depth", t) for t in plan.depth_stamps_s)
        write_frame_list(tmp / "rgb.txt", FrameList(plan.rgb_stamps_s, rgb_files), ["color images", note])
        write_frame_list(tmp / "depth.txt", FrameList(plan.depth_stamps_s, depth_files), ["depth maps", note])
        _copy_groundtruth_rows(source, tmp / "groundtruth.txt", plan.groundtruth.timestamps_s)
        metadata = _metadata(params, camera, plan, scene, photos)
        # Written last: a folder with synth.json is complete.
        atomic_write_text(tmp / SYNTH_METADATA, json.dumps(metadata, indent=1) + "\n")
    return SynthResult(
        out_dir, len(plan), time.perf_counter() - started, render_seconds, max(config.workers, 1), reused=False
    )


def _existing_folder(out_dir: Path, params: dict, force: bool) -> SynthResult | None:
    """An existing ``out_dir`` made with ``params``, reused (unless ``force``); None when there is none or ``force``
    may replace it. Raises :class:`SynthError` for a folder not the kit's, one of other parameters (without
    ``force``) and one holding an entry synth does not write."""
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
    return None


def _metadata(params: dict, camera: str, plan: FramePlan, scene: Scene, photos: TexturePhotos) -> dict:
    """The sequence's synth.json: its parameters, camera intrinsics, span, scene and texture pool."""
    intrinsics = CAMERAS[camera]
    return {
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
        "texture_pool": {"name": photos.pool or None, "images": list(photos.names)},
    }
