"""``paper-repro pretrain``: the encoders listed in ``[pretrain]`` learn exact optical flow before pose training.

Reads the frames of every split's training sequences (their frame caches at the networks' size; the flow targets
from their depth and ground truth, :mod:`paper_repro.pretrain.pairs`), never a validation or test sequence's
frames for training: the validation sequences only score each epoch's flow. Writes into ``pretrain.out_dir``:
``<modality>_encoder.weights.h5`` (the encoder alone, loaded by name into the odometry networks by
``train.pretrained_encoders``), ``<modality>_history.csv``, ``<modality>_summary.json`` and ``MANIFEST.sha256``.
Resumes after a kill from ``<out_dir>/<modality>_backup/``; a finished encoder is not retrained.
"""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Any

import keras
import numpy as np
import tensorflow as tf

from paper_repro import data
from paper_repro.atomic import atomic_write_text, sha256_file
from paper_repro.config import ExperimentConfig, write_resolved
from paper_repro.errors import PaperReproError
from paper_repro.models.encoders import DepthEncoder, RGBEncoder
from paper_repro.pretrain.flow_net import MaskedEPE, build_flow_network, flow_output_strides
from paper_repro.pretrain.pairs import FlowPairs, build_flow_pairs, zero_flow_epe_px
from paper_repro.train.keras_objects import (
    AtomicBackupAndRestore,
    DiskSpaceGuard,
    NamedCSVLogger,
    save_weights_atomically,
    tensorflow_disk_errors,
)
from paper_repro.train.run_folder import initial_epoch
from paper_repro.tum.files import DEPTH_UNITS_PER_M
from paper_repro.tum.layout import sequence_camera, sequence_dir
from paper_repro.variants.pretrained_encoders import MANIFEST, WEIGHTS_NAME

_logger = logging.getLogger(__name__)

PRETRAINABLE = ("rgb", "depth")


def cpu_model_name() -> str:
    """The CPU's model name as /proc/cpuinfo gives it ("unknown" elsewhere), to name it beside the time taken."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return "unknown"
    return next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")), "unknown")


def training_sequence_names(cfg: ExperimentConfig) -> tuple[str, ...]:
    """Every split's training sequences, none that any split validates or tests on."""
    held_out = {n for s in cfg.splits.values() for n in (*s.validation, *s.test)}
    names = dict.fromkeys(n for s in cfg.splits.values() for n in s.train if n not in held_out)
    return tuple(names)


def validation_sequence_names(cfg: ExperimentConfig) -> tuple[str, ...]:
    tests = {n for s in cfg.splits.values() for n in s.test}
    return tuple(dict.fromkeys(n for s in cfg.splits.values() for n in s.validation if n not in tests))


def _sequence_arrays(cfg: ExperimentConfig, name: str):
    folder = sequence_dir(cfg.data.root, name)
    frames = data.load_sequence_frames(folder, cfg, rate_hz=cfg.data.frame_rate_hz, name=name)
    cache = data.frame_cache_of(frames, cfg)
    camera = sequence_camera(folder, name).resized(cfg.data.image_height, cfg.data.image_width)
    depth_m = np.asarray(cache.depth_units, np.float32) * np.float32(1.0 / DEPTH_UNITS_PER_M)
    return np.asarray(cache.rgb), depth_m, frames.frame_poses, frames.frame_segment, camera


def load_flow_pairs(cfg: ExperimentConfig, names, *, both_ways: bool, strides) -> FlowPairs:
    p = cfg.pretrain
    return build_flow_pairs(
        [_sequence_arrays(cfg, n) for n in names], frame_steps=p.frame_steps, strides=strides, both_ways=both_ways
    )


def build_encoder(cfg: ExperimentConfig, modality: str):
    """The encoder of ``modality`` exactly as the odometry networks build it (same class, layers, name)."""
    cls, layers = (RGBEncoder, cfg.model.rgb_layers) if modality == "rgb" else (DepthEncoder, cfg.model.depth_layers)
    return cls(
        layers,
        image_height=cfg.data.image_height,
        image_width=cfg.data.image_width,
        batch_norm=cfg.model.batch_norm,
        name=f"{modality}_encoder",
    )


