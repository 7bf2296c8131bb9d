"""IMU synthesis from a ground-truth trajectory: smooth continuous-time fit, differentiate, add seeded noise.

TUM RGB-D has no gyroscope, so the paper simulates the IMU from the camera's ground truth and adds
Gaussian noise. The model here, for a trajectory of camera-to-world poses ``T_wc(t)``:

- specific force (what an accelerometer measures, gravity included) in the camera frame:
  ``f_c = R_wc^T (a_w - g_w)``, with ``a_w`` the second derivative of the camera position and ``g_w`` the
  gravity vector of the ground-truth world frame (``gravity_world``; at rest ``f_c`` points up, ``|f_c| = g``);
- angular rate in the camera (body) frame: ``omega_c`` with ``dR_wc/dt = R_wc [omega_c]_x``.

Motion-capture ground truth is noisy (positions jitter by ~0.1 mm, printed to 0.1 mm; quaternions to 1e-4)
and has gaps. A stamp step longer than ``max_gap_s`` splits the trajectory into gap-free segments and each
segment is fitted on its own, so nothing is ever differentiated across a gap:

- positions: a cubic smoothing spline (``scipy.interpolate.make_smoothing_spline``) per segment. For samples
  spaced ``h`` apart its penalty ``lam`` acts as the low-pass ``1 / (1 + lam h w^4)``, so the kit sets
  ``lam = 1 / (h (2 pi position_cutoff_hz)^4)``: the gain is 1/2 at the cutoff and falls as ``f^-4`` above it,
  where the twice-differentiated mocap jitter (rising as ``f^4``) would otherwise swamp the acceleration.
- orientations: the same smoothing spline on the quaternion components (signs made continuous first), with
  ``rotation_cutoff_hz``, renormalised. The body rate follows analytically from the spline ``p(t)``:
  ``omega_c = 2 vec(conj(p) * dp/dt) / |p|^2``, which is exactly the rate of the unit quaternion ``p / |p|``.
  An interpolating ``RotationSpline`` through the raw keyframes would pass through every jittered keyframe
  and amplify the noise into the rate; on smoothed keyframes it would only approximate the curve this
  already gives in closed form. (scipy's ``RotationSpline(t, 1)`` on camera-to-world rotations returns
  the same body-frame rate; tests/test_imu.py checks both conventions numerically.)
- a natural smoothing spline has zero curvature at its ends, which biases the acceleration there; the bias
  decays like ``exp(-2 pi cutoff t / sqrt 2)`` (measured: ~0.7 m/s^2 at a segment end of the real trajectories,
  3 % of the acceleration 0.1 s in, 0.2 % at 0.15 s), so samples within ``edge_trim_s`` of a segment's first
  and last pose are omitted.

Samples lie on the global grid ``k / rate_hz`` (whole multiples of the period, so every file of the kit shares
one clock) inside the trimmed span of each segment; samples inside gaps are omitted, never invented.

Gaps and errors, precisely. A ground-truth step longer than ``max_gap_s`` (0.1 s, one 10 Hz frame interval:
the IMU window of one frame pair) splits the fit, and from ``edge_trim_s`` before it to ``edge_trim_s`` after
it there are no samples. Synthesis does not refuse such a trajectory: fr2/desk, a paper test sequence, has 27
mocap gaps over 0.1 s (the longest 12 s) and fr1/xyz one of 0.110 s. The error is raised where a gap matters:
:func:`imu_window` raises :class:`IMUWindowError` for a frame interval that reaches into a gap (that frame pair
has no complete IMU window, and mostly no ground truth to associate either). A segment with fewer than
:data:`MIN_SEGMENT_POSES` poses, or with no grid sample after trimming, is skipped; a trajectory with no usable
segment raises :class:`TrajectoryTooShortError` naming its file.
"""

from __future__ import annotations

import dataclasses
import os
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.interpolate import BSpline, make_smoothing_spline
from scipy.spatial.transform import Rotation

from paper_repro.config import IMUConfig
from paper_repro.errors import PaperReproError
from paper_repro.tum.files import IMUData, Trajectory

# make_smoothing_spline needs at least 5 abscissae: a property of the cubic smoothing spline, not a setting.
MIN_SEGMENT_POSES = 5


class TrajectoryTooShortError(PaperReproError):
    """The trajectory has no gap-free stretch long enough to fit and sample."""


class IMUWindowError(PaperReproError):
    """A requested frame interval is not covered by IMU samples (a gap, or outside the IMU's span)."""


