"""train.checkpoint = "best_validation" keeps the epoch of least validation loss, never another (issue 42).

Histories with a known best epoch: the pure choice (:func:`best_epoch`, a resumed run's bar), the checkpoint
callback the loop builds fed those losses epoch by epoch, and a three-epoch training of a tiny IMU network on
text-only sequences (no frames are read), whose kept model scores the least ``val_loss`` of its history.csv.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from paper_repro.train.run_folder import CHECKPOINT_MONITOR, best_epoch, best_so_far, validation_losses

REPO = Path(__file__).resolve().parents[1]
# Best epoch 4 (1-based), worst epoch 5, neither first nor last, a tie at 2.0 and an epoch without a value.
HISTORY = [3.0, 2.0, 2.0, 0.5, 4.0, float("nan"), 1.0]


def test_best_epoch_is_the_least_validation_loss():
    assert best_epoch(HISTORY) == 4
    assert best_epoch([5.0, 4.0, 3.0]) == 3 and best_epoch([1.0, 2.0, 3.0]) == 1
    assert best_epoch([2.0, 1.0, 1.0]) == 2  # a tie keeps the first: a later epoch must be strictly better
    assert best_epoch([float("nan")] * 2) is None and best_epoch([]) is None
    assert CHECKPOINT_MONITOR == "val_loss"


def _history_csv(path: Path, val: list[float]) -> Path:
    lines = ["epoch,loss,val_loss"] + [f"{i},{1.0 + i},{'' if math.isnan(v) else v}" for i, v in enumerate(val)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_resumed_runs_bar_is_the_least_loss_of_the_epochs_done(tmp_path):
    history = _history_csv(tmp_path / "history.csv", HISTORY)
    assert validation_losses([{"val_loss": "2.5"}, {"val_loss": ""}, {}])[0] == 2.5
    assert best_so_far(history, 3) == 2.0
    assert best_so_far(history, 5) == 0.5 and best_so_far(history, 7) == 0.5
    assert best_so_far(history, 0) is None


def _tiny_model():
    import keras

    inputs = keras.Input((2,))
    return keras.Model(inputs, keras.layers.Dense(1, name="d")(inputs))


def _kept_epoch(model, path: Path) -> int:
    """Which epoch's weights ``path`` holds: epoch e's model has every weight equal to e."""
    model.load_weights(str(path))
    values = {float(v) for w in model.get_weights() for v in np.ravel(w)}
    assert len(values) == 1
    return int(values.pop())


def _feed(checkpoint, model, losses, first_epoch: int = 1) -> None:
    checkpoint.set_model(model)
    for epoch, loss in enumerate(losses, start=first_epoch):
        model.set_weights([np.full_like(w, epoch) for w in model.get_weights()])
        checkpoint.on_epoch_end(epoch - 1, {"loss": 1.0, CHECKPOINT_MONITOR: loss})


def test_the_loops_checkpoint_keeps_the_epoch_of_least_validation_loss(tmp_path):
    from paper_repro.train.keras_objects import best_validation_checkpoint

    val = [3.0, 2.0, 2.0, 0.5, 4.0, 1.0]  # best epoch 4; the worst (5) and the last (6) come after it
    model, best = _tiny_model(), tmp_path / "best.weights.h5"
    _feed(best_validation_checkpoint(best, CHECKPOINT_MONITOR), model, val)
    assert _kept_epoch(model, best) == best_epoch(val) == 4
    # Resumed after epoch 4 with that bar: epochs 5 (worse) and 6 (worse than 0.5) keep epoch 4's weights ...
    _feed(best_validation_checkpoint(best, CHECKPOINT_MONITOR, 0.5), model, [4.0, 1.0], first_epoch=5)
    assert _kept_epoch(model, best) == 4
    # ... and a later epoch below the bar replaces them.
    _feed(best_validation_checkpoint(best, CHECKPOINT_MONITOR, 0.5), model, [0.7, 0.25], first_epoch=5)
    assert _kept_epoch(model, best) == 6


# --------------------------------------------------------------------------------------------------------
# A real training run


def _text_sequence(folder: Path, gt_rows: list[str], imu_cfg) -> None:
    """A TUM-layout folder with ground truth, frame lists at 30 Hz (no images: an IMU network reads none) and the
    IMU synthesised from the ground truth."""
    from paper_repro.imu import write_sequence_imu

    folder.mkdir(parents=True)
    (folder / "groundtruth.txt").write_text("# timestamp tx ty tz qx qy qz qw\n" + "\n".join(gt_rows) + "\n")
    t0, t1 = float(gt_rows[0].split()[0]), float(gt_rows[-1].split()[0])
    stamps = np.arange(t0 + 0.05, t1 - 0.05, 1 / 30)
    for kind in ("rgb", "depth"):
        rows = [f"{t:.6f} {kind}/{t:.6f}.png" for t in stamps]
        (folder / f"{kind}.txt").write_text(f"# {kind}\n" + "\n".join(rows) + "\n")
    write_sequence_imu(folder, imu_cfg)


@pytest.fixture(scope="module")
def tiny_imu_run(tmp_path_factory, tum):
    """Three epochs of the smoke profile's IMU network on 6 s of fr1/xyz, validated on 3 s of fr2/desk."""
    from paper_repro.config import load_experiment
    from paper_repro.train import train

    root = tmp_path_factory.mktemp("tiny_imu")
    overrides = [
        f'data.root="{root / "data"}"',
        f'data.cache_dir="{root / "cache"}"',
        f'train.runs_root="{root / "runs"}"',
        "train.epochs=3",
        "train.learning_rate=0.01",  # large: the validation loss moves from epoch to epoch
        'splits.smoke.train=["tiny_train"]',
        'splits.smoke.validation=["tiny_val"]',
        'splits.smoke.test=["tiny_val"]',
    ]
    cfg = load_experiment(REPO / "experiments" / "smoke.toml", overrides)
    for name, source, start in (("tiny_train", "fr1_xyz", 100), ("tiny_val", "fr2_desk", 300)):
        rows = [r for r in (tum / source / "groundtruth.txt").read_text().splitlines() if not r.startswith("#")]
        span = 6.0 if name == "tiny_train" else 3.0
        t0 = float(rows[start].split()[0])
        _text_sequence(root / "data" / name, [r for r in rows if t0 <= float(r.split()[0]) <= t0 + span], cfg.imu)
    return cfg, train(cfg, "smoke", "imu", verbose=0)


