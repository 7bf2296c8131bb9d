"""The inference path with the weights cast once (models.InferenceNetwork): the windowed mode is the Keras
model's function, the streaming mode replays prediction's windows, bfloat16 stays close to float32, the
weights are held once in bfloat16, and predict / odometry take ``predict.dtype_policy = "bfloat16"``."""

from __future__ import annotations

import dataclasses
import gc
import weakref

import numpy as np
import pytest
import tensorflow as tf

from paper_repro.config import load_experiment, write_resolved
from paper_repro.data import SequenceSamples
from paper_repro.errors import ConfigError, ModelError, PaperReproError
from paper_repro.models import (
    MODALITIES,
    MODALITY_INPUTS,
    InferenceNetwork,
    NetworkSpec,
    OdometryModel,
    StreamingOdometry,
    build_model,
    imu_samples_per_step,
)

from .conftest import REPO, TINY, TINY_HW

PAPER = REPO / "experiments" / "paper.toml"
RTOL, ATOL = 1e-5, 1e-6  # float32 rounding


@pytest.fixture(scope="module")
def tiny():
    return load_experiment(PAPER, TINY)


def _model(cfg, modality, seed=0, **changes):
    model = build_model(
        dataclasses.replace(cfg.model, **changes),
        image_height=cfg.data.image_height,
        image_width=cfg.data.image_width,
        imu_samples=imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz),
        modality=modality,
    )
    return _trained_looking(model, seed)


def _trained_looking(model, seed=0):
    rng = np.random.default_rng(seed)
    for v in model.weights:  # trained-looking weights: batch-norm statistics and input / output statistics set
        value = rng.normal(0, 0.1, v.shape)
        if "variance" in v.path or v.path.endswith("/std"):
            value = np.abs(value) + 0.5
        if v.path.endswith("rgb_normalization/mean"):
            value = rng.uniform(80, 160, v.shape)
        v.assign(value.astype(np.float32))
    return model


def _inputs(rng, modality, steps, batch=2):
    h, w = TINY_HW
    every = {
        "rgb": rng.uniform(0, 255, (batch, steps, h, w, 6)),
        "depth": rng.uniform(0, 10, (batch, steps, h, w, 2)),
        "imu": rng.normal(0, 1, (batch, steps, 10, 6)),
    }
    return {k: every[k].astype(np.float32) for k in MODALITY_INPUTS[modality]}


def _keras(model, inputs):
    return np.asarray(model(inputs, training=False))


# --------------------------------------------------------------------------------------------------------
# Windowed: the Keras model's function


@pytest.mark.parametrize("modality", MODALITIES)
def test_windowed_float32_is_the_keras_model(tiny, rng, modality):
    model = _model(tiny, modality)
    network = InferenceNetwork(model, "float32")
    for steps in (7, 1, 3):
        x = _inputs(rng, modality, steps)
        got = network.windowed(x).numpy()
        assert got.shape == (2, steps, 6) and got.dtype == np.float32
        np.testing.assert_allclose(got, _keras(model, x), rtol=RTOL, atol=ATOL)
    # Called like the Keras model (what predict_relative does); inference only.
    np.testing.assert_allclose(np.asarray(network(x, training=False)), _keras(model, x), rtol=RTOL, atol=ATOL)
    with pytest.raises(ModelError, match="training=False"):
        network(x, training=True)


@pytest.mark.parametrize(
    "changes",
    [
        {"feature_reduction": "avgpool", "pose_lstm_layers": 1},
        {"batch_norm": False, "imu_lstm_layers": 1, "pose_lstm_layers": 3},
        {"rgbd_fusion": "early", "early_depth_scale": 100.0},
    ],
)
def test_windowed_float32_other_architectures(tiny, rng, changes):
    model = _model(tiny, "fused", **changes)
    x = _inputs(rng, "fused", 4)
    np.testing.assert_allclose(InferenceNetwork(model, "float32").windowed(x), _keras(model, x), rtol=RTOL, atol=ATOL)


