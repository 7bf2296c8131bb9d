"""Training's backup and best-checkpoint files are complete or absent, even when a run is killed while writing."""

from __future__ import annotations

import json

import keras
import numpy as np
import pytest

from paper_repro.errors import PaperReproError
from paper_repro.keras_training import AtomicBackupAndRestore, AtomicModelCheckpoint, partial_path
from paper_repro.memory import release_memory
from paper_repro.train import loop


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
