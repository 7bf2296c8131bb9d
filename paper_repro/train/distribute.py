"""The TensorFlow side of a training process: its devices, seed, determinism and tf.distribute strategy. The
strategies: ``default``, ``mirrored`` (one machine, several devices) and
``multi_worker`` (several processes or machines, described by the ``TF_CONFIG`` environment variable).

Keras 3's ``fit`` does not yet run under ``MultiWorkerMirroredStrategy`` as shipped (keras-team/keras#20585):
it reduces a sample batch and the scalar logs with cross-worker collectives that fail on eager tensors.
:func:`prepare_model_for_strategy` works around both spots for that strategy only; gradients are still
all-reduced across workers by the strategy, which is what makes the training data-parallel.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import keras
import tensorflow as tf
from keras.src.backend.tensorflow import trainer as keras_tf_trainer

from paper_repro.config.schema import STRATEGIES  # train.strategy's choices (re-exported)
from paper_repro.errors import PaperReproError


def configure_devices(strategy: str, cpu_replicas: int) -> None:
    """Before TensorFlow starts: on a machine without GPUs, ``mirrored`` splits the CPU into logical devices.

    Must run before any TensorFlow op; afterwards TensorFlow refuses to change devices.
    """
    if strategy != "mirrored" or tf.config.list_physical_devices("GPU"):
        return
    cpus = tf.config.list_physical_devices("CPU")
    try:
        tf.config.set_logical_device_configuration(
            cpus[0], [tf.config.LogicalDeviceConfiguration() for _ in range(cpu_replicas)]
        )
    except RuntimeError:
        if len(tf.config.list_logical_devices("CPU")) != cpu_replicas:
            raise PaperReproError(
                f"train.strategy = 'mirrored' over {cpu_replicas} CPU devices must be set up before TensorFlow "
                "starts; run training in a fresh process"
            ) from None


def make_strategy(strategy: str):
    """The tf.distribute strategy named by the config (``train.strategy``)."""
    if strategy not in STRATEGIES:
        raise PaperReproError(f"train.strategy must be one of {', '.join(STRATEGIES)}. Received: {strategy!r}")
    if strategy == "default":
        return tf.distribute.get_strategy()
    if strategy == "mirrored":
        gpus = tf.config.list_logical_devices("GPU")
        devices = [d.name for d in gpus] or [d.name for d in tf.config.list_logical_devices("CPU")]
        return tf.distribute.MirroredStrategy(devices)
    if "TF_CONFIG" not in os.environ:
        raise PaperReproError(
            "train.strategy = 'multi_worker' needs the TF_CONFIG environment variable describing the cluster "
            '(e.g. {"cluster": {"worker": ["host1:port", "host2:port"]}, "task": {"type": "worker", "index": 0}})'
        )
    return tf.distribute.MultiWorkerMirroredStrategy()


def worker_index() -> int:
    """This process's index in a multi-worker cluster (0 = chief; 0 without TF_CONFIG)."""
    task = json.loads(os.environ.get("TF_CONFIG", "{}")).get("task", {})
    return int(task.get("index", 0)) if task.get("type", "worker") in ("worker", "chief") else 0


def is_chief() -> bool:
    return worker_index() == 0


def prepare_model_for_strategy(model, strategy, dataset) -> None:
    """Work around keras-team/keras#20585 for MultiWorkerMirroredStrategy (no-op for other strategies).

    One local (inputs, targets) batch of ``dataset`` builds the model's metrics symbolically.
    """
    if not isinstance(strategy, tf.distribute.MultiWorkerMirroredStrategy):
        return
    sample_batch = next(iter(dataset.take(1)))

    def symbolic_build(iterator=None, data_batch=None):
        with strategy.scope():
            model._symbolic_build(data_batch=sample_batch)

    model._maybe_symbolic_build = symbolic_build
    # Logs (loss, metrics) are then averaged over this worker's replicas only; gradients stay global.
    keras_tf_trainer._collective_all_reduce_multi_worker = lambda _strategy: False


def make_deterministic(jit_compile: bool) -> None:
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


def start_training_process(cfg, seed: int, out: Path):
    """The devices, the seed, determinism and the distribution strategy; returns (strategy, the folder this process
    writes)."""
    configure_devices(cfg.train.strategy, cfg.train.cpu_replicas)  # before any TensorFlow op
    keras.utils.set_random_seed(seed)
    if cfg.train.deterministic:
        make_deterministic(cfg.train.jit_compile)
    strategy = make_strategy(cfg.train.strategy)
    chief = is_chief()
    # Non-chief workers of a multi-worker run write into a private folder, as tf.distribute requires.
    write_dir = out if chief else out / f".worker{worker_index()}"
    write_dir.mkdir(parents=True, exist_ok=True)
    return strategy, write_dir