@dataclasses.dataclass(frozen=True)
class _ToySpec(NetworkSpec):
    """A graph change made once, in the spec: an extra 1x1 convolution of other channels after the RGB CNN's last
    layer (which then gets a ReLU), and a third pose LSTM layer, the three of different widths."""

    def graph(self):
        graph = super().graph()
        rgb = graph.convs[0]
        layers = (*rgb.layers, {"name": "conv7", "kernel": 1, "stride": 1, "channels": 5})
        pose = dataclasses.replace(graph.pose, units=(24, 12, 8))
        return dataclasses.replace(graph, convs=(dataclasses.replace(rgb, layers=layers), *graph.convs[1:]), pose=pose)


def test_a_graph_change_in_the_spec_reaches_both_the_keras_model_and_the_inference_network(tiny, rng):
    from paper_repro.bench.roofline import model_macs_per_pair

    spec = _ToySpec(**_model(tiny, "fused").spec.arguments())
    model = _trained_looking(OdometryModel(spec=spec))
    encoder = model.get_layer("rgb_encoder")
    assert encoder.get_layer("conv7").kernel.shape[-1] == 5 and encoder.get_layer("conv6_relu")
    assert [model.get_layer(f"pose_lstm_{i}").units for i in (1, 2, 3)] == [24, 12, 8]
    x = _inputs(rng, "fused", 4)
    expected = _keras(model, x)
    network = InferenceNetwork(model, "float32")
    assert [c.kernel.shape[-1] for c in network._convs[0]][-2:] == [spec.rgb_layers[-1]["channels"], 5]
    assert network.state_units == (24, 12, 8)
    np.testing.assert_allclose(network.windowed(x), expected, rtol=RTOL, atol=ATOL)
    bf16 = InferenceNetwork(model, "bfloat16").windowed(x).numpy()
    assert np.abs(bf16 - expected).max() < 0.02 * np.abs(expected).max()
    assert network.macs_per_pair() == model_macs_per_pair(model)
    with pytest.raises(ModelError, match="either spec or its arguments"):
        OdometryModel(spec=spec, modality="rgb")


def test_both_weight_layouts_compute_the_same_function(tiny, rng):
    model = _model(tiny, "fused")
    x = _inputs(rng, "fused", 7)
    expected = _keras(model, x)
    for layout in ("ab", "ba"):
        network = InferenceNetwork(model, "float32", weight_layout=layout)
        assert network.weight_layout == layout
        np.testing.assert_allclose(network.windowed(x), expected, rtol=RTOL, atol=ATOL, err_msg=layout)
    assert InferenceNetwork(model, "bfloat16").weight_layout == "ba"  # "auto"
    assert InferenceNetwork(model, "float32").weight_layout == "ba"  # "auto" too: faster in both (make bench)
    bf16 = {layout: InferenceNetwork(model, "bfloat16", weight_layout=layout).windowed(x) for layout in ("ab", "ba")}
    np.testing.assert_allclose(bf16["ab"], bf16["ba"], rtol=1e-2, atol=1e-4)
    with pytest.raises(ModelError, match="weight_layout must be one of auto, ab, ba"):
        InferenceNetwork(model, "float32", weight_layout="ca")


@pytest.mark.parametrize("layout", ["ab", "ba"])
def test_windowed_input_projection_is_one_matrix_product_per_layer(tiny, layout):
    """Each pose-LSTM input kernel is read by exactly one MatMul per window, whatever T."""
    network = InferenceNetwork(_model(tiny, "rgbd"), "bfloat16", weight_layout=layout)
    graph = network.windowed_function(7).get_concrete_function().graph
    placeholders = {}  # the graph's placeholder of each captured variable -> the variable's name
    for external, internal in graph.captures:
        for v in network.variables:
            if external is v.handle:
                placeholders[internal.op.name] = v.name
    reads = {}  # variable name -> the types of the ops reading it
    for op in graph.get_operations():
        if op.type == "ReadVariableOp" and op.inputs[0].op.name in placeholders:
            reads.setdefault(placeholders[op.inputs[0].op.name], []).extend(c.type for c in op.outputs[0].consumers())
    for layer in (1, 2):
        assert reads[f"pose_lstm_{layer}_kernel:0"] == ["MatMul"]  # one product for all 7 steps
        assert reads[f"pose_lstm_{layer}_recurrent_kernel:0"] == ["MatMul"] * 7  # the small part per step


