"""Registry of the TUM RGB-D sequences the kit knows: name, camera, intrinsics, archive URL, role.

Sequences are named as in TUM's archives without the ``rgbd_dataset_`` prefix (``freiburg1_room``);
the short form ``fr1/room`` is accepted too. The intrinsics are TUM's published calibration of the
colour camera (the depth images are registered to it).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from paper_repro.errors import PaperReproError

TUM_HOST = "https://vision.in.tum.de"
TUM_MIRROR_HOST = "https://cvg.cit.tum.de"
ARCHIVE_SIZE_FACTOR = 1.5  # SequenceInfo.max_archive_bytes
ARCHIVE_PREFIX = "rgbd_dataset_"  # of TUM's archive folders and file names


# --------------------------------------------------------------------------------------------------------
# TUM's names: the sequences' and ground-truth trajectories' (paper_repro.tum.trajectories) alike


def sequence_name(camera_number: str, rest: str) -> str:
    """TUM's name of a sequence of the Freiburg camera ``camera_number``: ``freiburg1_room`` for ``1``, ``room``."""
    return f"freiburg{camera_number}_{rest}"


def freiburg_folder(sequence: str) -> str:
    """The folder of TUM's server holding a sequence's files: ``freiburg1`` for ``freiburg1_room``."""
    return sequence.split("_", 1)[0]


def archive_name(sequence: str) -> str:
    """TUM's top folder in a sequence's archive, and the stem of its file names: ``rgbd_dataset_freiburg1_room``."""
    return f"{ARCHIVE_PREFIX}{sequence}"


def dataset_url(host: str, sequence: str, file_name: str) -> str:
    """Where TUM's server (or a mirror at ``host``) has a file of a sequence:
    ``<host>/rgbd/dataset/freiburg1/<file_name>``."""
    return f"{host.rstrip('/')}/rgbd/dataset/{freiburg_folder(sequence)}/{file_name}"


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole colour camera of the TUM benchmark. Focal lengths and principal point in pixels."""

    name: str
    fx: float
    fy: float
    cx: float
    cy: float
    # OpenCV order k1 k2 p1 p2 k3; TUM's fr3 images are already undistorted.
    distortion: tuple[float, float, float, float, float]
    width: int = 640
    height: int = 480

    @property
    def matrix(self):
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def resized(self, height: int, width: int) -> Camera:
        """The same camera for its images resized to ``height`` x ``width`` (pixel centres kept in place)."""
        sx, sy = width / self.width, height / self.height
        return dataclasses.replace(
            self,
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
            width=width,
            height=height,
        )


CAMERAS: dict[str, Camera] = {
    "fr1": Camera(
        "fr1", 517.306408, 516.469215, 318.643040, 255.313989, (0.262383, -0.953104, -0.005358, 0.002628, 1.163314)
    ),
    "fr2": Camera(
        "fr2", 520.908620, 521.007327, 325.141442, 249.701764, (0.231222, -0.784899, -0.003257, -0.000105, 0.917205)
    ),
    "fr3": Camera("fr3", 535.4, 539.2, 320.1, 247.6, (0.0, 0.0, 0.0, 0.0, 0.0)),
}


@dataclasses.dataclass(frozen=True)
class SequenceInfo:
    """One TUM sequence. ``role`` says how the paper uses it: ``train``, ``test`` or ``other``."""

    name: str
    camera: str
    role: str
    description: str
    archive_mb: int  # size of the .tgz as TUM's download page gives it (rounded to 10 MB)
    sha256: str | None = None  # users may pin archives here; SHA256SUMS under the data root also works

    @property
    def max_archive_bytes(self) -> int:
        """The largest archive accepted for this sequence: :data:`ARCHIVE_SIZE_FACTOR` times ``archive_mb`` (room
        for the rounding and a republished archive; a wrong file or an endless stream is refused)."""
        return int(ARCHIVE_SIZE_FACTOR * self.archive_mb * 1e6)

    @property
    def freiburg(self) -> str:
        return freiburg_folder(self.name)

    @property
    def short_name(self) -> str:
        return f"fr{self.freiburg[-1]}/{self.name.split('_', 1)[1]}"

    @property
    def archive_folder(self) -> str:
        return archive_name(self.name)

    def archive_url(self, host: str = TUM_HOST) -> str:
        return dataset_url(host, self.name, f"{self.archive_folder}.tgz")

    @property
    def intrinsics(self) -> Camera:
        return CAMERAS[self.camera]


SEQUENCES: dict[str, SequenceInfo] = {
    s.name: s
    for s in [
        # The paper's test sequences (Table II).
        SequenceInfo("freiburg1_room", "fr1", "test", "hand-held sweep through an office room", 830),
        SequenceInfo("freiburg2_desk", "fr2", "test", "hand-held, slow, around an office desk", 2010),
        SequenceInfo(
            "freiburg3_long_office_household",
            "fr3",
            "test",
            "hand-held loop around two desks (the paper's 'fr3-office')",
            1580,
        ),
        # The paper's training sequences.
        SequenceInfo("freiburg1_360", "fr1", "train", "hand-held 360 degree rotation", 460),
        SequenceInfo("freiburg2_360_hemisphere", "fr2", "train", "hand-held sweep over a hemisphere", 1730),
        SequenceInfo("freiburg2_360_kidnap", "fr2", "train", "hand-held 360 degree sweep with kidnaps", 960),
        # Sequences whose real trajectories drive the synthetic default (see experiments/demo.toml).
        SequenceInfo("freiburg1_xyz", "fr1", "other", "hand-held translations along the axes", 470),
        SequenceInfo("freiburg1_desk", "fr1", "other", "hand-held sweep over four desks", 360),
        SequenceInfo("freiburg1_floor", "fr1", "other", "hand-held sweep over a wooden floor", 1240),
        SequenceInfo("freiburg2_xyz", "fr2", "other", "hand-held slow translations along the axes", 2390),
    ]
}

PAPER_SEQUENCES = tuple(name for name, s in SEQUENCES.items() if s.role in ("train", "test"))


def get_sequence(name: str) -> SequenceInfo:
    """Look a sequence up by ``freiburg1_room``, ``rgbd_dataset_freiburg1_room`` or ``fr1/room``."""
    key = name.strip().removeprefix(ARCHIVE_PREFIX)
    if key.startswith("fr") and "/" in key:
        key = sequence_name(*key[2:].split("/", 1))
    if key not in SEQUENCES:
        known = ", ".join(sorted(SEQUENCES))
        raise PaperReproError(f"unknown TUM sequence {name!r}; expected one of: {known}")
    return SEQUENCES[key]
