"""Reading and writing the TUM RGB-D file formats: the dataset boundary of the kit.

Conventions are converted exactly once, here:

- trajectory rows are ``timestamp tx ty tz qx qy qz qw`` (Hamilton quaternion, scalar last); in memory a
  :class:`Trajectory` keeps ``positions_xyz_m`` and ``quats_xyzw`` and builds (N, 4, 4) camera-to-world poses;
- depth PNGs are uint16 with 5000 units per metre (0 = no measurement): :func:`depth_to_png_units` here; the
  PNG frames themselves (RGB/BGR, depth to float32 metres) are read and written in :mod:`paper_repro.tum.images`.

Every malformed input raises :class:`~paper_repro.errors.TUMFormatError` naming the file, the line and what
was expected.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from paper_repro.atomic import atomic_write_text
from paper_repro.errors import TUMFormatError
from paper_repro.geometry import poses_from_positions_quats, positions_quats_from_poses
from paper_repro.tum.text import read_text_bytes

DEPTH_UNITS_PER_M = 5000.0
# Ground-truth quaternions are printed with 4 decimals, so their norm is off by up to ~1e-3;
# anything further than this from unit length is a corrupt row, not rounding.
QUAT_NORM_TOLERANCE = 1e-2
TIMESTAMP_FORMAT = "{:.6f}"


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A timestamped trajectory of camera-to-world poses.

    timestamps_s: (N,) float64 seconds, strictly increasing.
    positions_xyz_m: (N, 3) float64 metres.
    quats_xyzw: (N, 4) float64 unit quaternions, scalar last.
    """

    timestamps_s: np.ndarray
    positions_xyz_m: np.ndarray
    quats_xyzw: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.timestamps_s)
        if self.positions_xyz_m.shape != (n, 3) or self.quats_xyzw.shape != (n, 4):
            raise ValueError(
                "Trajectory arrays must have shapes (N,), (N, 3), (N, 4). Received: "
                f"{self.timestamps_s.shape}, {self.positions_xyz_m.shape}, {self.quats_xyzw.shape}"
            )

    def __len__(self) -> int:
        return len(self.timestamps_s)

    @property
    def poses(self) -> np.ndarray:
        """(N, 4, 4) camera-to-world homogeneous transforms."""
        return poses_from_positions_quats(self.positions_xyz_m, self.quats_xyzw)

    @classmethod
    def from_poses(cls, timestamps_s: np.ndarray, poses: np.ndarray) -> Trajectory:
        positions, quats = positions_quats_from_poses(poses)
        return cls(np.asarray(timestamps_s, dtype=np.float64), positions, quats)

    def slice(self, mask_or_index) -> Trajectory:
        return Trajectory(
            self.timestamps_s[mask_or_index], self.positions_xyz_m[mask_or_index], self.quats_xyzw[mask_or_index]
        )


@dataclasses.dataclass(frozen=True)
class FrameList:
    """An ``rgb.txt`` / ``depth.txt`` listing: timestamps and file paths relative to the sequence folder."""

    timestamps_s: np.ndarray
    files: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.timestamps_s)


@dataclasses.dataclass(frozen=True)
class IMUData:
    """Samples of ``imu.txt``: specific force (gravity included) and angular rate, in the camera frame.

    timestamps_s: (N,) seconds; accel_mps2: (N, 3) m/s^2; gyro_radps: (N, 3) rad/s.
    """

    timestamps_s: np.ndarray
    accel_mps2: np.ndarray
    gyro_radps: np.ndarray

    def __len__(self) -> int:
        return len(self.timestamps_s)


# --------------------------------------------------------------------------------------------------------
# Text tables


def _read_lines(path: Path) -> list[str]:
    # utf-8-sig: a leading byte-order mark (editors on Windows write one) is dropped, not read as part of a field
    if Path(path).exists() and not Path(path).is_dir() and not Path(path).is_file():
        # a FIFO, socket or device: reading it could block forever
        raise TUMFormatError(path, "expected a regular file (a FIFO, socket or device cannot be read as a TUM file)")
    if Path(path).suffix == ".gz":
        # the kit's own copies of TUM's trajectories (paper_repro/inputs/): the same lines as the text they hold
        try:
            return read_text_bytes(path).decode("utf-8-sig").splitlines()
        except UnicodeDecodeError as e:
            raise TUMFormatError(path, f"expected gzip-compressed UTF-8 text ({e.reason})") from None
    try:
        with open(path, encoding="utf-8-sig") as f:
            return f.read().splitlines()
    except FileNotFoundError:
        raise TUMFormatError(path, "file not found") from None
    except IsADirectoryError:
        raise TUMFormatError(path, "expected a file, found a folder") from None
    except UnicodeDecodeError as e:
        raise TUMFormatError(path, f"expected a UTF-8 text file ({e.reason})") from None


