"""Does a network learn odometry or its rooms? Per-frame RPE on training, validation and test sequences.

A learned odometer can memorise the rooms it was trained in (it beats zero motion there) and fail in new ones
(it loses to zero motion there). This module measures, for a trained model and any sequences of an experiment,
the per-frame relative pose error of its predictions against the ground truth, beside zero motion's (the
motion itself): translation RMSE in metres and rotation RMSE in degrees over every frame pair.

For one frame step the TUM RPE is exactly this: with ``E = rel_gt^-1 rel_est``, ``|trans(E)| = |t_est - t_gt|``
and ``angle(E)`` the angle of ``R_gt^T R_est``. So it needs no trajectory file and no alignment.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from paper_repro import geometry
from paper_repro.scoring.relative_poses import predict_relative
from paper_repro.scoring.sequence_estimate import sequence_source
from paper_repro.scoring.trained_network import load_trained


@dataclasses.dataclass(frozen=True)
class PairRPE:
    """Per-frame RPE (RMSE over pairs) of an estimate and of zero motion on the same pairs."""

    n_pairs: int
    rpe_trans_m: float
    rpe_rot_deg: float
    zero_rpe_trans_m: float
    zero_rpe_rot_deg: float

    @property
    def beats_zero(self) -> bool:
        return self.rpe_trans_m < self.zero_rpe_trans_m and self.rpe_rot_deg < self.zero_rpe_rot_deg

    def as_dict(self) -> dict:
        return {**dataclasses.asdict(self), "beats_zero": self.beats_zero}


def pair_rpe(predicted: np.ndarray, target: np.ndarray, rotation: str) -> PairRPE:
    """RPE of (P, 6) predicted relative-pose vectors against (P, 6) targets (``rotation`` parameterisation).

    Pairs without a target (a NaN row: no ground truth at either frame) are left out; ``n_pairs`` counts the rest.
    Every pair with a target needs a finite prediction.
    """
    predicted = np.asarray(predicted, np.float64)
    target = np.asarray(target, np.float64)
    if predicted.shape != target.shape or predicted.ndim != 2 or predicted.shape[1] != 6:
        raise ValueError(f"predicted and target must both be (P, 6). Received: {predicted.shape}, {target.shape}")
    scored = np.isfinite(target).all(axis=1)
    predicted, target = predicted[scored], target[scored]
    if not np.isfinite(predicted).all():
        raise ValueError("predicted must be finite wherever target is")
    est = geometry.vector_to_pose(predicted, rotation)
    gt = geometry.vector_to_pose(target, rotation)
    err = np.einsum("nji,njk->nik", gt[:, :3, :3], est[:, :3, :3])  # R_gt^T R_est
    trans = np.linalg.norm(est[:, :3, 3] - gt[:, :3, 3], axis=1)
    angle = np.degrees(geometry.rotation_angle_rad(err))
    zero_trans = np.linalg.norm(gt[:, :3, 3], axis=1)
    zero_angle = np.degrees(geometry.rotation_angle_rad(gt[:, :3, :3]))

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")

    return PairRPE(len(target), rms(trans), rms(angle), rms(zero_trans), rms(zero_angle))


def model_rpe(cfg, model, sequence: str, modality: str, sources: dict | None = None) -> PairRPE:
    """Per-frame RPE of ``model`` on sequence ``sequence`` of ``cfg.data.root`` over the pairs with ground truth.

    ``sources``: a dict kept across calls, so that the samples, frame cache and bridged IMU of a (sequence,
    modality) are built once for all the seeds measured on it, not once per model.
    """
    sources = {} if sources is None else sources
    if (sequence, modality) not in sources:
        sources[(sequence, modality)] = sequence_source(cfg, sequence, modality)
    source = sources[(sequence, modality)]
    samples = source.samples[0]
    # An IMU network is scored on the pairs it estimates itself (the rest would be another network's work).
    own = samples.pair_has_imu if "imu" in source.inputs else np.ones(samples.n_pairs, dtype=bool)
    predicted = predict_relative(model, source, 0, cfg.train.window, cfg.predict.batch_size, own)
    return pair_rpe(predicted, np.where(own[:, None], samples.pair_targets, np.nan), cfg.train.rotation)


def split_roles(split_cfg) -> dict[str, tuple[str, ...]]:
    """The sequences of a split by role: ``train``, ``validation``, ``test``."""
    return {"train": split_cfg.train, "validation": split_cfg.validation, "test": split_cfg.test}


def generalisation_report(cfg, split: str, modality: str, seed: int, model=None, sources: dict | None = None) -> dict:
    """Per-frame RPE of one trained network on every sequence of its split, grouped by role (``sources``: see
    :func:`model_rpe`).

    Returns ``{"split", "modality", "seed", "roles": {role: {sequence: PairRPE.as_dict()}}}``.
    """
    model = load_trained(cfg, split, modality, seed) if model is None else model
    roles = {
        role: {name: model_rpe(cfg, model, name, modality, sources).as_dict() for name in names}
        for role, names in split_roles(cfg.split(split)).items()
    }
    return {"split": split, "modality": modality, "seed": seed, "roles": roles}
