"""Texture pools: the disjoint sets of images that texture training, validation and test rooms.

A synthetic sequence's room is textured from the pool of its role (``role`` of its ``[[synth.sequences]]``
entry; generated motions are training sequences; ``paper-repro synth --trajectory ... --out ...`` uses the test
pool unless ``--texture-pool`` names another). ``[synth.texture_pools]`` lists each pool's image ids:

- ``skimage:NAME``: a photograph or texture that scikit-image ships inside its wheel (``skimage/data``; nothing
  is downloaded), one of :data:`SKIMAGE_IMAGES`. Grayscale ones are colourised with a fixed two-colour ramp;
- ``tum:PATTERN``: TUM colour frames under ``synth.textures`` matching the glob ``PATTERN`` (for example
  ``fr1_desk_first9/rgb/*.png``), an explicit opt-in; ``paper-repro check`` refuses any frame of a test sequence;
- ``file:PATH``: any 8-bit image file (relative to the working folder).

The rest of each room's faces is procedural (``synth.scene.photo_fraction``), drawn from the room's seed.

:func:`check_pool_ids` (at config load) refuses malformed and unknown ids, an id listed twice and an id or a
scene (a stereo pair) in two pools; :func:`check_texture_pools` (``paper-repro check``) also decodes every image
and refuses two pools sharing pixels (sha256 of the decoded image) and any image that is a frame of a test
sequence (by its TUM stamp, or by its pixels against the test sequences' frames found on disk). Light: numpy and
Pillow only, so that ``check --committed`` loads no OpenCV.
"""

from __future__ import annotations

import dataclasses
import glob
import gzip
import hashlib
import importlib.util
import os
import re
import zlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from PIL import Image

from paper_repro.errors import ConfigError, PaperReproError
from paper_repro.tum.trajectories import TrajectoryLookup, is_reference

if TYPE_CHECKING:  # the config imports this module to check the ids: no import back at run time
    from paper_repro.config.schema import ExperimentConfig, SynthConfig, SynthTexturePoolsConfig

POOL_ROLES = ("train", "validation", "test")
POOL_RECIPE_VERSION = 1  # bump when the decoding or colourising of pool images changes their pixels
SOURCES = ("skimage", "tum", "file")
RGB = tuple[int, int, int]


@dataclasses.dataclass(frozen=True)
class SkimageImage:
    """One image of scikit-image's data folder: its file, a two-colour ramp (dark, light) RGB for a grayscale one,
    and its scene (images of one scene, like a stereo pair, never go into two pools)."""

    file: str
    ramp: tuple[RGB, RGB] | None = None
    scene: str = ""


# The photographs and textures bundled in scikit-image's wheel (skimage/data; no download), by skimage.data's
# function names. Left out: synthetic pictures (color, logo, chessboard, phantom), binary masks (horse), tiny or
# nearly flat images (microaneurysms, cell, clock_motion) and multi-page or 3D files.
SKIMAGE_IMAGES: dict[str, SkimageImage] = {
    "astronaut": SkimageImage("astronaut.png"),
    "brick": SkimageImage("brick.png", ((70, 32, 24), (212, 128, 98))),  # terracotta
    "camera": SkimageImage("camera.png", ((34, 28, 22), (236, 222, 196))),  # sepia
    "chelsea": SkimageImage("chelsea.png"),
    "coffee": SkimageImage("coffee.png"),
    "coins": SkimageImage("coins.png", ((28, 30, 36), (222, 214, 196))),
    "grass": SkimageImage("grass.png", ((26, 44, 18), (168, 196, 110))),  # green carpet
    "gravel": SkimageImage("gravel.png", ((52, 46, 40), (214, 200, 176))),  # sand
    "hubble_deep_field": SkimageImage("hubble_deep_field.jpg"),
    "immunohistochemistry": SkimageImage("ihc.png"),
    "moon": SkimageImage("moon.png", ((30, 36, 56), (220, 226, 244))),  # cool grey
    "motorcycle_left": SkimageImage("motorcycle_left.png", scene="stereo_motorcycle"),
    "motorcycle_right": SkimageImage("motorcycle_right.png", scene="stereo_motorcycle"),
    "page": SkimageImage("page.png", ((44, 38, 32), (246, 240, 224))),  # paper
    "retina": SkimageImage("retina.jpg"),
    "rocket": SkimageImage("rocket.jpg"),
    "text": SkimageImage("text.png", ((22, 30, 60), (242, 232, 206))),  # blue ink on paper
}

# The recordings of the paper's three TUM test sequences (Table II), in TUM's absolute stamps (seconds; their
# colour frames and ground truth, ../shared/tum/associations and trajectories, with a second's margin). A frame
# stamped inside one is a frame of a test sequence whatever folder it sits in or name it is copied under.
PAPER_TEST_RECORDINGS: dict[str, tuple[float, float]] = {
    "fr1/room": (1305031906.2, 1305031957.2),
    "fr2/desk": (1311868162.8, 1311868264.3),
    "fr3/long_office_household": (1341847979.7, 1341848068.9),
}
_STAMP = re.compile(r"(\d{9,11}\.\d+)")


