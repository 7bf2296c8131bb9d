"""Byte-reproducible artifacts (issue 40): the same model or figure saved twice gives the same bytes, so a rerun is
checked by sha256 alone. The smoke pipeline's rerun (REPRODUCE.md section 9) shows it end to end."""

from __future__ import annotations

import errno
import hashlib
import os
import time
import zipfile

import numpy as np
import pytest

from paper_repro.reproducible import FIXED_DATE_SAVED, FIXED_ZIP_TIME, save_figure, save_keras_model


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _model():
    import keras

    keras.utils.set_random_seed(0)
    return keras.Sequential([keras.Input((3,)), keras.layers.Dense(2, name="dense")])


def test_a_saved_model_has_the_same_bytes_every_time(tmp_path):
    import keras

    model = _model()
    first = save_keras_model(model, tmp_path / "a" / "model.keras")
    time.sleep(1.1)  # Keras stamps the second of the save into the zip and metadata.json
    second = save_keras_model(model, tmp_path / "b" / "model.keras")
    assert _sha(first) == _sha(second)
    with zipfile.ZipFile(first) as z:
        assert [i.filename for i in z.infolist()] == ["metadata.json", "config.json", "model.weights.h5"]
        assert {i.date_time for i in z.infolist()} == {FIXED_ZIP_TIME}
        assert f'"date_saved": "{FIXED_DATE_SAVED}"' in z.read("metadata.json").decode()
    loaded = keras.models.load_model(first)
    for a, b in zip(loaded.get_weights(), model.get_weights(), strict=True):
        np.testing.assert_array_equal(a, b)
    assert sorted(p.name for p in first.parent.iterdir()) == ["model.keras"]  # no temporary left
    assert oct(first.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_model_save_on_a_full_disk_names_the_file_and_leaves_nothing(tmp_path, monkeypatch):
    model = _model()
    real_save = type(model).save

    def full(self, path, *args, **kwargs):
        real_save(self, path, *args, **kwargs)  # a whole raw archive, then the disk fills
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(type(model), "save", full)
    with pytest.raises(OSError) as e:
        save_keras_model(model, tmp_path / "model.keras")
    assert (e.value.errno, e.value.filename) == (errno.ENOSPC, str(tmp_path / "model.keras"))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("fmt", ["png", "pdf", "svg"])
def test_a_figure_saves_the_same_bytes_every_time(tmp_path, fmt):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [0, 1, 0], label="a line")
    ax.scatter(np.arange(50), np.sin(np.arange(50)), s=2, rasterized=True)
    ax.legend()
    first = save_figure(fig, tmp_path / f"a.{fmt}", dpi=60)
    time.sleep(1.1)  # a PDF's CreationDate, an SVG's Date: to the second
    second = save_figure(fig, tmp_path / f"b.{fmt}", dpi=60)
    plt.close(fig)
    assert first.read_bytes() == second.read_bytes()
    assert b"CreationDate" not in first.read_bytes() and b"<dc:date>" not in first.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"a.{fmt}", f"b.{fmt}"]
