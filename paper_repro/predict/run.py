"""The library side of ``paper-repro predict`` (trained runs over the split's test sequences) and ``odometry``
(one network file over any TUM-layout folder)."""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Sequence
from pathlib import Path

import keras

from paper_repro import data
from paper_repro.atomic import sha256_file
from paper_repro.config import ExperimentConfig, load_experiment
from paper_repro.errors import PaperReproError
from paper_repro.memory import release_memory
from paper_repro.methods import network_description, read_network_config
from paper_repro.modalities import MODALITIES, check_modality
from paper_repro.models import OdometryModel  # importing paper_repro.models registers its layers for load_model
from paper_repro.paths import calibrated_method, method_name, trajectory_dir
from paper_repro.scoring.gains import calibrated_trajectory, read_model_calibration
from paper_repro.scoring.relative_poses import inference_model, inference_policy
from paper_repro.scoring.sequence_estimate import (
    SequencePrediction,
    pairs_without_imu,
    predict_sequence,
    prediction_source,
    write_prediction,
)
from paper_repro.scoring.shipped_weights import trained_model_path
from paper_repro.scoring.trained_network import load_trained
from paper_repro.tum.layout import sequence_dir
from paper_repro.user_files import MODEL_CONFIG, ODOMETRY_MARK, check_odometry_output

_logger = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class PredictResult:
    """Where one sequence's estimated trajectory was written, and its number of poses."""

    trajectory_path: Path
    n_frames: int


def split_prediction(
    cfg: ExperimentConfig, split: str, sequence: str, modality: str, seed: int
) -> tuple[SequencePrediction, str]:
    """(the :class:`SequencePrediction`, the dtype policy): the trained network of (split, modality, seed) over any
    sequence of ``cfg.data.root``, the pairs without IMU handed to the split's rgbd network of that seed."""
    model = load_trained(cfg, split, modality, seed)
    policy = inference_policy(model, cfg.predict.dtype_policy)
    model = inference_model(model, policy)
    folder = sequence_dir(cfg.data.root, sequence)
    source = prediction_source(cfg, folder, tuple(model.input_names), sequence)
    fallback, fallback_name = None, ""
    if pairs_without_imu(source).any():
        fallback = load_trained(cfg, split, "rgbd", seed)
        fp = trained_model_path(cfg, split, "rgbd", seed)
        fallback_name = f"the rgbd network {fp} (sha256 {sha256_file(fp)})"
    return predict_sequence(cfg, model, source, fallback, fallback_name), policy


def predict(
    cfg: ExperimentConfig, split: str, sequence: str, modality: str, *, seed: int | None = None
) -> PredictResult:
    """Predict one test sequence with the trained model of (split, modality, seed), and, for a modality of
    ``calibrate.modalities``, write its calibrated trajectory beside it (method ``<modality>_cal``)."""
    check_modality(modality)
    split_cfg = cfg.split(split)
    if sequence not in split_cfg.test:
        raise PaperReproError(
            f"sequence {sequence!r} is not a test sequence of split {split!r}; expected one of: "
            f"{', '.join(split_cfg.test)}"
        )
    seed = cfg.train.seeds[0] if seed is None else seed
    prediction, policy = split_prediction(cfg, split, sequence, modality, seed)
    traj = prediction.trajectory
    path = trajectory_dir(cfg, split, sequence) / f"{method_name(modality, seed)}.txt"
    mp = trained_model_path(cfg, split, modality, seed)
    model_sha = sha256_file(mp)
    source_lines = [f"data source {cfg.data.source}", f"inference dtype policy {policy}"]
    of = f"of {sequence} by the {modality} network (seed {seed}), experiment {cfg.name}"
    what = network_description(modality, read_network_config(model_config_path(mp)))
    source_lines = [what, *source_lines]
    write_prediction(path, prediction, [f"estimated trajectory {of}", f"model {mp} sha256 {model_sha}", *source_lines])
    _logger.info(f"wrote {path} ({len(traj)} poses)")
    if modality in cfg.calibrate.modalities:
        calibration, line = read_model_calibration(
            mp,
            model_sha,
            f"calibrate.modalities lists {modality!r}, so fit its gains on the validation sequences first: "
            f"`paper-repro calibrate --experiment <config> --split {split}` (make calibrate)",
        )
        cal_path = path.with_name(f"{method_name(calibrated_method(modality), seed)}.txt")
        write_prediction(
            cal_path,
            dataclasses.replace(prediction, trajectory=calibrated_trajectory(traj, calibration.gains)),
            [f"calibrated trajectory {of}", f"model {mp} sha256 {model_sha}", line, *source_lines],
        )
        _logger.info(f"wrote {cal_path} ({len(traj)} poses, calibrated)")
    return PredictResult(path, len(traj))