class TexturePoolError(PaperReproError):
    """A texture pool cannot be resolved, or the pools are not disjoint or hold a frame of a test sequence."""


@dataclasses.dataclass(frozen=True)
class TexturePhotos:
    """The images that texture a room: ``names`` (pool image ids, or paths relative to the folder searched),
    (H, W, 3) uint8 RGB ``images``; ``pool`` is the pool's name ("" for a folder of photos loaded without pools),
    ``pixels_sha256`` the sha256 of each decoded image before colourising (empty when not computed)."""

    names: tuple[str, ...]
    images: tuple[np.ndarray, ...]
    pool: str = ""
    pixels_sha256: tuple[str, ...] = ()
    sources: tuple[str, ...] = ()

    def describe(self) -> dict:
        """What the synth cache key and ``synth.json`` record: the pool, each image id and its pixels' sha256."""
        if not self.pool:
            return {"pool": None, "images": list(self.names)}
        return {
            "pool": self.pool,
            "recipe_version": POOL_RECIPE_VERSION,
            "images": [{"id": n, "pixels_sha256": h} for n, h in zip(self.names, self.pixels_sha256, strict=True)],
        }


# --------------------------------------------------------------------------------------------------------
# Ids (at config load)


def parse_image_id(image_id: str) -> tuple[str, str]:
    """``"source:name"`` -> (source, name); raises ValueError saying what is expected."""
    source, sep, name = image_id.partition(":")
    if not sep or source not in SOURCES or not name.strip():
        raise ValueError(
            f"{image_id!r} is not an image id; expected 'skimage:NAME', 'tum:PATTERN' (a glob under synth.textures) "
            "or 'file:PATH'"
        )
    if source == "skimage" and name not in SKIMAGE_IMAGES:
        raise ValueError(f"unknown image id {image_id!r}; scikit-image images: {', '.join(sorted(SKIMAGE_IMAGES))}")
    if source == "tum" and (Path(name).is_absolute() or ".." in Path(name).parts):
        raise ValueError(f"{image_id!r}: a tum: pattern is relative to synth.textures and may not leave it")
    return source, name


def config_location(path: str | os.PathLike | None, needle: str) -> str:
    """``file:line`` of the first line holding ``"needle"`` in ``path`` or the files it inherits from (``base =``),
    the most derived first; ``path`` itself when none does."""
    if path is None:
        return "the config"
    seen: set[Path] = set()
    current: Path | None = Path(path)
    quoted = (f'"{needle}"', f"'{needle}'")
    while current is not None and current not in seen and current.is_file():
        seen.add(current)
        lines = current.read_text(encoding="utf-8", errors="replace").splitlines()
        for number, line in enumerate(lines, 1):
            if any(q in line for q in quoted):
                return f"{current}:{number}"
        parent = next((re.match(r"""\s*base\s*=\s*["'](.+)["']""", ln) for ln in lines if ln.startswith("base")), None)
        current = current.parent / parent.group(1) if parent else None
    return str(path)


def pool_ids(pools: SynthTexturePoolsConfig) -> dict[str, tuple[str, ...]]:
    return {role: tuple(getattr(pools, role)) for role in POOL_ROLES}


def check_pool_ids(pools: SynthTexturePoolsConfig, path: str | os.PathLike | None) -> None:
    """Every id well formed and known, none twice in a pool, no id and no scene in two pools (ConfigError)."""
    owner: dict[str, str] = {}
    scene_owner: dict[str, tuple[str, str]] = {}
    for role, ids in pool_ids(pools).items():
        for i, image_id in enumerate(ids):
            key = f"synth.texture_pools.{role}[{i}]"
            try:
                source, name = parse_image_id(image_id)
            except ValueError as e:
                raise ConfigError(path or "config", f"{key}: {e} ({config_location(path, image_id)})") from None
            if image_id in owner:
                where = config_location(path, image_id)
                if owner[image_id] == role:
                    raise ConfigError(path or "config", f"{key}: {image_id!r} is listed twice in pool {role} ({where})")
                raise ConfigError(
                    path or "config",
                    f"{key}: image {image_id!r} is in two texture pools, {owner[image_id]} and {role} ({where}); "
                    "the pools of training, validation and test rooms must be disjoint",
                )
            owner[image_id] = role
            scene = SKIMAGE_IMAGES[name].scene if source == "skimage" else ""
            if scene:
                other = scene_owner.setdefault(scene, (role, image_id))
                if other[0] != role:
                    raise ConfigError(
                        path or "config",
                        f"{key}: {image_id!r} (pool {role}) and {other[1]!r} (pool {other[0]}) show one scene "
                        f"({scene}; {config_location(path, image_id)}); one scene's images belong to one pool",
                    )


# --------------------------------------------------------------------------------------------------------
# Images


def skimage_data_dir() -> Path:
    """scikit-image's bundled data folder, found without importing scikit-image."""
    spec = importlib.util.find_spec("skimage")
    if spec is None or spec.origin is None:
        raise TexturePoolError(
            "scikit-image is not installed: its bundled photographs texture the rooms (skimage: ids of "
            "synth.texture_pools); run `make venv`, or list only tum:/file: images"
        )
    return Path(spec.origin).parent / "data"