def read_data_lines(path: str | os.PathLike, *, between_s: tuple[float, float] | None = None) -> list[str]:
    """The data lines of a TUM text file as written (stripped; comments and blank lines dropped).

    For verbatim copies and checksums of rows. ``between_s = (lo, hi)`` keeps the rows stamped in
    ``[lo, hi]``.
    """
    rows = [t for raw in _read_lines(Path(path)) if (t := raw.strip()) and not t.startswith("#")]
    if between_s is not None:
        lo, hi = between_s
        rows = [r for r in rows if lo <= float(r.replace(",", " ").split()[0]) <= hi]
    return rows


def _data_rows(path: Path, lines: list[str]) -> list[tuple[int, list[str]]]:
    """(line number, fields) of every non-comment, non-blank line. TUM files separate fields by spaces."""
    rows = []
    for number, raw in enumerate(lines, start=1):
        text = raw.strip()
        if not text or text.startswith("#"):
            continue
        rows.append((number, text.replace(",", " ").split()))
    if not rows:
        raise TUMFormatError(path, "holds no data rows (only comments or nothing)")
    return rows


def _parse_float(path: Path, line: int, field: str, column: int, layout: str) -> float:
    try:
        value = float(field)
    except ValueError:
        raise TUMFormatError(path, f"column {column} is {field!r}, expected a number ({layout})", line=line) from None
    if not math.isfinite(value):
        raise TUMFormatError(path, f"column {column} is {field!r}, expected a finite number ({layout})", line=line)
    return value


# Seconds: 1e11 s is the year 5138, so larger stamps are nanoseconds or microseconds; %.6f of such a float64 would
# not resolve 30 Hz frames (and every span, rate and RPE interval would be off by 1e3 or 1e9).
MAX_STAMP_S = 1e11


def _check_stamp_range(path: Path, lines: list[int], timestamps: np.ndarray) -> None:
    """Stamps are seconds (TUM's Unix time, ~1.3e9): none negative, none beyond :data:`MAX_STAMP_S`."""
    rules = (
        (timestamps < 0, "negative timestamp {}; expected seconds >= 0 (TUM's Unix time, ~1.3e9)", TIMESTAMP_FORMAT),
        (
            timestamps > MAX_STAMP_S,
            "timestamp {}; expected seconds (TUM's Unix time, ~1.3e9): stamps in nanoseconds or microseconds must "
            "be converted to seconds",
            "{:.6g}",
        ),
    )
    for bad, message, shown in rules:
        offending = np.flatnonzero(bad)
        if offending.size:
            k = int(offending[0])
            raise TUMFormatError(path, message.format(shown.format(timestamps[k])), line=lines[k])


