"""The check of ``paper-repro check``: the pools are disjoint (by id, scene and decoded pixels) and hold no frame
of a test sequence (by its TUM stamp, or by its pixels against the test sequences' frames found on disk)."""

from __future__ import annotations

import gzip
import re
import zlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from paper_repro.errors import PaperReproError
from paper_repro.texture_pools.ids import POOL_ROLES, check_pool_ids
from paper_repro.texture_pools.images import (
    TexturePhotos,
    TexturePoolError,
    decode_rgb,
    pixel_overlaps,
    pixels_sha256,
    resolve_pool_images,
)
from paper_repro.tum.trajectories import TrajectoryLookup, is_reference

if TYPE_CHECKING:
    from paper_repro.config.schema import ExperimentConfig

# The recordings of the paper's three TUM test sequences (Table II), in TUM's absolute stamps (seconds; their
# colour frames and ground truth, ../shared/tum/associations and trajectories, with a second's margin). A frame
# stamped inside one is a frame of a test sequence whatever folder it sits in or name it is copied under.
PAPER_TEST_RECORDINGS: dict[str, tuple[float, float]] = {
    "fr1/room": (1305031906.2, 1305031957.2),
    "fr2/desk": (1311868162.8, 1311868264.3),
    "fr3/long_office_household": (1341847979.7, 1341848068.9),
}
_STAMP = re.compile(r"(\d{9,11}\.\d+)")


def _stamps_span(path: Path) -> tuple[float, float] | None:
    """(first, last) stamp of a TUM text file's first column (comments skipped; a ``.gz`` file, the kit's copy of a
    trajectory, decompressed); None when unreadable."""
    stamps = []
    try:
        with (
            gzip.open(path, "rt", encoding="utf-8", errors="replace")
            if path.suffix == ".gz"
            else open(path, encoding="utf-8", errors="replace")
        ) as f:
            for line in f:
                fields = line.split()
                if fields and not fields[0].startswith("#"):
                    try:
                        stamps.append(float(fields[0]))
                    except ValueError:
                        return None
    except (OSError, EOFError, zlib.error):
        return None
    return (min(stamps), max(stamps)) if stamps else None


def _trajectory_file(entry, lookup: TrajectoryLookup) -> Path | None:
    """The file a synthetic sequence's trajectory resolves to; None when it cannot be found (a generated motion not
    written yet: it holds no TUM stamp)."""
    try:
        return lookup.resolve(entry.trajectory).path
    except PaperReproError:
        if is_reference(entry.trajectory):
            raise  # a TUM trajectory the check cannot read: not a reason to pass
        return None


def recordings_of_tests(
    cfg: ExperimentConfig, lookup: TrajectoryLookup | None = None
) -> dict[str, tuple[float, float]]:
    """Label -> (first, last) TUM stamp of every test sequence's recording: the paper's three, and every test
    sequence of ``cfg`` (a synthetic one by its whole trajectory file, found by ``lookup``; a TUM one by its
    frames)."""
    lookup = lookup or TrajectoryLookup()
    out = dict(PAPER_TEST_RECORDINGS)
    tests = {n for split in cfg.splits.values() for n in split.test}
    for entry in cfg.synth.sequences:
        if entry.role == "test" or entry.name in tests:
            path = _trajectory_file(entry, lookup)
            span = None if path is None else _stamps_span(path)
            if span is not None:
                out[f"{entry.name} ({entry.trajectory})"] = span
    if cfg.data.source == "tum":
        for name in sorted(tests):
            for listing in ("rgb.txt", "groundtruth.txt"):
                span = _stamps_span(Path(cfg.data.root) / name / listing)
                if span is not None:
                    out[f"{name} ({Path(cfg.data.root) / name})"] = span
                    break
    return out


def frame_stamp(path: Path) -> float | None:
    """The TUM stamp in a frame's file name (``1305031910.765238.png``), None when it has none."""
    match = _STAMP.fullmatch(path.stem)
    return float(match.group(1)) if match else None


def _recording_of(stamp: float | None, recordings: Mapping[str, tuple[float, float]]) -> str | None:
    if stamp is None:
        return None
    return next((label for label, (lo, hi) in recordings.items() if lo - 1.0 <= stamp <= hi + 1.0), None)


def _test_frame_files(
    cfg: ExperimentConfig, recordings: Mapping[str, tuple[float, float]], lookup: TrajectoryLookup
) -> Iterable[Path]:
    """Colour frames of test sequences found on disk: beside each test trajectory's file, and under
    synth.textures."""
    tests = {n for split in cfg.splits.values() for n in split.test}
    files = [_trajectory_file(e, lookup) for e in cfg.synth.sequences if e.role == "test" or e.name in tests]
    folders = {f.parent / "rgb" for f in files if f is not None}
    if cfg.data.source == "tum":
        folders |= {Path(cfg.data.root) / n / "rgb" for n in tests}
    for folder in sorted(folders):
        yield from sorted(folder.glob("*.png")) if folder.is_dir() else ()
    root = Path(cfg.synth.textures)
    for p in sorted(root.glob("*/rgb/*.png")) if root.is_dir() else ():
        if _recording_of(frame_stamp(p), recordings) is not None:
            yield p


def check_texture_pools(cfg: ExperimentConfig, lookup: TrajectoryLookup | None = None) -> str:
    """The pools of ``cfg`` are disjoint (by id, by scene and by decoded pixels) and hold no frame of a test
    sequence (by the TUM stamp of its name, or by its pixels; the test trajectories found by ``lookup``). Returns a
    one-line summary; raises :class:`TexturePoolError` (or ConfigError for the ids) naming the image and the
    pools."""
    lookup = lookup or TrajectoryLookup()
    check_pool_ids(cfg.synth.texture_pools, cfg.path)
    resolved = {role: resolve_pool_images(cfg.synth, role) for role in POOL_ROLES}
    pools = {
        role: TexturePhotos(tuple(i.id for i in images), (), role, tuple(pixels_sha256(i.decoded) for i in images))
        for role, images in resolved.items()
    }
    pixel_overlaps(pools)
    recordings = recordings_of_tests(cfg, lookup)
    frame_sized = {
        pixels_sha256(i.decoded): (role, i)
        for role, images in resolved.items()
        for i in images
        if i.decoded.shape[:2] == (480, 640)
    }
    for role, images in resolved.items():
        for image in images:
            label = _recording_of(frame_stamp(image.path), recordings)
            if label is not None:
                raise TexturePoolError(
                    f"texture pool {role} holds {image.id!r} ({image.path}), a frame of test sequence {label}: no "
                    "pool may hold a frame of a test sequence"
                )
    if frame_sized:  # only a 640x480 image can be a copy of a TUM frame: decode those frames only then
        for frame in _test_frame_files(cfg, recordings, lookup):
            digest = pixels_sha256(decode_rgb(frame))
            if digest in frame_sized:
                role, image = frame_sized[digest]
                raise TexturePoolError(
                    f"texture pool {role} holds {image.id!r} ({image.path}), whose pixels are those of test frame "
                    f"{frame}: no pool may hold a frame of a test sequence"
                )
    counts = ", ".join(f"{role} {len(images)}" for role, images in resolved.items())
    return (
        f"texture pools ({counts} images) are disjoint by id, scene and decoded pixels, and hold no frame of the "
        f"{len(recordings)} test recording(s)"
    )
