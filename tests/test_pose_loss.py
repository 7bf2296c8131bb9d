"""The pose loss: per pair, and on the window's composed motion (train.composed_weight)."""

from __future__ import annotations

from pathlib import Path

import keras
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paper_repro.config import load_experiment
from paper_repro.errors import ConfigError
from paper_repro.geometry import integrate_relative, vector_to_pose
from paper_repro.train.keras_objects import PoseLoss, composed_motions, rotvec_to_matrix

BASE = Path(__file__).resolve().parents[1] / "experiments" / "base.toml"


@pytest.fixture
def windows(rng) -> np.ndarray:
    v = np.concatenate([rng.normal(0, 0.02, (3, 7, 3)), rng.normal(0, 0.05, (3, 7, 3))], axis=-1)
    v[0, 0, 3:] = 0.0  # an exact zero rotation takes the series branch
    v[1, 2, 3:] = [1e-5, -2e-5, 0.0]
    return v.astype(np.float32)


def test_rotvec_to_matrix_is_scipys(windows):
    got = np.asarray(rotvec_to_matrix(keras.ops.convert_to_tensor(windows[..., 3:])))
    want = Rotation.from_rotvec(windows[..., 3:].reshape(-1, 3)).as_matrix().reshape(*windows.shape[:2], 3, 3)
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_composed_motions_are_the_integrated_trajectory(windows):
    t, r = composed_motions(keras.ops.convert_to_tensor(windows))
    for b in range(len(windows)):
        poses = integrate_relative(vector_to_pose(windows[b].astype(np.float64)))[1:]  # in the first camera
        np.testing.assert_allclose(np.asarray(t)[b], poses[:, :3, 3], atol=1e-6)
        np.testing.assert_allclose(np.asarray(r)[b], poses[:, :3, :3], atol=1e-6)


def test_composed_term_adds_to_the_per_pair_loss_and_vanishes_at_the_target(windows):
    shrunk = windows * 0.5
    per_pair = float(PoseLoss(1.0)(windows, shrunk))
    both = float(PoseLoss(1.0, composed_weight=1.0)(windows, shrunk))
    assert both > per_pair > 0
    assert float(PoseLoss(1.0, composed_weight=1.0)(windows, windows)) == pytest.approx(0.0, abs=1e-10)
    # A bias (the same error in every pair) costs the composed term more than errors of the same size that cancel.
    bias = windows.copy()
    bias[..., 0] += 0.01
    alternating = windows.copy()
    alternating[..., 0] += 0.01 * (-1.0) ** np.arange(7)
    assert float(PoseLoss(0.0, 1.0)(windows, bias)) > 2 * float(PoseLoss(0.0, 1.0)(windows, alternating))
    config = PoseLoss(2.0, composed_weight=0.5).get_config()
    assert PoseLoss.from_config(config).composed_weight == 0.5


def test_composed_weight_needs_rotation_vectors():
    assert load_experiment(BASE).train.composed_weight == 0.0
    with pytest.raises(ConfigError, match='needs train.rotation = "rotvec"'):
        load_experiment(BASE, ["train.composed_weight=1.0", 'train.rotation="euler"'])
    with pytest.raises(ConfigError, match="train.composed_weight"):
        load_experiment(BASE, ["train.composed_weight=-1.0"])


def test_standardized_loss_divides_each_component_by_its_variance(windows):
    """train.loss_scale = "standardized": an error of one std costs the same in every component."""
    std = np.array([0.01, 0.02, 0.04, 0.1, 0.2, 0.4], dtype=np.float32)
    loss = PoseLoss(1.0, component_std=std.tolist())
    for k in range(6):
        shifted = windows.copy()
        shifted[..., k] += std[k]
        assert float(loss(windows, shifted)) == pytest.approx(1 / 3, rel=1e-5)
    # The physical loss weighs the same errors by their size in m and rad: the rotation ones dominate.
    physical = [float(PoseLoss(1.0)(windows, windows + np.eye(6, dtype=np.float32)[k] * std[k])) for k in range(6)]
    assert physical[5] > 100 * physical[0]
    assert PoseLoss.from_config(loss.get_config()).component_std == pytest.approx(std.tolist())
    with pytest.raises(ValueError, match="6 positive"):
        PoseLoss(1.0, component_std=[0.1, 0.0, 0.1, 0.1, 0.1, 0.1])


def test_loss_scale_defaults_to_the_papers_units():
    assert load_experiment(BASE).train.loss_scale == "physical"
    with pytest.raises(ConfigError, match="loss_scale must be one of"):
        load_experiment(BASE, ['train.loss_scale="metres"'])
