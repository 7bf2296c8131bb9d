"""Checking synthesised IMU data against a real accelerometer: TUM's Kinect ``accelerometer.txt``.

Every TUM sequence comes with the Kinect's own accelerometer (~500 Hz, m/s^2, the Kinect's axes), recorded
during the ground truth. It measures specific force, as the synthesised accelerometer does, so the two must
agree up to the constant rotation between the Kinect's accelerometer axes and the camera's optical axes, a
clock offset, and the Kinect's noise. This module fits those and reports the agreement, which also settles
the gravity direction of the ground-truth world frame (``gravity_world``): only the right one makes the
gravity-dominated mean and the motion-dominated variation agree under one rotation.

``paper-repro imu-check`` prints :func:`format_imu_check` of each sequence folder.

Procedure (:func:`compare_accelerometer`):

1. synthesise the noise-free specific force of the ground truth (:func:`paper_repro.imu.ideal_imu`) for a
   candidate gravity vector;
2. low-pass both signals to a common bandwidth (zero-phase Butterworth): the Kinect's accelerometer is noisy
   and the fitted trajectory holds no information above its smoothing cutoff; the real one is first
   resampled onto a uniform grid at its mean rate (its stamps come in bursts), the synthesised one is filtered
   per gap-free run and its runs trimmed by ``1 / bandwidth`` at each end (filter start-up);
3. for each clock offset on a 1 ms grid within +-``max_offset_s``, the rotation ``R`` minimising
   ``sum |a_kinect(t + offset) - R f_camera(t)|^2`` (Kabsch, no scale); keep the offset with the least residual;
4. report per Kinect axis the Pearson correlation and the RMS of ``a_kinect - R f_camera``, plus the
   least-squares scale ``s`` of ``a_kinect ~ s R f_camera`` (a check on the Kinect's calibration; not applied).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
from scipy import signal

from paper_repro.config import IMUConfig
from paper_repro.errors import PaperReproError
from paper_repro.imu import gap_free_segments, ideal_imu
from paper_repro.tum.files import Trajectory, read_accelerometer, read_groundtruth

# A 4th-order Butterworth (applied forwards and backwards: zero phase, effective order 8) is a standard
# choice that keeps the passband flat and the transition short; the bandwidth is the config key.
BUTTERWORTH_ORDER = 4
OFFSET_STEP_S = 0.001


@dataclasses.dataclass(frozen=True)
class AccelerometerAgreement:
    """How well synthesised specific force matches a real accelerometer after the best constant rotation.

    rotation_sensor_from_camera: (3, 3), maps camera-frame vectors to the accelerometer's axes.
    offset_s: clock offset; the real sample at ``t + offset_s`` matches the synthesised one at ``t``.
    correlation: (3,) Pearson correlation per accelerometer axis. rms_mps2: (3,) RMS difference per axis.
    scale: least-squares scale of the real signal against the rotated synthesised one.
    n_samples: samples compared (at the IMU rate).
    """

    gravity_world: tuple[float, ...]
    rotation_sensor_from_camera: np.ndarray
    offset_s: float
    correlation: np.ndarray
    rms_mps2: np.ndarray
    scale: float
    n_samples: int


def gravity_candidates(magnitude_mps2: float) -> dict[str, tuple[float, float, float]]:
    """Gravity along each of the world axes: ``{"+x": (g, 0, 0), "-x": (-g, 0, 0), ...}``."""
    out = {}
    for axis, name in enumerate("xyz"):
        for sign, prefix in ((1.0, "+"), (-1.0, "-")):
            g = [0.0, 0.0, 0.0]
            g[axis] = sign * magnitude_mps2
            out[prefix + name] = (g[0], g[1], g[2])
    return out


def _lowpass(x: np.ndarray, rate_hz: float, bandwidth_hz: float) -> np.ndarray:
    b, a = signal.butter(BUTTERWORTH_ORDER, bandwidth_hz / (rate_hz / 2.0))
    return signal.filtfilt(b, a, x, axis=0)


def kabsch_rotation(target: np.ndarray, source: np.ndarray) -> np.ndarray:
    """The rotation ``R`` (3, 3) minimising ``sum |target_i - R source_i|^2`` for (N, 3) arrays (no centring)."""
    u, _, vt = np.linalg.svd(source.T @ target)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def compare_accelerometer(
    trajectory: Trajectory,
    accel_timestamps_s: np.ndarray,
    accel_mps2: np.ndarray,
    config: IMUConfig,
    gravity_world: Sequence[float] | None = None,
    source: str = "accelerometer",
) -> AccelerometerAgreement:
    """Fit rotation and clock offset between the synthesised and a real accelerometer; see the module doc.

    trajectory: the ground truth (camera-to-world). accel_timestamps_s (N,), accel_mps2 (N, 3): the real
    accelerometer in its own axes. ``gravity_world`` overrides ``config.gravity_world`` (to try candidates);
    bandwidth and offset range are ``config.check_bandwidth_hz`` and ``config.check_max_offset_s``.
    """
    gravity = tuple(float(v) for v in (config.gravity_world if gravity_world is None else gravity_world))
    config = dataclasses.replace(config, gravity_world=gravity)
    bandwidth = config.check_bandwidth_hz
    max_offset = config.check_max_offset_s
    synth = ideal_imu(trajectory, config, source)

    times, forces = [], []
    trim = 1.0 / bandwidth
    for start, stop in gap_free_segments(synth.timestamps_s, 1.5 / config.rate_hz):
        t = synth.timestamps_s[start:stop]
        keep = (t >= t[0] + trim) & (t <= t[-1] - trim)
        # filtfilt needs more samples than its padding (3 x filter length); shorter runs hold nothing useful
        if stop - start <= 3 * (2 * BUTTERWORTH_ORDER + 1) or not keep.any():
            continue
        times.append(t[keep])
        forces.append(_lowpass(synth.accel_mps2[start:stop], config.rate_hz, bandwidth)[keep])
    if not times:
        raise PaperReproError(f"{source}: no stretch of ground truth longer than 2 / {bandwidth:g} Hz to compare")
    t_synth = np.concatenate(times)
    f_synth = np.concatenate(forces)

    stamps = np.asarray(accel_timestamps_s, dtype=np.float64)
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    grid = np.arange(stamps[0], stamps[-1], 1.0 / rate)
    measured = np.stack([np.interp(grid, stamps, accel_mps2[:, i]) for i in range(3)], axis=1)
    measured = _lowpass(measured, rate, bandwidth)

    inside = (t_synth - max_offset >= grid[0] + trim) & (t_synth + max_offset <= grid[-1] - trim)
    if inside.sum() < 2:
        raise PaperReproError(f"{source}: the accelerometer does not overlap the ground truth")
    t_synth, f_synth = t_synth[inside], f_synth[inside]

    def at(offset: float) -> np.ndarray:
        return np.stack([np.interp(t_synth + offset, grid, measured[:, i]) for i in range(3)], axis=1)

    best = None
    for offset in np.round(np.arange(-max_offset, max_offset + OFFSET_STEP_S / 2, OFFSET_STEP_S), 6):
        real = at(offset)
        rotation = kabsch_rotation(real, f_synth)
        residual = float(np.sum((real - f_synth @ rotation.T) ** 2))
        if best is None or residual < best[0]:
            best = (residual, float(offset), rotation)
    if best is None:
        raise PaperReproError(f"{source}: no clock offset to try (check_max_offset_s = {max_offset!r})")
    _, offset, rotation = best
    real = at(offset)
    predicted = f_synth @ rotation.T
    correlation = np.array([np.corrcoef(real[:, i], predicted[:, i])[0, 1] for i in range(3)])
    rms = np.sqrt(np.mean((real - predicted) ** 2, axis=0))
    scale = float(np.sum(real * predicted) / np.sum(predicted * predicted))
    return AccelerometerAgreement(gravity, rotation, offset, correlation, rms, scale, len(t_synth))


def imu_check_lines(sequence_dir: str | os.PathLike, config: IMUConfig) -> Iterator[str]:
    """The ``imu-check`` report of one TUM folder (``groundtruth.txt`` and ``accelerometer.txt``), line by line
    as each gravity candidate is fitted: per-axis correlation and RMS difference, clock offset and scale for
    gravity along each world axis, then the best fit's rotation."""
    folder = Path(sequence_dir)
    magnitude = float(np.linalg.norm(config.gravity_world))
    gt_path = folder / "groundtruth.txt"
    trajectory = read_groundtruth(gt_path)
    stamps, accel = read_accelerometer(folder / "accelerometer.txt")
    yield f"{folder}: synthesised vs real accelerometer, low-passed to {config.check_bandwidth_hz:g} Hz"
    yield "gravity   corr_x  corr_y  corr_z   rms_x  rms_y  rms_z (m/s^2)  offset_s  scale"
    results = {}
    for name, g in gravity_candidates(magnitude).items():
        r = compare_accelerometer(trajectory, stamps, accel, config, g, source=str(gt_path))
        results[name] = r
        configured = " (configured)" if np.allclose(g, config.gravity_world) else ""
        yield (
            f"{name:>7}  "
            + "  ".join(f"{c:6.4f}" for c in r.correlation)
            + "  "
            + " ".join(f"{v:6.4f}" for v in r.rms_mps2)
            + f"        {r.offset_s:+.3f}  {r.scale:.4f}{configured}"
        )
    best = min(results, key=lambda k: float(np.sum(results[k].rms_mps2 ** 2)))
    rotation = np.array2string(results[best].rotation_sensor_from_camera, precision=3, suppress_small=True)
    yield f"best fit: gravity {best} ({results[best].n_samples} samples); rotation sensor-from-camera:"
    yield rotation


def format_imu_check(sequence_dir: str | os.PathLike, config: IMUConfig) -> str:
    """:func:`imu_check_lines` as one text (no final newline)."""
    return "\n".join(imu_check_lines(sequence_dir, config))
