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
from collections.abc import Sequence
from pathlib import Path

import keras
import numpy as np

from paper_repro import data, models
from paper_repro.atomic import atomic_write_text, output_lock, sha256_file
from paper_repro.config import ExperimentConfig, write_resolved
from paper_repro.errors import PaperReproError
from paper_repro.memory import release_memory
from paper_repro.modalities import check_modality, network_inputs
from paper_repro.paths import run_dir
from paper_repro.reproducible import save_keras_model
from paper_repro.scoring.trained_network import load_trained
from paper_repro.train import distribute
from paper_repro.train.datasets import training_dataset, validation_data, window_source
from paper_repro.train.keras_objects import (
    AtomicBackupAndRestore,
    DiskSpaceGuard,
    EpochSeeds,
    NamedCSVLogger,
    PoseLoss,
    best_validation_checkpoint,
    tensorflow_disk_errors,
)
from paper_repro.train.networks import build_experiment_model, encoder_sources, inference_model, pretrained_sources
from paper_repro.train.run_folder import (
    CHECKPOINT_MONITOR,
    best_so_far,
    check_same_training,
    history_rows,
    initial_epoch,
    remove_run_folder,
    scores_start,
)
from paper_repro.train.validation import BEST_WEIGHTS, keep_weights, score_start
from paper_repro.variants import registry as variants

_logger = logging.getLogger(__name__)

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
    if (done := _finished_run(cfg, split, modality, out, force)) is not None:
        return done
    strategy, write_dir = distribute.start_training_process(cfg, seed, out)

    epochs = cfg.train.modality_epochs.get(modality, cfg.train.epochs)
    inputs = network_inputs(modality)
    windows, stats, source = _training_windows(cfg, split, inputs)
    validation = validation_data(cfg, split_cfg, inputs)
    if cfg.train.checkpoint == "best_validation" and validation is None:
        raise PaperReproError(
            f'train.checkpoint = "best_validation" needs validation sequences; split {split!r} lists none '
            f"(splits.{split}.validation)"
        )
    model = _compiled_model(cfg, split, modality, seed, strategy, stats)

    backup = write_dir / "backup"
    initial = initial_epoch(backup)
    write_resolved(cfg, write_dir / "config.toml")  # first, so a resumed run can be checked against it
    steps = len(windows) // cfg.train.batch_size
    dataset = training_dataset(cfg, source, windows, seed=seed, initial=initial, epochs=epochs, steps=steps)
    distribute.prepare_model_for_strategy(model, strategy, dataset)
    _logger.info(
        f"training {modality} on {', '.join(split_cfg.train)}: {len(windows)} windows of {cfg.train.window} pairs, "
        f"{steps} steps x {epochs} epochs, batch {cfg.train.batch_size}, "
        f"strategy {cfg.train.strategy} ({strategy.num_replicas_in_sync} replica(s))"
        + (", step compiled with XLA" if cfg.train.jit_compile else "")
        + (f", resuming after epoch {initial}" if initial else "")
    )
    history_path = write_dir / "history.csv"
    _keep_backed_up_history(history_path, initial)
    callbacks, fit_kwargs, start_record = _callbacks(
        cfg, split_cfg, modality, model, validation, seed, write_dir, initial
    )
    history, seconds = _fit(
        model, dataset, callbacks, fit_kwargs, epochs=epochs, steps=steps, verbose=verbose, where=write_dir
    )
    rows = history_rows(history_path)
    final_loss = _final_loss(history.history.get("loss", []), rows, initial=initial, epochs=epochs, where=write_dir)
    best, best_val_loss, kept_epoch = keep_weights(
        cfg, split_cfg, model, validation, rows, epochs, start_record, write_dir
    )
    parameters = int(model.count_params())
    validation_windows = int(validation[2]) if validation is not None else 0
    network = inference_model(model)
    # The training state (Adam's moments, the traced train step, the callbacks' references to the model) goes
    # before the save, which holds the weights once more in memory: the paper profile's RGB-D run otherwise
    # peaks above 23.5 GiB here (make rehearse on a 2-core, 23.5 GiB CPU machine; REPRODUCE.md section 1).
    del model, history, callbacks, dataset, fit_kwargs, validation
    gc.collect()

    _write_run(
        cfg,
        split,
        modality,
        seed,
        network,
        write_dir=write_dir,
        windows=int(len(windows)),
        steps_per_epoch=int(steps),
        epochs=epochs,
        resumed_from_epoch=initial,
        final_loss=final_loss,
        validation_windows=validation_windows,
        best_epoch=best,
        best_val_loss=best_val_loss,
        start=start_record,
        kept_epoch=kept_epoch,
        seconds_this_process=round(seconds, 3),
        parameters=parameters,
        replicas=int(strategy.num_replicas_in_sync),
    )
    return TrainResult(write_dir, write_dir / "model.keras", epochs, final_loss, seconds, initial)


