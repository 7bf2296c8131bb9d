"""The frame plan: colour and depth stamps on a ``rate_hz`` grid, as TUM's Kinect recordings have them, and their poses.

Colour stamps lie on the grid with ~1 ms jitter, depth stamps a few ms after each (always within the 0.02 s
association window); the ground truth is interpolated at every stamp (linear position, slerp rotation).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from paper_repro.config import SynthSensorConfig
from paper_repro.errors import PaperReproError
from paper_repro.geometry import interpolate_poses
from paper_repro.tum.files import MAX_STAMP_S, Trajectory  # stamps beyond: nanoseconds, not seconds

ASSOCIATION_WINDOW_S = 0.02  # TUM's associate.py default: every depth frame must be this close to its colour frame
STREAM_SCENE, STREAM_STAMPS, STREAM_RGB, STREAM_DEPTH = range(4)


class SynthError(PaperReproError):
    """A synthetic sequence cannot be made as asked (bad span, gaps, existing output, no textures)."""


# --------------------------------------------------------------------------------------------------------
# Frame plan


@dataclasses.dataclass(frozen=True)
class FramePlan:
    """Stamps (N,) in seconds and camera-to-world poses (N, 4, 4) of the colour and depth frames."""

    rgb_stamps_s: np.ndarray
    depth_stamps_s: np.ndarray
    rgb_poses: np.ndarray
    depth_poses: np.ndarray
    groundtruth: Trajectory  # the input rows over the span (one row beyond each end, for interpolation)

    def __len__(self) -> int:
        return len(self.rgb_stamps_s)


def plan_frames(
    trajectory: Trajectory,
    *,
    start_s: float,
    duration_s: float | None,
    rate_hz: float,
    sensor: SynthSensorConfig,
    max_gap_s: float,
    rng: np.random.Generator,
    source: str | os.PathLike = "trajectory",
) -> FramePlan:
    """Colour and depth stamps over ``[t0 + start_s, t0 + start_s + duration_s]`` and their poses.

    ``t0`` is the trajectory's first stamp; ``duration_s=None`` runs to its end. Raises :class:`SynthError`
    naming ``source`` when the span leaves the trajectory or holds a gap longer than ``max_gap_s``.
    """
    if rate_hz <= 0:
        raise SynthError(f"rate must be positive. Received: {rate_hz}")
    jitter = sensor.stamp_jitter_s
    off_lo, off_hi = sensor.depth_offset_s
    limit = min(ASSOCIATION_WINDOW_S, 0.5 / rate_hz)
    if not 0 <= off_lo <= off_hi or off_hi + 2 * jitter >= limit:
        raise SynthError(
            f"synth.sensor.depth_offset_s {list(sensor.depth_offset_s)} with stamp_jitter_s {jitter} would put "
            f"depth frames {off_hi + 2 * jitter:.4f} s from their colour frames; at {rate_hz:g} Hz it must stay "
            f"below {limit:.4f} s so that every pair associates unambiguously within {ASSOCIATION_WINDOW_S} s"
        )
    stamps = trajectory.timestamps_s
    t_first, t_last = float(stamps[0]), float(stamps[-1])
    if t_last > MAX_STAMP_S:
        raise SynthError(
            f"{source}: stamps up to {t_last:.6g}; expected seconds (TUM's Unix time, ~1.3e9). Stamps in nanoseconds "
            "or microseconds would collapse to identical frame stamps and file names; convert them to seconds"
        )
    begin = t_first + start_s + jitter
    if start_s < 0 or begin >= t_last:
        raise SynthError(
            f"{source}: --start {start_s} s is outside the trajectory, which spans {t_last - t_first:.2f} s"
        )
    tail = jitter + off_hi  # the last depth frame may lie this far after the last grid point
    room = t_last - tail - begin
    n = int(np.floor(room * rate_hz + 1e-9)) + 1 if duration_s is None else int(round(duration_s * rate_hz))
    if n < 2 or (n - 1) / rate_hz > room + 1e-9:
        raise SynthError(
            f"{source}: the span from {start_s} s lasting {duration_s if duration_s is not None else 'to the end'} "
            f"s does not fit the trajectory, which spans {t_last - t_first:.2f} s (need at least 2 frames)"
        )
    grid = begin + np.arange(n) / rate_hz
    rgb = np.round(grid + rng.uniform(-jitter, jitter, n), 6)
    depth = np.round(rgb + rng.uniform(off_lo, off_hi, n), 6)

    lo = max(int(np.searchsorted(stamps, rgb[0], side="right")) - 1, 0)
    hi = min(int(np.searchsorted(stamps, depth[-1], side="left")), len(stamps) - 1)
    rows = np.arange(lo, hi + 1)
    gaps = np.diff(stamps[rows])
    if gaps.size and gaps.max() > max_gap_s:
        k = int(np.argmax(gaps))
        raise SynthError(
            f"{source}: the ground truth has a {gaps[k]:.3f} s gap after {stamps[rows[k]]:.4f} "
            f"({stamps[rows[k]] - t_first:.2f} s after its first pose), inside the requested span "
            f"{rgb[0] - t_first:.2f}-{depth[-1] - t_first:.2f} s; expected gaps of at most {max_gap_s} s "
            "(synth.max_gap_s): choose --start/--duration where the trajectory is gap-free"
        )
    poses = trajectory.poses
    return FramePlan(
        rgb_stamps_s=rgb,
        depth_stamps_s=depth,
        rgb_poses=interpolate_poses(rgb, stamps, poses),
        depth_poses=interpolate_poses(depth, stamps, poses),
        groundtruth=trajectory.slice(rows),
    )