def _dataset(pairs: FlowPairs, modality: str, order: np.ndarray, keys: np.ndarray, cfg, rgb_mean, *, train: bool):
    """Batches ``(input, (flow targets coarse to fine))`` of the pairs in ``order``; augmented with ``keys``."""
    p = cfg.pretrain
    rgb = tf.constant(pairs.rgb)
    depth = tf.constant(np.clip(pairs.depth_m.astype(np.float32), 0.0, cfg.data.depth_clip_m))
    first, second = tf.constant(pairs.first), tf.constant(pairs.second)
    targets = [tf.constant(t) for t in reversed(pairs.targets)]  # coarse to fine, as the network's outputs
    mean = tf.constant(np.tile(np.asarray(rgb_mean, np.float32), 2))
    seed = int(p.seed)

    def load(i, key):
        a, b = first[i], second[i]
        if modality == "rgb":
            x = tf.concat([tf.cast(rgb[a], tf.float32), tf.cast(rgb[b], tf.float32)], axis=-1)
        else:
            x = tf.stack([depth[a], depth[b]], axis=-1)
        ys = [tf.cast(t[i], tf.float32) for t in targets]
        if train:
            draws = tf.random.stateless_uniform([2], seed=tf.stack([tf.constant(seed, tf.int64), key]))
            if modality == "rgb":
                gain = 1.0 + p.brightness * (2.0 * draws[1] - 1.0)
                x = tf.clip_by_value(x * gain, 0.0, 255.0)
                if p.noise_sigma > 0:
                    noise_seed = tf.stack([tf.constant(seed + 1, tf.int64), key])
                    x = x + p.noise_sigma * tf.random.stateless_normal(tf.shape(x), seed=noise_seed)
            if p.flip_prob > 0:
                flip = draws[0] < p.flip_prob
                x = tf.cond(flip, lambda: x[:, ::-1], lambda: x)
                ys = [tf.cond(flip, lambda y=y: y[:, ::-1] * tf.constant([-1.0, 1.0, 1.0]), lambda y=y: y) for y in ys]
        if modality == "rgb":
            x = x - mean
        return x, tuple(ys)

    ds = tf.data.Dataset.from_tensor_slices((order.astype(np.int32), keys.astype(np.int64)))
    ds = ds.map(load, num_parallel_calls=tf.data.AUTOTUNE, deterministic=True)
    return ds.batch(p.batch_size, drop_remainder=train).prefetch(2)


PairCache = dict[tuple[int, ...], tuple[FlowPairs, FlowPairs | None]]


def pretrain_encoder(
    cfg: ExperimentConfig, modality: str, *, force: bool = False, pairs: PairCache | None = None
) -> dict:
    """Pretrain one encoder (see the module doc); returns its summary. ``pairs`` keeps the (training, validation)
    pairs built for each set of target strides, so that encoders of the same strides read and solve them once."""
    if modality not in PRETRAINABLE:
        raise PaperReproError(f"pretrain.modalities: {modality!r} has no encoder to pretrain; expected rgb or depth")
    p = cfg.pretrain
    out = Path(p.out_dir)
    weights_path = out / WEIGHTS_NAME.format(modality)
    summary_path = out / f"{modality}_summary.json"
    if weights_path.is_file() and summary_path.is_file() and not force:
        _logger.info(f"{weights_path}: already pretrained; use --force to pretrain again")
        return json.loads(summary_path.read_text())
    out.mkdir(parents=True, exist_ok=True)
    keras.utils.set_random_seed(p.seed)
    encoder = build_encoder(cfg, modality)
    network = build_flow_network(encoder, decoder_channels=p.decoder_channels, output_stride=p.output_stride)
    strides = flow_output_strides(encoder, p.output_stride)  # coarse to fine
    if len(p.scale_weights) != len(strides):
        raise PaperReproError(
            f"{cfg.path}: pretrain.scale_weights has {len(p.scale_weights)} values; the flow network predicts at "
            f"{len(strides)} strides {strides} (coarse to fine), one weight each"
        )
    start = time.monotonic()
    train_names = training_sequence_names(cfg)
    val_names = validation_sequence_names(cfg)
    _logger.info(f"pretrain {modality}: reading {len(train_names)} training and {len(val_names)} validation sequences")
    train_pairs, val_pairs = _cached_pairs(cfg, train_names, val_names, sorted(strides), {} if pairs is None else pairs)
    initial, val_ds = _fit_flow_network(cfg, modality, network, strides, train_pairs, val_pairs)
    result: dict[str, Any] = {
        "modality": modality,
        "train_sequences": list(train_names),
        "validation_sequences": list(val_names),
    }
    if val_ds is not None:
        scores = network.evaluate(val_ds, return_dict=True, verbose=0)
        result["validation_epe_px"] = float(scores.get(f"flow{strides[-1]}_loss", scores["loss"]))
        result["validation_zero_flow_epe_px"] = zero_flow_epe_px(val_pairs)
    result.update(
        {
            "train_pairs": int(train_pairs.n_pairs),
            "train_zero_flow_epe_px": zero_flow_epe_px(train_pairs),
            "epochs": int(p.epochs),
            "resumed_from_epoch": int(initial),
            "seconds_this_process": round(time.monotonic() - start, 1),
            "cpu": cpu_model_name(),
            "cores": os.cpu_count(),
            "image_size": [cfg.data.image_height, cfg.data.image_width],
            "output_strides": strides,
        }
    )
    _write_pretrained(cfg, encoder, weights_path, summary_path, result)
    return result


def _cached_pairs(cfg: ExperimentConfig, train_names, val_names, fine_to_coarse: list[int], pairs: PairCache):
    """The (training, validation) flow pairs at these target strides, built once per set of strides."""
    p = cfg.pretrain
    key = tuple(fine_to_coarse)
    if key not in pairs:
        pairs[key] = (
            load_flow_pairs(cfg, train_names, both_ways=p.both_ways, strides=fine_to_coarse),
            load_flow_pairs(cfg, val_names, both_ways=False, strides=fine_to_coarse) if val_names else None,
        )
    return pairs[key]


