"""Reading and writing TUM's PNG frames: RGB/BGR and depth units converted once, here.

OpenCV decodes colour PNGs as BGR; :func:`load_rgb` flips them to RGB, so every array the kit passes around is
RGB. Depth PNGs are uint16 with 5000 units per metre (0 = no measurement) and become float32 metres. A broken
or wrong-kind file raises :class:`~paper_repro.errors.TUMFormatError` naming it. Kept apart from
:mod:`paper_repro.tum.files` so that reading trajectories and frame lists does not load OpenCV.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from paper_repro.atomic import atomic_output_path
from paper_repro.errors import TUMFormatError
from paper_repro.native_stderr import captured_stderr
from paper_repro.tum.files import DEPTH_UNITS_PER_M, depth_to_png_units


def _imread(path: Path, flags: int) -> np.ndarray:
    if not path.is_file():
        raise TUMFormatError(path, "image file not found")
    with captured_stderr() as decoder:  # libpng reports a broken file on descriptor 2: into the error instead
        image = cv2.imread(str(path), flags)
    if image is None:
        detail = "; ".join(line.strip() for line in decoder.text.splitlines() if line.strip())
        raise TUMFormatError(
            path, "could not be decoded as an image (expected a PNG)" + (f": {detail}" if detail else "")
        )
    return image


def load_rgb(path: str | os.PathLike) -> np.ndarray:
    """Load a colour frame as (H, W, 3) uint8 in **RGB** order (OpenCV's BGR is converted here, once)."""
    path = Path(path)
    image = _imread(path, cv2.IMREAD_UNCHANGED)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] not in (3, 4):
        raise TUMFormatError(path, f"expected an 8-bit 3-channel colour PNG, found {_describe(image)}")
    return np.ascontiguousarray(image[:, :, 2::-1])


def load_depth(path: str | os.PathLike) -> np.ndarray:
    """Load a depth map as (H, W) float32 metres; 0 means no measurement."""
    path = Path(path)
    image = _imread(path, cv2.IMREAD_UNCHANGED)
    if image.dtype != np.uint16 or image.ndim != 2:
        raise TUMFormatError(
            path,
            f"expected a 16-bit single-channel depth PNG ({DEPTH_UNITS_PER_M:g} per metre), found {_describe(image)}",
        )
    return image.astype(np.float32) / np.float32(DEPTH_UNITS_PER_M)


def _describe(image: np.ndarray) -> str:
    channels = 1 if image.ndim == 2 else image.shape[2]
    return f"{image.dtype} with {channels} channel{'s' if channels != 1 else ''}"


def write_rgb(path: str | os.PathLike, rgb: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 RGB array as a PNG (converted to OpenCV's BGR here)."""
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"write_rgb expects (H, W, 3) uint8. Received: {rgb.shape} {rgb.dtype}")
    with atomic_output_path(path) as tmp:
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(rgb[:, :, ::-1])):
            raise OSError(f"could not write {path}")
    return Path(path)


def write_depth(path: str | os.PathLike, depth_m: np.ndarray) -> Path:
    """Write an (H, W) depth map in metres as a TUM 16-bit PNG."""
    if depth_m.ndim != 2:
        raise ValueError(f"write_depth expects (H, W) metres. Received: {depth_m.shape}")
    with atomic_output_path(path) as tmp:
        if not cv2.imwrite(str(tmp), depth_to_png_units(depth_m)):
            raise OSError(f"could not write {path}")
    return Path(path)
