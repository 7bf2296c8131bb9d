"""The paper's networks: Table I as built, every modality and dtype policy, save/load, config round trips,
initialisation of the fused model from the single-modality ones, and clear errors on bad arguments."""

from __future__ import annotations

import dataclasses
import json

import keras
import numpy as np
import pytest

from paper_repro.cli import main
from paper_repro.config import load_experiment
from paper_repro.errors import ModelError
from paper_repro.models import (
    DTYPE_POLICIES,
    MODALITIES,
    MODALITY_INPUTS,
    DepthEncoder,
    IMUEncoder,
    NetworkSpec,
    OdometryModel,
    RGBEncoder,
    build_model,
    imu_samples_per_step,
    initialize_from_pretrained,
    initialize_pose_from,
    set_input_statistics,
)
from paper_repro.models.summary import encoder_table, parameter_counts
from paper_repro.train import encoder_sources, pretrained_sources

from .conftest import REPO, TINY, TINY_HW

PAPER = REPO / "experiments" / "paper.toml"

# The paper's Table I, transcribed: layer, kernel, stride, feature size (width x height), output channels.
TABLE_I = [
    ("conv1", 7, 2, (320, 224), 64),
    ("conv2", 5, 2, (160, 112), 128),
    ("conv3_1", 5, 2, (80, 56), 256),
    ("conv3_2", 3, 1, (80, 56), 256),
    ("conv4_1", 3, 2, (40, 28), 512),
    ("conv4_2", 3, 1, (40, 28), 512),
    ("conv5_1", 3, 2, (20, 14), 512),
    ("conv5_2", 3, 1, (20, 14), 512),
    ("conv6", 3, 2, (10, 7), 1024),
]
# REPRODUCE.md section 2 (Design choices): the 6-layer depth CNN is Table I without the stride-1 layers.
DEPTH_ROWS = [row for row in TABLE_I if row[2] == 2]


@pytest.fixture(scope="module")
def tiny():
    return load_experiment(PAPER, TINY)


def _build(cfg, modality, **changes):
    model_cfg = dataclasses.replace(cfg.model, **changes)
    return build_model(
        model_cfg,
        image_height=cfg.data.image_height,
        image_width=cfg.data.image_width,
        imu_samples=imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz),
        modality=modality,
    )


def _inputs(rng, modality, steps, batch=2, hw=TINY_HW, imu_samples=10):
    h, w = hw
    every = {
        "rgb": rng.uniform(0, 255, (batch, steps, h, w, 6)),
        "depth": rng.uniform(0, 10, (batch, steps, h, w, 2)),
        "imu": rng.normal(0, 1, (batch, steps, imu_samples, 6)),
    }
    return {k: every[k].astype(np.float32) for k in MODALITY_INPUTS[modality]}


def _randomise(model, rng):
    for v in model.weights:
        value = rng.normal(0, 0.1, v.shape)
        if "variance" in v.path or v.path.endswith("/std"):
            value = np.abs(value) + 0.5
        v.assign(value.astype(np.float32))


# --------------------------------------------------------------------------------------------------------
# Table I


def _assert_rows(encoder, expected):
    rows = encoder_table(encoder)
    assert [r["layer"] for r in rows] == [e[0] for e in expected]
    for row, (name, kernel, stride, (width, height), channels) in zip(rows, expected, strict=True):
        assert (row["kernel"], row["stride"]) == (kernel, stride), name
        assert (row["feature_width"], row["feature_height"]) == (width, height), name
        assert row["channels"] == channels, name
        assert row["padding"] == "same" and row["batch_norm"], name
        assert row["relu"] == (name != "conv6"), name  # the paper: ReLU after every layer except Conv6
        conv = encoder.get_layer(name)
        assert conv.kernel.shape[-1] == channels and conv.kernel.shape[:2] == (kernel, kernel)
        assert conv.kernel.path == f"{encoder.name}/{name}/kernel"
        # The graph itself: conv -> its BN -> its ReLU, and nothing after conv6's BN.
        bn = encoder.get_layer(f"{name}_bn")
        assert bn.input._keras_history[0] is conv
        if name != "conv6":
            assert encoder.get_layer(f"{name}_relu").input._keras_history[0] is bn
    assert encoder.output._keras_history[0] is encoder.get_layer("conv6_bn")
    assert tuple(encoder.output.shape) == (None, 7, 10, 1024)
    assert not any(isinstance(layer, keras.layers.ReLU) and layer.name.startswith("conv6") for layer in encoder.layers)