def predict_trained(
    cfg: ExperimentConfig,
    splits: Sequence[str],
    seeds: Sequence[int],
    *,
    sequences: Sequence[str] = (),
    modalities: Sequence[str] = (),
) -> list[PredictResult]:
    """:func:`predict` for every split, test sequence (or ``sequences``), seed and modality (or ``modalities``).

    Without ``modalities``, every modality with a trained model is predicted and the others are skipped; with
    them, a missing model is an error. Raises when no trained model was found at all.
    """
    for m in modalities:
        check_modality(m)
    results = []
    for split in splits:
        for sequence in sequences or cfg.split(split).test:
            for seed in seeds:
                for modality in modalities or MODALITIES:
                    if not modalities and not trained_model_path(cfg, split, modality, seed).is_file():
                        continue
                    results.append(predict(cfg, split, sequence, modality, seed=seed))
                    release_memory()
    if not results:
        raise PaperReproError(f"no trained model found under {cfg.train.runs_root}/{cfg.name}/; train first")
    return results


# --------------------------------------------------------------------------------------------------------
# Any trained network on any TUM-layout folder


def load_model_file(path: str | os.PathLike):
    """A trained :class:`~paper_repro.models.OdometryModel` from a ``.keras`` file, or a one-line error."""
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
    return Path(model_file).parent / MODEL_CONFIG


def _with_cache_dir(
    cfg: ExperimentConfig,
    overrides: Sequence[str],
    cache_dir: str | os.PathLike | None,
    default_cache_dir: str | os.PathLike | None,
) -> ExperimentConfig:
    """``cfg`` with the frame cache of :func:`run_odometry`'s rule (``--set data.cache_dir`` first, then
    ``cache_dir``, an absolute ``data.cache_dir``, ``default_cache_dir``)."""
    if any(o.partition("=")[0].strip() == "data.cache_dir" for o in overrides):
        return cfg
    chosen = cache_dir
    if chosen is None and not Path(cfg.data.cache_dir).is_absolute():
        chosen = default_cache_dir
    if chosen is None:
        return cfg
    return dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, cache_dir=os.fspath(chosen)))