def test_flops_match_the_bench_count(tiny):
    from paper_repro.bench.roofline import model_macs_per_pair

    for modality in MODALITIES:
        model = _model(tiny, modality)
        assert InferenceNetwork(model, "float32").macs_per_pair() == model_macs_per_pair(model)


# --------------------------------------------------------------------------------------------------------
# Streaming


def test_streaming_t_pairs_from_zero_state_is_the_window(tiny, rng):
    model = _model(tiny, "fused")
    network = InferenceNetwork(model, "float32")
    x = _inputs(rng, "fused", 7)
    stream = StreamingOdometry(network, batch_size=2)
    poses = np.stack([stream({k: v[:, t] for k, v in x.items()}) for t in range(7)], axis=1)
    np.testing.assert_allclose(poses, _keras(model, x), rtol=RTOL, atol=ATOL)
    # The state is (h, c) per pose-LSTM layer, carried: a second pass without a reset differs.
    assert [tuple(s.shape) for s in stream.state] == [(2, 8)] * 4
    again = np.stack([stream({k: v[:, t] for k, v in x.items()}) for t in range(7)], axis=1)
    assert np.abs(again - poses).max() > 1e-4
    stream.reset()
    np.testing.assert_allclose(stream({k: v[:, 0] for k, v in x.items()}), poses[:, 0], rtol=RTOL, atol=ATOL)


def test_streaming_reset_every_window_is_consecutive_windows(tiny, rng):
    model = _model(tiny, "rgb")
    network = InferenceNetwork(model, "float32")
    x = _inputs(rng, "rgb", 10, batch=1)
    stream = StreamingOdometry(network, reset_every=4)
    poses = np.concatenate([stream({"rgb": x["rgb"][:, t]}) for t in range(10)])
    expected = np.concatenate([_keras(model, {"rgb": x["rgb"][:, s : s + 4]})[0] for s in (0, 4, 8)])
    np.testing.assert_allclose(poses, expected, rtol=RTOL, atol=ATOL)
    with pytest.raises(ModelError, match="reset_every"):
        StreamingOdometry(network, reset_every=0)


@dataclasses.dataclass
class _Source:
    """The part of a WindowSource that prediction reads: one sequence of pairs in segments, random inputs."""

    samples: list
    arrays: dict
    inputs: tuple

    def window_arrays(self, seq, start, length):
        return {k: v[start : start + length] for k, v in self.arrays.items()}


def _source(rng, modality, segment_lengths):
    segment = np.concatenate([np.full(n, i) for i, n in enumerate(segment_lengths)])
    n = len(segment)
    samples = SequenceSamples.__new__(SequenceSamples)
    object.__setattr__(samples, "pair_first", np.arange(n) + segment)  # a frame missing between segments
    object.__setattr__(samples, "pair_segment", segment)
    arrays = {k: v[0] for k, v in _inputs(rng, modality, n, batch=1).items()}
    return _Source([samples], arrays, MODALITY_INPUTS[modality])