def test_rgb_encoder_is_table_one():
    cfg = load_experiment(PAPER)
    encoder = RGBEncoder(cfg.model.rgb_layers, image_height=448, image_width=640, batch_norm=True)
    assert encoder.name == "rgb_encoder" and tuple(encoder.input.shape) == (None, 448, 640, 6)
    _assert_rows(encoder, TABLE_I)
    assert encoder.count_params() == 14_623_872  # as REPRODUCE.md reports


def test_depth_encoder_is_the_six_stride_two_layers_of_table_one():
    cfg = load_experiment(PAPER)
    encoder = DepthEncoder(cfg.model.depth_layers, image_height=448, image_width=640, batch_norm=True)
    assert encoder.name == "depth_encoder" and tuple(encoder.input.shape) == (None, 448, 640, 2)
    _assert_rows(encoder, DEPTH_ROWS)
    assert encoder.count_params() == 9_297_792


def test_paper_profile_model_section():
    cfg = load_experiment(PAPER)
    assert cfg.model.feature_reduction == "flatten" and cfg.model.batch_norm
    assert (cfg.model.pose_lstm_layers, cfg.model.pose_lstm_units, cfg.model.dropout) == (2, 1000, 0.5)
    assert cfg.model.dtype_policy == "float32"
    assert imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz) == 10


# --------------------------------------------------------------------------------------------------------
# Shapes and dtypes


@pytest.mark.parametrize("policy", DTYPE_POLICIES)
@pytest.mark.parametrize("modality", MODALITIES)
def test_every_modality_and_policy_gives_float32_poses_for_any_window(tiny, rng, modality, policy):
    model = _build(tiny, modality, dtype_policy=policy)
    assert sorted(model.input_names) == sorted(MODALITY_INPUTS[modality])
    assert sorted(t.name for t in model.inputs) == sorted(MODALITY_INPUTS[modality])
    assert model.output_names == ["pose"]
    assert model.get_layer("pose_lstm_1").compute_dtype == keras.DTypePolicy(policy).compute_dtype
    assert model.dtype_policy.name == policy  # compile() wraps Adam in a LossScaleOptimizer under mixed_float16
    for steps in (2, 3):  # the time axis is None in the graph
        poses = model(_inputs(rng, modality, steps), training=False)
        assert tuple(poses.shape) == (2, steps, 6)
        assert keras.backend.standardize_dtype(poses.dtype) == "float32"
        assert np.all(np.isfinite(keras.ops.convert_to_numpy(poses)))


def test_training_mode_reaches_the_encoders(tiny, rng):
    fp16 = _build(tiny, "imu", dtype_policy="mixed_float16")
    fp16.compile(optimizer="adam", loss="mse")
    assert isinstance(fp16.optimizer, keras.optimizers.LossScaleOptimizer)
    model = _build(tiny, "fused")
    before = {v.path: v.numpy().copy() for v in model.weights}
    x = _inputs(rng, "fused", 3)
    first = model(x, training=True).numpy()
    # batch normalisation inside the per-step encoders saw training=True: its moving statistics moved
    for path in ("rgb_encoder/conv1_bn/moving_mean", "depth_encoder/conv6_bn/moving_variance"):
        assert not np.array_equal(_var(model, path), before[path]), path
    assert not np.array_equal(model(x, training=True).numpy(), first)  # dropout is active
    inference = model(x, training=False).numpy()
    np.testing.assert_array_equal(model(x, training=False).numpy(), inference)