def _check_increasing(path: Path, lines: list[int], timestamps: np.ndarray, allow_duplicates: bool = False) -> None:
    _check_stamp_range(path, lines, timestamps)
    if len(timestamps) < 2:
        return
    steps = np.diff(timestamps)
    bad = np.flatnonzero(steps < 0 if allow_duplicates else steps <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        if steps[i - 1] == 0:
            raise TUMFormatError(
                path,
                f"duplicated timestamp {TIMESTAMP_FORMAT.format(timestamps[i])} (also on line {lines[i - 1]}); "
                "expected strictly increasing timestamps",
                line=lines[i],
            )
        raise TUMFormatError(
            path,
            f"timestamp {TIMESTAMP_FORMAT.format(timestamps[i])} is earlier than "
            f"{TIMESTAMP_FORMAT.format(timestamps[i - 1])} on line {lines[i - 1]}; "
            "expected strictly increasing timestamps",
            line=lines[i],
        )


def _read_numeric_table(
    path: str | os.PathLike, n_columns: int, layout: str, allow_duplicates: bool = False
) -> tuple[np.ndarray, list[int]]:
    """Parse a whitespace-separated numeric table with ``n_columns`` per row and increasing timestamps."""
    path = Path(path)
    rows = _data_rows(path, _read_lines(path))
    values = np.empty((len(rows), n_columns), dtype=np.float64)
    numbers = []
    for k, (line, fields) in enumerate(rows):
        if len(fields) != n_columns:
            raise TUMFormatError(
                path, f"found {len(fields)} entries, expected {n_columns} per row ({layout})", line=line
            )
        for c, field in enumerate(fields):
            values[k, c] = _parse_float(path, line, field, c + 1, layout)
        numbers.append(line)
    _check_increasing(path, numbers, values[:, 0], allow_duplicates)
    return values, numbers


def _format_rows(header: Sequence[str], columns: np.ndarray, timestamps_s: np.ndarray) -> str:
    out = [f"# {h}" for h in header]
    for t, row in zip(timestamps_s, columns, strict=True):
        out.append(" ".join([TIMESTAMP_FORMAT.format(t), *(f"{v:.9g}" for v in row)]))
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------------------------------------
# Trajectories (groundtruth.txt and estimated trajectories share the format)

TRAJECTORY_LAYOUT = "timestamp tx ty tz qx qy qz qw"


def read_trajectory(path: str | os.PathLike, *, groundtruth: bool = False) -> Trajectory:
    """Read a TUM trajectory file. Quaternions are renormalised.

    Timestamps must increase strictly. With ``groundtruth=True`` a stamp repeated on consecutive rows is
    accepted and the later row kept: TUM's motion-capture files print stamps to 0.1 ms, so a few rows
    collide (1 in fr2/desk, 8 in fr2/xyz), and TUM's own tools (a dict keyed by stamp) keep the last.
    Estimated trajectories get no such leniency.
    """
    path = Path(path)
    values, lines = _read_numeric_table(path, 8, TRAJECTORY_LAYOUT, allow_duplicates=groundtruth)
    if groundtruth:
        keep = np.append(np.diff(values[:, 0]) > 0, True)
        values, lines = values[keep], [n for n, k in zip(lines, keep, strict=True) if k]
    quats = values[:, 4:8]
    norms = np.linalg.norm(quats, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUAT_NORM_TOLERANCE)
    if bad.size:
        k = int(bad[0])
        raise TUMFormatError(
            path,
            f"quaternion (qx qy qz qw) has norm {norms[k]:.4f}, expected unit length (within {QUAT_NORM_TOLERANCE})",
            line=lines[k],
        )
    return Trajectory(values[:, 0].copy(), values[:, 1:4].copy(), quats / norms[:, None])


def read_groundtruth(path: str | os.PathLike) -> Trajectory:
    """Read a ground-truth trajectory (``groundtruth.txt``); see :func:`read_trajectory`."""
    return read_trajectory(path, groundtruth=True)


def write_trajectory(path: str | os.PathLike, trajectory: Trajectory, header: Sequence[str] = ()) -> Path:
    """Write a TUM trajectory file atomically."""
    columns = np.hstack([trajectory.positions_xyz_m, trajectory.quats_xyzw])
    text = _format_rows([*header, TRAJECTORY_LAYOUT], columns, trajectory.timestamps_s)
    return atomic_write_text(path, text)


# --------------------------------------------------------------------------------------------------------
# Frame lists (rgb.txt, depth.txt)

FRAME_LIST_LAYOUT = "timestamp filename"


def read_frame_list(path: str | os.PathLike) -> FrameList:
    path = Path(path)
    rows = _data_rows(path, _read_lines(path))
    timestamps = np.empty(len(rows), dtype=np.float64)
    files = []
    lines = []
    for k, (line, fields) in enumerate(rows):
        if len(fields) != 2:
            raise TUMFormatError(
                path, f"found {len(fields)} entries, expected 2 per row ({FRAME_LIST_LAYOUT})", line=line
            )
        timestamps[k] = _parse_float(path, line, fields[0], 1, FRAME_LIST_LAYOUT)
        files.append(fields[1])
        lines.append(line)
    _check_increasing(path, lines, timestamps)
    return FrameList(timestamps, tuple(files))


def write_frame_list(path: str | os.PathLike, frames: FrameList, header: Sequence[str] = ()) -> Path:
    out = [f"# {h}" for h in [*header, FRAME_LIST_LAYOUT]]
    out += [f"{TIMESTAMP_FORMAT.format(t)} {f}" for t, f in zip(frames.timestamps_s, frames.files, strict=True)]
    return atomic_write_text(path, "\n".join(out) + "\n")


# --------------------------------------------------------------------------------------------------------
# Accelerometer (TUM) and IMU (the kit's own imu.txt)

ACCEL_LAYOUT = "timestamp ax ay az"
IMU_LAYOUT = "timestamp ax ay az gx gy gz"


def read_accelerometer(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read TUM's ``accelerometer.txt``: (timestamps_s (N,), accel_mps2 (N, 3)) in the Kinect's own frame."""
    values, _ = _read_numeric_table(path, 4, ACCEL_LAYOUT)
    return values[:, 0].copy(), values[:, 1:4].copy()


def read_imu(path: str | os.PathLike) -> IMUData:
    """Read the kit's ``imu.txt``: specific force in m/s^2 and angular rate in rad/s, camera frame."""
    values, _ = _read_numeric_table(path, 7, IMU_LAYOUT)
    return IMUData(values[:, 0].copy(), values[:, 1:4].copy(), values[:, 4:7].copy())


def write_imu(path: str | os.PathLike, imu: IMUData, header: Sequence[str] = ()) -> Path:
    columns = np.hstack([imu.accel_mps2, imu.gyro_radps])
    text = _format_rows(
        [*header, "accel in m/s^2 (specific force, gravity included), gyro in rad/s, camera frame", IMU_LAYOUT],
        columns,
        imu.timestamps_s,
    )
    return atomic_write_text(path, text)


# --------------------------------------------------------------------------------------------------------
# Depth units


def depth_to_png_units(depth_m: np.ndarray) -> np.ndarray:
    """Metres -> uint16 TUM units (5000 per metre, rounded; 0 stays 0 = no measurement; clipped to uint16)."""
    units = np.rint(np.nan_to_num(depth_m, nan=0.0, posinf=0.0) * DEPTH_UNITS_PER_M)
    return np.clip(units, 0, np.iinfo(np.uint16).max).astype(np.uint16)
