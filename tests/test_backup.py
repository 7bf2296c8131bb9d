"""Training's backup and best-checkpoint files are complete or absent, even when a run is killed while writing."""

from __future__ import annotations

import errno
import json
import os

import keras
import numpy as np
import pytest

from paper_repro.errors import PaperReproError
from paper_repro.memory import release_memory
from paper_repro.train import loop
from paper_repro.train.keras_objects import (
    AtomicBackupAndRestore,
    AtomicModelCheckpoint,
    DiskSpaceGuard,
    NamedCSVLogger,
    partial_path,
    save_weights_atomically,
    tensorflow_disk_errors,
    weights_file_bytes,
)


def _model(seed: int = 0) -> keras.Model:
    keras.utils.set_random_seed(seed)
    model = keras.Sequential([keras.Input((3,)), keras.layers.Dense(2)])
    model.compile(optimizer=keras.optimizers.Adam(1e-3), loss="mse")
    model.optimizer.build(model.trainable_variables)  # as after a training step: the backup holds its moments
    return model


def _weights(model: keras.Model) -> list[np.ndarray]:
    return [np.array(w) for w in model.get_weights()]


def test_partial_path_keeps_keras_suffix(tmp_path):
    assert partial_path(tmp_path / "latest.weights.h5").name == "latest.partial.weights.h5"
    with pytest.raises(ValueError, match=r"\.weights\.h5"):
        partial_path(tmp_path / "model.keras")


