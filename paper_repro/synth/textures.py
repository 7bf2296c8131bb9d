"""Face textures: procedural indoor materials or crops of texture-pool images, lit by ceiling lamps, as mip pyramids.

Pure and seeded, apart from :func:`load_texture_photos`, which reads a folder of TUM colour frames. The pools of
images that texture training, validation and test rooms are :mod:`paper_repro.texture_pools`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from paper_repro.texture_pools import TexturePhotos
from paper_repro.tum.images import load_rgb

MAX_TEXTURE_PX = 2048  # the longest side of a face texture; larger faces get coarser texels


def load_texture_photos(root: str | os.PathLike) -> TexturePhotos:
    """Every ``<root>/*/rgb/*.png``, sorted by name (the order feeds the seeded draws), outside any pool (tools and
    tests; experiments texture their rooms from :func:`paper_repro.texture_pools.load_texture_pools`)."""
    root = Path(root)
    paths = sorted(root.glob("*/rgb/*.png"))
    return TexturePhotos(tuple(p.relative_to(root).as_posix() for p in paths), tuple(load_rgb(p) for p in paths))


# --------------------------------------------------------------------------------------------------------
# Textures


def _fractal_noise(rng: np.random.Generator, rows: int, cols: int, cell_px: float, octaves: int) -> np.ndarray:
    """Smooth value noise in [0, 1] (rows, cols) float32: octaves of bicubically upsampled random grids."""
    out = np.zeros((rows, cols), np.float32)
    total = 0.0
    for k in range(octaves):
        cell = cell_px / 2**k
        if cell < 2.0:
            break  # finer octaves would only repeat the 2-texel one
        grid = rng.random((int(rows / cell) + 2, int(cols / cell) + 2), dtype=np.float32)
        amplitude = 0.55**k
        up = cv2.resize(grid, (int(grid.shape[1] * cell), int(grid.shape[0] * cell)), interpolation=cv2.INTER_CUBIC)
        out += amplitude * up[:rows, :cols]
        total += amplitude
    if total == 0.0:  # a texture finer than 2 texels per cell has no octave: a flat grey, never 0/0 = NaN
        return np.full((rows, cols), 0.5, np.float32)
    out /= total
    lo, hi = np.percentile(out[:: max(1, rows // 64), :: max(1, cols // 64)], [1, 99])
    return np.clip((out - lo) / max(hi - lo, 1e-6), 0.0, 1.0)


def _palette(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) float32 RGB colours in [0, 255] of moderate saturation (indoor materials)."""
    hsv = np.stack([rng.uniform(0, 180, n), rng.uniform(20, 140, n), rng.uniform(90, 235, n)], axis=1).astype(np.uint8)
    return cv2.cvtColor(hsv[None], cv2.COLOR_HSV2RGB)[0].astype(np.float32)


def _procedural(rng: np.random.Generator, rows: int, cols: int, texel_m: float) -> np.ndarray:
    """One of a few indoor materials as (rows, cols, 3) float32 RGB: plaster, wood, tiles, carpet, patchwork."""
    kind = int(rng.integers(5))
    colours = _palette(rng, 3)
    if kind == 0:  # plaster / painted wall: soft blotches with fine grain
        n = _fractal_noise(rng, rows, cols, 0.25 / texel_m, 6)
        return colours[0] * (0.75 + 0.5 * n[..., None])
    if kind == 1:  # wood: warped stripes along u
        warp = _fractal_noise(rng, rows, cols, 0.3 / texel_m, 4)
        period = rng.uniform(0.01, 0.04) / texel_m
        rows_idx = np.arange(rows, dtype=np.float32)[:, None]
        grain = 0.5 + 0.5 * np.sin(2 * np.pi * (rows_idx + 12.0 * period * warp) / period)
        fine = _fractal_noise(rng, rows, cols, 0.01 / texel_m, 2)
        t = (0.7 * grain + 0.3 * fine)[..., None]
        return colours[0] * (1 - t) + colours[1] * t
    if kind == 2:  # tiles with mortar lines and per-tile shade
        tile = rng.uniform(0.1, 0.4) / texel_m
        r = np.arange(rows, dtype=np.float32)[:, None] / tile
        c = np.arange(cols, dtype=np.float32)[None, :] / tile
        shade = rng.uniform(0.8, 1.2, (int(rows / tile) + 2, int(cols / tile) + 2)).astype(np.float32)
        t = shade[r.astype(int), c.astype(int)][..., None]
        mortar = ((r % 1.0) < 0.04) | ((c % 1.0) < 0.04)
        fine = _fractal_noise(rng, rows, cols, 0.02 / texel_m, 3)[..., None]
        out = colours[0] * t * (0.85 + 0.3 * fine)
        out[mortar] = colours[1] * 0.6
        return out
    if kind == 3:  # carpet / fabric: strong fine grain on a slow variation
        coarse = _fractal_noise(rng, rows, cols, 0.5 / texel_m, 3)[..., None]
        fine = _fractal_noise(rng, rows, cols, 0.006 / texel_m, 2)[..., None]
        return colours[0] * (0.6 + 0.4 * coarse) * (0.7 + 0.6 * fine)
    # patchwork of overlapping rectangles (posters, papers, book spines)
    out = np.empty((rows, cols, 3), np.float32)
    out[:] = colours[2]
    for _ in range(int(rng.integers(20, 60))):
        h, w = rng.uniform(0.05, 0.5, 2) / texel_m
        r0, c0 = rng.uniform(-0.2, 1.0) * rows, rng.uniform(-0.2, 1.0) * cols
        rs, cs = slice(max(int(r0), 0), max(int(r0 + h), 0)), slice(max(int(c0), 0), max(int(c0 + w), 0))
        out[rs, cs] = _palette(rng, 1)[0]
    fine = _fractal_noise(rng, rows, cols, 0.03 / texel_m, 3)[..., None]
    return out * (0.85 + 0.3 * fine)


def _photo_texture(
    rng: np.random.Generator, photos: Sequence[np.ndarray], rows: int, cols: int, texel_m: float, tile_m: float
) -> np.ndarray:
    """(rows, cols, 3) float32: a random crop of a pool image, colour-jittered, mirror-tiled at ``tile_m`` wide."""
    photo = photos[int(rng.integers(len(photos)))]
    h, w = photo.shape[:2]
    scale = rng.uniform(0.5, 1.0)
    ch, cw = int(h * scale), int(w * scale)
    r0, c0 = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
    crop = photo[r0 : r0 + ch, c0 : c0 + cw]
    tile_cols = max(int(round(tile_m / texel_m)), 8)
    tile_rows = max(int(round(tile_cols * ch / cw)), 8)
    tile = cv2.resize(crop, (tile_cols, tile_rows), interpolation=cv2.INTER_AREA)
    gain = rng.uniform(0.8, 1.2, 3).astype(np.float32)
    if rng.random() < 0.5:
        tile = tile[:, ::-1]
    block = np.concatenate([tile, tile[:, ::-1]], axis=1)
    block = np.concatenate([block, block[::-1]], axis=0)  # a mirrored 2x2 block tiles without seams
    r_off, c_off = int(rng.integers(block.shape[0])), int(rng.integers(block.shape[1]))
    rows_idx = (np.arange(rows) + r_off) % block.shape[0]
    cols_idx = (np.arange(cols) + c_off) % block.shape[1]
    return block.take(rows_idx, axis=0).take(cols_idx, axis=1).astype(np.float32) * gain


def _orient_photo(image_fn, rows: int, cols: int, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Lay a photo texture on a face so that on walls the picture's top points up (+z)."""
    if abs(v[2]) > 0.5:  # v vertical: texture rows run along z
        img = image_fn(rows, cols)
        return img[::-1] if v[2] > 0 else img
    if abs(u[2]) > 0.5:  # u vertical: build the picture with z along its rows, then transpose
        img = image_fn(cols, rows)
        return np.ascontiguousarray((img[::-1] if u[2] > 0 else img).transpose(1, 0, 2))
    return image_fn(rows, cols)


def _lighting(
    origin: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    normal: np.ndarray,
    size: np.ndarray,
    lights: np.ndarray,
    rows: int,
    cols: int,
    ambient: float,
) -> np.ndarray:
    """(rows, cols) float32 gain: ambient plus Lambertian light from point lamps (cos / distance^2)."""
    step = 16
    gr, gc = max(rows // step, 2), max(cols // step, 2)
    s = (np.arange(gc) + 0.5) / gc * size[0]
    t = (np.arange(gr) + 0.5) / gr * size[1]
    points = origin + s[None, :, None] * u + t[:, None, None] * v  # (gr, gc, 3)
    light = np.zeros((gr, gc))
    for lamp in lights:
        to_lamp = lamp - points
        dist = np.linalg.norm(to_lamp, axis=-1)
        light += np.maximum(to_lamp @ normal, 0.0) / dist**3
    # A floor 1.5 m under one lamp is the reference brightness.
    gain = ambient + (1.0 - ambient) * np.minimum(light * 1.5**2, 1.4)
    return cv2.resize(gain.astype(np.float32), (cols, rows), interpolation=cv2.INTER_LINEAR)


def _mip_pyramid(texture: np.ndarray) -> tuple[np.ndarray, ...]:
    levels = [texture]
    while min(levels[-1].shape[:2]) >= 16 and len(levels) < 8:
        levels.append(cv2.pyrDown(levels[-1]))
    return tuple(levels)
