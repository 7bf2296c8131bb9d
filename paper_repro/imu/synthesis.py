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
:func:`~.windows.imu_window` raises :class:`~.windows.IMUWindowError` for a frame interval that reaches into a
gap (that frame pair has no complete IMU window, and mostly no ground truth to associate either). A segment with
fewer than :data:`MIN_SEGMENT_POSES` poses, or with no grid sample after trimming, is skipped; a trajectory with
no usable segment raises :class:`TrajectoryTooShortError` naming its file.
"""

from __future__ import annotations

import dataclasses
import zlib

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
