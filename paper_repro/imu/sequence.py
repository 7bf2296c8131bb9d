"""The edge: a sequence folder's ``groundtruth.txt`` -> ``imu.txt``."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from paper_repro.config import IMUConfig
from paper_repro.imu.synthesis import gap_free_segments, sequence_rng, synthesize_imu
from paper_repro.tum.files import read_groundtruth, write_imu
from paper_repro.user_files import check_output, has_header_line

IMU_FILE = "imu.txt"
GROUNDTRUTH_FILE = "groundtruth.txt"
TUM_ARCHIVE_PREFIX = "rgbd_dataset_"


@dataclasses.dataclass(frozen=True)
class SequenceIMUSummary:
    """What :func:`write_sequence_imu` wrote: counts for the command's one-line report."""

    path: Path
    n_samples: int
    n_runs: int  # stretches of consecutive samples (gap-free segments that yielded samples)
    covered_s: float  # time with samples, n_samples / rate_hz
    span_s: float  # the ground truth's span


def sequence_name(sequence_dir: str | os.PathLike) -> str:
    """The sequence's name: its folder name without TUM's archive prefix, so both layouts seed alike."""
    name = Path(sequence_dir).resolve().name
    return name[len(TUM_ARCHIVE_PREFIX) :] if name.startswith(TUM_ARCHIVE_PREFIX) else name


IMU_MARK = "IMU synthesised by paper_repro"  # the first header line of every imu.txt the kit writes


def check_imu_output(sequence_dir: str | os.PathLike, *, force: bool = False) -> None:
    """Refuse to write ``imu.txt`` over a file the kit did not write (unless ``force``) or over the ground truth."""
    folder = Path(sequence_dir)
    check_output(
        folder / IMU_FILE,
        [folder / GROUNDTRUTH_FILE],
        has_header_line(IMU_MARK),
        force=force,
        what=f"'# {IMU_MARK}' header: it may be a real IMU recording; --force replaces it",
    )


def write_sequence_imu(
    sequence_dir: str | os.PathLike, config: IMUConfig, *, force: bool = False
) -> SequenceIMUSummary:
    """Synthesise ``imu.txt`` from ``groundtruth.txt`` in ``sequence_dir`` (atomically; same config, same bytes).

    The noise generator is :func:`sequence_rng` of ``config.seed`` and the sequence's name. An existing
    ``imu.txt`` without the kit's header (a real IMU recording) is refused unless ``force``; ``groundtruth.txt``
    reached through a link from ``imu.txt`` is refused always.
    """
    folder = Path(sequence_dir)
    gt_path = folder / GROUNDTRUTH_FILE
    check_imu_output(folder, force=force)
    trajectory = read_groundtruth(gt_path)
    name = sequence_name(folder)
    imu = synthesize_imu(trajectory, config, sequence_rng(config.seed, name), source=str(gt_path))
    n_runs = len(gap_free_segments(imu.timestamps_s, 1.5 / config.rate_hz))
    header = [
        f"{IMU_MARK} from {GROUNDTRUTH_FILE} of {name}",
        "config: "
        + " ".join(
            f"{f.name}={_format_value(getattr(config, f.name))}"
            for f in dataclasses.fields(config)
            if not f.name.startswith(("check_", "bridge_"))  # not used by synthesis
        ),
        f"{len(imu)} samples in {n_runs} gap-free runs; none where the ground truth has a gap over max_gap_s "
        "or within edge_trim_s of one",
    ]
    path = write_imu(folder / IMU_FILE, imu, header)
    span = float(trajectory.timestamps_s[-1] - trajectory.timestamps_s[0])
    return SequenceIMUSummary(path, len(imu), n_runs, len(imu) / config.rate_hz, span)


def _format_value(value: object) -> str:
    if isinstance(value, tuple):
        return "[" + ",".join(f"{v:g}" for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else str(value)
