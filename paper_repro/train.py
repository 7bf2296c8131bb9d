"""Training one modality's pose network, as the paper does: Adam, 200 epochs, dropout and batch norm.

RGB, depth and IMU networks are trained separately, each with its own pose LSTM; the fused (and the
rgb+depth) network then starts from their encoders. Everything a run writes goes to
``runs/<experiment>/<split>/<modality>/seed<k>/``:

- ``model.keras`` (weights, architecture, the input statistics the model holds), written last;
- ``config.toml`` (the resolved experiment config), ``history.csv`` (loss per epoch), ``tensorboard/``;
- ``summary.json``: what was trained on, how long it took, the final loss, the model's sha256;
- ``backup/`` while training runs: Keras ``BackupAndRestore``, so a killed run resumes where it stopped.

Resuming is exact when ``train.deterministic`` is on: the batch order of each epoch depends only on
(seed, epoch) (:func:`paper_repro.data.epoch_orders`), the optimizer state is in the backup, and the
dropout seeds are reset from (seed, epoch) at the start of every epoch (:class:`EpochSeeds`).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from paper_repro.atomic import sha256_file
from paper_repro.config import ExperimentConfig, write_resolved
from paper_repro.errors import PaperReproError
from paper_repro.modalities import MODALITY_INPUTS, check_modality

PRETRAINED_SOURCES = {"rgbd": ("rgb", "depth"), "fused": ("rgb", "depth", "imu")}


def run_dir(cfg: ExperimentConfig, split: str, modality: str, seed: int) -> Path:
    return Path(cfg.train.runs_root) / cfg.name / split / modality / f"seed{seed}"


def model_path(cfg: ExperimentConfig, split: str, modality: str, seed: int) -> Path:
    return run_dir(cfg, split, modality, seed) / "model.keras"


def build_experiment_model(cfg: ExperimentConfig, modality: str, *, dtype_policy: str | None = None):
    """The untrained network of ``modality`` at ``cfg``'s input size (and dtype policy, unless given)."""
    from paper_repro.models import build_model, imu_samples_per_step

    model_cfg = cfg.model if dtype_policy is None else dataclasses.replace(cfg.model, dtype_policy=dtype_policy)
    return build_model(
        model_cfg,
        image_height=cfg.data.image_height,
        image_width=cfg.data.image_width,
        imu_samples=imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz),
        modality=modality,
    )


# --------------------------------------------------------------------------------------------------------
# Keras pieces


def _keras_pieces():
    """Loss and callbacks, defined on first use so that importing this module does not load TensorFlow."""
    import keras
    from keras import ops

    @keras.saving.register_keras_serializable(package="paper_repro")
    class PoseLoss(keras.losses.Loss):
        """MSE of the translation (m) plus ``rotation_weight`` times the MSE of the rotation (rad).

        y_true, y_pred: (batch, T, 6) ``[t, r]``. DeepVO's loss with its weight kappa.
        """

        def __init__(self, rotation_weight: float, name: str = "pose_loss", **kwargs):
            super().__init__(name=name, **kwargs)
            self.rotation_weight = float(rotation_weight)

        def call(self, y_true, y_pred):
            y_pred = ops.cast(y_pred, y_true.dtype)
            err = ops.square(y_true - y_pred)
            return ops.mean(err[..., :3], axis=-1) + self.rotation_weight * ops.mean(err[..., 3:], axis=-1)

        def get_config(self):
            return {**super().get_config(), "rotation_weight": self.rotation_weight}

    class EpochSeeds(keras.callbacks.Callback):
        """Set every dropout seed generator from (seed, epoch) when an epoch begins.

        Keras does not save seed-generator states in its backups, so without this a resumed run would
        draw different dropout masks than an uninterrupted one.
        """

        def __init__(self, seed: int):
            super().__init__()
            self.seed = seed

        def on_epoch_begin(self, epoch, logs=None):
            k = 0
            for v in self.model.non_trainable_variables:
                if v.path.endswith("seed_generator_state"):
                    v.assign(np.array([self.seed * 1_000_003 + k, epoch << 32], dtype=v.dtype))
                    k += 1

    return PoseLoss, EpochSeeds


def pose_loss(rotation_weight: float):
    return _keras_pieces()[0](rotation_weight)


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


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _initial_epoch(backup: Path) -> int:
    meta = backup / "training_metadata.json"
    if not meta.is_file():
        return 0
    return int(json.loads(meta.read_text())["epoch"])


def load_trained(cfg: ExperimentConfig, split: str, modality: str, seed: int):
    """The trained ``model.keras`` of a run, or a clear error naming the run and how to make it."""
    import keras

    import paper_repro.models  # noqa: F401  (registers the kit's layers for load_model)

    path = model_path(cfg, split, modality, seed)
    if not path.is_file():
        target = {"rgb": "train-rgb", "depth": "train-depth", "imu": "train-imu"}.get(modality, f"train-{modality}")
        raise PaperReproError(
            f"no trained {modality} model at {path}; train it first: "
            f"`paper-repro train --experiment <config> --split {split} --modality {modality}` (make {target})"
        )
    return keras.models.load_model(path, compile=False)


