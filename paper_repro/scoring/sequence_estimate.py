"""One sequence's estimate: every 10 Hz frame, the IMU pairs a network cannot estimate handed to a fallback,
and the coverage record written beside the trajectory (see :mod:`paper_repro.predict`)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from paper_repro import data
from paper_repro.atomic import atomic_write_text
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.modalities import network_inputs
from paper_repro.scoring.relative_poses import predict_relative, trajectory_from_relative
from paper_repro.tum.files import Trajectory, write_trajectory
from paper_repro.tum.layout import sequence_dir
from paper_repro.user_files import coverage_path


def sequence_source(cfg: ExperimentConfig, sequence: str, modality: str):
    """A one-sequence :class:`~paper_repro.data.WindowSource` over every 10 Hz frame, with the inputs of
    ``modality``'s network (frames cached; the IMU bridged, :func:`paper_repro.data.load_prediction_samples`)."""
    return prediction_source(cfg, sequence_dir(cfg.data.root, sequence), network_inputs(modality), sequence)


def prediction_source(cfg: ExperimentConfig, folder: Path, inputs: tuple[str, ...], name: str):
    """A one-sequence :class:`~paper_repro.data.WindowSource` over ``folder`` with ``inputs``."""
    samples = data.load_prediction_samples(folder, cfg, name=name, with_imu="imu" in inputs)
    cache = data.frame_cache_of(samples, cfg) if {"rgb", "depth"} & set(inputs) else None
    return data.WindowSource([samples], [cache], cfg.train.window, tuple(inputs))


def pairs_without_imu(source) -> np.ndarray:
    """(P,) bool: pairs the model of ``source`` cannot estimate, as it reads the IMU and they have none."""
    samples = source.samples[0]
    if "imu" not in source.inputs:
        return np.zeros(samples.n_pairs, dtype=bool)
    return ~samples.pair_has_imu


def _spans(stamps: np.ndarray, first: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """[[t0, t1], ...]: the time spans of the runs of consecutive masked pairs."""
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return []
    cut = np.flatnonzero(np.diff(first[idx]) != 1) + 1
    return [
        [round(float(stamps[first[r[0]]]), 6), round(float(stamps[first[r[-1]] + 1]), 6)] for r in np.split(idx, cut)
    ]


@dataclasses.dataclass(frozen=True)
class SequencePrediction:
    """A network's trajectory over every frame of a sequence, and what its coverage record says."""

    trajectory: Trajectory
    coverage: dict

    def header_lines(self) -> list[str]:
        c = self.coverage
        lines = [
            f"{c['frames']} frames at {c['frame_rate_hz']:g} Hz, every one estimated; "
            f"{c['frames_without_groundtruth']} without ground truth (estimated through the gaps, not scored); "
            f"{len(c['image_breaks_s'])} breaks in the image stream (pose held)"
        ]
        if "imu" in c:
            imu = c["imu"]
            lines.append(
                f"IMU bridged over {len(imu['bridged_gaps_s'])} ground-truth gaps up to {imu['bridge_max_gap_s']:g} s "
                f"and filled at {len(imu['filled_ends_s'])} trimmed ends ({imu['pairs_bridged']} pairs); "
                f"{imu['pairs_handed_over']} pairs without IMU estimated by {imu['handed_to'] or 'no other network'} "
                f"(spans in {c['sidecar']})"
            )
        return lines


def predict_sequence(
    cfg: ExperimentConfig, model, source, fallback_model=None, fallback_name: str = ""
) -> SequencePrediction:
    """``model``'s trajectory over the one sequence of ``source``, integrated from the identity.

    Pairs the model cannot estimate (it reads the IMU and they have none, even bridged) are estimated by
    ``fallback_model`` (an rgbd network) on the same frames; without one they raise a one-line error.
    """
    samples = source.samples[0]
    missing = pairs_without_imu(source)
    rel = predict_relative(model, source, 0, cfg.train.window, cfg.predict.batch_size, ~missing)
    if missing.any():
        spans = _spans(samples.frame_stamps_s, samples.pair_first, missing)
        if fallback_model is None:
            raise PaperReproError(
                f"{samples.folder}: {int(missing.sum())} frame pairs in {len(spans)} spans (first "
                f"{spans[0][0]:.3f}..{spans[0][1]:.3f} s) have no IMU, even with ground-truth gaps up to "
                f"imu.bridge_max_gap_s = {cfg.imu.bridge_max_gap_s:g} s bridged; expected an rgbd network to "
                "estimate them (predict uses the split's; odometry takes --fallback-model)"
            )
        inputs = tuple(fallback_model.input_names)
        cache = source.caches[0]
        if cache is None:
            cache = data.frame_cache_of(samples, cfg)
        fb_source = data.WindowSource([samples], [cache], cfg.train.window, inputs)
        rel[missing] = predict_relative(fallback_model, fb_source, 0, cfg.train.window, cfg.predict.batch_size)[missing]
    traj = trajectory_from_relative(samples.frame_stamps_s, samples.pair_first, rel, cfg.train.rotation)
    stamps, first = samples.frame_stamps_s, samples.pair_first
    breaks = np.setdiff1d(np.arange(len(stamps) - 1), first)
    coverage = {
        "sequence": str(samples.folder),
        "frames": len(stamps),
        "frame_rate_hz": cfg.data.frame_rate_hz,
        "frames_without_groundtruth": int((~samples.frame_has_groundtruth).sum()),
        "pairs": samples.n_pairs,
        "pairs_without_target": int((~samples.pair_has_target).sum()),
        "image_breaks_s": [[round(float(stamps[i]), 6), round(float(stamps[i + 1]), 6)] for i in breaks],
        "sidecar": "",
    }
    if "imu" in source.inputs:
        coverage["imu"] = {
            "bridge_max_gap_s": cfg.imu.bridge_max_gap_s,
            "bridged_gaps_s": [[round(a, 6), round(b, 6)] for a, b in samples.imu_bridged_gaps_s],
            "filled_ends_s": [[round(a, 6), round(b, 6)] for a, b in samples.imu_edges_s],
            "long_gaps_s": [[round(a, 6), round(b, 6)] for a, b in samples.imu_long_gaps_s],
            "pairs_bridged": int(samples.pair_imu_bridged.sum()),
            "bridged_pair_spans_s": _spans(stamps, first, samples.pair_imu_bridged),
            "pairs_handed_over": int(missing.sum()),
            "handed_to": fallback_name if missing.any() else "",
            "handed_over_spans_s": _spans(stamps, first, missing),
        }
    return SequencePrediction(traj, coverage)


def predicted_trajectory(cfg: ExperimentConfig, model, source, fallback_model=None) -> Trajectory:
    """``model``'s trajectory over the one sequence of ``source``, integrated from the identity."""
    return predict_sequence(cfg, model, source, fallback_model).trajectory


def write_prediction(path: Path, prediction: SequencePrediction, header: list[str]) -> None:
    """The trajectory (TUM format, header plus coverage summary) and its coverage sidecar."""
    sidecar = coverage_path(path)
    coverage = {**prediction.coverage, "sidecar": sidecar.name, "trajectory": path.name}
    prediction = dataclasses.replace(prediction, coverage=coverage)
    write_trajectory(path, prediction.trajectory, header=[*header, *prediction.header_lines()])
    atomic_write_text(sidecar, json.dumps(coverage, indent=1) + "\n")
