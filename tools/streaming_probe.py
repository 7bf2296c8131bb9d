"""Where a streaming step of the paper's fused network spends its time, and how fast its LSTM projection reads.

    python tools/streaming_probe.py --out results/bench-probes/streaming-<cpu>.json [--rounds 10]

The fused network at the paper profile (random weights, as ``make bench``), batch 1, float32 "ab" and bfloat16
"ba" (the bench's usual choices), every call timed round-robin so a change of the host's speed touches each
figure alike (median and fastest of ``--rounds``):

- ``halves``: the plain step, its two halves alone (the encoders, ``pending_function``; the pose LSTM and head,
  ``pending_pose_function``) and the pipelined step;
- ``projection``: the first pose-LSTM layer's input product alone, one row times its kernel, as ``tf.matmul`` in
  both layouts and as numpy, beside ``tf.reduce_sum`` over the same kernel (GB/s of kernel bytes);
- ``split_projection``: the plain float32 step against the same step with that product taken per feature block
  (rgb, depth, imu), so the rgb block can start while the depth encoder runs, and their largest difference.

A probe for REPRODUCE.md section 8, not a bench section: the machine is named in the output.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import keras
import numpy as np
import tensorflow as tf

from paper_repro.atomic import atomic_write_text
from paper_repro.bench.machine import machine_info
from paper_repro.bench.timing import random_inputs
from paper_repro.config import load_experiment
from paper_repro.models import InferenceNetwork
from paper_repro.train import build_experiment_model


def round_robin(fns: dict, rounds: int) -> dict:
    """Each of ``fns`` called twice to warm up, then once per round in turn: median and fastest, in ms."""
    for f in fns.values():
        f()
        f()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            t = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t)
    return {k: {"median_ms": 1e3 * float(np.median(v)), "min_ms": 1e3 * min(v)} for k, v in times.items()}


def halves(net: InferenceNetwork, pair: dict, rounds: int) -> dict:
    zero = net.initial_state(1)
    step, pend = net.step_function(1), net.pending_function(1)
    half, pipe = net.pending_pose_function(1), net.pipelined_step_function(1)
    pending = pend(pair)
    return round_robin(
        {
            "step": lambda: step(pair, zero)[0].numpy(),
            "encoders": lambda: [t.numpy() for t in pend(pair)],
            "pose_lstm": lambda: half(pending, zero)[0].numpy(),
            "pipelined": lambda: pipe(pair, pending, zero)[0].numpy(),
        },
        rounds,
    )


def projection(kernel_ab: np.ndarray, rounds: int) -> dict:
    """GB/s of one row times the (F, 4U) kernel, float32 "ab" / "ba" / numpy and bfloat16 "ba", and reduce_sum."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal((1, kernel_ab.shape[0]), dtype=np.float32)
    ab, ba = tf.constant(kernel_ab), tf.constant(np.ascontiguousarray(kernel_ab.T))
    ba16, x16 = tf.cast(ba, tf.bfloat16), tf.cast(x, tf.bfloat16)
    xt = tf.constant(x)
    times = round_robin(
        {
            "float32_ab": tf.function(lambda: tf.matmul(xt, ab)[0, 0]),
            "float32_ba": tf.function(lambda: tf.matmul(xt, ba, transpose_b=True)[0, 0]),
            "float32_numpy_ab": lambda: (x @ kernel_ab)[0, 0],
            "bfloat16_ba": tf.function(lambda: tf.matmul(x16, ba16, transpose_b=True)[0, 0]),
            "float32_reduce_sum": tf.function(lambda: tf.reduce_sum(ab)),
        },
        rounds,
    )
    for k, t in times.items():
        nbytes = kernel_ab.size * (2 if k.startswith("bfloat16") else 4)
        t["gbs_median"] = nbytes / t["median_ms"] * 1e-6
    return times


