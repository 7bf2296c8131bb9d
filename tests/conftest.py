"""Shared fixtures. Real TUM files are read from ../shared/tum at run time (never copied into the repo)."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

from paper_repro.config import load_experiment

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("PAPER_REPRO_SHARED", REPO.parent / "shared"))
TUM = SHARED / "tum"

# The base profile on optical flow at the networks' 64x96, with its data and frame cache under a test's folder.
# Overrides for a tiny network of the paper's shape (model tests; builds in well under a second).
TINY_HW = (32, 48)
TINY_LAYERS = (
    '[{name="conv1", kernel=5, stride=2, channels=4}, {name="conv2", kernel=3, stride=2, channels=8},'
    ' {name="conv3", kernel=3, stride=1, channels=8}, {name="conv6", kernel=3, stride=2, channels=8}]'
)
TINY = [
    f"model.rgb_layers={TINY_LAYERS}",
    f"model.depth_layers={TINY_LAYERS}",
    "model.pose_lstm_units=8",
    "model.imu_lstm_units=4",
    f"data.image_height={TINY_HW[0]}",
    f"data.image_width={TINY_HW[1]}",
]

TUM_MISSING = (
    None
    if (TUM / "README.md").is_file()
    else f"the real TUM files are expected at {TUM} (the read-only ../shared beside the checkout); "
    "set PAPER_REPRO_SHARED to the folder holding tum/"
)


def cut_groundtruth(src: Path, dst: Path, lo: float, hi: float) -> None:
    """Write ``src``'s ground truth to ``dst`` less its poses stamped strictly between ``lo`` and ``hi`` seconds."""
    lines = [
        line
        for line in src.read_text().splitlines()
        if line.startswith("#") or not line.strip() or not lo < float(line.split()[0]) < hi
    ]
    dst.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="session")
def tum() -> Path:
    """The real TUM files; a test that needs them (directly or through a fixture) is skipped without them."""
    if TUM_MISSING:
        pytest.skip(TUM_MISSING)
    return TUM


@pytest.fixture(scope="module")
def desk(tmp_path_factory, tum) -> Path:
    """A copy of the real fr1_desk_first9 folder with imu.txt synthesised from its (full) ground truth."""
    import shutil

    from paper_repro.imu import write_sequence_imu

    folder = tmp_path_factory.mktemp("desk") / "desk"
    shutil.copytree(tum / "fr1_desk_first9", folder)
    write_sequence_imu(folder, load_experiment(REPO / "experiments" / "base.toml").imu)
    return folder


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(12345)


def load_tool(name: str):
    """``tools/<name>.py`` as a module (the tools are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
