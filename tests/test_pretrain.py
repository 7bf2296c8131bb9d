"""Encoder pretraining on exact optical flow (paper_repro.pretrain): the targets, the network, the weights' path
into the odometry networks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from paper_repro.pretrain.pairs import build_flow_pairs, pair_flow, pool_flow, sequence_pairs, zero_flow_epe_px
from paper_repro.tum.sequences import CAMERAS


def _camera(h=48, w=64):
    return CAMERAS["fr1"].resized(h, w)


def test_pool_flow_means_only_valid_pixels():
    flow = np.zeros((4, 4, 2), np.float32)
    flow[0, 0] = [4.0, 8.0]
    flow[0, 1] = [100.0, 100.0]  # invalid: must not enter the mean
    valid = np.zeros((4, 4), bool)
    valid[0, 0] = True
    valid[1, 1] = True  # flow 0 there
    out = pool_flow(flow, valid, 2)
    assert out.shape == (2, 2, 3)
    np.testing.assert_allclose(out[0, 0], [2.0, 4.0, 1.0])
    np.testing.assert_allclose(out[1, 1], [0.0, 0.0, 0.0])  # no valid pixel: flow 0, valid 0
    with pytest.raises(ValueError, match="multiple of the stride"):
        pool_flow(np.zeros((5, 4, 2)), np.ones((5, 4), bool), 2)


def test_pair_flow_of_a_sideways_step_is_minus_f_t_over_z():
    camera = _camera()
    depth = np.full((48, 64), 2.0, np.float32)
    relative = np.eye(4)
    relative[0, 3] = 0.1  # the second camera 0.1 m to the right: the scene moves left by fx * 0.1 / 2 pixels
    flow, valid = pair_flow(depth, relative, camera)
    expected = -camera.fx * 0.1 / 2.0
    np.testing.assert_allclose(flow[valid][:, 0], expected, rtol=1e-5)
    np.testing.assert_allclose(flow[valid][:, 1], 0.0, atol=1e-5)
    # pixels that leave the image on the left are not valid; the rest are
    columns_out = int(np.ceil(-expected))
    assert not valid[:, : columns_out - 1].any() and valid[:, columns_out + 1 :].all()
    depth[5, 40] = 0.0  # no depth there: no target
    assert not pair_flow(depth, relative, camera)[1][5, 40]


def test_sequence_pairs_stay_in_segments_and_reverse():
    poses = np.tile(np.eye(4), (6, 1, 1))
    poses[2] = np.nan  # no ground truth at frame 2
    segment = np.array([0, 0, 0, 0, 1, 1])
    first, second = sequence_pairs(poses, segment, (1, 2), both_ways=False)
    pairs = set(zip(first.tolist(), second.tolist(), strict=True))
    assert pairs == {(0, 1), (4, 5), (1, 3)}
    first2, second2 = sequence_pairs(poses, segment, (1, 2), both_ways=True)
    assert set(zip(first2.tolist(), second2.tolist(), strict=True)) == pairs | {(b, a) for a, b in pairs}


def test_build_flow_pairs_offsets_sequences_and_scores_zero_flow():
    camera = _camera()
    n = 4
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = 0.02 * np.arange(n)  # 2 cm to the right per frame
    rgb = np.zeros((n, 48, 64, 3), np.uint8)
    depth = np.full((n, 48, 64), 2.0)
    seq = (rgb, depth, poses, np.zeros(n, int), camera)
    pairs = build_flow_pairs([seq, seq], frame_steps=(1,), strides=(4, 8), both_ways=False)
    assert pairs.n_pairs == 6 and pairs.rgb.shape[0] == 8
    assert pairs.first.tolist() == [0, 1, 2, 4, 5, 6]
    assert [t.shape for t in pairs.targets] == [(6, 12, 16, 3), (6, 6, 8, 3)]
    step_px = camera.fx * 0.02 / 2.0
    assert zero_flow_epe_px(pairs) == pytest.approx(step_px, rel=1e-2)
    with pytest.raises(ValueError, match="no sequences"):
        build_flow_pairs([], frame_steps=(1,), strides=(4,), both_ways=False)


def test_flow_network_shapes_and_encoder_weights_load_into_the_odometry_network(tmp_path):
    keras = pytest.importorskip("keras")
    from paper_repro.errors import ModelError
    from paper_repro.models import OdometryModel
    from paper_repro.models.encoders import RGBEncoder
    from paper_repro.pretrain.flow_net import MaskedEPE, build_flow_network, flow_output_strides

    layers = [
        {"name": "conv1", "kernel": 3, "stride": 2, "channels": 4},
        {"name": "conv2", "kernel": 3, "stride": 2, "channels": 8},
        {"name": "conv6", "kernel": 3, "stride": 2, "channels": 8},
    ]
    encoder = RGBEncoder(layers, image_height=32, image_width=48, batch_norm=True, name="rgb_encoder")
    net = build_flow_network(encoder, decoder_channels=4, output_stride=2)
    assert flow_output_strides(encoder, 2) == [8, 4, 2]
    assert [tuple(o.shape[1:]) for o in net.outputs] == [(4, 6, 2), (8, 12, 2), (16, 24, 2)]
    with pytest.raises(ModelError, match="output_stride"):
        build_flow_network(encoder, decoder_channels=4, output_stride=8)
    # one optimizer step moves the encoder's weights, which then load by name into a pose network
    net.compile(optimizer="adam", loss=[MaskedEPE()] * 3)
    x = np.random.default_rng(0).normal(size=(2, 32, 48, 6)).astype(np.float32)
    ys = [np.concatenate([np.ones((2, h, w, 2)), np.ones((2, h, w, 1))], -1) for h, w in ((4, 6), (8, 12), (16, 24))]
    net.train_on_batch(x, ys)
    from paper_repro.pretrain.run import save_encoder_weights

    path = save_encoder_weights(encoder, tmp_path / "rgb_encoder.weights.h5")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rgb_encoder.weights.h5"]  # no partial file left
    pose = OdometryModel(
        modality="rgb",
        rgb_layers=layers,
        depth_layers=layers,
        batch_norm=True,
        feature_reduction="avgpool",
        imu_lstm_units=4,
        imu_lstm_layers=1,
        pose_lstm_units=4,
        pose_lstm_layers=1,
        dropout=0.0,
        image_height=32,
        image_width=48,
        imu_samples=10,
    )
    target = pose.get_layer("rgb_encoder")
    assert not np.allclose(target(x), encoder(x))
    target.load_weights(str(path))
    np.testing.assert_allclose(keras.ops.convert_to_numpy(target(x)), keras.ops.convert_to_numpy(encoder(x)))


def test_masked_epe_ignores_invalid_cells():
    pytest.importorskip("keras")
    from paper_repro.pretrain.flow_net import MaskedEPE

    y_true = np.zeros((1, 2, 2, 3), np.float32)
    y_true[0, 0, 0] = [3.0, 4.0, 1.0]  # valid, error 5 against a zero prediction
    y_true[0, 1, 1] = [30.0, 40.0, 0.0]  # invalid
    value = float(MaskedEPE()(y_true, np.zeros((1, 2, 2, 2), np.float32)))
    assert value == pytest.approx(5.0, rel=1e-4)


# --------------------------------------------------------------------------------------------------------
# Which sequences pretraining reads

# Two splits that hold sequences out in different roles: tr3 trains in b only; va1 trains in b but validates in a;
# te2 trains in a but tests in b; te1 tests in a but validates in b. Pretraining trains on frames that no split
# validates or tests on, and scores on validation sequences that no split tests on.
PRETRAIN_SPLITS = {
    "a": {"train": ("tr1", "tr2", "te2"), "validation": ("va1",), "test": ("te1",)},
    "b": {"train": ("tr2", "tr3", "va1"), "validation": ("va2", "te1"), "test": ("te2",)},
}
TRAIN_ONLY, VALIDATION_ONLY = ("tr1", "tr2", "tr3"), ("va1", "va2")


def _pretrain_config(tmp_path):
    from paper_repro.config import load_experiment

    from .conftest import REPO, TINY

    cfg = load_experiment(
        REPO / "experiments" / "smoke.toml", [*TINY, f'pretrain.out_dir="{tmp_path}"', "pretrain.batch_size=4"]
    )
    smoke = cfg.split("smoke")
    return dataclasses.replace(
        cfg, splits={name: dataclasses.replace(smoke, **roles) for name, roles in PRETRAIN_SPLITS.items()}
    )


def test_pretraining_sequences_are_those_no_split_holds_out(tmp_path):
    from paper_repro.pretrain.run import training_sequence_names, validation_sequence_names

    cfg = _pretrain_config(tmp_path)
    assert training_sequence_names(cfg) == TRAIN_ONLY
    assert validation_sequence_names(cfg) == VALIDATION_ONLY


class _Stop(Exception):
    pass


def test_pretrain_builds_its_training_pairs_and_rgb_mean_from_training_sequences_only(tmp_path, monkeypatch):
    """The encoder's pretraining reads the pairs of the training sequences (frames of value 10) for its batches and
    RGB mean, and those of the validation sequences (value 200) only to score: stopped at its first batch."""
    from paper_repro.pretrain import run
    from paper_repro.pretrain.pairs import FlowPairs

    cfg = _pretrain_config(tmp_path)
    h, w = cfg.data.image_height, cfg.data.image_width
    read = []

    def load_flow_pairs(cfg_, names, *, both_ways, strides):
        read.append((tuple(names), both_ways))
        value = 10 if set(names) <= set(TRAIN_ONLY) else 200
        n = 2 * cfg.pretrain.batch_size
        return FlowPairs(
            rgb=np.full((n + 1, h, w, 3), value, np.uint8),
            depth_m=np.ones((n + 1, h, w), np.float16),
            first=np.arange(n, dtype=np.int32),
            second=np.arange(1, n + 1, dtype=np.int32),
            strides=tuple(strides),
            targets=tuple(np.zeros((n, h // s, w // s, 3), np.float16) for s in strides),
        )

    datasets = []

    def dataset(pairs, modality, order, keys, cfg_, rgb_mean, *, train):
        datasets.append((int(pairs.rgb[0, 0, 0, 0]), np.asarray(rgb_mean), train))
        raise _Stop

    monkeypatch.setattr(run, "load_flow_pairs", load_flow_pairs)
    monkeypatch.setattr(run, "_dataset", dataset)
    scale_weights = [1.0] * len(run.flow_output_strides(run.build_encoder(cfg, "rgb"), cfg.pretrain.output_stride))
    cfg = dataclasses.replace(cfg, pretrain=dataclasses.replace(cfg.pretrain, scale_weights=tuple(scale_weights)))
    with pytest.raises(_Stop):
        run.pretrain_encoder(cfg, "rgb")
    assert read == [(TRAIN_ONLY, cfg.pretrain.both_ways), (VALIDATION_ONLY, False)]
    ((frames, mean, train),) = datasets
    assert frames == 10 and train and mean.tolist() == [10.0, 10.0, 10.0]
