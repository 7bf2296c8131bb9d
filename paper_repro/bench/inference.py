"""Inference sections: Keras models per modality and policy (``inference``), and the cast-once
:class:`~paper_repro.models.InferenceNetwork` one pair per call (``streaming``) and ``T`` per call (``windowed``)."""

from __future__ import annotations

import gc
from typing import Any

import keras
import numpy as np
import tensorflow as tf

from paper_repro.bench.roofline import model_macs_per_pair, with_roofline
from paper_repro.bench.timing import POLICIES, fetched, log, peak_dtype, random_inputs, timed
from paper_repro.config import ExperimentConfig
from paper_repro.models import InferenceNetwork
from paper_repro.train import build_experiment_model

# --------------------------------------------------------------------------------------------------------
# Inference


def bench_inference(cfg: ExperimentConfig, modalities, *, repeats: int, peaks: dict) -> list[dict]:
    rng = np.random.default_rng(0)
    rows = []
    for modality in modalities:
        for policy in POLICIES:
            model = build_experiment_model(cfg, modality, dtype_policy=policy)
            inputs = {k: tf.constant(v) for k, v in random_inputs(rng, modality, cfg, 1, 1).items()}
            macs = model_macs_per_pair(model)
            for mode in ("graph", "xla"):
                fn = tf.function(lambda x, m=model: m(x, training=False), jit_compile=(mode == "xla"))
                try:
                    t = timed(fetched(fn, inputs), warmup=2, repeats=repeats)
                except Exception as e:  # XLA may not support an op on this backend: record, don't fail
                    rows.append({"modality": modality, "policy": policy, "mode": mode, "error": str(e)[:200]})
                    continue
                fps = 1.0 / t["median_s"]
                peak = peaks[peak_dtype(policy)]["gflops"]
                achieved = 2 * macs * fps / 1e9
                rows.append(
                    {
                        "modality": modality,
                        "policy": policy,
                        "mode": mode,
                        "frame_pairs_per_s": fps,
                        "gflop_per_pair": 2 * macs / 1e9,
                        "achieved_gflops": achieved,
                        # The roofline's inputs: Keras keeps float32 variables under every policy and reads them
                        # all on each call (mixed_bfloat16 then also writes and reads a bf16 copy: not counted).
                        "flop_per_pair": 2 * macs,
                        "weight_bytes_per_call": 4 * model.count_params(),
                        "pairs_per_call": 1,
                        "peak_dtype": peak_dtype(policy),
                        **t,
                    }
                )
                log(
                    f"  inference {modality:5s} {policy:14s} {mode:5s}: {fps:8.2f} frame pairs/s "
                    f"({achieved:.1f} GFLOP/s, {achieved / peak:.0%} of the compute peak)"
                )
            del model
            keras.backend.clear_session()
    return rows


# --------------------------------------------------------------------------------------------------------
# Streaming and windowed inference with the weights cast once

INFERENCE_MODES = ("streaming", "windowed")
# A variant counts as correct when its poses are within 5 % (of the largest pose component) of the float32
# graph's on the same input: bf16 keeps 8 significant bits (0.4 %), and a random-weight network's small poses
# amplify it (the tiny test network: 1.3 %). The trajectory-level check is the bf16 ATE (section bf16).
POSE_TOLERANCE = 0.05


def _max_relative(a: np.ndarray, reference: np.ndarray) -> float:
    return float(np.abs(a - reference).max() / max(np.abs(reference).max(), 1e-12))


def bench_inference_modes(
    cfg: ExperimentConfig,
    *,
    modality: str = "fused",
    modes: tuple[str, ...] = INFERENCE_MODES,
    steps: int = 7,
    dtypes: tuple[str, ...] = ("float32", "bfloat16"),
    layouts: tuple[str, ...] = ("ab", "ba"),
    variants: tuple[str, ...] = ("graph", "xla"),
    pipelined: tuple[bool, ...] = (False, True),
    repeats: int,
    peaks: dict,
    bandwidth: dict,
) -> dict:
    """Streaming (one pair per call, state carried) and windowed (``steps`` pairs per call) frame pairs/s of
    ``modality`` at ``cfg``'s size, batch 1, for each dtype, LSTM weight layout
    (:data:`~paper_repro.models.inference.WEIGHT_LAYOUTS`) and variant (traced graph, XLA), with rooflines.
    Streaming is timed plain and ``pipelined`` (pair ``t``'s encoders beside pair ``t - 1``'s pose LSTM in one
    call, :meth:`~paper_repro.models.InferenceNetwork.pipelined_step_function`).

    One Keras model (random weights) is built; each :class:`~paper_repro.models.InferenceNetwork` casts its
    weights once and is dropped after its figures. Correctness rides along: every variant's poses on a probe
    input against the float32 graph's (``max_relative_diff_vs_float32``), and the float32 windowed poses
    against the Keras model's own (``max_abs_diff_vs_keras``). The choice per mode is the fastest variant
    within :data:`POSE_TOLERANCE` of float32.
    """
    keras.utils.set_random_seed(0)
    model = build_experiment_model(cfg, modality, dtype_policy="float32")
    rng = np.random.default_rng(0)
    window = {k: tf.constant(v) for k, v in random_inputs(rng, modality, cfg, 1, steps).items()}
    pair = {k: v[:, 0] for k, v in window.items()}
    out: dict = {
        "modality": modality,
        "image": [cfg.data.image_width, cfg.data.image_height],
        "batch_size": 1,
        "keras_parameters": model.count_params(),
    }
    for mode in modes:
        out[mode] = {"pairs_per_call": 1 if mode == "streaming" else steps, "rows": []}
    keras_poses = np.asarray(model(window, training=False)) if "windowed" in modes else None
    references: dict[str, np.ndarray] = {}
    for dtype, layout in ((d, lay) for d in dtypes for lay in layouts):
        network = InferenceNetwork(model, dtype, weight_layout=layout)
        for variant in variants:
            network.set_jit_compile(variant == "xla")
            for mode, piped in ((m, p) for m in modes for p in (pipelined if m == "streaming" else (False,))):
                row: dict[str, Any] = {"dtype": dtype, "layout": layout, "variant": variant, "peak_dtype": dtype}
                if mode == "streaming":
                    row["pipelined"] = piped
                _measure_mode(
                    row,
                    network,
                    mode,
                    piped,
                    modality=modality,
                    inputs=(pair, window, steps),
                    pairs=out[mode]["pairs_per_call"],
                    repeats=repeats,
                    references=references,
                    keras_poses=keras_poses,
                    limits=(peaks, bandwidth),
                )
                out[mode]["rows"].append(row)
        del network
        gc.collect()
    for mode in modes:
        out[mode]["choice"] = _choose(out[mode]["rows"])
    del model
    keras.backend.clear_session()
    return out


