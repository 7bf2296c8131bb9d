"""One training run: the split's windows and statistics, the network, Keras ``fit``, and what the run writes."""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import json
import logging
import shutil
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import keras
import numpy as np
import tensorflow as tf

from paper_repro import data, models
from paper_repro.atomic import atomic_write_text, output_lock, sha256_file
from paper_repro.config import ExperimentConfig, write_resolved
from paper_repro.data.pipeline import make_dataset
from paper_repro.errors import PaperReproError
from paper_repro.memory import release_memory
from paper_repro.modalities import check_modality, network_inputs
from paper_repro.paths import run_dir
from paper_repro.reproducible import save_keras_model
from paper_repro.scoring.sequence_estimate import predict_sequence, prediction_source
from paper_repro.scoring.trained_network import load_trained
from paper_repro.scoring.trajectory_errors import absolute_trajectory_error
from paper_repro.train import distribute
from paper_repro.train.keras_objects import (
    AtomicBackupAndRestore,
    DiskSpaceGuard,
    EpochSeeds,
    NamedCSVLogger,
    PoseLoss,
    best_validation_checkpoint,
    save_weights_atomically,
    tensorflow_disk_errors,
)
from paper_repro.train.networks import build_experiment_model, encoder_sources, inference_model, pretrained_sources
from paper_repro.train.pretrained_encoder import load_pretrained_encoder
from paper_repro.train.run_folder import (
    CHECKPOINT_MONITOR,
    best_epoch,
    best_so_far,
    check_same_training,
    history_rows,
    initial_epoch,
    remove_run_folder,
    scores_start,
    validation_losses,
)
from paper_repro.tum.files import read_groundtruth
from paper_repro.tum.layout import sequence_dir

_logger = logging.getLogger(__name__)
START_WEIGHTS = "start.weights.h5"  # train.checkpoint_start: the starting weights, kept if no epoch beats them

# --------------------------------------------------------------------------------------------------------
# Training


@dataclasses.dataclass(frozen=True)
class TrainResult:
    run_dir: Path
    model_path: Path
    epochs: int
    final_loss: float
    seconds: float
    resumed_from_epoch: int
    skipped: bool = False


AUGMENT_KEY_STRIDE = 1 << 32  # keys of epoch e: e * stride + slot (an epoch has far fewer than 2^32 windows)


FRAME_STEP_STREAM = 1  # frame steps draw from rng([seed, key, FRAME_STEP_STREAM]), not augment's rng([seed, key])


def _augments(aug) -> bool:
    """Whether any per-window transform is on (frame steps other than consecutive frames are drawn separately)."""
    return any(getattr(aug, f.name) for f in dataclasses.fields(aug) if f.name != "frame_steps")


def _window_source(cfg: ExperimentConfig, samples, caches, inputs: tuple[str, ...]) -> data.WindowSource:
    """The training windows' source of ``samples``: the config's window and rotation."""
    return data.WindowSource(samples, caches, cfg.train.window, inputs, cfg.train.rotation)


def _validation_data(cfg: ExperimentConfig, split_cfg, inputs):
    """(dataset, steps, windows) over the split's validation sequences, in order, no augmentation; or None.

    Windows do not overlap (stride = window): each validation pair counts once per epoch.
    """
    if not split_cfg.validation:
        return None
    samples = data.load_split_samples(cfg, split_cfg.validation)
    needs_images = "rgb" in inputs or "depth" in inputs
    caches: list[data.FrameCache | None] = (
        [data.training_frame_cache(s, cfg) for s in samples] if needs_images else [None] * len(samples)
    )
    windows = data.training_windows(samples, cfg.train.window, cfg.train.window)
    batch = min(cfg.train.batch_size, len(windows))
    steps = len(windows) // batch
    source = _window_source(cfg, samples, caches, inputs)
    order = np.arange(steps * batch)
    return make_dataset(source, windows, order, batch, cfg.train.prefetch), steps, len(windows)


