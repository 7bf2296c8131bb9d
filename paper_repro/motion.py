"""Generated camera motion: smooth, gravity-consistent hand-held and robot trajectories in TUM's convention.

The paper's training trajectories are few (fr1/360, a spin in place; fr2/360_hemisphere, a slow sweep), so a
network trained on them learns the translation that goes with *their* rotations and not translation itself.
This module draws new motions whose speeds and turn rates span the real ones (TUM hand-held: 0.05-0.45 m/s and
5-65 deg/s median; robot: 0.2-0.3 m/s, 15 deg/s), as band-limited random processes:

- ``handheld``: position = sum of random sinusoids per axis (0.05-0.6 Hz), height varying less; yaw from a
  band-limited random rate, pitch within +-25 degrees and roll within +-10 degrees, both smooth;
- ``robot``: planar, non-holonomic: the camera moves along its heading at a smoothly varying speed, the heading
  turns at a band-limited rate, the camera height is fixed, pitch and roll small (a camera on a mast).

The output is a :class:`~paper_repro.tum.files.Trajectory` of camera-to-world poses of the optical frame (x right,
y down, z forward) in a z-up world, at ``rate_hz`` (100 Hz, as TUM's mocap), stamped from ``start_stamp_s``:
exactly what rendering and IMU synthesis read from a real ``groundtruth.txt``. Everything is drawn from ``rng``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from paper_repro.config.schema import MOTION_KINDS  # synth.motions[].kind's choices (re-exported)
from paper_repro.errors import PaperReproError
from paper_repro.tum.files import Trajectory, write_trajectory

_FREQUENCIES_HZ = (0.05, 0.6)  # hand-held motion energy lies below ~1 Hz; mocap-smooth at 100 Hz
_COMPONENTS = 6  # sinusoids per channel


def _band_limited(rng: np.random.Generator, t: np.ndarray, n: int = _COMPONENTS) -> np.ndarray:
    """A smooth zero-mean random signal of unit RMS over ``t``: a sum of ``n`` random sinusoids."""
    f = rng.uniform(*_FREQUENCIES_HZ, n)
    phase = rng.uniform(0, 2 * np.pi, n)
    amp = rng.uniform(0.3, 1.0, n) / np.sqrt(f)  # more amplitude at low frequency, like real hand motion
    x = (amp[:, None] * np.sin(2 * np.pi * f[:, None] * t[None] + phase[:, None])).sum(axis=0)
    return x / max(float(np.sqrt(np.mean(x**2))), 1e-12)


def _camera_rotations(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(N, 3, 3) camera-to-world rotations: optical z along the heading (yaw about world z, pitch up), roll about it."""
    # Optical axes of a level camera looking along world +x: z_c = +x_w, x_c = -y_w, y_c = -z_w.
    level = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    world = Rotation.from_euler("ZY", np.stack([yaw, -pitch], axis=1))  # yaw about z, then pitch the nose up
    camera_roll = Rotation.from_rotvec(np.stack([np.zeros_like(roll), np.zeros_like(roll), roll], axis=1))
    return (world * Rotation.from_matrix(level) * camera_roll).as_matrix()


def _median_speed(positions: np.ndarray, rate_hz: float) -> float:
    return float(np.median(np.linalg.norm(np.diff(positions, axis=0), axis=1)) * rate_hz)


def _median_turn_rate(rotations: np.ndarray, rate_hz: float) -> float:
    r = Rotation.from_matrix(rotations)
    return float(np.median((r[:-1].inv() * r[1:]).magnitude()) * rate_hz)


