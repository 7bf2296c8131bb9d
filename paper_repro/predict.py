"""Running a trained pose network over a whole test sequence and writing its trajectory.

The estimate covers every 10 Hz frame with colour and depth (issue 14: TUM scores an estimate of the whole
sequence at the frames that have ground truth; ground truth enters only the targets and the scoring). The
sequence's frame pairs are cut into windows of the training length that cover every pair exactly once
(:meth:`paper_repro.data.SequenceSamples.cover_windows`); the predicted relative poses are integrated from the
identity at the first frame (no ground truth enters the estimate) and written as a TUM trajectory at the frame
stamps to ``results/<experiment>/trajectories/<split>/<sequence>/<method>.txt``. The visual networks run
straight through ground-truth gaps; only where the image stream itself breaks does the estimate hold its pose.

The IMU networks (imu, fused) where the ground truth, hence the synthesised IMU, has a gap: gaps up to
``imu.bridge_max_gap_s`` get IMU synthesised from the motion interpolated across them
(:func:`paper_repro.imu.bridge_gaps`); the pairs still without IMU are handed to the split's rgbd network
(``fallback_model``). What was bridged and handed over is written to a sidecar ``<method>.coverage.json`` and
summarised in the trajectory's header.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from pathlib import Path

import numpy as np

from paper_repro import geometry
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.paths import method_name, trajectory_dir
from paper_repro.tum.files import Trajectory, write_trajectory


def trajectory_from_relative(
    frame_stamps_s: np.ndarray, pair_first: np.ndarray, rel_vectors: np.ndarray, rotation: str
) -> Trajectory:
    """Integrate per-pair 6-vectors into a trajectory over all frames (identity across chain breaks)."""
    rel = np.tile(np.eye(4), (len(frame_stamps_s) - 1, 1, 1))
    rel[pair_first] = geometry.vector_to_pose(rel_vectors, rotation)
    return Trajectory.from_poses(frame_stamps_s, geometry.integrate_relative(rel))


def predict_relative(
    model, source, samples_index: int, window: int, batch_size: int, pairs: np.ndarray | None = None
) -> np.ndarray:
    """(P, 6) predicted relative-pose vectors for every pair of one sequence (or the pairs of the mask ``pairs``;
    the others are NaN)."""
    samples = source.samples[samples_index]
    out = np.full((samples.n_pairs, 6), np.nan)
    wanted = np.ones(samples.n_pairs, dtype=bool) if pairs is None else np.asarray(pairs, dtype=bool)
    by_length: dict[int, list[tuple[int, int]]] = {}
    for start, length, new in samples.cover_windows(window, wanted):
        by_length.setdefault(length, []).append((start, new))
    for length, group in by_length.items():
        for b in range(0, len(group), batch_size):
            chunk = group[b : b + batch_size]
            arrays = [source.window_arrays(samples_index, start, length) for start, _ in chunk]
            inputs = {k: np.stack([a[k] for a in arrays]).astype(np.float32) for k in source.inputs}
            pred = np.asarray(model(inputs, training=False), dtype=np.float64)
            for (start, new), p in zip(chunk, pred, strict=True):
                out[start + length - new : start + length] = p[length - new :]
    if np.isnan(out[wanted]).any():
        raise AssertionError("cover_windows left pairs without a prediction")
    return out


def sequence_source(cfg: ExperimentConfig, sequence: str, modality: str):
    """A one-sequence :class:`~paper_repro.data.WindowSource` over every 10 Hz frame, with the inputs of
    ``modality`` (frames cached; the IMU bridged, :func:`paper_repro.data.load_prediction_samples`)."""
    from paper_repro.modalities import MODALITY_INPUTS
    from paper_repro.tum.layout import sequence_dir

    return prediction_source(cfg, sequence_dir(cfg.data.root, sequence), MODALITY_INPUTS[modality], sequence)


def prediction_source(cfg: ExperimentConfig, folder: Path, inputs: tuple[str, ...], name: str):
    from paper_repro import data

    samples = data.load_prediction_samples(folder, cfg, name=name, with_imu="imu" in inputs)
    pre = data.Preprocessing.from_config(cfg)
    cache = data.build_frame_cache(samples, pre, cfg.data.cache_dir) if {"rgb", "depth"} & set(inputs) else None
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
    from paper_repro import data
    from paper_repro.modalities import MODALITY_INPUTS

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
        inputs = MODALITY_INPUTS["rgbd"]
        cache = source.caches[0]
        if cache is None:
            cache = data.build_frame_cache(samples, data.Preprocessing.from_config(cfg), cfg.data.cache_dir)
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


def coverage_path(trajectory_path: str | os.PathLike) -> Path:
    """The sidecar beside a trajectory: ``<method>.coverage.json`` (what was bridged and handed over)."""
    path = Path(trajectory_path)
    return path.with_name(f"{path.stem}.coverage.json")


def write_prediction(path: Path, prediction: SequencePrediction, header: list[str]) -> None:
    """The trajectory (TUM format, header plus coverage summary) and its coverage sidecar."""
    from paper_repro.atomic import atomic_write_text

    sidecar = coverage_path(path)
    coverage = {**prediction.coverage, "sidecar": sidecar.name, "trajectory": path.name}
    prediction = dataclasses.replace(prediction, coverage=coverage)
    write_trajectory(path, prediction.trajectory, header=[*header, *prediction.header_lines()])
    atomic_write_text(sidecar, json.dumps(coverage, indent=1) + "\n")


def inference_policy(model, requested: str) -> str:
    """The dtype policy to predict under: ``requested``, or the model's own for ``"trained"``.

    A Keras policy (``float32``, ``mixed_bfloat16``, ``mixed_float16``) recomputes the same float32 weights
    under it; ``"bfloat16"`` casts them once into an :class:`~paper_repro.models.InferenceNetwork` with
    bfloat16 weights (:func:`inference_model`).
    """
    from paper_repro.models import DTYPE_POLICIES, INFERENCE_POLICIES

    if requested == "trained":
        return model.dtype_policy.name
    if requested not in DTYPE_POLICIES + INFERENCE_POLICIES:
        raise PaperReproError(
            f'predict.dtype_policy must be "trained" or one of {", ".join(DTYPE_POLICIES + INFERENCE_POLICIES)}; '
            f"got {requested!r}"
        )
    return requested


def inference_model(model, policy: str):
    """``model`` to predict with under ``policy`` (from :func:`inference_policy`): the model itself under its own
    policy, a copy under another Keras policy, or, for ``"bfloat16"``, an
    :class:`~paper_repro.models.InferenceNetwork` holding the weights cast once (called like the model, the
    same windows, the same function in bfloat16 arithmetic)."""
    from paper_repro.models import INFERENCE_POLICIES, InferenceNetwork, with_dtype_policy

    if policy in INFERENCE_POLICIES:
        return InferenceNetwork(model, policy)
    if policy != model.dtype_policy.name:
        return with_dtype_policy(model, policy)
    return model


def stream_relative(network, source, samples_index: int, window: int, pairs: np.ndarray | None = None) -> np.ndarray:
    """:func:`predict_relative`'s result computed in the streaming mode, one frame pair per call.

    ``network`` is an :class:`~paper_repro.models.InferenceNetwork`. The state is reset at the first pair of each
    of prediction's windows (:meth:`~paper_repro.data.SequenceSamples.cover_windows`), so the poses are those of
    :func:`predict_relative` (to float32 rounding): a stream that resets every ``window`` pairs, except that
    a segment's last window, moved back to end on the segment's last pair, is streamed again from its start.
    """
    from paper_repro.models import StreamingOdometry

    samples = source.samples[samples_index]
    out = np.full((samples.n_pairs, 6), np.nan)
    wanted = np.ones(samples.n_pairs, dtype=bool) if pairs is None else np.asarray(pairs, dtype=bool)
    stream = StreamingOdometry(network)
    for start, length, new in samples.cover_windows(window, wanted):
        arrays = source.window_arrays(samples_index, start, length)
        stream.reset()
        for t in range(length):
            pose = stream({k: np.asarray(arrays[k][t : t + 1], dtype=np.float32) for k in source.inputs})
            if t >= length - new:
                out[start + t] = pose[0]
    if np.isnan(out[wanted]).any():
        raise AssertionError("cover_windows left pairs without a prediction")
    return out


@dataclasses.dataclass(frozen=True)
class PredictResult:
    trajectory_path: Path
    n_frames: int


def predict(
    cfg: ExperimentConfig, split: str, sequence: str, modality: str, *, seed: int | None = None
) -> PredictResult:
    """Predict one test sequence with the trained model of (split, modality, seed)."""
    from paper_repro.atomic import sha256_file
    from paper_repro.modalities import check_modality
    from paper_repro.train import load_trained
    from paper_repro.weights import trained_model_path

    check_modality(modality)
    split_cfg = cfg.split(split)
    if sequence not in split_cfg.test:
        raise PaperReproError(
            f"sequence {sequence!r} is not a test sequence of split {split!r}; expected one of: "
            f"{', '.join(split_cfg.test)}"
        )
    seed = cfg.train.seeds[0] if seed is None else seed
    model = load_trained(cfg, split, modality, seed)
    policy = inference_policy(model, cfg.predict.dtype_policy)
    model = inference_model(model, policy)
    source = sequence_source(cfg, sequence, modality)
    fallback, fallback_name = None, ""
    if pairs_without_imu(source).any():
        fallback = load_trained(cfg, split, "rgbd", seed)
        fp = trained_model_path(cfg, split, "rgbd", seed)
        fallback_name = f"the rgbd network {fp} (sha256 {sha256_file(fp)})"
    prediction = predict_sequence(cfg, model, source, fallback, fallback_name)
    traj = prediction.trajectory
    path = trajectory_dir(cfg, split, sequence) / f"{method_name(modality, seed)}.txt"
    mp = trained_model_path(cfg, split, modality, seed)
    write_prediction(
        path,
        prediction,
        [
            f"estimated trajectory of {sequence} by the {modality} network (seed {seed}), experiment {cfg.name}",
            f"model {mp} sha256 {sha256_file(mp)}",
            f"data source {cfg.data.source}",
            f"inference dtype policy {policy}",
        ],
    )
    print(f"wrote {path} ({len(traj)} poses)", file=sys.stderr)
    return PredictResult(path, len(traj))


# --------------------------------------------------------------------------------------------------------
# Any trained network on any TUM-layout folder


def load_model_file(path: str | os.PathLike):
    """A trained :class:`~paper_repro.models.OdometryModel` from a ``.keras`` file, or a one-line error."""
    import keras

    import paper_repro.models  # noqa: F401  (registers the kit's layers for load_model)
    from paper_repro.models import OdometryModel

    path = Path(path)
    if not path.is_file():
        raise PaperReproError(f"{path}: no such model file")
    try:
        model = keras.models.load_model(path, compile=False)
    except Exception as e:  # Keras raises ValueError, OSError, zipfile errors ... for a file that is not a model
        raise PaperReproError(f"{path}: not a Keras model saved by paper_repro ({type(e).__name__}: {e})") from None
    if not isinstance(model, OdometryModel):
        raise PaperReproError(f"{path}: a Keras model, but not a paper_repro odometry network ({type(model).__name__})")
    return model


def model_config_path(model_file: str | os.PathLike) -> Path:
    """The resolved experiment config written beside a trained model (``config.toml`` of its run folder)."""
    return Path(model_file).parent / "config.toml"


def run_odometry(
    model_file: str | os.PathLike,
    sequence_folder: str | os.PathLike,
    out: str | os.PathLike,
    *,
    config_file: str | os.PathLike | None = None,
    overrides: tuple[str, ...] = (),
    fallback_model_file: str | os.PathLike | None = None,
) -> PredictResult:
    """Run a trained network over any TUM-layout folder and write its trajectory (TUM format) to ``out``.

    Settings (image size, frame rate, IMU rate, window, rotation parameterisation, inference policy, IMU bridging)
    come from ``config_file``, by default the ``config.toml`` saved beside the model. The folder needs ``rgb.txt``
    and ``depth.txt``; every 10 Hz frame with colour and depth is estimated. The imu and fused networks also need
    ``imu.txt`` (and ``groundtruth.txt`` to bridge its short gaps); pairs with no IMU are estimated by
    ``fallback_model_file`` (an rgbd network), or refused with a one-line error without one. Frames must be
    640x480, as TUM's (and the kit's synthetic ones) are. A ``<out stem>.coverage.json`` sidecar records what was
    bridged and handed over.
    """
    from paper_repro import data
    from paper_repro.atomic import sha256_file
    from paper_repro.config import load_experiment

    model_file, folder = Path(model_file), Path(sequence_folder)
    config_file = Path(config_file) if config_file is not None else model_config_path(model_file)
    if not config_file.is_file():
        raise PaperReproError(
            f"{config_file}: no experiment config beside the model; "
            "pass --experiment with the config it was trained with"
        )
    cfg = load_experiment(config_file, overrides)
    model = load_model_file(model_file)
    fallback = load_model_file(fallback_model_file) if fallback_model_file is not None else None
    for m, f in ((model, model_file), (fallback, fallback_model_file)):
        if m is not None and (m.image_height, m.image_width) != (cfg.data.image_height, cfg.data.image_width):
            raise PaperReproError(
                f"{f}: built for {m.image_width}x{m.image_height} frames, but {config_file} preprocesses "
                f"to {cfg.data.image_width}x{cfg.data.image_height}; use the config the model was trained with"
            )
    if fallback is not None and fallback.modality != "rgbd":
        raise PaperReproError(
            f"{fallback_model_file}: a {fallback.modality} network; expected an rgbd network as the fallback"
        )
    if not folder.is_dir():
        raise PaperReproError(f"{folder}: no such sequence folder")
    if "imu" in model.input_names and not (folder / "imu.txt").is_file():
        raise PaperReproError(
            f"{folder / 'imu.txt'}: missing; the {model.modality} network reads the IMU "
            f"(synthesise it with `paper-repro imu {folder}`)"
        )
    samples = data.load_prediction_samples(folder, cfg, name=folder.name, with_imu="imu" in model.input_names)
    cache = None
    needs_frames = {"rgb", "depth"} & set(model.input_names)
    if needs_frames or (fallback is not None and "imu" in model.input_names and not samples.pair_has_imu.all()):
        cache = data.build_frame_cache(samples, data.Preprocessing.from_config(cfg), cfg.data.cache_dir)
    source = data.WindowSource([samples], [cache if needs_frames else None], cfg.train.window, model.input_names)
    policy = inference_policy(model, cfg.predict.dtype_policy)
    model = inference_model(model, policy)
    if fallback is not None and policy != fallback.dtype_policy.name:
        fallback = inference_model(fallback, policy)
    fallback_name = f"the rgbd network {fallback_model_file}" if fallback is not None else ""
    if cache is not None and not needs_frames:
        source = dataclasses.replace(source, caches=[cache])
    prediction = predict_sequence(cfg, model, source, fallback, fallback_name)
    out = Path(out)
    write_prediction(
        out,
        prediction,
        [
            f"estimated trajectory of {folder} by the {model.modality} network {model_file}",
            f"model sha256 {sha256_file(model_file)}, config {config_file}",
            f"inference dtype policy {policy}",
        ],
    )
    print(f"wrote {out} ({len(prediction.trajectory)} poses)", file=sys.stderr)
    return PredictResult(out, len(prediction.trajectory))