def _var(model, path):
    return next(v for v in model.weights if v.path == path).numpy()


def test_avgpool_reduction_and_single_lstm(tiny, rng):
    model = _build(tiny, "rgbd", feature_reduction="avgpool", pose_lstm_layers=1)
    assert model.get_layer("pose_lstm_1").input.shape[-1] == 16  # 8 channels per encoder
    assert tuple(model(_inputs(rng, "rgbd", 4), training=False).shape) == (2, 4, 6)


def test_parameter_counts_add_up(tiny):
    model = _build(tiny, "fused")
    counts = parameter_counts(model)
    units, features = 8, 2 * (4 * 6 * 8) + 4  # two flattened 6x4x8 maps (32x48 / 8) and the IMU's 4 units
    assert counts["pose_lstm_input_features"] == features
    assert counts["pose_lstm"] == 4 * units * (features + units + 1) + 4 * units * (2 * units + 1)
    assert counts["head"] == 6 * (units + 1)
    assert counts["input_statistics"] == 3 + 6 + 6 + 6 + 6  # RGB mean, IMU mean and std, pose mean and std
    assert counts["total"] == model.count_params() == counts["trainable"] + counts["non_trainable"]


# --------------------------------------------------------------------------------------------------------
# Saving, configs


def test_save_and_load_give_identical_outputs(tiny, rng, tmp_path):
    model = _build(tiny, "fused")
    _randomise(model, rng)
    set_input_statistics(model, rgb_mean=[120.0, 115.0, 100.0], imu_mean=[0, 0, 9.8, 0, 0, 0], imu_std=[2] * 6)
    x = _inputs(rng, "fused", 3)
    expected = keras.ops.convert_to_numpy(model(x, training=False))
    model.save(tmp_path / "model.keras")
    loaded = keras.models.load_model(tmp_path / "model.keras")  # no custom_objects: the classes are registered
    assert type(loaded) is OdometryModel and loaded.modality == "fused"
    np.testing.assert_array_equal(keras.ops.convert_to_numpy(loaded(x, training=False)), expected)
    np.testing.assert_array_equal(loaded.get_layer("rgb_normalization").mean.numpy(), [120.0, 115.0, 100.0])
    for a, b in zip(model.weights, loaded.weights, strict=True):
        assert a.path == b.path
        np.testing.assert_array_equal(a.numpy(), b.numpy())


@pytest.mark.parametrize("modality", ["imu", "fused"])
def test_get_config_from_config_round_trips(tiny, rng, modality):
    model = _build(tiny, modality, dtype_policy="mixed_bfloat16")
    config = model.get_config()
    json.dumps(config)  # plain JSON values only
    clone = OdometryModel.from_config(config)
    assert clone.get_config() == config
    assert [(w.path, tuple(w.shape)) for w in clone.weights] == [(w.path, tuple(w.shape)) for w in model.weights]
    clone.set_weights(model.get_weights())
    x = _inputs(rng, modality, 2)
    np.testing.assert_allclose(
        keras.ops.convert_to_numpy(clone(x, training=False)), keras.ops.convert_to_numpy(model(x, training=False))
    )


def test_encoder_configs_round_trip(tiny):
    for encoder in (
        RGBEncoder(tiny.model.rgb_layers, image_height=32, image_width=48, batch_norm=False, name="rgb_encoder"),
        DepthEncoder(tiny.model.depth_layers, image_height=32, image_width=48, batch_norm=True),
        IMUEncoder(units=4, num_layers=2, imu_samples=10, dtype="mixed_float16"),
    ):
        config = encoder.get_config()
        clone = type(encoder).from_config(config)
        assert clone.get_config() == config
        assert clone.count_params() == encoder.count_params()
    no_bn = RGBEncoder(tiny.model.rgb_layers, image_height=32, image_width=48, batch_norm=False)
    assert not any(r["batch_norm"] for r in encoder_table(no_bn)) and no_bn.get_layer("conv1").use_bias