def validation_ate_m(cfg: ExperimentConfig, split_cfg, model) -> float:
    """The mean ATE (m) of ``model`` over the split's validation sequences: every 10 Hz pair estimated, the
    trajectory chained and scored against the ground truth, as ``predict`` does for a test sequence."""
    ates = []
    for sequence in split_cfg.validation:
        folder = sequence_dir(cfg.data.root, sequence)
        source = prediction_source(cfg, folder, tuple(model.input_names), sequence)
        trajectory = predict_sequence(cfg, model, source, None, "").trajectory
        ates.append(absolute_trajectory_error(read_groundtruth(folder / "groundtruth.txt"), trajectory).ate_rmse_m)
    return float(np.mean(ates))


def _score_start(cfg, split_cfg, model, validation, write_dir: Path, initial: int) -> dict:
    """``train.checkpoint_start``: the starting weights' validation loss and ATE (:func:`validation_ate_m`), their
    weights kept in ``start.weights.h5``. A fresh run scores them before the first epoch and writes ``start.json``;
    a resumed run reads it back."""
    record_path, weights_path = write_dir / "start.json", write_dir / START_WEIGHTS
    if initial and record_path.is_file() and weights_path.is_file():
        return json.loads(record_path.read_text())
    record = {
        "val_loss": float(model.evaluate(validation[0], steps=validation[1], verbose=0)),
        "val_ate_m": validation_ate_m(cfg, split_cfg, model),
    }
    if not all(np.isfinite(v) for v in record.values()):
        raise PaperReproError(f"{write_dir}: the starting weights score {record} on validation")
    save_weights_atomically(model, weights_path, what="the starting weights")
    atomic_write_text(record_path, json.dumps(record) + "\n")
    _logger.info(
        f"starting weights: validation loss {record['val_loss']:.6g}, ATE {record['val_ate_m']:.4f} m "
        "(train.checkpoint_start)"
    )
    return record


def _make_deterministic(jit_compile: bool) -> None:
    """Make training deterministic on this machine (``train.deterministic``).

    Without XLA: TensorFlow's op determinism. With XLA (``train.jit_compile``) Keras would turn XLA off under op
    determinism, and XLA's CPU code needs none: the same run twice gives the same weights bit for bit
    (tests/test_train.py; REPRODUCE.md section 11). XLA's GPU code is not deterministic by default, so that
    combination is refused where a GPU is visible.
    """
    if not jit_compile:
        tf.config.experimental.enable_op_determinism()
    elif tf.config.list_physical_devices("GPU"):
        raise PaperReproError(
            "train.deterministic with train.jit_compile is deterministic on CPUs only (XLA's GPU kernels are not); "
            "set train.jit_compile = false on a GPU machine, or train.deterministic = false"
        )


def window_stride(cfg: ExperimentConfig, split: str) -> int:
    """Pairs between the starts of two training windows of ``split``: its own ``window_stride``, else ``train``'s."""
    return cfg.split(split).window_stride or cfg.train.window_stride


def train(
    cfg: ExperimentConfig,
    split: str,
    modality: str,
    *,
    seed: int | None = None,
    force: bool = False,
    verbose: int | None = None,
) -> TrainResult:
    """Train one modality on the split's training sequences. Returns where the model was written.

    The run folder is locked while this runs (``.seed<k>.lock`` beside it): a second process training the same
    run waits, then finds it trained. A multi-worker run's workers share the folder by design and take no lock.
    """
    check_modality(modality)
    seed = cfg.train.seeds[0] if seed is None else seed
    lock = (
        contextlib.nullcontext()
        if cfg.train.strategy == "multi_worker"
        else output_lock(run_dir(cfg, split, modality, seed), note=_logger.info)
    )
    with lock:
        return _train(cfg, split, modality, seed=seed, force=force, verbose=verbose)


def train_runs(
    cfg: ExperimentConfig, splits: Sequence[str], seeds: Sequence[int], modality: str, *, force: bool = False
) -> list[TrainResult]:
    """:func:`train` for every split and seed, in one process, each network's memory released before the next."""
    check_modality(modality)
    results = []
    for split in splits:
        for seed in seeds:
            results.append(train(cfg, split, modality, seed=seed, force=force))
            release_memory()
    return results