def test_a_save_killed_midway_leaves_the_previous_backup(tmp_path, monkeypatch):
    model = _model()
    backup = AtomicBackupAndRestore(str(tmp_path / "backup"), delete_checkpoint=False)
    backup.set_model(model)
    backup.on_epoch_end(0)
    saved = _weights(model)
    assert json.loads((tmp_path / "backup" / "training_metadata.json").read_text())["epoch"] == 1

    model.set_weights([w + 1.0 for w in saved])

    def killed(filepath, overwrite=True):  # writes part of the file, then the process "dies"
        with open(filepath, "wb") as f:
            f.write(b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
        raise KeyboardInterrupt

    monkeypatch.setattr(model, "save_weights", killed)
    with pytest.raises(KeyboardInterrupt):
        backup.on_epoch_end(1)
    monkeypatch.undo()
    assert json.loads((tmp_path / "backup" / "training_metadata.json").read_text())["epoch"] == 1

    resumed = _model(seed=1)
    restore = AtomicBackupAndRestore(str(tmp_path / "backup"))
    restore.set_model(resumed)
    restore.on_train_begin()
    for a, b in zip(_weights(resumed), saved, strict=True):
        np.testing.assert_array_equal(a, b)
    assert resumed._initial_epoch == 1


def test_an_unreadable_backup_is_an_error_naming_it(tmp_path):
    folder = tmp_path / "backup"
    folder.mkdir()
    (folder / "latest.weights.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 64)  # truncated by an older kit
    restore = AtomicBackupAndRestore(str(folder))
    restore.set_model(_model())
    with pytest.raises(PaperReproError, match=r"latest\.weights\.h5: the backup of an interrupted run cannot be read"):
        restore.on_train_begin()


def test_best_checkpoint_is_renamed_into_place(tmp_path):
    model = _model()
    best = tmp_path / "best.weights.h5"
    checkpoint = AtomicModelCheckpoint(best, monitor="val_loss", save_best_only=True)
    checkpoint.set_model(model)
    checkpoint.on_train_begin()
    checkpoint.on_epoch_end(0, {"val_loss": 1.0})
    assert best.is_file() and not partial_path(best).exists()
    first = best.read_bytes()
    model.set_weights([w + 1.0 for w in _weights(model)])
    checkpoint.on_epoch_end(1, {"val_loss": 2.0})  # no improvement: the best stays
    assert best.read_bytes() == first
    checkpoint.on_epoch_end(2, {"val_loss": 0.5})
    restored = _model(seed=3)
    restored.load_weights(str(best))
    for a, b in zip(_weights(restored), _weights(model), strict=True):
        np.testing.assert_array_equal(a, b)


def test_train_runs_releases_memory_after_each_network(monkeypatch):
    calls = []
    monkeypatch.setattr(loop, "train", lambda cfg, split, modality, seed, force: calls.append(("train", split, seed)))
    monkeypatch.setattr(loop, "release_memory", lambda: calls.append(("release",)))
    loop.train_runs(None, ["a", "b"], [0, 1], "imu")
    assert calls == [c for s in ("a", "b") for seed in (0, 1) for c in (("train", s, seed), ("release",))]
    with pytest.raises(PaperReproError, match="modality"):
        loop.train_runs(None, ["a"], [0], "sonar")


def test_release_memory_leaves_keras_usable():
    release_memory()
    model = _model()
    assert model.predict(np.zeros((1, 3)), verbose=0).shape == (1, 2)


# --------------------------------------------------------------------------------------------------------
# A full disk (issue 40): training stops at the epoch's end, naming the path, the last backup kept; nothing
# half-written is left. tests/test_pipeline.py shows it on a real tmpfs, with the resume.


def _files(folder) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def _epoch_callbacks(tmp_path):
    """The loop's order: the disk check first, the best checkpoint, the history row, the backup last."""
    return [
        DiskSpaceGuard(tmp_path),
        AtomicModelCheckpoint(tmp_path / "best.weights.h5", monitor="val_loss", save_best_only=True),
        NamedCSVLogger(str(tmp_path / "history.csv"), append=True),
        AtomicBackupAndRestore(str(tmp_path / "backup"), delete_checkpoint=False),
    ]


def test_a_full_disk_stops_at_the_epoch_end_before_writing_and_keeps_the_backup(tmp_path, monkeypatch):
    import paper_repro.atomic

    model = _model()
    callbacks = _epoch_callbacks(tmp_path)
    for c in callbacks:
        c.set_model(model)
        c.on_train_begin()
    for c in callbacks:
        c.on_epoch_end(0, {"loss": 1.0, "val_loss": 1.0})
    before = {name: (tmp_path / name).read_bytes() for name in _files(tmp_path)}
    assert sorted(before) == ["backup/latest.weights.h5", "backup/training_metadata.json", "best.weights.h5",
                              "history.csv"]  # fmt: skip

    monkeypatch.setattr(paper_repro.atomic, "free_bytes", lambda path: weights_file_bytes(model) - 1)
    with pytest.raises(OSError) as e:
        callbacks[0].on_epoch_end(1, {"loss": 0.5, "val_loss": 0.5})
    assert (e.value.errno, e.value.filename) == (errno.ENOSPC, str(tmp_path))
    assert e.value.strerror.startswith("No space left on device (saving epoch 2 needs about ")
    assert e.value.strerror.endswith(
        "; the backup of epoch 1 is kept: free some space and run again to resume from it)"
    )
    # Each writer checks too: neither starts a file that cannot fit (h5py would crash on it)
    for c, name in ((callbacks[1], "best.weights.h5"), (callbacks[3], "backup/latest.weights.h5")):
        with pytest.raises(OSError, match="No space left on device") as e:
            c.on_epoch_end(1, {"loss": 0.5, "val_loss": 0.5})
        assert e.value.filename == str(tmp_path / name)
    assert {name: (tmp_path / name).read_bytes() for name in _files(tmp_path)} == before  # nothing new, no partial
    assert json.loads((tmp_path / "backup" / "training_metadata.json").read_text())["epoch"] == 1


def test_a_fresh_run_on_a_full_disk_stops_before_the_first_epoch(tmp_path, monkeypatch):
    import paper_repro.atomic

    monkeypatch.setattr(paper_repro.atomic, "free_bytes", lambda path: 4096)
    guard = DiskSpaceGuard(tmp_path)
    guard.set_model(_model())
    with pytest.raises(OSError, match=r"an epoch's backup needs about .* 4 kB free; no epoch was backed up yet"):
        guard.on_train_begin()


def test_weights_that_fail_half_way_leave_no_partial_and_name_the_file(tmp_path, monkeypatch):
    model = _model()
    target = tmp_path / "best.weights.h5"
    save_weights_atomically(model, target, what="the best weights")
    old = target.read_bytes()

    def full(filepath, overwrite=True):  # h5py's own error: a page of HDF5 internals, naming the partial file
        with open(filepath, "wb") as f:
            f.write(b"\x89HDF\r\n\x1a\n")
        raise OSError(errno.ENOSPC, f"Can't close file (file write failed: filename = '{filepath}', errno = 28)")

    monkeypatch.setattr(model, "save_weights", full)
    with pytest.raises(OSError) as e:
        save_weights_atomically(model, target, what="the best weights")
    assert (e.value.errno, e.value.strerror, e.value.filename) == (errno.ENOSPC, os.strerror(errno.ENOSPC), str(target))
    assert _files(tmp_path) == ["best.weights.h5"] and target.read_bytes() == old


def test_history_rows_on_a_full_disk_name_the_file(tmp_path, monkeypatch):
    logger = NamedCSVLogger(str(tmp_path / "history.csv"))
    logger.set_model(_model())
    logger.on_train_begin()

    class Full:
        def write(self, *a):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        flush = write

    monkeypatch.setattr(logger, "csv_file", Full())
    with pytest.raises(OSError) as e:
        logger.on_epoch_end(0, {"loss": 1.0})
    assert e.value.filename == str(tmp_path / "history.csv")


def test_tensorflow_disk_errors_become_one_line_naming_the_file(tmp_path):
    import tensorflow as tf

    events = tmp_path / "tensorboard" / "validation" / "events.out.tfevents.1.v2"
    message = f"{{{{function_node __wrapped__CreateSummaryFileWriter}}}} {events}; No space left on device"
    with pytest.raises(OSError) as e, tensorflow_disk_errors(tmp_path):
        raise tf.errors.ResourceExhaustedError(None, None, message)
    assert (e.value.errno, e.value.filename) == (errno.ENOSPC, str(events))
    with pytest.raises(tf.errors.InvalidArgumentError), tensorflow_disk_errors(tmp_path):
        raise tf.errors.InvalidArgumentError(None, None, "not about the disk")
