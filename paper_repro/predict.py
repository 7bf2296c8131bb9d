"""Running a trained pose network over a whole test sequence and writing its trajectory.

The sequence's frame pairs are cut into windows of the training length that cover every pair exactly
once (:meth:`paper_repro.data.SequenceSamples.cover_windows`); the predicted relative poses are integrated
from the identity at the first frame (no ground truth enters the estimate) and written as a TUM trajectory
at the frame stamps to ``results/<experiment>/trajectories/<split>/<sequence>/<method>.txt``. Where the
frame chain breaks (a hole in the data) the estimate holds its pose across the hole.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

import numpy as np

from paper_repro import geometry
from paper_repro.config import ExperimentConfig
from paper_repro.errors import PaperReproError
from paper_repro.tum.files import Trajectory, write_trajectory


def trajectory_dir(cfg: ExperimentConfig, split: str, sequence: str) -> Path:
    return Path(cfg.predict.results_root) / cfg.name / "trajectories" / split / sequence


def method_name(modality: str, seed: int) -> str:
    return f"{modality}-seed{seed}"


def trajectory_from_relative(
    frame_stamps_s: np.ndarray, pair_first: np.ndarray, rel_vectors: np.ndarray, rotation: str
) -> Trajectory:
    """Integrate per-pair 6-vectors into a trajectory over all frames (identity across chain breaks)."""
    rel = np.tile(np.eye(4), (len(frame_stamps_s) - 1, 1, 1))
    rel[pair_first] = geometry.vector_to_pose(rel_vectors, rotation)
    return Trajectory.from_poses(frame_stamps_s, geometry.integrate_relative(rel))


def predict_relative(model, source, samples_index: int, window: int, batch_size: int) -> np.ndarray:
    """(P, 6) predicted relative-pose vectors for every pair of one sequence."""
    samples = source.samples[samples_index]
    out = np.full((samples.n_pairs, 6), np.nan)
    by_length: dict[int, list[tuple[int, int]]] = {}
    for start, length, new in samples.cover_windows(window):
        by_length.setdefault(length, []).append((start, new))
    for length, group in by_length.items():
        for b in range(0, len(group), batch_size):
            chunk = group[b : b + batch_size]
            arrays = [source.window_arrays(samples_index, start, length) for start, _ in chunk]
            inputs = {k: np.stack([a[k] for a in arrays]).astype(np.float32) for k in source.inputs}
            pred = np.asarray(model(inputs, training=False), dtype=np.float64)
            for (start, new), p in zip(chunk, pred, strict=True):
                out[start + length - new : start + length] = p[length - new :]
    if np.isnan(out).any():
        raise AssertionError("cover_windows left pairs without a prediction")
    return out


def sequence_source(cfg: ExperimentConfig, sequence: str, modality: str):
    """A one-sequence :class:`~paper_repro.data.WindowSource` with the inputs of ``modality`` (frames cached)."""
    from paper_repro import data
    from paper_repro.modalities import MODALITY_INPUTS
    from paper_repro.tum.layout import sequence_dir

    samples = data.load_sequence_samples(sequence_dir(cfg.data.root, sequence), cfg, name=sequence)
    inputs = MODALITY_INPUTS[modality]
    pre = data.Preprocessing.from_config(cfg)
    cache = data.build_frame_cache(samples, pre, cfg.data.cache_dir) if {"rgb", "depth"} & set(inputs) else None
    return data.WindowSource([samples], [cache], cfg.train.window, inputs)


def predicted_trajectory(cfg: ExperimentConfig, model, source) -> Trajectory:
    """``model``'s trajectory over the one sequence of ``source``, integrated from the identity."""
    samples = source.samples[0]
    rel = predict_relative(model, source, 0, cfg.train.window, cfg.predict.batch_size)
    return trajectory_from_relative(samples.frame_stamps_s, samples.pair_first, rel, cfg.train.rotation)


def inference_policy(model, requested: str) -> str:
    """The dtype policy to predict under: ``requested``, or the model's own for ``"trained"``."""
    from paper_repro.models import DTYPE_POLICIES

    if requested == "trained":
        return model.dtype_policy.name
    if requested not in DTYPE_POLICIES:
        raise PaperReproError(
            f'predict.dtype_policy must be "trained" or one of {", ".join(DTYPE_POLICIES)}; got {requested!r}'
        )
    return requested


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
    from paper_repro.models import with_dtype_policy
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
    if policy != model.dtype_policy.name:
        model = with_dtype_policy(model, policy)
    traj = predicted_trajectory(cfg, model, sequence_source(cfg, sequence, modality))
    path = trajectory_dir(cfg, split, sequence) / f"{method_name(modality, seed)}.txt"
    mp = trained_model_path(cfg, split, modality, seed)
    write_trajectory(
        path,
        traj,
        header=[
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
) -> PredictResult:
    """Run a trained network over any TUM-layout folder and write its trajectory (TUM format) to ``out``.

    Settings (image size, frame rate, IMU rate, window, rotation parameterisation, inference policy) come from
    ``config_file``, by default the ``config.toml`` saved beside the model. The folder needs ``rgb.txt``,
    ``depth.txt``, ``groundtruth.txt`` (for the frames' IMU and the targets' coverage) and, for the imu and fused
    networks, ``imu.txt``. Frames must be 640x480, as TUM's (and the kit's synthetic ones) are.
    """
    from paper_repro import data
    from paper_repro.atomic import sha256_file
    from paper_repro.config import load_experiment
    from paper_repro.models import with_dtype_policy

    model_file, folder = Path(model_file), Path(sequence_folder)
    config_file = Path(config_file) if config_file is not None else model_config_path(model_file)
    if not config_file.is_file():
        raise PaperReproError(
            f"{config_file}: no experiment config beside the model; "
            "pass --experiment with the config it was trained with"
        )
    cfg = load_experiment(config_file, overrides)
    model = load_model_file(model_file)
    if (model.image_height, model.image_width) != (cfg.data.image_height, cfg.data.image_width):
        raise PaperReproError(
            f"{model_file}: built for {model.image_width}x{model.image_height} frames, but {config_file} preprocesses "
            f"to {cfg.data.image_width}x{cfg.data.image_height}; use the config the model was trained with"
        )
    if not folder.is_dir():
        raise PaperReproError(f"{folder}: no such sequence folder")
    if "imu" in model.input_names and not (folder / "imu.txt").is_file():
        raise PaperReproError(
            f"{folder / 'imu.txt'}: missing; the {model.modality} network reads the IMU "
            f"(synthesise it with `paper-repro imu {folder}`)"
        )
    samples = data.load_sequence_samples(folder, cfg, name=folder.name)
    cache = None
    if {"rgb", "depth"} & set(model.input_names):
        data.check_frame_size(samples)
        cache = data.build_frame_cache(samples, data.Preprocessing.from_config(cfg), cfg.data.cache_dir)
    source = data.WindowSource([samples], [cache], cfg.train.window, model.input_names)
    policy = inference_policy(model, cfg.predict.dtype_policy)
    if policy != model.dtype_policy.name:
        model = with_dtype_policy(model, policy)
    traj = predicted_trajectory(cfg, model, source)
    out = Path(out)
    write_trajectory(
        out,
        traj,
        header=[
            f"estimated trajectory of {folder} by the {model.modality} network {model_file}",
            f"model sha256 {sha256_file(model_file)}, config {config_file}",
            f"inference dtype policy {policy}",
        ],
    )
    print(f"wrote {out} ({len(traj)} poses)", file=sys.stderr)
    return PredictResult(out, len(traj))
