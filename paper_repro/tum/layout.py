"""Where sequences live on disk: ``<root>/<name>/`` in the TUM layout.

A sequence folder holds ``rgb.txt``, ``depth.txt``, ``groundtruth.txt``, ``rgb/`` and ``depth/`` exactly as
TUM's archives do, plus the kit's ``imu.txt`` once synthesised. Downloaded sequences and synthetic ones
share this layout, so every later stage treats them alike. A downloaded archive's own folder name
(``rgbd_dataset_freiburg1_room``) is found too, for users who extracted TUM archives by hand.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from paper_repro.errors import PaperReproError
from paper_repro.tum.sequences import CAMERAS, get_sequence

REQUIRED_FILES = ("rgb.txt", "depth.txt", "groundtruth.txt")
SYNTH_METADATA = "synth.json"  # what a synthetic sequence folder holds beside the TUM files (paper_repro.synth)


def sequence_dir(root: str | os.PathLike, name: str) -> Path:
    """The folder of sequence ``name`` under ``root``; raises if it is missing or incomplete."""
    root = Path(root)
    candidates = [root / name, root / f"rgbd_dataset_{name}"]
    for folder in candidates:
        if folder.is_dir():
            missing = [f for f in REQUIRED_FILES if not (folder / f).is_file()]
            if missing:
                raise PaperReproError(
                    f"{folder}: not a complete TUM sequence folder (missing {', '.join(missing)}); "
                    "expected rgb.txt, depth.txt, groundtruth.txt, rgb/ and depth/"
                )
            return folder
    raise PaperReproError(
        f"sequence {name!r} not found: expected a folder {candidates[0]} "
        "(run `make download` for TUM data or `make synth` for the synthetic default)"
    )


# TUM's own naming: every sequence of a Kinect is freiburg<N>_..., whose calibration is the camera fr<N>.
_CAMERA_IN_NAME = re.compile(r"^(?:rgbd_dataset_)?(?:freiburg|fr)([123])(?:[_/]|$)")


def sequence_camera(folder: str | os.PathLike, name: str):
    """The pinhole camera of a sequence folder: a synthetic sequence names it in ``synth.json``; a TUM
    sequence's camera comes from the registry, or, for a folder of TUM data the registry does not list (an
    excerpt, a renamed copy), from the ``freiburg<N>`` / ``fr<N>`` its name starts with, as TUM names them."""
    meta = Path(folder) / SYNTH_METADATA
    if meta.is_file():
        camera = json.loads(meta.read_text()).get("camera")
        key = camera.get("name") if isinstance(camera, dict) else camera
        if key not in CAMERAS:
            raise PaperReproError(f"{meta}: camera {key!r} is not one of {', '.join(CAMERAS)}")
        return CAMERAS[key]
    try:
        return get_sequence(name).intrinsics
    except PaperReproError:
        match = _CAMERA_IN_NAME.match(name)
        if match is None:
            raise PaperReproError(
                f"{folder}: cannot tell which camera recorded it; expected a {SYNTH_METADATA} naming the camera, a "
                "registered TUM sequence name, or a folder name starting with freiburg1/2/3 or fr1/2/3 (TUM's "
                "convention: the Kinect of fr<N>)"
            ) from None
        return CAMERAS[f"fr{match.group(1)}"]