def _validation_loss(cfg, model) -> float:
    """The mean pose loss of ``model`` over the split's validation windows, as Keras' validation computes it."""
    from paper_repro.modalities import network_inputs
    from paper_repro.train.datasets import validation_data
    from paper_repro.train.keras_objects import PoseLoss

    dataset, steps, _ = validation_data(cfg, cfg.split("smoke"), network_inputs("imu"))
    loss = PoseLoss(cfg.train.rotation_weight, cfg.train.composed_weight)
    values = [float(loss(y, model(x, training=False))) for x, y in dataset.take(steps)]
    return float(np.mean(values))


def test_a_trained_run_keeps_the_model_of_least_validation_loss(tiny_imu_run):
    import keras

    cfg, result = tiny_imu_run
    rows = (result.run_dir / "history.csv").read_text().splitlines()
    header = rows[0].split(",")
    val = [float(r.split(",")[header.index("val_loss")]) for r in rows[1:]]
    assert len(val) == cfg.train.epochs == 3
    assert max(val) - min(val) > 1e-3 * min(val), val  # the epochs differ: keeping another one cannot pass
    summary = json.loads((result.run_dir / "summary.json").read_text())
    assert summary["best_epoch"] == summary["kept_epoch"] == int(np.argmin(val)) + 1
    assert summary["best_val_loss"] == pytest.approx(min(val))
    kept = keras.models.load_model(result.model_path, compile=False)
    assert _validation_loss(cfg, kept) == pytest.approx(min(val), rel=1e-4)
