"""Texture pool ids, checked at config load: the sources, scikit-image's bundled images and :func:`check_pool_ids`
(malformed and unknown ids, an id listed twice, an id or a scene in two pools). Light: no image is decoded."""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING

from paper_repro.errors import ConfigError

if TYPE_CHECKING:  # the config imports this module to check the ids: no import back at run time
    from paper_repro.config.schema import SynthTexturePoolsConfig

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