# --------------------------------------------------------------------------------------------------------
# Continuous-time fit


def gap_free_segments(timestamps_s: np.ndarray, max_gap_s: float) -> list[tuple[int, int]]:
    """Index ranges ``[start, stop)`` of the stretches whose consecutive stamps are at most ``max_gap_s`` apart."""
    stamps = np.asarray(timestamps_s, dtype=np.float64)
    if stamps.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(stamps) > max_gap_s) + 1
    edges = np.concatenate([[0], breaks, [stamps.size]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _smoothing_lambda(x: np.ndarray, cutoff_hz: float) -> float:
    spacing = float(np.median(np.diff(x)))
    return 1.0 / (spacing * (2.0 * np.pi * cutoff_hz) ** 4)


def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (N, 4) scalar-last quaternions (not necessarily unit)."""
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=1,
    )


@dataclasses.dataclass(frozen=True)
class SmoothSegment:
    """A smooth fit of one gap-free stretch of a trajectory, valid on ``[start_s, end_s]``.

    Times are absolute seconds; the splines run on ``t - start_s`` for numerical conditioning.
    """

    start_s: float
    end_s: float
    position_spline: BSpline  # (3,) metres, world frame
    quat_spline: BSpline  # (4,) unnormalised scalar-last quaternion of R_wc

    def positions_m(self, t_s: np.ndarray) -> np.ndarray:
        """(N, 3) camera positions in the world frame, metres."""
        return self.position_spline(np.asarray(t_s) - self.start_s)

    def velocities_mps(self, t_s: np.ndarray) -> np.ndarray:
        """(N, 3) camera velocities in the world frame, m/s."""
        return self.position_spline(np.asarray(t_s) - self.start_s, 1)

    def accelerations_mps2(self, t_s: np.ndarray) -> np.ndarray:
        """(N, 3) camera accelerations in the world frame (gravity not included), m/s^2."""
        return self.position_spline(np.asarray(t_s) - self.start_s, 2)

    def rotations(self, t_s: np.ndarray) -> Rotation:
        """Camera-to-world rotations ``R_wc`` at ``t_s``."""
        return Rotation.from_quat(self.quat_spline(np.asarray(t_s) - self.start_s))

    def body_rates_radps(self, t_s: np.ndarray) -> np.ndarray:
        """(N, 3) angular rate in the camera frame, rad/s: ``dR_wc/dt = R_wc [omega_c]_x``."""
        x = np.asarray(t_s) - self.start_s
        p = self.quat_spline(x)
        dp = self.quat_spline(x, 1)
        # For q = p/|p|, conj(q) * dq/dt has zero scalar part and the radial part of dp drops out.
        conj = p * np.array([-1.0, -1.0, -1.0, 1.0])
        return 2.0 * _quat_multiply(conj, dp)[:, :3] / np.sum(p * p, axis=1, keepdims=True)


def fit_segment(
    timestamps_s: np.ndarray,
    positions_xyz_m: np.ndarray,
    quats_xyzw: np.ndarray,
    position_cutoff_hz: float,
    rotation_cutoff_hz: float,
) -> SmoothSegment:
    """Fit smoothing splines to one gap-free stretch of poses (at least :data:`MIN_SEGMENT_POSES`)."""
    t = np.asarray(timestamps_s, dtype=np.float64)
    if t.size < MIN_SEGMENT_POSES:
        raise ValueError(f"fit_segment needs at least {MIN_SEGMENT_POSES} poses. Received: {t.size}")
    x = t - t[0]
    quats = np.array(quats_xyzw, dtype=np.float64)
    # q and -q are the same rotation; the spline needs the sign that keeps the curve continuous.
    flips = np.concatenate([[1.0], np.sign(np.sum(quats[1:] * quats[:-1], axis=1))])
    flips[flips == 0] = 1.0
    quats *= np.cumprod(flips)[:, None]
    position_spline = make_smoothing_spline(x, positions_xyz_m, lam=_smoothing_lambda(x, position_cutoff_hz))
    quat_spline = make_smoothing_spline(x, quats, lam=_smoothing_lambda(x, rotation_cutoff_hz))
    return SmoothSegment(float(t[0]), float(t[-1]), position_spline, quat_spline)


def fit_trajectory(trajectory: Trajectory, config: IMUConfig) -> list[SmoothSegment]:
    """Smooth fits of every gap-free segment with at least :data:`MIN_SEGMENT_POSES` poses."""
    fits = []
    for start, stop in gap_free_segments(trajectory.timestamps_s, config.max_gap_s):
        if stop - start >= MIN_SEGMENT_POSES:
            fits.append(
                fit_segment(
                    trajectory.timestamps_s[start:stop],
                    trajectory.positions_xyz_m[start:stop],
                    trajectory.quats_xyzw[start:stop],
                    config.position_cutoff_hz,
                    config.rotation_cutoff_hz,
                )
            )
    return fits


def segment_sample_times(segment: SmoothSegment, rate_hz: float, edge_trim_s: float) -> np.ndarray:
    """Grid stamps ``k / rate_hz`` inside ``[start_s + edge_trim_s, end_s - edge_trim_s]``, seconds."""
    first = int(np.ceil((segment.start_s + edge_trim_s) * rate_hz))
    last = int(np.floor((segment.end_s - edge_trim_s) * rate_hz))
    return np.arange(first, last + 1, dtype=np.float64) / rate_hz


# --------------------------------------------------------------------------------------------------------
# Synthesis


def ideal_imu(trajectory: Trajectory, config: IMUConfig, source: str = "trajectory") -> IMUData:
    """Noise-free, bias-free IMU samples of ``trajectory`` at ``config.rate_hz``.

    Returns specific force ``f_c = R_wc^T (a_w - g_w)`` (m/s^2) and body rate (rad/s), both in the camera
    frame, on the grid ``k / rate_hz`` inside every usable gap-free segment. ``source`` names the trajectory
    (its file) in errors. Raises :class:`TrajectoryTooShortError` when no segment yields a sample.
    """
    gravity = np.asarray(config.gravity_world, dtype=np.float64)
    if gravity.shape != (3,):
        raise ValueError(f"gravity_world must have 3 components. Received: {config.gravity_world!r}")
    stamps, accel, gyro = [], [], []
    for segment in fit_trajectory(trajectory, config):
        t = segment_sample_times(segment, config.rate_hz, config.edge_trim_s)
        if t.size == 0:
            continue
        rotations = segment.rotations(t)
        stamps.append(t)
        accel.append(rotations.inv().apply(segment.accelerations_mps2(t) - gravity))
        gyro.append(segment.body_rates_radps(t))
    if not stamps:
        raise TrajectoryTooShortError(_too_short_message(trajectory, config, source))
    return IMUData(np.concatenate(stamps), np.concatenate(accel), np.concatenate(gyro))


def _too_short_message(trajectory: Trajectory, config: IMUConfig, source: str) -> str:
    segments = gap_free_segments(trajectory.timestamps_s, config.max_gap_s)
    if segments:
        start, stop = max(segments, key=lambda s: trajectory.timestamps_s[s[1] - 1] - trajectory.timestamps_s[s[0]])
        longest = f"its longest stretch without a gap over {config.max_gap_s:g} s spans "
        longest += (
            f"{trajectory.timestamps_s[stop - 1] - trajectory.timestamps_s[start]:.3f} s with {stop - start} poses"
        )
    else:
        longest = "it holds no poses"
    return (
        f"{source}: trajectory too short to synthesise IMU data: {longest}; expected at least "
        f"{MIN_SEGMENT_POSES} poses spanning more than 2 x edge_trim_s = {2 * config.edge_trim_s:g} s "
        f"plus one sample period (1/{config.rate_hz:g} s)"
    )


def add_noise(imu: IMUData, config: IMUConfig, rng: np.random.Generator) -> IMUData:
    """Add the constant biases and white Gaussian noise (``sigma_acc``, ``sigma_gyro`` per sample, per axis).

    The draws are one ``(N, 6)`` standard-normal block (accelerometer columns first), so the same generator
    state gives the same samples.
    """
    bias_acc = np.asarray(config.bias_acc, dtype=np.float64)
    bias_gyro = np.asarray(config.bias_gyro, dtype=np.float64)
    if bias_acc.shape != (3,) or bias_gyro.shape != (3,):
        raise ValueError(
            f"bias_acc and bias_gyro must have 3 components. Received: {config.bias_acc!r}, {config.bias_gyro!r}"
        )
    noise = rng.standard_normal((len(imu), 6))
    return IMUData(
        imu.timestamps_s.copy(),
        imu.accel_mps2 + bias_acc + config.sigma_acc * noise[:, :3],
        imu.gyro_radps + bias_gyro + config.sigma_gyro * noise[:, 3:],
    )


def synthesize_imu(
    trajectory: Trajectory, config: IMUConfig, rng: np.random.Generator, source: str = "trajectory"
) -> IMUData:
    """IMU samples of ``trajectory`` with the configured bias and noise: :func:`ideal_imu` then :func:`add_noise`."""
    return add_noise(ideal_imu(trajectory, config, source), config, rng)


def sequence_rng(seed: int, sequence_name: str) -> np.random.Generator:
    """The noise generator of one sequence: seeded by ``seed`` and the sequence's name.

    Each sequence of an experiment gets its own noise stream (one seed would otherwise repeat the same noise
    at the start of every sequence), and each file can be regenerated alone.
    """
    return np.random.default_rng([seed, zlib.crc32(sequence_name.encode("utf-8"))])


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
    (where the spline's end effect biases the acceleration by up to ~0.7 m/s^2, see the module docstring; that
    is what ``edge_trim_s`` keeps out of training). The file's samples are kept as they are.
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
    """The noise generator of a sequence's bridged samples (:func:`sequence_rng`'s seeds plus a stream id)."""
    return np.random.default_rng([seed, zlib.crc32(sequence_name.encode("utf-8")), BRIDGE_STREAM])


# --------------------------------------------------------------------------------------------------------
# Consumers: frame windows and strapdown integration


def imu_windows(
    imu: IMUData,
    start_s: Sequence[float] | np.ndarray,
    end_s: Sequence[float] | np.ndarray,
    n: int,
    source: str = "IMU",
) -> np.ndarray:
    """The IMU samples of frame intervals ``(start_s[i], end_s[i]]``: (M, n, 6) ``[ax ay az gx gy gz]``.

    For each interval the n stamps ``start + (k + 1) (end - start) / n`` (k = 0..n-1, the last one at the
    later frame) each take the **nearest actual sample** (never a blend of two: interpolating would shrink
    the noise below the configured sigma by up to 1/sqrt(2), depending on where frames fall on the grid).
    At 100 Hz and 10 Hz frames with n = 10 this is the 10 samples of the interval; a frame interval a few ms
    off 0.1 s repeats or skips one sample rather than changing the count. Raises :class:`IMUWindowError`
    naming ``source`` and the interval if any stamp has no sample within half a sample period plus 10 %
    (a gap in the IMU, where the ground truth has a gap, or outside the IMU's span).
    """
    starts = np.atleast_1d(np.asarray(start_s, dtype=np.float64))
    ends = np.atleast_1d(np.asarray(end_s, dtype=np.float64))
    if starts.shape != ends.shape or starts.ndim != 1:
        raise ValueError(f"start_s and end_s must be 1-D of equal length. Received: {starts.shape}, {ends.shape}")
    if n < 1:
        raise ValueError(f"n must be >= 1. Received: {n}")
    if np.any(ends <= starts):
        i = int(np.flatnonzero(ends <= starts)[0])
        raise ValueError(f"each window must end after it starts. Received: ({starts[i]:.6f}, {ends[i]:.6f}]")
    stamps = imu.timestamps_s
    if len(stamps) == 0:
        raise IMUWindowError(f"{source}: holds no IMU samples")
    query, nearest, error, period = _nearest_samples(stamps, starts, ends, n)
    bad = error > 0.55 * period
    if np.any(bad):
        i, k = (int(v) for v in np.argwhere(bad)[0])
        before = stamps[stamps <= query[i, k]]
        after = stamps[stamps > query[i, k]]
        around = (
            f"the nearest samples are at {before[-1]:.6f} and {after[0]:.6f}"
            if before.size and after.size
            else f"the IMU spans [{stamps[0]:.6f}, {stamps[-1]:.6f}]"
        )
        raise IMUWindowError(
            f"{source}: frame interval ({starts[i]:.6f}, {ends[i]:.6f}] is not covered by IMU samples: no sample "
            f"within {0.55 * period:.4f} s of {query[i, k]:.6f} ({around}); expected samples every "
            f"{period:.4f} s (the IMU is omitted where the ground truth has a gap over max_gap_s)"
        )
    samples = np.hstack([imu.accel_mps2, imu.gyro_radps])
    return samples[nearest]


def _nearest_samples(
    stamps: np.ndarray, starts: np.ndarray, ends: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(query stamps, index of the nearest sample, its distance, sample period) of the n stamps of each interval."""
    period = float(np.median(np.diff(stamps))) if len(stamps) > 1 else np.inf
    query = starts[:, None] + (ends - starts)[:, None] * (np.arange(1, n + 1) / n)
    right = np.clip(np.searchsorted(stamps, query), 1, len(stamps) - 1) if len(stamps) > 1 else np.zeros_like(query)
    right = right.astype(np.int64)
    left = np.maximum(right - 1, 0)
    nearest = np.where(np.abs(stamps[left] - query) <= np.abs(stamps[right] - query), left, right)
    return query, nearest, np.abs(stamps[nearest] - query), period


def imu_window_indices(imu: IMUData, start_s: np.ndarray, end_s: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """((M, n) indices of the samples :func:`imu_windows` takes, (M,) bool: which intervals it would accept)."""
    starts = np.atleast_1d(np.asarray(start_s, dtype=np.float64))
    ends = np.atleast_1d(np.asarray(end_s, dtype=np.float64))
    if len(imu) == 0 or len(starts) == 0:
        return np.zeros((len(starts), n), dtype=np.int64), np.zeros(len(starts), dtype=bool)
    _, nearest, error, period = _nearest_samples(imu.timestamps_s, starts, ends, n)
    return nearest, np.all(error <= 0.55 * period, axis=1)


def imu_covers(imu: IMUData, start_s: np.ndarray, end_s: np.ndarray, n: int) -> np.ndarray:
    """(M,) bool: which frame intervals :func:`imu_windows` would accept (every stamp has a sample near it)."""
    return imu_window_indices(imu, start_s, end_s, n)[1]


def imu_window(imu: IMUData, t0_s: float, t1_s: float, n: int, source: str = "IMU") -> np.ndarray:
    """The n IMU samples of one frame interval ``(t0_s, t1_s]``: (n, 6). See :func:`imu_windows`."""
    return imu_windows(imu, [t0_s], [t1_s], n, source)[0]


def integrate_imu(
    imu: IMUData,
    gravity_world: Sequence[float],
    rotation0: Rotation,
    velocity0_mps: np.ndarray,
    position0_m: np.ndarray,
) -> tuple[Rotation, np.ndarray, np.ndarray]:
    """Strapdown integration of consecutive samples: orientations, velocities (m/s), positions (m).

    The inverse of the synthesis, for checks: ``R_{k+1} = R_k exp(dt (w_k + w_{k+1}) / 2)``, world acceleration
    ``R_k f_k + g``, trapezoidal velocity and position. Starts from ``R_wc``, velocity and position at the first
    sample; returns (N,) rotations and (N, 3) arrays. The samples must be gap-free.
    """
    t = imu.timestamps_s
    dt = np.diff(t)
    gyro_mid = 0.5 * (imu.gyro_radps[1:] + imu.gyro_radps[:-1])
    steps = Rotation.from_rotvec(gyro_mid * dt[:, None])
    quats = np.empty((len(t), 4))
    r = rotation0
    quats[0] = r.as_quat()
    for k, step in enumerate(steps):
        r = r * step
        quats[k + 1] = r.as_quat()
    rotations = Rotation.from_quat(quats)
    accel_w = rotations.apply(imu.accel_mps2) + np.asarray(gravity_world, dtype=np.float64)
    velocity = np.asarray(velocity0_mps, dtype=np.float64) + np.concatenate(
        [np.zeros((1, 3)), np.cumsum(0.5 * (accel_w[1:] + accel_w[:-1]) * dt[:, None], axis=0)]
    )
    position = np.asarray(position0_m, dtype=np.float64) + np.concatenate(
        [np.zeros((1, 3)), np.cumsum(0.5 * (velocity[1:] + velocity[:-1]) * dt[:, None], axis=0)]
    )
    return rotations, velocity, position


# --------------------------------------------------------------------------------------------------------
# Edge: a sequence folder's groundtruth.txt -> imu.txt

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


def write_sequence_imu(sequence_dir: str | os.PathLike, config: IMUConfig) -> SequenceIMUSummary:
    """Synthesise ``imu.txt`` from ``groundtruth.txt`` in ``sequence_dir`` (atomically; same config, same bytes).

    The noise generator is :func:`sequence_rng` of ``config.seed`` and the sequence's name.
    """
    from paper_repro.tum.files import read_groundtruth, write_imu

    folder = Path(sequence_dir)
    gt_path = folder / GROUNDTRUTH_FILE
    trajectory = read_groundtruth(gt_path)
    name = sequence_name(folder)
    imu = synthesize_imu(trajectory, config, sequence_rng(config.seed, name), source=str(gt_path))
    n_runs = len(gap_free_segments(imu.timestamps_s, 1.5 / config.rate_hz))
    header = [
        f"IMU synthesised by paper_repro from {GROUNDTRUTH_FILE} of {name}",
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