# --------------------------------------------------------------------------------------------------------
# Input statistics, pretrained initialisation


def test_set_input_statistics_subtracts_the_mean(tiny, rng):
    model = _build(tiny, "rgb")
    x = _inputs(rng, "rgb", 2)
    mean = np.array([100.0, 50.0, 25.0], dtype=np.float32)
    set_input_statistics(model, rgb_mean=mean, imu_mean=np.zeros(6), imu_std=np.ones(6))  # IMU ignored: no input
    shifted = model(x, training=False)
    set_input_statistics(model, rgb_mean=[0, 0, 0])
    unshifted = model({"rgb": x["rgb"] - np.tile(mean, 2)}, training=False)
    np.testing.assert_allclose(keras.ops.convert_to_numpy(shifted), keras.ops.convert_to_numpy(unshifted), atol=1e-5)
    with pytest.raises(ModelError, match=r"imu_std must be positive. Received: imu_std="):
        set_input_statistics(_build(tiny, "imu"), imu_std=[1, 1, 0, 1, 1, 1])
    with pytest.raises(ModelError, match=r"rgb_mean must be \(3,\) finite numbers. Received: rgb_mean of shape \(4,\)"):
        set_input_statistics(model, rgb_mean=[1, 2, 3, 4])


@pytest.mark.parametrize("target", ["fused", "rgbd"])
def test_initialize_from_pretrained_copies_every_encoder_weight(tiny, rng, target):
    sources = {key: _build(tiny, key) for key in MODALITY_INPUTS[target]}
    for source in sources.values():
        _randomise(source, rng)
        set_input_statistics(source, rgb_mean=rng.uniform(0, 255, 3), imu_mean=rng.normal(size=6), imu_std=[3] * 6)
    model = _build(tiny, target)
    lstm_before = model.get_layer("pose_lstm_1").weights[0].numpy()
    copied = initialize_from_pretrained(model, sources)
    n_compared = 0
    for key, source in sources.items():
        for layer_name in (f"{key}_encoder", f"{key}_normalization"):
            if key == "depth" and layer_name == "depth_normalization":
                continue
            ours, theirs = model.get_layer(layer_name).weights, source.get_layer(layer_name).weights
            assert len(ours) == len(theirs) > 0
            for a, b in zip(ours, theirs, strict=True):
                assert a.path == b.path and a.path in copied
                np.testing.assert_array_equal(a.numpy(), b.numpy())
                n_compared += 1
    assert n_compared == len(copied)
    # the pose LSTM keeps its own initialisation (its input is the concatenation)
    np.testing.assert_array_equal(model.get_layer("pose_lstm_1").weights[0].numpy(), lstm_before)


def test_initialize_from_pretrained_rejects_mismatches(tiny):
    model = _build(tiny, "rgbd")
    depth = _build(tiny, "depth")
    wider = dataclasses.replace(
        tiny.model, rgb_layers=(tiny.model.rgb_layers[0], dataclasses.replace(tiny.model.rgb_layers[1], channels=16))
    )
    wider_rgb = build_model(wider, image_height=32, image_width=48, imu_samples=10, modality="rgb")
    with pytest.raises(ModelError, match=r"only in the target: \['rgb_encoder/conv3/kernel'"):
        initialize_from_pretrained(model, {"rgb": wider_rgb, "depth": depth})
    other = dataclasses.replace(tiny.model, rgb_layers=wider.rgb_layers + tiny.model.rgb_layers[2:])
    other_rgb = build_model(other, image_height=32, image_width=48, imu_samples=10, modality="rgb")
    with pytest.raises(
        ModelError, match=r"rgb_encoder/conv2/kernel .* shape \(3, 3, 4, 8\) in the target, \(3, 3, 4, 16\)"
    ):
        initialize_from_pretrained(model, {"rgb": other_rgb, "depth": depth})
    with pytest.raises(
        ModelError, match=r"needs exactly one pretrained model .* \(rgb, depth\). Received: sources for rgb"
    ):
        initialize_from_pretrained(model, {"rgb": depth})
    with pytest.raises(ModelError, match=r"for 'rgb' \(depth_odometry\) has no layer 'rgb_encoder'"):
        initialize_from_pretrained(model, {"rgb": depth, "depth": depth})