def train(
    cfg: ExperimentConfig,
    split: str,
    modality: str,
    *,
    seed: int | None = None,
    force: bool = False,
    verbose: int | None = None,
) -> TrainResult:
    """Train one modality on the split's training sequences. Returns where the model was written."""
    check_modality(modality)
    seed = cfg.train.seeds[0] if seed is None else seed
    split_cfg = cfg.split(split)
    out = run_dir(cfg, split, modality, seed)
    summary_path = out / "summary.json"
    if summary_path.is_file() and not force:
        summary = json.loads(summary_path.read_text())
        _log(f"{out}: already trained ({summary['epochs']} epochs); use --force to train again")
        return TrainResult(out, out / "model.keras", summary["epochs"], summary["final_loss"], 0.0, 0, skipped=True)
    if force and out.exists():
        import shutil

        shutil.rmtree(out)

    from paper_repro import distribute

    distribute.configure_devices(cfg.train.strategy, cfg.train.cpu_replicas)
    import keras
    import tensorflow as tf

    from paper_repro import data
    from paper_repro.models import initialize_from_pretrained, set_input_statistics

    keras.utils.set_random_seed(seed)
    if cfg.train.deterministic:
        tf.config.experimental.enable_op_determinism()
    strategy = distribute.make_strategy(cfg.train.strategy)
    chief = distribute.is_chief()
    # Non-chief workers of a multi-worker run write into a private folder, as tf.distribute requires.
    write_dir = out if chief else out / f".worker{distribute.worker_index()}"
    write_dir.mkdir(parents=True, exist_ok=True)

    inputs = MODALITY_INPUTS[modality]
    samples = data.load_split_samples(cfg, split_cfg.train)
    pre = data.Preprocessing.from_config(cfg)
    needs_images = "rgb" in inputs or "depth" in inputs
    caches = (
        [data.build_frame_cache(s, pre, cfg.data.cache_dir) for s in samples] if needs_images else [None] * len(samples)
    )
    windows = data.training_windows(samples, cfg.train.window, cfg.train.window_stride)
    stats = data.input_statistics(samples, caches if needs_images else [])
    source = data.WindowSource(samples, caches, cfg.train.window, inputs)

    PoseLoss, EpochSeeds = _keras_pieces()
    with strategy.scope():
        model = build_experiment_model(cfg, modality)
        set_input_statistics(model, **stats)
        if modality in PRETRAINED_SOURCES:
            sources = {m: load_trained(cfg, split, m, seed) for m in PRETRAINED_SOURCES[modality]}
            initialize_from_pretrained(model, sources)
            _log(f"initialised {modality} encoders from {', '.join(sources)} runs of seed {seed}")
        model.compile(
            optimizer=keras.optimizers.Adam(cfg.train.learning_rate), loss=PoseLoss(cfg.train.rotation_weight)
        )

    backup = write_dir / "backup"
    initial = _initial_epoch(backup)
    steps = len(windows) // cfg.train.batch_size
    # Epochs still to run; a backup taken after the last epoch still needs a (never consumed) dataset.
    epochs_left = range(min(initial, cfg.train.epochs - 1), cfg.train.epochs)
    order = data.epoch_orders(len(windows), cfg.train.batch_size, seed, epochs_left, cfg.train.shuffle)
    dataset = data.make_dataset(source, windows, order, cfg.train.batch_size, cfg.train.prefetch)
    distribute.prepare_model_for_strategy(model, strategy, dataset)
    _log(
        f"training {modality} on {', '.join(split_cfg.train)}: {len(windows)} windows of {cfg.train.window} pairs, "
        f"{steps} steps x {cfg.train.epochs} epochs, batch {cfg.train.batch_size}, "
        f"strategy {cfg.train.strategy} ({strategy.num_replicas_in_sync} replica(s))"
        + (f", resuming after epoch {initial}" if initial else "")
    )
    callbacks = [
        keras.callbacks.BackupAndRestore(str(backup), delete_checkpoint=True),
        EpochSeeds(seed),
        keras.callbacks.CSVLogger(str(write_dir / "history.csv"), append=True),
        keras.callbacks.TensorBoard(str(write_dir / "tensorboard"), write_graph=False, profile_batch=0),
    ]
    if verbose is None:
        verbose = 1 if sys.stderr.isatty() and sys.stdout.isatty() else 2
    start = time.monotonic()
    history = model.fit(
        dataset, epochs=cfg.train.epochs, steps_per_epoch=steps, callbacks=callbacks, verbose=verbose, shuffle=False
    )
    seconds = time.monotonic() - start
    losses = history.history.get("loss", [])
    final_loss = float(losses[-1]) if losses else float("nan")

    from paper_repro.atomic import atomic_output_path, atomic_write_text

    with atomic_output_path(write_dir / "model.keras") as tmp:
        model.save(tmp)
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
        "epochs": cfg.train.epochs,
        "resumed_from_epoch": initial,
        "final_loss": final_loss,
        "seconds_this_process": round(seconds, 3),
        "parameters": int(model.count_params()),
        "model_sha256": sha256_file(write_dir / "model.keras"),
        "strategy": cfg.train.strategy,
        "replicas": int(strategy.num_replicas_in_sync),
    }
    atomic_write_text(write_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    _log(f"{modality}: final loss {final_loss:.6g} after {cfg.train.epochs} epochs; wrote {write_dir / 'model.keras'}")
    return TrainResult(write_dir, write_dir / "model.keras", cfg.train.epochs, final_loss, seconds, initial)