def run_odometry(
    model_file: str | os.PathLike,
    sequence_folder: str | os.PathLike,
    out: str | os.PathLike,
    *,
    config_file: str | os.PathLike | None = None,
    overrides: tuple[str, ...] = (),
    fallback_model_file: str | os.PathLike | None = None,
    calibrated: bool = False,
    force: bool = False,
    cache_dir: str | os.PathLike | None = None,
    default_cache_dir: str | os.PathLike | None = None,
) -> PredictResult:
    """Run a trained network over any TUM-layout folder and write its trajectory (TUM format) to ``out``.

    Settings (image size, frame rate, IMU rate, window, rotation parameterisation, inference policy, IMU bridging)
    come from ``config_file``, by default the ``config.toml`` saved beside the model. The folder needs ``rgb.txt``
    and ``depth.txt``; every 10 Hz frame with colour and depth is estimated. The imu and fused networks also need
    ``imu.txt`` (and ``groundtruth.txt`` to bridge its short gaps); pairs with no IMU are estimated by
    ``fallback_model_file`` (an rgbd network), or refused with a one-line error without one. Frames must be
    640x480, as TUM's (and the kit's synthetic ones) are. A ``<out stem>.coverage.json`` sidecar records what was
    bridged and handed over. With ``calibrated``, the per-pair motion is divided by the gains of the
    ``calibration.json`` beside the model (:mod:`paper_repro.scoring.gains`, fitted on validation sequences; a
    deviation, so not by default), and the header says so.

    The frame cache goes to ``cache_dir`` if given, else to the config's ``data.cache_dir`` if it is absolute, else
    to ``default_cache_dir``: a relative ``data.cache_dir`` is relative to the checkout the model was trained in,
    and would put ``./data/cache`` under whatever folder this runs from. A ``data.cache_dir`` set by ``overrides``
    wins over both.

    Before any work, ``out`` and its sidecar are checked (:mod:`paper_repro.user_files`): not a folder, not one of
    the files read (the model, its config and calibration, the sequence's lists, trajectories and frames), and, if
    they exist, written by the kit (``force`` replaces any other file that is not an input).
    """
    model_file, folder, out = Path(model_file), Path(sequence_folder), Path(out)
    if not model_file.is_file():
        raise PaperReproError(f"{model_file}: no such model file (expected a trained model.keras)")
    config_file = Path(config_file) if config_file is not None else model_config_path(model_file)
    check_odometry_output(out, model_file, folder, config_file, fallback_model_file, force=force)
    if not config_file.is_file():
        raise PaperReproError(
            f"{config_file}: no experiment config beside the model; "
            "pass --experiment with the config it was trained with"
        )
    cfg = load_experiment(config_file, overrides)
    cfg = _with_cache_dir(cfg, overrides, cache_dir, default_cache_dir)
    model = load_model_file(model_file)
    fallback = load_model_file(fallback_model_file) if fallback_model_file is not None else None
    _check_odometry_inputs(cfg, config_file, folder, model, model_file, fallback, fallback_model_file)
    source = _odometry_source(cfg, folder, model, fallback)
    policy = inference_policy(model, cfg.predict.dtype_policy)
    model = inference_model(model, policy)
    if fallback is not None and policy != fallback.dtype_policy.name:
        fallback = inference_model(fallback, policy)
    fallback_name = f"the rgbd network {fallback_model_file}" if fallback is not None else ""
    prediction = predict_sequence(cfg, model, source, fallback, fallback_name)
    model_sha = sha256_file(model_file)
    header = [
        f"{ODOMETRY_MARK}{folder} by the {model.modality} network {model_file}",
        f"model sha256 {model_sha}, config {config_file}",
        network_description(model.modality, read_network_config(config_file)),
        f"inference dtype policy {policy}",
    ]
    if calibrated:
        calibration, line = read_model_calibration(
            model_file,
            model_sha,
            "--calibrated divides by the gains kept beside the model "
            "(paper-repro calibrate fits them on the validation sequences)",
        )
        traj = calibrated_trajectory(prediction.trajectory, calibration.gains)
        prediction = dataclasses.replace(prediction, trajectory=traj)
        header.append(f"{line} (--calibrated)")
    write_prediction(out, prediction, header)
    _logger.info(f"wrote {out} ({len(prediction.trajectory)} poses)")
    return PredictResult(out, len(prediction.trajectory))


def _check_odometry_inputs(cfg, config_file: Path, folder: Path, model, model_file, fallback, fallback_model_file):
    """The networks' frame size against the config's, the fallback an rgbd network, the folder and its IMU there."""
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


def _odometry_source(cfg, folder: Path, model, fallback) -> data.WindowSource:
    """The folder's windows for ``model``; the frame cache is built where the network reads frames, or where the
    rgbd fallback estimates the pairs with no IMU."""
    samples = data.load_prediction_samples(folder, cfg, name=folder.name, with_imu="imu" in model.input_names)
    cache = None
    needs_frames = {"rgb", "depth"} & set(model.input_names)
    if needs_frames or (fallback is not None and "imu" in model.input_names and not samples.pair_has_imu.all()):
        cache = data.frame_cache_of(samples, cfg)
    source = data.WindowSource([samples], [cache if needs_frames else None], cfg.train.window, model.input_names)
    if cache is not None and not needs_frames:
        source = dataclasses.replace(source, caches=[cache])
    return source