def _finished_run(cfg: ExperimentConfig, split: str, modality: str, out: Path, force: bool) -> TrainResult | None:
    """The result of a run already trained (unless ``force``, which removes its folder); None to train it."""
    summary_path = out / "summary.json"
    if (summary_path.is_file() or (out / "backup").is_dir()) and not force:
        check_same_training(cfg, split, out, modality)
    if summary_path.is_file() and not force:
        summary = json.loads(summary_path.read_text())
        _logger.info(f"{out}: already trained ({summary['epochs']} epochs); use --force to train again")
        return TrainResult(out, out / "model.keras", summary["epochs"], summary["final_loss"], 0.0, 0, skipped=True)
    if force and (out.exists() or out.is_symlink()):
        remove_run_folder(out)
    return None


def _training_windows(cfg: ExperimentConfig, split: str, inputs: tuple[str, ...]):
    """(windows, input statistics, window source) of the split's training sequences."""
    split_cfg = cfg.split(split)
    samples = data.load_split_samples(cfg, split_cfg.train)
    needs_images = "rgb" in inputs or "depth" in inputs
    image_caches = [data.training_frame_cache(s, cfg) for s in samples] if needs_images else []
    caches: list[data.FrameCache | None] = list(image_caches) if needs_images else [None] * len(samples)
    windows = data.training_windows(samples, cfg.train.window, window_stride(cfg, split))
    stats = data.input_statistics(samples, image_caches)
    source = window_source(cfg, samples, caches, inputs)
    return windows, stats, source


def _compiled_model(cfg: ExperimentConfig, split: str, modality: str, seed: int, strategy, stats: dict):
    """The network of ``modality`` under ``strategy``'s scope: its input statistics, its start (the variants', then
    the encoders of the split's trained runs), compiled with the pose loss (and the variants' options of it)."""
    with strategy.scope():
        model = build_experiment_model(cfg, modality)
        models.set_input_statistics(model, **stats)
        for started in variants.start_network(cfg, model, modality):  # e.g. the encoder from paper-repro pretrain
            _logger.info(started)
        if sources_of := pretrained_sources(cfg, modality):
            trained = {m: load_trained(cfg, split, m, seed) for m in sources_of}
            sources = {encoder: trained[m] for encoder, m in encoder_sources(cfg, modality).items()}
            models.initialize_from_pretrained(model, sources)
            _logger.info(f"initialised {modality} encoders from {', '.join(trained)} runs of seed {seed}")
            for source, why in variants.pose_sources(cfg, modality):
                models.initialize_pose_from(model, trained[source])
                _logger.info(f"started {modality}'s pose LSTM and head as the {source} run's ({why})")
            # The source networks are copied; holding them through training would keep their weights in memory
            # (about 2.4 GiB for the paper profile's fused network).
            del sources, trained
            gc.collect()
        model.compile(
            optimizer=keras.optimizers.Adam(cfg.train.learning_rate),
            loss=PoseLoss(
                cfg.train.rotation_weight,
                cfg.train.composed_weight,
                **variants.loss_options(cfg, modality, stats),
            ),
            jit_compile=cfg.train.jit_compile,
        )
        if cfg.train.jit_compile and not model.jit_compile:
            raise PaperReproError(
                "train.jit_compile = true, but Keras compiled the training step without XLA: it does so while "
                "TensorFlow's op determinism is on, and an earlier run of this process turned it on "
                "(train.deterministic with train.jit_compile = false). Train them in separate processes"
            )
    return model


def _keep_backed_up_history(history_path: Path, initial: int) -> None:
    """Cut ``history.csv`` to the epochs the backup holds."""
    if history_path.exists():
        # Keep exactly the epochs the backup holds: a run that starts over keeps no rows of an earlier one, and a
        # run killed after logging an epoch but before backing it up logs that epoch again, once.
        lines = history_path.read_text().splitlines()
        if initial and len(lines) > 1:
            atomic_write_text(history_path, "\n".join(lines[: 1 + initial]) + "\n")
        else:
            history_path.unlink()