def decode_rgb(path: Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an 8-bit image file (grey replicated, alpha dropped), through Pillow."""
    try:
        with Image.open(path) as image:
            if image.mode not in ("L", "RGB", "RGBA", "P", "LA"):
                raise TexturePoolError(f"{path}: expected an 8-bit grey or colour image, found mode {image.mode}")
            return np.ascontiguousarray(np.asarray(image.convert("RGB"), dtype=np.uint8))
    except FileNotFoundError:
        raise TexturePoolError(f"{path}: texture image not found") from None
    except OSError as e:
        raise TexturePoolError(f"{path}: could not be decoded as an image: {e}") from None


def pixels_sha256(rgb: np.ndarray) -> str:
    """sha256 of a decoded image's shape and RGB bytes: two files of the same pixels hash alike."""
    digest = hashlib.sha256(f"{rgb.shape[0]}x{rgb.shape[1]}x3:".encode())
    digest.update(np.ascontiguousarray(rgb, dtype=np.uint8).tobytes())
    return digest.hexdigest()


def colourise(grey: np.ndarray, ramp: tuple[RGB, RGB]) -> np.ndarray:
    """A grey image mapped onto the ramp from ``ramp[0]`` (black) to ``ramp[1]`` (white), uint8 RGB."""
    t = grey[..., :1].astype(np.float32) / 255.0
    dark, light = (np.asarray(c, np.float32) for c in ramp)
    return np.clip(np.rint(dark + t * (light - dark)), 0, 255).astype(np.uint8)


@dataclasses.dataclass(frozen=True)
class PoolImage:
    id: str  # a skimage:/file: id as listed; a tum: pattern becomes one "tum:<relative path>" per file
    path: Path
    decoded: np.ndarray  # as decoded (before colourising): what the pixel checks hash
    image: np.ndarray  # what textures the room


def resolve_image_id(image_id: str, textures_root: str | os.PathLike) -> list[PoolImage]:
    """The image(s) an id names, sorted (the order feeds the seeded draws)."""
    try:
        source, name = parse_image_id(image_id)
    except ValueError as e:
        raise TexturePoolError(str(e)) from None
    if source == "skimage":
        entry = SKIMAGE_IMAGES[name]
        path = skimage_data_dir() / entry.file
        if not path.is_file():
            raise TexturePoolError(
                f"{image_id}: {path} is not in the installed scikit-image; a newer scikit-image bundles it"
            )
        decoded = decode_rgb(path)
        return [PoolImage(image_id, path, decoded, colourise(decoded, entry.ramp) if entry.ramp else decoded)]
    if source == "file":
        path = Path(name)
        decoded = decode_rgb(path)
        return [PoolImage(image_id, path, decoded, decoded)]
    root = Path(textures_root)
    paths = sorted(Path(p) for p in glob.glob(str(root / name)) if Path(p).is_file())
    if not paths:
        raise TexturePoolError(
            f"{image_id}: no file matches {root / name} (tum: patterns are globs under synth.textures = {root})"
        )
    out = []
    for p in paths:
        decoded = decode_rgb(p)
        out.append(PoolImage(f"tum:{p.relative_to(root).as_posix()}", p, decoded, decoded))
    return out


def resolve_pool_images(config: SynthConfig, role: str) -> list[PoolImage]:
    if role not in POOL_ROLES:
        raise TexturePoolError(f"unknown texture pool {role!r}; expected one of: {', '.join(POOL_ROLES)}")
    images: list[PoolImage] = []
    for image_id in getattr(config.texture_pools, role):
        images += resolve_image_id(image_id, config.textures)
    return images


def load_texture_pool(config: SynthConfig, role: str) -> TexturePhotos:
    """The pool of ``role`` ("train", "validation" or "test") as :class:`TexturePhotos`."""
    images = resolve_pool_images(config, role)
    return TexturePhotos(
        tuple(i.id for i in images),
        tuple(i.image for i in images),
        pool=role,
        pixels_sha256=tuple(pixels_sha256(i.decoded) for i in images),
        sources=tuple(i.path.as_posix() for i in images),
    )


def load_texture_pools(config: SynthConfig) -> dict[str, TexturePhotos]:
    """All three pools, refused when two of them share an image's pixels."""
    pools = {role: load_texture_pool(config, role) for role in POOL_ROLES}
    pixel_overlaps(pools)
    return pools


def pixel_overlaps(pools: Mapping[str, TexturePhotos]) -> None:
    """Raise :class:`TexturePoolError` when two pools hold an image of the same decoded pixels."""
    seen: dict[str, tuple[str, str]] = {}
    for role, pool in pools.items():
        for name, digest in zip(pool.names, pool.pixels_sha256, strict=True):
            other = seen.setdefault(digest, (role, name))
            if other[0] != role:
                raise TexturePoolError(
                    f"texture pools {other[0]} and {role} share an image: {other[1]!r} and {name!r} decode to the "
                    f"same pixels (sha256 {digest[:16]}...); the pools must be disjoint"
                )


# --------------------------------------------------------------------------------------------------------
# The check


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