def _measure_mode(
    row: dict[str, Any],
    network: InferenceNetwork,
    mode: str,
    piped: bool,
    *,
    modality: str,
    inputs: tuple[dict, dict, int],
    pairs: int,
    repeats: int,
    references: dict[str, np.ndarray],
    keras_poses: np.ndarray | None,
    limits: tuple[dict, dict],
) -> None:
    """Fills ``row`` with one variant's figures in one mode (``inputs``: the probe pair, window and its length), or
    with its error; the first variant measured in a mode becomes its reference in ``references``."""
    pair, window, steps = inputs
    try:
        call, probe = _mode_call(network, mode, piped, pair, window, steps)
        if (mode, row["dtype"], row["layout"], row["variant"]) == ("windowed", "float32", "ab", "graph"):
            row["max_abs_diff_vs_keras"] = float(np.abs(probe - keras_poses).max())
        t = timed(call, warmup=2, repeats=repeats)
    except Exception as e:  # XLA may not support an op on this backend: record, don't fail
        row["error"] = f"{type(e).__name__}: {str(e)[:200]}"
        log(f"  {mode} {_label(row)}: {row['error']}")
        return
    references.setdefault(mode, probe)  # the first variant: float32, Keras' layout, graph, not pipelined
    row.update(
        {
            "frame_pairs_per_s": pairs / t["median_s"],
            "pairs_per_call": pairs,
            "flop_per_pair": 2 * network.macs_per_pair(),
            "weight_bytes_per_call": network.weight_bytes(),
            "max_relative_diff_vs_float32": _max_relative(probe, references[mode]),
            **t,
        }
    )
    with_roofline(row, *limits)
    log(
        f"  {mode:9s} {modality} {_label(row):24s}: {row['frame_pairs_per_s']:7.2f} frame pairs/s, "
        f"{row['fraction_of_limit']:.0%} of its {row['bound']}-bound limit {row['limit_pairs_per_s']:.2f}"
    )


def _mode_call(network: InferenceNetwork, mode: str, piped: bool, pair: dict, window: dict, steps: int):
    """The timed call of one mode (its result fetched) and its poses on the probe input from the zero state."""
    if mode == "windowed":
        fn = network.windowed_function(steps)
        return (lambda: fn(window).numpy()), fn(window).numpy()
    zero = network.initial_state(1)
    if not piped:
        step = network.step_function(1)
        state = [zero]

        def call_streaming():
            pose, state[0] = step(pair, state[0])
            pose.numpy()

        return call_streaming, step(pair, zero)[0].numpy()
    # Pipelined: each call runs pair t's encoders and pair t - 1's pose LSTM; the probe is the pair's own pose
    # (pending from the pair itself, from the zero state), which is what the plain step gives.
    pipe = network.pipelined_step_function(1)
    pending = network.pending_function(1)(pair)
    carried = [pending, zero]

    def call_pipelined():
        pose, carried[0], carried[1] = pipe(pair, carried[0], carried[1])
        pose.numpy()

    return call_pipelined, pipe(pair, pending, zero)[0].numpy()


def _label(row: dict) -> str:
    return f"{row['dtype']} {row['layout']} {row['variant']}" + (" pipelined" if row.get("pipelined") else "")


def _choose(rows: list[dict]) -> dict | None:
    """The fastest variant whose poses are within :data:`POSE_TOLERANCE` of float32's, and why."""
    ok = [r for r in rows if "frame_pairs_per_s" in r and r["max_relative_diff_vs_float32"] <= POSE_TOLERANCE]
    if not ok:
        return None
    best = max(ok, key=lambda r: r["frame_pairs_per_s"])
    others = ", ".join(
        f"{_label(r)} {r['frame_pairs_per_s']:.2f}" if "frame_pairs_per_s" in r else f"{_label(r)} failed"
        for r in rows
        if r is not best
    )
    choice = {
        "dtype": best["dtype"],
        "layout": best["layout"],
        "variant": best["variant"],
        "frame_pairs_per_s": best["frame_pairs_per_s"],
        "why": f"fastest of the variants within {POSE_TOLERANCE:.0%} of float32's poses "
        f"(max relative difference {best['max_relative_diff_vs_float32']:.2g}); the others: {others} frame pairs/s",
    }
    if "pipelined" in best:
        choice["pipelined"] = best["pipelined"]
    return choice