def _callbacks(cfg, split_cfg, modality: str, model, validation, seed: int, write_dir: Path, initial: int):
    """(callbacks, ``fit``'s validation arguments, the starting weights' record or None) of a run; with
    ``train.checkpoint_start`` the starting weights are scored here, before the first epoch."""
    history_path, best_path = write_dir / "history.csv", write_dir / BEST_WEIGHTS
    # Order matters: the disk check first (a full disk stops the run before anything of the epoch is written), the
    # backup last, as the epoch's commit: a run stopped between them resumes from the epoch before and writes the
    # best checkpoint and the history row of the epoch again, the same way.
    callbacks: list[keras.callbacks.Callback] = [
        DiskSpaceGuard(write_dir, initial),
        EpochSeeds(seed),
    ]
    fit_kwargs = {}
    start_record: dict | None = None
    if validation is not None:
        fit_kwargs = {"validation_data": validation[0], "validation_steps": validation[1]}
        if cfg.train.checkpoint == "best_validation":
            bar = best_so_far(history_path, initial) if best_path.is_file() else None
            callbacks.append(best_validation_checkpoint(best_path, CHECKPOINT_MONITOR, bar))
            if scores_start(cfg, modality):
                start_record = score_start(cfg, split_cfg, model, validation, write_dir, initial)
    callbacks += [
        NamedCSVLogger(str(history_path), append=True),
        keras.callbacks.TensorBoard(str(write_dir / "tensorboard"), write_graph=False, profile_batch=0),
        # Kept until model.keras and summary.json are written, so a full disk at the final save resumes too
        AtomicBackupAndRestore(str(write_dir / "backup"), delete_checkpoint=False),
    ]
    return callbacks, fit_kwargs, start_record


def _final_loss(losses: list, rows: list, *, initial: int, epochs: int, where: Path) -> float:
    """The training loss after the last epoch, or an error if it is not finite."""
    if not losses and rows and initial >= epochs:
        # Every epoch was backed up before (a run stopped at its final save, by a kill or a full disk): no epoch ran
        # in this process, and the last one's loss is in history.csv
        losses = [float(rows[-1]["loss"])]
    final_loss = float(losses[-1]) if losses else float("nan")
    if not np.isfinite(final_loss):
        raise PaperReproError(
            f"{where}: the training loss is {final_loss} after epoch {epochs}; no model written "
            "(lower train.learning_rate or check the data)"
        )
    return final_loss


def _fit(model, dataset, callbacks, fit_kwargs: dict, *, epochs: int, steps: int, verbose: int | None, where: Path):
    """Keras ``fit`` of the epochs still to run; returns (its history, the seconds it took)."""
    if verbose is None:
        verbose = 1 if sys.stderr.isatty() and sys.stdout.isatty() else 2
    start = time.monotonic()
    with tensorflow_disk_errors(where):
        history = model.fit(
            dataset,
            epochs=epochs,
            steps_per_epoch=steps,
            callbacks=callbacks,
            verbose=verbose,
            shuffle=False,
            **fit_kwargs,
        )
    return history, time.monotonic() - start


def _write_run(
    cfg: ExperimentConfig,
    split: str,
    modality: str,
    seed: int,
    network,
    *,
    write_dir: Path,
    windows: int,
    steps_per_epoch: int,
    epochs: int,
    resumed_from_epoch: int,
    final_loss: float,
    validation_windows: int,
    best_epoch: int | None,
    best_val_loss: float | None,
    start: dict | None,
    kept_epoch: int | None,
    seconds_this_process: float,
    parameters: int,
    replicas: int,
) -> None:
    """``model.keras``, the resolved config and ``summary.json`` of a trained run, then its backup removed."""
    split_cfg = cfg.split(split)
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
        "windows": windows,
        "steps_per_epoch": steps_per_epoch,
        "epochs": epochs,
        "resumed_from_epoch": resumed_from_epoch,
        "final_loss": final_loss,
        "validation_sequences": list(split_cfg.validation),
        "validation_windows": validation_windows,
        "checkpoint": cfg.train.checkpoint,
        "best_epoch": best_epoch,
        "best_val_loss": best_val_loss,
        "start": start,
        "kept_epoch": kept_epoch,
        "seconds_this_process": seconds_this_process,
        "parameters": parameters,
        "model_sha256": sha256_file(write_dir / "model.keras"),
        "strategy": cfg.train.strategy,
        "replicas": replicas,
    }
    atomic_write_text(write_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    backup = write_dir / "backup"
    if backup.is_dir():  # the run is complete: its resume point goes (Keras' delete_checkpoint, after the save)
        shutil.rmtree(backup)
    _logger.info(f"{modality}: final loss {final_loss:.6g} after {epochs} epochs; wrote {write_dir / 'model.keras'}")
