"""Encoder pretraining on exact optical flow (paper_repro.pretrain): the targets, the network, the weights' path
into the odometry networks."""

from __future__ import annotations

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