# --------------------------------------------------------------------------------------------------------
# Bad arguments


def _layers(*specs):
    return [dict(zip(("name", "kernel", "stride", "channels"), s, strict=True)) for s in specs]


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"modality": "stereo"}, "modality must be one of rgb, depth, imu, rgbd, fused. Received: modality='stereo'"),
        ({"rgb_layers": _layers(("conv1", 3, 0, 4))}, r"model.rgb_layers\[0\].stride must be a positive integer"),
        ({"rgb_layers": _layers(("conv1", 3, 2, 4), ("conv1", 3, 2, 4))}, "names must be unique. Received: 'conv1'"),
        ({"rgb_layers": _layers(("rgb/conv1", 3, 2, 4))}, r"name must be a letter .* Received: name='rgb/conv1'"),
        ({"depth_layers": [{"name": "conv1", "kernel": 3, "stride": 2}]}, "missing channels. Received:"),
        ({"depth_layers": []}, "model.depth_layers must be a non-empty list"),
        (
            {"image_width": 44},
            "divisible by 8, the product of the strides .* Received: image_height=32, image_width=44",
        ),
        ({"feature_reduction": "maxpool"}, "feature_reduction must be one of flatten, avgpool. Received:"),
        (
            {"dtype": "float16"},
            "dtype must be one of float32, mixed_bfloat16, mixed_float16. Received: dtype='float16'",
        ),
        ({"dropout": 1.0}, r"dropout must be a number in \[0, 1\). Received: dropout=1.0"),
        ({"pose_lstm_units": 0}, "pose_lstm_units must be a positive integer. Received: pose_lstm_units=0"),
        ({"rgbd_fusion": "mid"}, "rgbd_fusion must be one of late, early. Received: rgbd_fusion='mid'"),
        ({"early_depth_scale": -1.0}, "early_depth_scale must be a positive number"),
    ],
)
def test_bad_arguments_are_clear_errors(tiny, changes, expected):
    kwargs = {
        "modality": "rgbd",
        **{f.name: getattr(tiny.model, f.name) for f in dataclasses.fields(tiny.model) if f.name != "dtype_policy"},
        "dtype": tiny.model.dtype_policy,
        "image_height": 32,
        "image_width": 48,
        "imu_samples": 10,
        **changes,
    }
    with pytest.raises(ModelError, match=expected):
        OdometryModel(**kwargs)


def test_the_network_spec_is_the_saved_config_and_its_graph_names_the_layers(tiny):
    model = _build(tiny, "fused", rgbd_fusion="early")
    spec = model.spec
    assert isinstance(spec, NetworkSpec) and spec.modality == "fused" and model.rgbd_fusion == "early"
    assert model.get_config() == {"name": model.name, "trainable": True, **spec.arguments(), "dtype": "float32"}
    assert OdometryModel.from_config(model.get_config()).spec == spec
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.dropout = 0.5  # type: ignore[misc]
    graph = model.network_graph
    assert graph.input_names == ("rgb", "depth", "imu") and [b.key for b in graph.convs] == ["rgbd"]
    names = {layer.name for layer in model.layers}
    assert {b.encoder for b in graph.convs} | {graph.imu.encoder, graph.pose.head, *graph.pose.lstm_names} <= names
    encoder = model.get_layer("rgbd_encoder")
    for step in graph.convs[0].steps:
        assert all(encoder.get_layer(n) for n in (step.name, step.batch_norm, step.relu) if n is not None)
    assert graph.convs[0].steps[-1].relu is None  # no ReLU after conv6
    h, w, c = graph.convs[0].map_size()
    assert model.get_layer("feature_concat").output.shape[-1] == h * w * c + spec.imu_lstm_units


