"""Prediction only: the IMU a sequence file lacks, synthesised across short ground-truth gaps and at the trimmed ends.

``imu.txt`` (:mod:`paper_repro.imu.synthesis`) has no samples in a ground-truth gap over ``max_gap_s`` nor within
``edge_trim_s`` of one; :func:`bridge_gaps` fills them where the motion is known well enough, from a second fit
with the gaps up to ``bridge_max_gap_s`` joined, and with noise from its own stream (:func:`bridge_rng`).
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from paper_repro.config import IMUConfig
from paper_repro.imu.synthesis import add_noise, fit_trajectory, segment_sample_times
from paper_repro.tum.files import IMUData, Trajectory

# The noise stream of bridged samples: apart from imu.txt's (which uses sequence_rng unmodified), so bridging
# never changes a sample of the file.
BRIDGE_STREAM = 1


@dataclasses.dataclass(frozen=True)
class BridgedIMU:
    """The IMU of a sequence with its short ground-truth gaps and its trimmed ends filled (:func:`bridge_gaps`).

    imu: the file's samples plus the filled ones, in time order; filled: (N,) bool, which samples were filled.
    bridged_gaps_s: the ground-truth gaps ``(last pose before, first pose after)`` whose IMU was synthesised from
    the fit across them; long_gaps_s: the gaps over ``bridge_max_gap_s``, left without IMU; edges_s: the spans at
    the ends of the fitted stretches (within ``edge_trim_s`` of the first or last pose) filled from their own fit.
    """

    imu: IMUData
    filled: np.ndarray
    bridged_gaps_s: tuple[tuple[float, float], ...]
    long_gaps_s: tuple[tuple[float, float], ...]
    edges_s: tuple[tuple[float, float], ...]

    @property
    def n_filled(self) -> int:
        return int(self.filled.sum())


def _runs(t: np.ndarray, period: float) -> list[tuple[float, float]]:
    """(first, last) stamp of each run of samples at most 1.5 periods apart."""
    if len(t) == 0:
        return []
    cut = np.flatnonzero(np.diff(t) > 1.5 * period) + 1
    return [(float(r[0]), float(r[-1])) for r in np.split(t, cut)]


def bridge_gaps(trajectory: Trajectory, imu: IMUData, config: IMUConfig, rng: np.random.Generator) -> BridgedIMU:
    """Fill the IMU the file lacks where the motion is known well enough (prediction only, never training).

    ``imu`` is the sequence's synthesised file: no samples in a ground-truth gap over ``max_gap_s``, nor within
    ``edge_trim_s`` of one or of the trajectory's ends. The trajectory is fitted again with the gaps up to
    ``bridge_max_gap_s`` joined (the smoothing spline then interpolates the motion across each, with no data to
    follow there), and every grid sample inside a fitted stretch that ``imu`` lacks is synthesised from that fit,
    with the configured bias and noise drawn from ``rng``: across the short gaps, and at the stretch's own ends
    (where the spline's end effect biases the acceleration by up to ~0.7 m/s^2, see :mod:`~paper_repro.imu.synthesis`;
    that is what ``edge_trim_s`` keeps out of training). The file's samples are kept as they are.
    """
    stamps = trajectory.timestamps_s
    steps = np.diff(stamps)
    over = np.flatnonzero(steps > config.max_gap_s)
    short = tuple((float(stamps[i]), float(stamps[i + 1])) for i in over if steps[i] <= config.bridge_max_gap_s)
    long = tuple((float(stamps[i]), float(stamps[i + 1])) for i in over if steps[i] > config.bridge_max_gap_s)
    gravity = np.asarray(config.gravity_world, dtype=np.float64)
    period = 1.0 / config.rate_hz
    bridged: list[tuple[float, float]] = []
    parts_t, parts_a, parts_g = [], [], []
    for segment in fit_trajectory(trajectory, dataclasses.replace(config, max_gap_s=config.bridge_max_gap_s)):
        t = segment_sample_times(segment, config.rate_hz, 0.0)
        if len(imu) and len(t):
            j = np.clip(np.searchsorted(imu.timestamps_s, t), 1, max(len(imu) - 1, 1))
            j0 = np.maximum(j - 1, 0)
            nearest = np.minimum(np.abs(imu.timestamps_s[j0] - t), np.abs(imu.timestamps_s[j] - t))
            t = t[nearest >= 0.5 * period]
        if t.size == 0:
            continue
        bridged += [(a, b) for a, b in short if segment.start_s <= a and b <= segment.end_s]
        rotations = segment.rotations(t)
        parts_t.append(t)
        parts_a.append(rotations.inv().apply(segment.accelerations_mps2(t) - gravity))
        parts_g.append(segment.body_rates_radps(t))
    if not parts_t:
        return BridgedIMU(imu, np.zeros(len(imu), dtype=bool), (), long, ())
    extra = add_noise(IMUData(np.concatenate(parts_t), np.concatenate(parts_a), np.concatenate(parts_g)), config, rng)
    t = np.concatenate([imu.timestamps_s, extra.timestamps_s])
    order = np.argsort(t, kind="stable")
    merged = IMUData(
        t[order],
        np.concatenate([imu.accel_mps2, extra.accel_mps2])[order],
        np.concatenate([imu.gyro_radps, extra.gyro_radps])[order],
    )
    filled = np.concatenate([np.zeros(len(imu), dtype=bool), np.ones(len(extra), dtype=bool)])[order]
    in_gap = np.zeros(len(extra), dtype=bool)
    for a, b in bridged:
        in_gap |= (extra.timestamps_s > a - config.edge_trim_s - period) & (
            extra.timestamps_s < b + config.edge_trim_s + period
        )
    edges = tuple(_runs(np.sort(extra.timestamps_s[~in_gap]), period))
    return BridgedIMU(merged, filled, tuple(sorted(bridged)), long, edges)


def bridge_rng(seed: int, sequence_name: str) -> np.random.Generator:
    """The noise generator of a sequence's bridged samples (``sequence_rng``'s seeds plus a stream id)."""
    return np.random.default_rng([seed, zlib.crc32(sequence_name.encode("utf-8")), BRIDGE_STREAM])