def split_projection(net: InferenceNetwork, pair: dict, rounds: int) -> dict:
    """The plain float32 "ab" step against one whose first pose-LSTM product is taken per feature block."""
    lstm = net._pose_lstm[0]
    kernel = lstm.kernel.numpy()
    features = _feature_parts(net, pair)
    offsets = np.cumsum([0] + [int(f.shape[-1]) for f in features])
    kernels = [tf.constant(kernel[offsets[i] : offsets[i + 1]]) for i in range(len(features))]
    zero = net.initial_state(1)

    def split_step(p, state):
        z = tf.add_n([tf.matmul(f, k) for f, k in zip(_feature_parts(net, p), kernels, strict=True)]) + lstm.bias
        z = z + tf.matmul(state[0], lstm.recurrent_kernel)
        zi, zf, zc, zo = tf.split(z, 4, axis=1)
        c = tf.sigmoid(zf) * state[1] + tf.sigmoid(zi) * tf.tanh(zc)
        h = tf.sigmoid(zo) * tf.tanh(c)
        x, new = h[:, None], [h, c]
        for i, later in enumerate(net._pose_lstm[1:], start=1):
            x, hh, cc = net._lstm_layer(later, x, state[2 * i], state[2 * i + 1])
            new += [hh, cc]
        hidden = tf.reshape(x, (-1, net._pose_lstm[-1].units))
        return (tf.matmul(hidden, net._head_kernel) + net._head_bias) * net._pose_std + net._pose_mean, tuple(new)

    split = tf.function(split_step)
    step = net.step_function(1)
    diff = float(np.abs(split(pair, zero)[0].numpy() - step(pair, zero)[0].numpy()).max())
    out = round_robin(
        {"step": lambda: step(pair, zero)[0].numpy(), "split": lambda: split(pair, zero)[0].numpy()}, rounds
    )
    return {**out, "blocks": [int(f.shape[-1]) for f in features], "max_abs_diff": diff}


def _feature_parts(net: InferenceNetwork, pair: dict) -> list[tf.Tensor]:
    """The blocks ``InferenceNetwork._features`` concatenates, in its order."""
    parts: list[tf.Tensor] = []
    real_concat = tf.concat

    def keep(values, axis):
        parts.extend(values)
        return real_concat(values, axis)

    tf.concat = keep
    try:
        net._features(pair)
    finally:
        tf.concat = real_concat
    return parts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="experiments/paper.toml")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--rounds", type=int, default=10)
    args = parser.parse_args()
    cfg = load_experiment(args.experiment)
    keras.utils.set_random_seed(0)
    model = build_experiment_model(cfg, "fused", dtype_policy="float32")
    window = random_inputs(np.random.default_rng(0), "fused", cfg, 1, 1)
    pair = {k: tf.constant(v[:, 0]) for k, v in window.items()}
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    record: dict = {"machine": machine_info(), "experiment": args.experiment, "rounds": args.rounds}
    net = InferenceNetwork(model, "float32", weight_layout="ab")
    record["halves"] = {"float32_ab": halves(net, pair, args.rounds)}
    print("halves float32 ab:", json.dumps(record["halves"]["float32_ab"]), flush=True)
    record["split_projection"] = split_projection(net, pair, args.rounds)
    print("split projection:", json.dumps(record["split_projection"]), flush=True)
    kernel = net._pose_lstm[0].kernel.numpy()
    del net
    bf16 = InferenceNetwork(model, "bfloat16", weight_layout="ba")
    record["halves"]["bfloat16_ba"] = halves(bf16, pair, args.rounds)
    print("halves bfloat16 ba:", json.dumps(record["halves"]["bfloat16_ba"]), flush=True)
    del bf16
    record["projection"] = {"kernel_shape": list(kernel.shape), **projection(kernel, args.rounds)}
    print("projection:", json.dumps(record["projection"]), flush=True)
    record["started"], record["finished"] = started, time.strftime("%Y-%m-%dT%H:%M:%S%z")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