def test_stream_relative_replays_predict_relative(tiny, rng):
    """Prediction's windows (every train.window pairs, state from zeros, each segment's last window moved back)
    in the streaming mode: the Keras model's poses on every pair."""
    from paper_repro.scoring.relative_poses import predict_relative, stream_relative

    model = _model(tiny, "fused")
    network = InferenceNetwork(model, "float32")
    source = _source(rng, "fused", (17, 5, 7))  # 7 + 7 + a moved-back 7; a short segment; one exact window
    assert source.samples[0].cover_windows(7)[:3] == [(0, 7, 7), (7, 7, 7), (10, 7, 3)]
    expected = predict_relative(model, source, 0, 7, batch_size=4)
    np.testing.assert_allclose(predict_relative(network, source, 0, 7, batch_size=4), expected, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(stream_relative(network, source, 0, 7), expected, rtol=RTOL, atol=ATOL)
    # Pipelined: a reset at each window's first pair, the pair pending from the window before keeping its state.
    piped = stream_relative(network, source, 0, 7, pipelined=True)
    np.testing.assert_allclose(piped, expected, rtol=RTOL, atol=ATOL)
    # A stream that never resets is another function (the network was trained on windows from zero state).
    stream = StreamingOdometry(network)
    carried = np.concatenate([stream({k: v[t : t + 1] for k, v in source.arrays.items()}) for t in range(29)])
    np.testing.assert_allclose(carried[:7], expected[:7], rtol=RTOL, atol=ATOL)
    assert np.abs(carried[7:] - expected[7:]).max() > 1e-4


# --------------------------------------------------------------------------------------------------------
# bfloat16: cast once, close to float32


def test_bfloat16_is_close_to_float32(tiny, rng):
    model = _model(tiny, "fused")
    x = _inputs(rng, "fused", 7)
    f32 = InferenceNetwork(model, "float32").windowed(x).numpy()
    bf16 = InferenceNetwork(model, "bfloat16").windowed(x).numpy()
    assert bf16.dtype == np.float32  # the pose head and output stay float32
    error = np.abs(bf16 - f32).max()
    assert 0 < error < 0.02 * np.abs(f32).max()
    stream = StreamingOdometry(InferenceNetwork(model, "bfloat16"), batch_size=2)
    streamed = np.stack([stream({k: v[:, t] for k, v in x.items()}) for t in range(7)], axis=1)
    np.testing.assert_allclose(streamed, bf16, rtol=1e-2, atol=1e-4)


def test_bfloat16_weights_are_cast_once(tiny):
    model = _model(tiny, "fused")
    kernel = model.get_layer("pose_lstm_1").cell.kernel
    big_shape = tuple(kernel.shape)
    network = InferenceNetwork(model, "bfloat16")
    by_name = {v.name.split(":")[0]: v for v in network.variables}
    float32 = {n for n, v in by_name.items() if v.dtype == tf.float32}
    # float32: the input / output statistics, the LSTM biases (added to float32 gates) and the pose head only.
    assert float32 == {
        "rgb_mean",
        "imu_mean",
        "imu_std",
        "pose_mean",
        "pose_std",
        "pose_head_kernel",
        "pose_head_bias",
        *(f"{p}_{i}_bias" for p, n in (("imu_lstm", 2), ("pose_lstm", 2)) for i in range(1, n + 1)),
    }
    assert by_name["pose_lstm_1_kernel"].dtype == tf.bfloat16
    assert tuple(by_name["pose_lstm_1_kernel"].shape) == big_shape[::-1]  # the "ba" layout (auto in bfloat16)
    assert all(v.dtype == tf.bfloat16 for n, v in by_name.items() if "conv" in n)
    assert not any(tuple(v.shape) in (big_shape, big_shape[::-1]) for v in network.variables if v.dtype == tf.float32)
    assert network.weight_bytes() < 0.6 * sum(int(np.prod(v.shape)) * 4 for v in model.weights)
    # No weight is cast in the traced computation: every Cast reads an activation, none a variable.
    graph = network.windowed_function(7).get_concrete_function().graph
    for op in graph.get_operations():
        if op.type == "Cast":
            assert op.inputs[0].op.type != "ReadVariableOp", op.name
    # The network keeps no reference to the Keras model: dropping it frees the float32 kernel.
    gone = weakref.ref(kernel)
    del model, kernel
    gc.collect()
    assert gone() is None
    assert network.windowed(_inputs(np.random.default_rng(0), "fused", 2)).shape == (2, 2, 6)


@pytest.mark.parametrize(("dtype", "layout"), [("bfloat16", "ab"), ("bfloat16", "ba"), ("float32", "ba")])
def test_large_weights_are_cast_in_blocks_to_the_same_values(tiny, monkeypatch, dtype, layout):
    from paper_repro.models import inference_weights

    model = _model(tiny, "rgbd")
    whole = InferenceNetwork(model, dtype, weight_layout=layout)
    monkeypatch.setattr(inference_weights, "_CAST_BLOCK_ELEMENTS", 100)  # every kernel over 100 values: in row blocks
    blocks = InferenceNetwork(model, dtype, weight_layout=layout)
    assert [v.name for v in blocks.variables] == [v.name for v in whole.variables]
    for a, b in zip(blocks.variables, whole.variables, strict=True):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a.numpy().astype(np.float32), b.numpy().astype(np.float32), err_msg=a.name)


