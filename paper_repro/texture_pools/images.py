"""Texture pool images: decoding (Pillow only), colourising, resolving each id to its files, loading a pool as
:class:`TexturePhotos`, and refusing two pools of the same decoded pixels."""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import importlib.util
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from PIL import Image

from paper_repro.errors import PaperReproError
from paper_repro.texture_pools.ids import POOL_RECIPE_VERSION, POOL_ROLES, RGB, SKIMAGE_IMAGES, parse_image_id

if TYPE_CHECKING:
    from paper_repro.config.schema import SynthConfig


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