def _train(cfg: ExperimentConfig, split: str, modality: str, *, seed: int, force: bool, verbose: int | None):
    split_cfg = cfg.split(split)
    out = run_dir(cfg, split, modality, seed)
    summary_path = out / "summary.json"
    if (summary_path.is_file() or (out / "backup").is_dir()) and not force:
        check_same_training(cfg, split, out, modality)
    if summary_path.is_file() and not force:
        summary = json.loads(summary_path.read_text())
        _logger.info(f"{out}: already trained ({summary['epochs']} epochs); use --force to train again")
        return TrainResult(out, out / "model.keras", summary["epochs"], summary["final_loss"], 0.0, 0, skipped=True)
    if force and (out.exists() or out.is_symlink()):
        remove_run_folder(out)

    distribute.configure_devices(cfg.train.strategy, cfg.train.cpu_replicas)  # before any TensorFlow op
    keras.utils.set_random_seed(seed)
    if cfg.train.deterministic:
        _make_deterministic(cfg.train.jit_compile)
    strategy = distribute.make_strategy(cfg.train.strategy)
    chief = distribute.is_chief()
    # Non-chief workers of a multi-worker run write into a private folder, as tf.distribute requires.
    write_dir = out if chief else out / f".worker{distribute.worker_index()}"
    write_dir.mkdir(parents=True, exist_ok=True)

    epochs = cfg.train.modality_epochs.get(modality, cfg.train.epochs)
    inputs = network_inputs(modality)
    samples = data.load_split_samples(cfg, split_cfg.train)
    needs_images = "rgb" in inputs or "depth" in inputs
    image_caches = [data.training_frame_cache(s, cfg) for s in samples] if needs_images else []
    caches: list[data.FrameCache | None] = list(image_caches) if needs_images else [None] * len(samples)
    windows = data.training_windows(samples, cfg.train.window, window_stride(cfg, split))
    stats = data.input_statistics(samples, image_caches)
    source = _window_source(cfg, samples, caches, inputs)
    validation = _validation_data(cfg, split_cfg, inputs)
    if cfg.train.checkpoint == "best_validation" and validation is None:
        raise PaperReproError(
            f'train.checkpoint = "best_validation" needs validation sequences; split {split!r} lists none '
            f"(splits.{split}.validation)"
        )

    with strategy.scope():
        model = build_experiment_model(cfg, modality)
        models.set_input_statistics(model, **stats)
        if (
            modality in cfg.train.pretrained_encoders
        ):  # train.pretrained_encoders: the encoder from paper-repro pretrain
            _logger.info(f"started the {modality} encoder from {load_pretrained_encoder(cfg, model, modality)}")
        if sources_of := pretrained_sources(cfg, modality):
            trained = {m: load_trained(cfg, split, m, seed) for m in sources_of}
            sources = {encoder: trained[m] for encoder, m in encoder_sources(cfg, modality).items()}
            models.initialize_from_pretrained(model, sources)
            _logger.info(f"initialised {modality} encoders from {', '.join(trained)} runs of seed {seed}")
            if modality == "fused" and cfg.train.fused_init == "rgbd":
                models.initialize_pose_from(model, trained["rgbd"])
                _logger.info("started fused's pose LSTM and head as the rgbd run's (train.fused_init = \"rgbd\")")
            # The source networks are copied; holding them through training would keep their weights in memory
            # (about 2.4 GiB for the paper profile's fused network).
            del sources, trained
            gc.collect()
        model.compile(
            optimizer=keras.optimizers.Adam(cfg.train.learning_rate),
            loss=PoseLoss(
                cfg.train.rotation_weight,
                cfg.train.composed_weight,
                component_std=stats["pose_std"].tolist() if cfg.train.loss_scale == "standardized" else None,
            ),
            jit_compile=cfg.train.jit_compile,
        )
        if cfg.train.jit_compile and not model.jit_compile:
            raise PaperReproError(
                "train.jit_compile = true, but Keras compiled the training step without XLA: it does so while "
                "TensorFlow's op determinism is on, and an earlier run of this process turned it on "
                "(train.deterministic with train.jit_compile = false). Train them in separate processes"
            )

    backup = write_dir / "backup"
    initial = initial_epoch(backup)
    write_resolved(cfg, write_dir / "config.toml")  # first, so a resumed run can be checked against it
    steps = len(windows) // cfg.train.batch_size
    # Epochs still to run; a backup taken after the last epoch still needs a (never consumed) dataset.
    epochs_left = range(min(initial, epochs - 1), epochs)
    order = data.epoch_orders(len(windows), cfg.train.batch_size, seed, epochs_left, cfg.train.shuffle)
    # A window's augmentation key is (epoch, slot in the epoch): a resumed run draws what an uninterrupted one does.
    keys = np.concatenate([e * AUGMENT_KEY_STRIDE + np.arange(steps * cfg.train.batch_size) for e in epochs_left])
    augment = None
    if _augments(cfg.train.augment):

        def augment(arrays, key):
            rng = np.random.default_rng([seed, int(key)])
            return data.augment_window(arrays, rng, cfg.train.augment, cfg.train.rotation)

    frame_step = None
    steps_drawn = cfg.train.augment.frame_steps
    if set(steps_drawn) != {1}:

        def frame_step(key):  # its own stream of the window's key, apart from augment's draws
            return int(np.random.default_rng([seed, int(key), FRAME_STEP_STREAM]).choice(steps_drawn))

    dataset = make_dataset(
        source,
        windows,
        order,
        cfg.train.batch_size,
        cfg.train.prefetch,
        augment=augment,
        keys=keys,
        frame_step=frame_step,
    )
    distribute.prepare_model_for_strategy(model, strategy, dataset)
    _logger.info(
        f"training {modality} on {', '.join(split_cfg.train)}: {len(windows)} windows of {cfg.train.window} pairs, "
        f"{steps} steps x {epochs} epochs, batch {cfg.train.batch_size}, "
        f"strategy {cfg.train.strategy} ({strategy.num_replicas_in_sync} replica(s))"
        + (", step compiled with XLA" if cfg.train.jit_compile else "")
        + (f", resuming after epoch {initial}" if initial else "")
    )
    history_path = write_dir / "history.csv"
    if history_path.exists():
        # Keep exactly the epochs the backup holds: a run that starts over keeps no rows of an earlier one, and a
        # run killed after logging an epoch but before backing it up logs that epoch again, once.
        lines = history_path.read_text().splitlines()
        if initial and len(lines) > 1:
            atomic_write_text(history_path, "\n".join(lines[: 1 + initial]) + "\n")
        else:
            history_path.unlink()
    # Order matters: the disk check first (a full disk stops the run before anything of the epoch is written), the
    # backup last, as the epoch's commit: a run stopped between them resumes from the epoch before and writes the
    # best checkpoint and the history row of the epoch again, the same way.
    callbacks: list[keras.callbacks.Callback] = [
        DiskSpaceGuard(write_dir, initial),
        EpochSeeds(seed),
    ]
    best_path = write_dir / "best.weights.h5"
    fit_kwargs = {}
    start_record: dict | None = None
    if validation is not None:
        fit_kwargs = {"validation_data": validation[0], "validation_steps": validation[1]}
        if cfg.train.checkpoint == "best_validation":
            bar = best_so_far(history_path, initial) if best_path.is_file() else None
            callbacks.append(best_validation_checkpoint(best_path, CHECKPOINT_MONITOR, bar))
            if scores_start(cfg, modality):
                start_record = _score_start(cfg, split_cfg, model, validation, write_dir, initial)
    callbacks += [
        NamedCSVLogger(str(history_path), append=True),
        keras.callbacks.TensorBoard(str(write_dir / "tensorboard"), write_graph=False, profile_batch=0),
        # Kept until model.keras and summary.json are written, so a full disk at the final save resumes too
        AtomicBackupAndRestore(str(backup), delete_checkpoint=False),
    ]
    if verbose is None:
        verbose = 1 if sys.stderr.isatty() and sys.stdout.isatty() else 2
    start = time.monotonic()
    with tensorflow_disk_errors(write_dir):
        history = model.fit(
            dataset,
            epochs=epochs,
            steps_per_epoch=steps,
            callbacks=callbacks,
            verbose=verbose,
            shuffle=False,
            **fit_kwargs,
        )
    seconds = time.monotonic() - start
    losses = history.history.get("loss", [])
    rows = history_rows(history_path)
    if not losses and rows and initial >= epochs:
        # Every epoch was backed up before (a run stopped at its final save, by a kill or a full disk): no epoch ran
        # in this process, and the last one's loss is in history.csv
        losses = [float(rows[-1]["loss"])]
    final_loss = float(losses[-1]) if losses else float("nan")
    if not np.isfinite(final_loss):
        raise PaperReproError(
            f"{write_dir}: the training loss is {final_loss} after epoch {epochs}; no model written "
            "(lower train.learning_rate or check the data)"
        )
    best, best_val_loss = None, None
    if validation is not None and rows:
        val = validation_losses(rows)
        best = best_epoch(val)
        best_val_loss = None if best is None else val[best - 1]
    kept_epoch = best if cfg.train.checkpoint == "best_validation" else epochs
    if cfg.train.checkpoint == "best_validation":
        model.load_weights(str(best_path))
    if start_record is not None:
        # train.checkpoint_start: the best epoch (by validation loss) against the start, by validation ATE.
        start_record["kept_epoch_val_ate_m"] = validation_ate_m(cfg, split_cfg, model)
        if not start_record["val_ate_m"] > start_record["kept_epoch_val_ate_m"]:
            with warnings.catch_warnings():
                # The start's weights were saved before the optimizer had its moments; only the network's matter.
                warnings.filterwarnings("ignore", message="Skipping variable loading for optimizer")
                model.load_weights(str(write_dir / START_WEIGHTS))
            kept_epoch = 0
        _logger.info(
            f"validation ATE: start {start_record['val_ate_m']:.4f} m, epoch {best} "
            f"{start_record['kept_epoch_val_ate_m']:.4f} "
            f"m; kept {'the start' if kept_epoch == 0 else f'epoch {kept_epoch}'} (train.checkpoint_start)"
        )
    parameters = int(model.count_params())
    validation_windows = int(validation[2]) if validation is not None else 0
    network = inference_model(model)
    # The training state (Adam's moments, the traced train step, the callbacks' references to the model) goes
    # before the save, which holds the weights once more in memory: the paper profile's RGB-D run otherwise
    # peaks above 23.5 GiB here (make rehearse on a 2-core, 23.5 GiB CPU machine; REPRODUCE.md section 1).
    del model, history, callbacks, dataset, fit_kwargs, validation
    gc.collect()

    # The network alone, without the optimizer's moments (a third of the size); resuming uses backup/. Its bytes
    # depend only on the weights (no save time inside), so a rerun can be checked by its sha256.
    save_keras_model(network, write_dir / "model.keras")
    write_resolved(cfg, write_dir / "config.toml")
    summary = {
        "experiment": cfg.name,
        "split": split,
        "modality": modality,
        "seed": seed,
        "train_sequences": list(split_cfg.train),
        "data_source": cfg.data.source,
        "windows": int(len(windows)),
        "steps_per_epoch": int(steps),
        "epochs": epochs,
        "resumed_from_epoch": initial,
        "final_loss": final_loss,
        "validation_sequences": list(split_cfg.validation),
        "validation_windows": validation_windows,
        "checkpoint": cfg.train.checkpoint,
        "best_epoch": best,
        "best_val_loss": best_val_loss,
        "start": start_record,
        "kept_epoch": kept_epoch,
        "seconds_this_process": round(seconds, 3),
        "parameters": parameters,
        "model_sha256": sha256_file(write_dir / "model.keras"),
        "strategy": cfg.train.strategy,
        "replicas": int(strategy.num_replicas_in_sync),
    }
    atomic_write_text(write_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    if backup.is_dir():  # the run is complete: its resume point goes (Keras' delete_checkpoint, after the save)
        shutil.rmtree(backup)
    _logger.info(f"{modality}: final loss {final_loss:.6g} after {epochs} epochs; wrote {write_dir / 'model.keras'}")
    return TrainResult(write_dir, write_dir / "model.keras", epochs, final_loss, seconds, initial)