def test_bad_arguments(tiny):
    model = _model(tiny, "imu")
    with pytest.raises(ModelError, match="dtype must be one of float32, bfloat16"):
        InferenceNetwork(model, "float16")
    with pytest.raises(ModelError, match="OdometryModel"):
        InferenceNetwork(model.get_layer("imu_encoder"), "float32")
    with pytest.raises(ModelError, match="needs the inputs imu"):
        InferenceNetwork(model, "float32").windowed({"rgb": np.zeros((1, 1, 32, 48, 6), np.float32)})
    with pytest.raises(ModelError, match="batch must be a positive integer"):
        InferenceNetwork(model, "float32").step_function(0)


def test_a_step_function_per_batch_size_with_static_shapes(tiny, rng):
    network = InferenceNetwork(_model(tiny, "fused"), "float32")
    x = _inputs(rng, "fused", 1, batch=2)
    pair = {k: v[:, 0] for k, v in x.items()}
    both, _ = network.step(pair, network.initial_state(2))
    one, _ = network.step({k: v[:1] for k, v in pair.items()}, network.initial_state(1))
    np.testing.assert_allclose(np.asarray(both)[:1], np.asarray(one), rtol=RTOL, atol=ATOL)
    assert set(network._step_fns) == {("step", 1), ("step", 2)}
    spec = network.step_function(2).input_signature[0]["rgb"]
    assert tuple(spec.shape) == (2, 32, 48, 6)  # every dimension static


# --------------------------------------------------------------------------------------------------------
# Config, predict and the odometry command


def test_config_takes_bfloat16_for_prediction_only():
    from paper_repro import config
    from paper_repro.models import base

    assert config.INFERENCE_POLICIES == base.INFERENCE_POLICIES == ("bfloat16",)
    assert load_experiment(PAPER, ['predict.dtype_policy="bfloat16"']).predict.dtype_policy == "bfloat16"
    with pytest.raises(ConfigError, match="model.dtype_policy"):
        load_experiment(PAPER, ['model.dtype_policy="bfloat16"'])  # training keeps the Keras policies


def test_inference_model_per_policy(tiny):
    from paper_repro.scoring.relative_poses import inference_model, inference_policy

    model = _model(tiny, "rgb")
    assert inference_model(model, inference_policy(model, "trained")) is model
    assert inference_model(model, "mixed_bfloat16").dtype_policy.name == "mixed_bfloat16"
    network = inference_model(model, inference_policy(model, "bfloat16"))
    assert isinstance(network, InferenceNetwork) and network.dtype == "bfloat16"
    assert (network.modality, network.input_names) == ("rgb", ("rgb",))
    with pytest.raises(PaperReproError, match="predict.dtype_policy must be"):
        inference_policy(model, "float64")


def test_odometry_command_takes_the_bfloat16_policy(tiny, tum, tmp_path, capsys):
    from paper_repro.cli import main
    from paper_repro.tum.files import read_trajectory

    data_cfg = dataclasses.replace(tiny.data, cache_dir=str(tmp_path))
    model = _model(tiny, "rgbd")
    folder = tmp_path / "models"
    folder.mkdir()
    model.save(folder / "model.keras")
    cfg = dataclasses.replace(tiny, data=data_cfg)
    write_resolved(cfg, folder / "config.toml")
    trajectories = {}
    for policy in ("trained", "bfloat16"):
        out = tmp_path / f"{policy}.txt"
        args = ["odometry", "--model", str(folder / "model.keras"), "--sequence", str(tum / "fr1_desk_first9")]
        assert main([*args, "--out", str(out), "--set", f'predict.dtype_policy="{policy}"']) == 0, capsys.readouterr()
        trajectories[policy] = read_trajectory(out)
        assert f"# inference dtype policy {'float32' if policy == 'trained' else policy}" in out.read_text()
    f32, bf16 = trajectories["trained"], trajectories["bfloat16"]
    assert len(f32) == len(bf16) >= 3
    np.testing.assert_array_equal(f32.timestamps_s, bf16.timestamps_s)
    np.testing.assert_allclose(bf16.positions_xyz_m, f32.positions_xyz_m, atol=0.02 * np.abs(f32.positions_xyz_m).max())