def generate_motion(
    rng: np.random.Generator,
    *,
    kind: str,
    duration_s: float,
    speed_m_s: float,
    turn_rate_deg_s: float,
    rate_hz: float = 100.0,
    start_stamp_s: float = 2.0e9,
    height_m: float = 1.3,
) -> Trajectory:
    """A ``kind`` motion of ``duration_s`` whose median speed and median turn rate are the given ones.

    The turn rate is the camera's whole rotation rate for ``handheld``, and its heading's (yaw about the world's
    z) for ``robot``: the robot's small pitch and roll add to its whole rotation rate (by ~10-25 % at 15-20 deg/s).

    Raises :class:`PaperReproError` for an unknown kind or non-positive duration, speed, turn rate or rate.
    """
    if kind not in MOTION_KINDS:
        raise PaperReproError(f"motion kind must be one of {', '.join(MOTION_KINDS)}. Received: {kind!r}")
    for name, value in (
        ("duration_s", duration_s),
        ("speed_m_s", speed_m_s),
        ("turn_rate_deg_s", turn_rate_deg_s),
        ("rate_hz", rate_hz),
    ):
        if not np.isfinite(value) or value <= 0:
            raise PaperReproError(f"motion {name} must be a positive number. Received: {value!r}")
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    turn = np.radians(turn_rate_deg_s)
    if kind == "handheld":
        positions = np.stack([_band_limited(rng, t), _band_limited(rng, t), 0.4 * _band_limited(rng, t)], axis=1)
        positions *= speed_m_s / max(_median_speed(positions, rate_hz), 1e-12)
        positions[:, 2] += height_m
        yaw_rate = _band_limited(rng, t) + rng.uniform(-0.5, 0.5)  # a drift in one direction, as sweeps have
        pitch_swing = np.radians(25.0) * np.tanh(0.8 * _band_limited(rng, t))
        pitch_mean = -np.radians(rng.uniform(0, 20))  # hand-held cameras look slightly down
        roll = np.radians(10.0) * np.tanh(0.8 * _band_limited(rng, t))
        yaw = np.cumsum(yaw_rate) / rate_hz
        # Scale yaw, pitch swing and roll together until the median turn rate matches the target.
        scale = 1.0
        for _ in range(6):
            rotations = _camera_rotations(scale * yaw, pitch_mean + scale * pitch_swing, scale * roll)
            scale *= turn / max(_median_turn_rate(rotations, rate_hz), 1e-12)
        rotations = _camera_rotations(scale * yaw, pitch_mean + scale * pitch_swing, scale * roll)
    else:
        yaw_rate = _band_limited(rng, t) + rng.uniform(-0.7, 0.7)
        yaw_rate *= turn / max(float(np.median(np.abs(yaw_rate))), 1e-12)
        yaw = np.cumsum(yaw_rate) / rate_hz
        speed = speed_m_s * np.clip(1.0 + 0.5 * _band_limited(rng, t), 0.1, None)
        velocity = np.stack([speed * np.cos(yaw), speed * np.sin(yaw), np.zeros(n)], axis=1)
        positions = np.cumsum(velocity, axis=0) / rate_hz
        positions *= speed_m_s / max(_median_speed(positions, rate_hz), 1e-12)
        positions[:, 2] = height_m
        pitch = np.radians(3.0) * _band_limited(rng, t)
        roll = np.radians(2.0) * _band_limited(rng, t)
        rotations = _camera_rotations(yaw, pitch, roll)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = rotations
    poses[:, :3, 3] = positions - positions[0] * np.array([1.0, 1.0, 0.0])
    return Trajectory.from_poses(start_stamp_s + t, poses)


MOTION_RATE_HZ = 100.0  # as TUM's fr1/fr3 motion capture
MOTION_FIRST_STAMP_S = 2.0e9  # after every TUM recording (2011-2012 stamps are ~1.3e9)


def motion_path(synth_root, name: str):
    return Path(synth_root) / "motions" / f"{name}-groundtruth.txt"


def motion_trajectory(motion) -> Trajectory:
    """The trajectory of a ``[[synth.motions]]`` entry (:class:`paper_repro.config.MotionConfig`); deterministic."""
    return generate_motion(
        np.random.default_rng([motion.seed, 0x6D6F74]),
        kind=motion.kind,
        duration_s=motion.duration_s,
        speed_m_s=motion.speed_m_s,
        turn_rate_deg_s=motion.turn_rate_deg_s,
        rate_hz=MOTION_RATE_HZ,
        start_stamp_s=MOTION_FIRST_STAMP_S + 1000.0 * motion.seed,
    )


def write_motions(synth_config) -> list:
    """Write every ``synth.motions`` entry's ground truth (TUM format) under ``synth.root/motions/``."""
    written = []
    for motion in synth_config.motions:
        path = motion_path(synth_config.root, motion.name)
        header = [
            f"generated {motion.kind} motion {motion.name} (paper_repro.motion): {motion.duration_s} s, median "
            f"{motion.speed_m_s} m/s and {motion.turn_rate_deg_s} deg/s, seed {motion.seed}",
        ]
        # Deterministic: rewriting gives the same bytes, so rendered sequences along it stay valid (synth keys on
        # the trajectory's sha256), and a changed entry replaces its file.
        path.parent.mkdir(parents=True, exist_ok=True)
        write_trajectory(path, motion_trajectory(motion), header=header)
        written.append(path)
    return written