def _fit_flow_network(cfg: ExperimentConfig, modality: str, network, strides, train_pairs: FlowPairs, val_pairs):
    """Fit the flow network over ``pretrain.epochs`` (resuming after the backup's epoch); returns the epoch it
    resumed after and the validation dataset (None without validation pairs)."""
    p = cfg.pretrain
    out = Path(p.out_dir)
    rgb_mean = train_pairs.rgb.reshape(-1, 3).mean(axis=0)
    steps = train_pairs.n_pairs // p.batch_size
    if steps == 0:
        raise PaperReproError(
            f"pretrain {modality}: {train_pairs.n_pairs} pairs, fewer than one batch of {p.batch_size}"
        )
    backup = out / f"{modality}_backup"
    initial = initial_epoch(backup)
    rng = np.random.default_rng(p.seed)
    orders = [rng.permutation(train_pairs.n_pairs)[: steps * p.batch_size] for _ in range(p.epochs)]
    left = range(min(initial, p.epochs - 1), p.epochs)
    order = np.concatenate([orders[e] for e in left])
    keys = np.concatenate([e * train_pairs.n_pairs + np.arange(steps * p.batch_size) for e in left])
    train_ds = _dataset(train_pairs, modality, order, keys, cfg, rgb_mean, train=True)
    val_ds = None
    if val_pairs is not None:
        val_order = np.arange(val_pairs.n_pairs)
        val_ds = _dataset(val_pairs, modality, val_order, val_order, cfg, rgb_mean, train=False)
    network.compile(
        optimizer=keras.optimizers.Adam(p.learning_rate),
        loss=[MaskedEPE() for _ in strides],
        loss_weights=list(p.scale_weights),
    )
    history_path = out / f"{modality}_history.csv"
    if history_path.exists() and not initial:
        history_path.unlink()
    _logger.info(
        f"pretrain {modality}: {train_pairs.n_pairs} pairs ({train_pairs.rgb.shape[1]}x{train_pairs.rgb.shape[2]}, "
        f"frame steps {list(p.frame_steps)}), {steps} steps x {p.epochs} epochs, batch {p.batch_size}; "
        f"zero-flow EPE {zero_flow_epe_px(train_pairs):.3f} px"
        + (f", resuming after epoch {initial}" if initial else "")
    )
    with tensorflow_disk_errors(out):
        network.fit(
            train_ds,
            epochs=p.epochs,
            steps_per_epoch=steps,
            callbacks=[  # as training's (paper_repro.train.loop): the disk check first, the backup last
                DiskSpaceGuard(out, initial),
                NamedCSVLogger(str(history_path), append=True),
                AtomicBackupAndRestore(str(backup), delete_checkpoint=True),
            ],
            verbose=2,
            **({"validation_data": val_ds} if val_ds is not None else {}),
        )
    return initial, val_ds


def _write_pretrained(cfg: ExperimentConfig, encoder, weights_path: Path, summary_path: Path, result: dict) -> None:
    """The encoder's weights, its summary (with the weights' sha256), the resolved config and the manifest."""
    out = Path(cfg.pretrain.out_dir)
    save_encoder_weights(encoder, weights_path)
    result["weights_sha256"] = sha256_file(weights_path)
    atomic_write_text(summary_path, json.dumps(result, indent=2) + "\n")
    write_resolved(cfg, out / "config.toml")
    write_manifest(out)
    _logger.info(
        f"pretrain {result['modality']}: wrote {weights_path}"
        + (
            f"; validation EPE {result['validation_epe_px']:.3f} px (zero flow "
            f"{result['validation_zero_flow_epe_px']:.3f} px)"
            if "validation_epe_px" in result
            else ""
        )
    )


def save_encoder_weights(encoder, path: Path) -> Path:
    """``encoder``'s weights at ``path`` (``*.weights.h5``), written under Keras' partial name and renamed when
    complete, the free space checked first (:func:`~paper_repro.train.keras_objects.save_weights_atomically`)."""
    return save_weights_atomically(encoder, path, what="the pretrained encoder")


def write_manifest(out: Path) -> Path:
    """``MANIFEST.sha256`` (``sha256sum -c`` format) of every pretrained encoder in ``out``."""
    lines = [f"{sha256_file(f)}  {f.name}" for f in sorted(out.glob(WEIGHTS_NAME.format("*")))]
    return atomic_write_text(out / MANIFEST, "\n".join(lines) + "\n")


def pretrain(cfg: ExperimentConfig, modalities=None, *, force: bool = False) -> list[dict]:
    """Every encoder of ``pretrain.modalities`` (or ``modalities``), one after another."""
    chosen = tuple(modalities or cfg.pretrain.modalities)
    if not chosen:  # the paper's profile: nothing to pretrain (make pipeline runs this step for every profile)
        _logger.info(f"{cfg.name}: pretrain.modalities is empty; no encoder is pretrained")
        return []
    pairs: PairCache = {}  # the RGB and depth encoders of one profile share their pairs and targets
    return [pretrain_encoder(cfg, m, force=force, pairs=pairs) for m in chosen]