# --------------------------------------------------------------------------------------------------------
# Pipelined streaming: pair t's encoders beside pair t - 1's pose LSTM, the same poses one call later


@pytest.mark.parametrize("modality", ["fused", "rgb"])
def test_pipelined_stream_gives_the_plain_streams_poses_one_call_later(tiny, rng, modality):
    model = _model(tiny, modality)
    network = InferenceNetwork(model, "float32")
    x = _inputs(rng, modality, 10)
    pairs = [{k: v[:, t] for k, v in x.items()} for t in range(10)]
    plain = StreamingOdometry(network, batch_size=2, reset_every=4)
    expected = np.stack([plain(p) for p in pairs], axis=1)
    piped = StreamingOdometry(network, batch_size=2, reset_every=4, pipelined=True)
    out = [piped(p) for p in pairs]
    assert out[0] is None  # nothing is pending before the first pair
    poses = np.stack([*out[1:], piped.flush()], axis=1)
    np.testing.assert_allclose(poses, expected, rtol=RTOL, atol=ATOL)
    for a, b in zip(piped.state, plain.state, strict=True):  # the state after the last pair is the plain stream's
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=ATOL)
    assert piped.flush() is None and plain.flush() is None  # nothing left pending
    # The first 4 poses are the Keras model's window (reset_every = 4 pairs from zero state).
    np.testing.assert_allclose(poses[:, :4], _keras(model, {k: v[:, :4] for k, v in x.items()}), rtol=RTOL, atol=ATOL)


def test_pipelined_reset_applies_to_the_next_pair_not_the_pending_one(tiny, rng):
    """reset() between pairs: the pair still pending keeps its segment's state, the next one starts fresh."""
    model = _model(tiny, "fused")
    network = InferenceNetwork(model, "float32")
    x = _inputs(rng, "fused", 6, batch=1)
    pairs = [{k: v[:, t] for k, v in x.items()} for t in range(6)]
    piped = StreamingOdometry(network, pipelined=True)
    out = [piped(p) for p in pairs[:3]]
    piped.reset()
    out += [piped(p) for p in pairs[3:]] + [piped.flush()]
    poses = np.concatenate(out[1:])
    expected = np.concatenate([_keras(model, {k: v[:, s : s + 3] for k, v in x.items()})[0] for s in (0, 3)])
    np.testing.assert_allclose(poses, expected, rtol=RTOL, atol=ATOL)


def test_pipelined_step_is_one_traced_function_of_both_halves(tiny, rng):
    model = _model(tiny, "fused")
    network = InferenceNetwork(model, "bfloat16")
    pair = {k: v[:, 0] for k, v in _inputs(rng, "fused", 1).items()}
    pending = network.pending(pair)
    assert len(pending) == 1 and pending[0].dtype == tf.bfloat16  # the features, in the compute dtype
    assert tuple(pending[0].shape) == (2, network._pose_lstm[0].inputs)
    fn = network.pipelined_step_function(2)
    assert network.pipelined_step_function(2) is fn  # traced once per batch size
    pose, nxt, state = fn(network._as_inputs(pair), pending, network.initial_state(2))
    want, want_state = network.step(pair, network.initial_state(2))
    np.testing.assert_array_equal(pose, want)  # the same operations on the same values
    np.testing.assert_array_equal(nxt[0], pending[0])
    for a, b in zip(state, want_state, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_zero_head_means_the_output_is_constant(tiny, rng):
    """make bench's bf16 section marks such a network: its ATE is the same in every dtype by construction."""
    from paper_repro.bench.accuracy import output_is_prior

    model = _model(tiny, "fused")
    assert not output_is_prior(model)
    head = model.get_layer("pose_head")
    head.kernel.assign(np.zeros(head.kernel.shape, np.float32))
    head.bias.assign(np.zeros(head.bias.shape, np.float32))
    assert output_is_prior(model)
    x = _inputs(rng, "fused", 3)
    f32 = InferenceNetwork(model, "float32").windowed(x).numpy()
    bf16 = InferenceNetwork(model, "bfloat16").windowed(x).numpy()
    np.testing.assert_array_equal(f32, bf16)  # the LSTM's weights and the dtype do not reach the output
