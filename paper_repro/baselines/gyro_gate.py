"""The gyro gate of the classical baseline ``flow_depth_gyro`` (``baseline.gyro_gate_deg``): each pair's
least-squares motion checked against the gyro (until issue 41 also the fused network's gate on its motion prior,
``model.prior_gyro_gate_deg``: a removed variant, in git history).

The least-squares motion (:mod:`paper_repro.baselines.least_squares`; "prior" below, its name when networks
corrected it) is accurate on almost every pair, but on a few fast ones its flow breaks and it is off by decimetres
and tens of degrees. The gyro sees most such failures: the rotation its samples give for a pair disagrees with a
good prior by the gyro's own error (about 1.5 deg per 10 Hz pair at sigma 0.5 rad/s), and with a failed one by
10-30 deg (``results/study/selection/README.md``, row ``prior_gyro``). The gate flags a pair whose prior's rotation
is more than the threshold from the gyro's and puts in its place the gyro's rotation and the translation of its
nearest unflagged neighbours (constant velocity across the 0.1 s steps between them).
Pure numpy.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from paper_repro.imu import chained_gyro

GYRO_CHANNELS = slice(3, 6)  # [accel m/s^2, gyro rad/s] per IMU sample


def gyro_rotvecs(pair_imu: np.ndarray, pair_dt_s: np.ndarray) -> np.ndarray:
    """(P, 3) rotation vector (rad) of each pair from its (P, S, 6) IMU samples alone: the S gyro samples, each
    held for ``pair_dt_s / S``, chained in time order (:func:`paper_repro.imu.chained_gyro`). NaN rows where a
    pair has no (finite) samples."""
    imu = np.asarray(pair_imu, dtype=np.float64)
    out = np.full((len(imu), 3), np.nan)
    ok = np.isfinite(imu).all(axis=(1, 2)) & np.isfinite(pair_dt_s)
    if ok.any():
        dt = np.asarray(pair_dt_s, dtype=np.float64)[ok] / imu.shape[1]
        out[ok] = chained_gyro(imu[ok][:, :, GYRO_CHANNELS], dt).as_rotvec()
    return out


def gyro_disagreement_deg(prior: np.ndarray, gyro_rotvec: np.ndarray) -> np.ndarray:
    """(N,) angle (deg) between each prior's rotation (columns 3:6, rotation vector) and the gyro's; NaN where the
    gyro has none."""
    out = np.full(len(prior), np.nan)
    ok = np.isfinite(gyro_rotvec).all(axis=1)
    if ok.any():
        relative = Rotation.from_rotvec(gyro_rotvec[ok]).inv() * Rotation.from_rotvec(np.asarray(prior)[ok, 3:6])
        out[ok] = np.degrees(relative.magnitude())
    return out


def check_links(contiguous: np.ndarray, n: int) -> np.ndarray:
    """``contiguous`` as a bool array, checked to hold one entry per neighbouring pair of ``n`` pairs."""
    contiguous = np.asarray(contiguous, dtype=bool)
    if contiguous.shape != (max(n - 1, 0),):
        raise ValueError(f"contiguous needs one entry per neighbouring pair ({n - 1}). Received: {contiguous.shape}")
    return contiguous


def segment_links(frame_segment: np.ndarray, n: int) -> np.ndarray:
    """(n - 1,) whether frame pairs k and k + 1 (frames k..k + 2) lie in one gap-free segment: the
    ``contiguous`` of the first ``n`` frame pairs of a sequence with these frame segment ids."""
    segment = np.asarray(frame_segment)
    in_segment = segment[1 : n + 1] == segment[:n]  # frame pair k lies in one segment
    return in_segment[:-1] & in_segment[1:]


def gate_priors(
    prior: np.ndarray, gyro_rotvec: np.ndarray, threshold_deg: float, contiguous: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(gated prior, flagged): the (N, 6) priors ``[t (m), rotation vector (rad)]`` of N consecutive frame pairs
    with every pair whose rotation is more than ``threshold_deg`` from the gyro's (``gyro_rotvec``, (N, 3), NaN
    rows are never flagged) replaced by the gyro's rotation and the translation interpolated, by pair index,
    between the nearest unflagged pairs before and after it in its run of neighbours (the one there is, at a run's
    end; its own where there is none). ``contiguous``: (N - 1,) whether pairs i and i + 1 are neighbours (one
    gap-free segment, consecutive frames). ``threshold_deg <= 0`` flags nothing. Same dtype out."""
    prior = np.asarray(prior)
    n = len(prior)
    contiguous = check_links(contiguous, n)
    flagged = np.zeros(n, dtype=bool)
    if threshold_deg <= 0 or n == 0:
        return prior.copy(), flagged
    disagreement = gyro_disagreement_deg(prior, gyro_rotvec)
    flagged = np.nan_to_num(disagreement, nan=0.0) > threshold_deg
    gated = prior.astype(np.float64)
    run = np.concatenate([[0], np.cumsum(~contiguous)])  # run id of each pair
    for i in np.flatnonzero(flagged):
        members = np.flatnonzero((run == run[i]) & ~flagged)
        before, after = members[members < i], members[members > i]
        if len(before) and len(after):
            a, b = before[-1], after[0]
            w = (i - a) / (b - a)
            gated[i, :3] = (1 - w) * prior[a, :3] + w * prior[b, :3]
        elif len(before) or len(after):
            gated[i, :3] = prior[before[-1] if len(before) else after[0], :3]
        gated[i, 3:6] = gyro_rotvec[i]
    return gated.astype(prior.dtype), flagged


def sequence_gate(
    frame_stamps_s: np.ndarray,
    frame_segment: np.ndarray,
    pair_first: np.ndarray,
    pair_imu: np.ndarray,
    prior: np.ndarray,
    threshold_deg: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`gate_priors` of a sequence's (F - 1, 6) priors of consecutive frames, each frame pair ``k`` (frames
    ``k``, ``k + 1``) checked against the gyro of the sample pair whose ``pair_first`` is ``k`` (its ``pair_imu``);
    frame pairs without one are never flagged. Neighbours are frame pairs inside one segment."""
    stamps = np.asarray(frame_stamps_s, dtype=np.float64)
    n = len(prior)
    first = np.asarray(pair_first, dtype=np.int64)
    gyro = np.full((n, 3), np.nan)
    gyro[first] = gyro_rotvecs(pair_imu, stamps[first + 1] - stamps[first])
    return gate_priors(prior, gyro, threshold_deg, segment_links(frame_segment, n))