def test_build_model_rejects_unknown_modality_and_imu_rate(tiny):
    with pytest.raises(ModelError, match="Received: modality='RGB'"):
        build_model(tiny.model, image_height=32, image_width=48, imu_samples=10, modality="RGB")
    with pytest.raises(ModelError, match="whole number of IMU samples per frame. Received: imu.rate_hz=100.0"):
        imu_samples_per_step(100.0, 30.0)


# --------------------------------------------------------------------------------------------------------
# model-summary


def test_model_summary_command(tmp_path, capsys):
    out = tmp_path / "summary.json"
    sets = [arg for item in TINY for arg in ("--set", item)]
    assert main(["model-summary", "--experiment", str(PAPER), *sets, "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "conv6" in text and "6 x 4" in text and "fused" in text
    summary = json.loads(out.read_text())
    assert list(summary["models"]) == list(MODALITIES)
    assert [r["layer"] for r in summary["encoders"]["rgb_encoder"]["rows"]] == ["conv1", "conv2", "conv3", "conv6"]
    fused = summary["models"]["fused"]
    assert fused["total"] == sum(
        fused[k] for k in ("rgb_encoder", "depth_encoder", "imu_encoder", "input_statistics", "pose_lstm", "head")
    )

    assert main(["model-summary", "--experiment", str(PAPER), *sets, "--modality", "imu"]) == 0
    text = capsys.readouterr().out
    assert "imu_encoder: input 10 samples x 6 channels" in text and "rgb_encoder" not in text


def test_model_summary_bad_config_is_one_line(capsys):
    code = main(["model-summary", "--experiment", str(PAPER), "--set", "data.image_width=650", "--modality", "rgb"])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"paper-repro model-summary: error: {PAPER}: image_height and image_width")
    assert "Received: image_height=448, image_width=650" in lines[0]


def test_pose_head_is_destandardised_by_the_training_statistics(tiny, rng):
    model = _build(tiny, "imu")
    mean = np.array([0.01, -0.02, 0.03, 0.001, 0.002, -0.003], np.float32)
    std = np.array([0.02, 0.02, 0.01, 0.01, 0.02, 0.01], np.float32)
    set_input_statistics(model, pose_mean=mean, pose_std=std)
    head = model.get_layer("pose_head")
    head.set_weights([np.zeros_like(w) for w in head.get_weights()])
    out = np.asarray(model(_inputs(rng, "imu", 3), training=False))
    np.testing.assert_allclose(out, np.broadcast_to(mean, out.shape), atol=1e-7)
    head.set_weights([np.zeros_like(head.get_weights()[0]), np.ones(6, np.float32)])
    out = np.asarray(model(_inputs(rng, "imu", 3), training=False))
    np.testing.assert_allclose(out, np.broadcast_to(mean + std, out.shape), atol=1e-7)


def test_dtype_is_keras_standard_argument_and_old_configs_load(tiny):
    model = _build(tiny, "imu", dtype_policy="mixed_bfloat16")
    config = model.get_config()
    assert config["dtype"] == "mixed_bfloat16" and "dtype_policy" not in config
    legacy = {k: v for k, v in config.items() if k != "dtype"} | {"dtype_policy": "mixed_bfloat16"}  # saved before
    assert OdometryModel.from_config(legacy).dtype_policy.name == "mixed_bfloat16"
    as_policy = OdometryModel.from_config(config | {"dtype": keras.DTypePolicy("float32")})
    assert as_policy.dtype_policy.name == "float32"


# --------------------------------------------------------------------------------------------------------
# Early RGB-D fusion (a deviation): one CNN on RGB and depth stacked


def test_early_fusion_is_one_cnn_on_eight_channels_that_initialises_the_fused_network(tiny, rng, tmp_path):
    early = {"rgbd_fusion": "early", "early_depth_scale": 100.0}
    rgbd = _build(tiny, "rgbd", **early)
    names = [layer.name for layer in rgbd.layers]
    assert "rgbd_encoder" in names and "rgb_encoder" not in names and "depth_encoder" not in names
    assert rgbd.get_layer("rgbd_encoder").inputs[0].shape[-1] == 8
    _randomise(rgbd, rng)
    x = _inputs(rng, "rgbd", 2)
    # depth enters as metres x early_depth_scale: the same network with depth / 2 and the scale x 2 is unchanged
    twice = OdometryModel.from_config({**rgbd.get_config(), "early_depth_scale": 200.0})
    twice.set_weights(rgbd.get_weights())
    half = {**x, "depth": x["depth"] / 2}
    np.testing.assert_allclose(
        keras.ops.convert_to_numpy(twice(half, training=False)),
        keras.ops.convert_to_numpy(rgbd(x, training=False)),
        rtol=1e-4,
        atol=1e-5,
    )
    imu = _build(tiny, "imu", **early)
    _randomise(imu, rng)
    fused = _build(tiny, "fused", **early)
    copied = initialize_from_pretrained(fused, {"rgbd": rgbd, "imu": imu})
    assert any(p.startswith("rgbd_encoder/") for p in copied) and any("rgb_normalization" in p for p in copied)
    for v in fused.get_layer("rgbd_encoder").weights:
        source = next(w for w in rgbd.get_layer("rgbd_encoder").weights if w.path == v.path)
        np.testing.assert_array_equal(v.numpy(), source.numpy())
    with pytest.raises(ModelError, match=r"needs exactly one pretrained model .* \(rgbd, imu\)"):
        initialize_from_pretrained(fused, {"rgb": rgbd, "depth": rgbd, "imu": imu})
    fused.save(tmp_path / "fused.keras")
    loaded = keras.models.load_model(tmp_path / "fused.keras")
    assert (loaded.rgbd_fusion, loaded.early_depth_scale) == ("early", 100.0)
    xf = _inputs(rng, "fused", 2)
    np.testing.assert_array_equal(
        keras.ops.convert_to_numpy(loaded(xf, training=False)), keras.ops.convert_to_numpy(fused(xf, training=False))
    )
    # single-modality networks are the same under either setting
    assert [w.path for w in _build(tiny, "rgb", **early).weights] == [w.path for w in _build(tiny, "rgb").weights]


def test_a_network_saved_with_a_removed_variants_arguments_loads_where_it_was_off(tiny, rng, tmp_path):
    """Networks saved before issue 41 name rgb_input, motion_prior, prior_solver and prior_gyro_gate_deg in their
    config (the shipped study's, at "frames", "none", None and 0.0): such a network loads as the paper's; one that
    turned a variant on is refused, naming it."""
    fused = _build(tiny, "fused")
    _randomise(fused, rng)
    old = {"rgb_input": "frames", "motion_prior": "none", "prior_solver": None, "prior_gyro_gate_deg": 0.0}
    config = {**fused.get_config(), **old}
    again = OdometryModel.from_config(config)
    assert again.input_names == fused.input_names == ("rgb", "depth", "imu")
    assert [w.path for w in again.weights] == [w.path for w in fused.weights]
    assert not set(old) & set(again.get_config())  # saved again, without them
    for key, value in (("rgb_input", "flow"), ("motion_prior", "flow_depth"), ("prior_gyro_gate_deg", 4.0)):
        with pytest.raises(ModelError, match=f"saved with {key}=.*a network variant removed in issue 41"):
            OdometryModel.from_config({**config, key: value})


def test_pretrained_sources_follow_the_fusion_setting(tiny):
    assert pretrained_sources(tiny, "fused") == ("rgb", "depth", "imu")
    assert pretrained_sources(tiny, "rgbd") == ("rgb", "depth")
    assert pretrained_sources(tiny, "rgb") == ()
    early = dataclasses.replace(tiny, model=dataclasses.replace(tiny.model, rgbd_fusion="early"))
    assert pretrained_sources(early, "fused") == ("rgbd", "imu")
    assert pretrained_sources(early, "rgbd") == ()
    assert encoder_sources(tiny, "fused") == {"rgb": "rgb", "depth": "depth", "imu": "imu"}
    from_rgbd = dataclasses.replace(tiny, train=dataclasses.replace(tiny.train, fused_init="rgbd"))
    assert pretrained_sources(from_rgbd, "fused") == ("rgbd", "imu")
    assert encoder_sources(from_rgbd, "fused") == {"rgb": "rgbd", "depth": "rgbd", "imu": "imu"}
    assert pretrained_sources(from_rgbd, "rgbd") == ("rgb", "depth")  # the rgbd network starts as before
    both = dataclasses.replace(from_rgbd, model=early.model)
    assert encoder_sources(both, "fused") == {"rgbd": "rgbd", "imu": "imu"}


@pytest.mark.parametrize("fusion", ["late", "early"])
def test_a_fused_network_started_from_the_rgbd_one_computes_what_it_computes(tiny, rng, fusion):
    """train.fused_init = "rgbd": encoders, pose LSTM and head copied, the IMU's pose-LSTM inputs at zero."""
    changes = {"rgbd_fusion": fusion, "early_depth_scale": 100.0}
    rgbd, imu, fused = (_build(tiny, m, **changes) for m in ("rgbd", "imu", "fused"))
    _randomise(rgbd, rng)
    _randomise(imu, rng)
    keys = ("rgbd",) if fusion == "early" else ("rgb", "depth")
    initialize_from_pretrained(fused, {**{k: rgbd for k in keys}, "imu": imu})
    copied = initialize_pose_from(fused, rgbd)
    expected_paths = {"pose_head/kernel", "pose/mean", "pose_lstm_1/lstm_cell/kernel", "pose_lstm_2/lstm_cell/bias"}
    assert expected_paths <= set(copied)
    x = _inputs(rng, "fused", 3)
    expected = keras.ops.convert_to_numpy(rgbd({k: x[k] for k in MODALITY_INPUTS["rgbd"]}, training=False))
    for scale in (1.0, 50.0):  # whatever the IMU holds
        out = keras.ops.convert_to_numpy(fused({**x, "imu": x["imu"] * scale}, training=False))
        np.testing.assert_allclose(out, expected, rtol=1e-4, atol=1e-5)
    kernel = fused.get_layer("pose_lstm_1").get_weights()[0]
    features = rgbd.get_layer("pose_lstm_1").get_weights()[0].shape[0]
    assert kernel.shape[0] == features + tiny.model.imu_lstm_units and not kernel[features:].any()
    # the IMU's input weights learn: their gradient is not zero
    import tensorflow as tf

    with tf.GradientTape() as tape:
        loss = keras.ops.sum(fused(x, training=False) ** 2)
    grad = tape.gradient(loss, fused.get_layer("pose_lstm_1").trainable_weights[0])
    assert np.abs(grad.numpy()[features:]).max() > 0
    with pytest.raises(ModelError, match="must be some of"):
        initialize_pose_from(rgbd, fused)
    with pytest.raises(ModelError, match="pose LSTM layers differ"):
        initialize_pose_from(fused, _build(tiny, "rgbd", pose_lstm_layers=tiny.model.pose_lstm_layers + 1, **changes))
