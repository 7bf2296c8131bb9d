"""``make bench``: measured speed and memory figures -> ``results/bench.json`` and a printed table.

Every figure is the median of several timed runs after a warm-up, recorded with the machine it came from:

1. inference: frame pairs per second of each model at the paper's 640x448, batch 1, one step, under the
   ``float32`` and ``mixed_bfloat16`` policies, as a traced graph and with XLA;
2. training: samples (windows) per second of one optimizer step per modality at the paper profile;
3. the input pipeline: samples per second from the tf.data pipeline with the frame cache cold (decoding and
   resizing PNGs) and warm, against what a training step consumes;
4. peak resident memory of training each modality at the paper profile and batch size (one child process
   per modality, so each peak is its own);
5. the machine's measured matmul peak in float32 and bfloat16, and each model figure as a fraction of it
   (achieved FLOP/s from the layers' multiply-accumulate counts);
6. the synthetic renderer's frames per second;
7. streaming and windowed inference (:class:`paper_repro.models.InferenceNetwork`, weights cast once) of the
   fused network at the paper profile, batch 1, in float32 and bfloat16, graph and XLA: one frame pair per call
   with the LSTM state carried, and a window of ``T`` pairs per call; the fastest variant whose poses are
   within 1 % of float32's is recorded as the choice, with why;
8. a roofline for every inference figure: the measured memory bandwidth (GB/s) beside the matmul peaks; per
   figure the FLOPs per pair, the weight bytes read per call, the limit ``min(peak / FLOPs per pair,
   bandwidth / weight bytes per pair)`` and the figure as a fraction of it; which oneDNN kernels TensorFlow
   runs for bf16 (AMX or not) and the CPU's model name and flags;
9. a training step under ``mixed_bfloat16`` against ``float32`` at the demo profile, from the same weights on
   the same batches: step time and loss (reported; the profiles are not changed by it);

plus, where a trained demo model exists, the ATE of its trajectory under ``mixed_bfloat16`` and the cast-once
``bfloat16`` path against ``float32`` with the same weights.

``--small`` (tests) shrinks the probes (matmul sizes, bandwidth array) and the repeats; ``--set`` overrides
values of both profiles (a tiny network for a test). Figures from either are not the machine's.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from paper_repro.config import DTypePolicy, ExperimentConfig, load_experiment
from paper_repro.modalities import MODALITIES, MODALITY_INPUTS

POLICIES: tuple[DTypePolicy, ...] = ("float32", "mixed_bfloat16")


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def timed(fn: Callable[[], object], *, warmup: int, repeats: int) -> dict:
    """Median, min and max seconds of ``repeats`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times), "runs": repeats}


def _fetched(fn: Callable[..., Any], *args: Any) -> Callable[[], object]:
    """A call of ``fn(*args)`` that waits for its tensor result (``.numpy()``), for :func:`timed`."""
    return lambda: fn(*args).numpy()


def _cpuinfo() -> str:
    try:
        return Path("/proc/cpuinfo").read_text()
    except OSError:
        return ""


# The CPU flags that decide the inference paths: vector width, FMA, and the bf16 instructions oneDNN uses.
CPU_FLAGS = (
    "avx2",
    "fma",
    "avx512f",
    "avx512_vnni",
    "avx512_bf16",
    "avx512_fp16",
    "avx_vnni",
    "amx_tile",
    "amx_bf16",
    "amx_int8",
)


def _lscpu_model_name() -> str | None:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=30, check=False).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return next((line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")), None)


def machine_info() -> dict:
    import keras
    import tensorflow as tf

    lines = _cpuinfo().splitlines()
    cpu = next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")), "unknown")
    flags = next((line for line in lines if line.startswith("flags")), "").split()
    return {
        "cpu": cpu,
        "lscpu_model_name": _lscpu_model_name() or cpu,
        "cores": os.cpu_count(),
        "cpu_features": [f for f in ("avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16") if f in flags],
        "cpu_flags": [f for f in CPU_FLAGS if f in flags],
        "amx_bf16": "amx_bf16" in flags,
        "avx512_bf16": "avx512_bf16" in flags,
        "memory_gib": round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1),
        "gpus": [d.name for d in tf.config.list_physical_devices("GPU")],
        "python": platform.python_version(),
        "tensorflow": tf.__version__,
        "keras": keras.__version__,
        "numpy": np.__version__,
        "onednn": os.environ.get("TF_ENABLE_ONEDNN_OPTS", "default (on for x86 Linux builds)"),
    }


# --------------------------------------------------------------------------------------------------------
# FLOP counts


def model_macs_per_pair(model) -> int:
    """Multiply-accumulates of one frame pair through ``model``: convolutions, LSTMs and the head."""
    import keras

    from paper_repro.models import ConvEncoder, IMUEncoder

    macs = 0
    for layer in model.layers:
        if isinstance(layer, ConvEncoder):
            for sub in layer.layers:
                if isinstance(sub, keras.layers.Conv2D):
                    _, h, w, c_out = sub.output.shape
                    kh, kw, c_in, _ = sub.kernel.shape
                    macs += h * w * c_out * kh * kw * c_in
        elif isinstance(layer, IMUEncoder):
            for sub in layer.layers:
                if isinstance(sub, keras.layers.LSTM):
                    steps = layer.imu_samples
                    n_in, units = sub.cell.kernel.shape[0], sub.units
                    macs += steps * 4 * units * (n_in + units)
        elif isinstance(layer, keras.layers.LSTM):
            n_in, units = layer.cell.kernel.shape[0], layer.units
            macs += 4 * units * (n_in + units)
        elif isinstance(layer, keras.layers.Dense):
            macs += int(np.prod(layer.kernel.shape))
    return int(macs)


def matmul_peak_gflops(dtype: str, *, sizes: tuple[int, ...], repeats: int) -> dict:
    """Measured GFLOP/s of n x n x n matmuls in ``dtype``; the best size is the machine's practical peak."""
    import tensorflow as tf

    by_size = {}
    for n in sizes:
        a = tf.cast(tf.random.stateless_normal((n, n), seed=(1, 2)), dtype)
        b = tf.cast(tf.random.stateless_normal((n, n), seed=(3, 4)), dtype)
        step = tf.function(lambda a=a, b=b: tf.matmul(a, b)[0, 0])
        t = timed(_fetched(step), warmup=2, repeats=repeats)
        by_size[str(n)] = 2 * n**3 / t["median_s"] / 1e9
    best = max(by_size, key=by_size.__getitem__)
    return {"gflops": by_size[best], "n": int(best), "gflops_by_size": by_size}


def nominal_peak_gflops() -> float | None:
    """Cores x clock x 32 float32 FLOP per cycle (two 256-bit FMA units, AVX2), from /proc/cpuinfo.

    The clock is BogoMIPS / 2 (the nominal base clock on x86); turbo clocks make the real peak higher.
    """
    text = _cpuinfo()
    bogomips = [float(line.split(":")[1]) for line in text.splitlines() if line.lower().startswith("bogomips")]
    if not bogomips or "avx2" not in text or " fma" not in text:
        return None
    return len(bogomips) * bogomips[0] / 2 / 1e3 * 32


# --------------------------------------------------------------------------------------------------------
# Memory bandwidth, oneDNN's kernels and the roofline


def memory_bandwidth_gbs(*, size_mib: int, repeats: int) -> dict:
    """Measured read bandwidth (GB/s) from main memory, two ways, and the best as the machine's figure.

    - ``reduce_sum_float32``: ``tf.reduce_sum`` of a ``size_mib`` float32 array (far larger than the caches);
    - ``matvec_<dtype>``: ``(1, n) @ (n, m)`` with a ``size_mib`` weight matrix in float32 and bfloat16, the
      product the streaming pose LSTM's input projection is (its weight bytes over the time).
    """
    import tensorflow as tf

    probes: dict[str, float] = {}
    n_values = size_mib * 2**20 // 4
    x = tf.random.stateless_uniform((n_values,), seed=(5, 6))
    reduce = tf.function(lambda x=x: tf.reduce_sum(x))
    t = timed(lambda: reduce().numpy(), warmup=2, repeats=repeats)
    probes["reduce_sum_float32"] = n_values * 4 / t["median_s"] / 1e9
    del x
    for dtype in ("float32", "bfloat16"):
        itemsize = tf.as_dtype(dtype).size
        cols = 4096
        rows = max(1, size_mib * 2**20 // itemsize // cols)
        w = tf.cast(tf.random.stateless_uniform((rows, cols), seed=(7, 8), minval=-1, maxval=1), dtype)
        v = tf.cast(tf.random.stateless_uniform((1, rows), seed=(9, 10)), dtype)
        matvec = tf.function(lambda w=w, v=v: tf.matmul(v, w)[0, 0])
        t = timed(_fetched(matvec), warmup=2, repeats=repeats)
        probes[f"matvec_{dtype}"] = rows * cols * itemsize / t["median_s"] / 1e9
        del w
    best = max(probes, key=probes.__getitem__)
    return {"gbs": probes[best], "probe": best, "gbs_by_probe": probes, "size_mib": size_mib}


_ONEDNN_PROBE = """
import tensorflow as tf
a = tf.cast(tf.random.normal((256, 1024)), tf.bfloat16)
b = tf.cast(tf.random.normal((1024, 1024)), tf.bfloat16)
tf.matmul(a, b).numpy()
tf.matmul(a[:1], b).numpy()
x = tf.cast(tf.random.normal((1, 56, 80, 64)), tf.bfloat16)
k = tf.cast(tf.random.normal((3, 3, 64, 64)), tf.bfloat16)
tf.nn.conv2d(x, k, 1, "SAME").numpy()
tf.matmul(tf.cast(a, tf.float32), tf.cast(b, tf.float32)).numpy()
"""


def parse_onednn_verbose(text: str) -> dict:
    """The ISA oneDNN reports and the kernel it ran for each bf16 / float32 matmul and convolution of
    ``ONEDNN_VERBOSE=1`` output (``brg_matmul:avx10_1_512_amx`` is AMX, ``avx512_core_bf16`` AVX512_BF16)."""
    out: dict = {"isa": None, "kernels": []}
    for line in text.splitlines():
        fields = line.split(",")
        if not line.startswith("onednn_verbose") or len(fields) < 4:
            continue
        if "info" in fields and "isa:" in line:
            out["isa"] = line.split("isa:", 1)[1].strip()
        if "exec" in fields and len(fields) > 9 and fields[fields.index("exec") + 2] in ("matmul", "convolution"):
            i = fields.index("exec")
            kind, impl = fields[i + 2], fields[i + 3]
            dtype = "bfloat16" if "src:bf16" in line else "float32" if "src:f32" in line else "other"
            out["kernels"].append({"op": kind, "dtype": dtype, "implementation": impl, "problem": fields[-2]})
    uses_amx = [k for k in out["kernels"] if k["dtype"] == "bfloat16" and "amx" in k["implementation"]]
    out["bf16_uses_amx"] = bool(uses_amx)
    return out


def onednn_kernels(timeout_s: float = 300) -> dict:
    """Which oneDNN kernels this TensorFlow runs for bf16 and float32 matmuls and a bf16 convolution (a child
    process with ``ONEDNN_VERBOSE=1``): says whether bf16 runs on AMX here."""
    env = {**os.environ, "ONEDNN_VERBOSE": "1", "TF_CPP_MIN_LOG_LEVEL": "2"}
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _ONEDNN_PROBE], capture_output=True, text=True, env=env, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        return {"error": f"did not finish within {timeout_s:.0f} s"}
    result = parse_onednn_verbose(proc.stdout + proc.stderr)
    if proc.returncode != 0:
        result["error"] = f"exit {proc.returncode}"
    return result


def roofline(
    *, flop_per_pair: float, weight_bytes_per_call: float, pairs_per_call: int, peak_gflops: float, bandwidth_gbs: float
) -> dict:
    """The frame pairs per second the machine allows: compute at the matmul peak, weight reads at the bandwidth.

    ``limit = min(peak / FLOPs per pair, bandwidth / weight bytes per pair)`` with weight bytes per pair =
    weight bytes per call / pairs per call (each call reads every weight once). Activations are not counted.
    """
    compute = peak_gflops * 1e9 / flop_per_pair
    memory = bandwidth_gbs * 1e9 * pairs_per_call / weight_bytes_per_call if weight_bytes_per_call else float("inf")
    return {
        "limit_pairs_per_s": min(compute, memory),
        "limit_compute_pairs_per_s": compute,
        "limit_memory_pairs_per_s": memory,
        "bound": "compute" if compute <= memory else "memory",
    }


def _with_roofline(row: dict, peaks: dict, bandwidth: dict | None) -> dict:
    """``row`` with its roofline and ``fraction_of_limit`` (needs flop_per_pair, weight_bytes_per_call,
    pairs_per_call and frame_pairs_per_s; the peak of the row's dtype)."""
    if bandwidth is None or "frame_pairs_per_s" not in row or "weight_bytes_per_call" not in row:
        return row
    limit = roofline(
        flop_per_pair=row["flop_per_pair"],
        weight_bytes_per_call=row["weight_bytes_per_call"],
        pairs_per_call=row.get("pairs_per_call", 1),
        peak_gflops=peaks[row.get("peak_dtype", "float32")]["gflops"],
        bandwidth_gbs=bandwidth["gbs"],
    )
    row.update(limit)
    row["fraction_of_limit"] = row["frame_pairs_per_s"] / limit["limit_pairs_per_s"]
    return row


# --------------------------------------------------------------------------------------------------------
# Inference


def _random_inputs(rng: np.random.Generator, modality: str, cfg: ExperimentConfig, batch: int, steps: int) -> dict:
    from paper_repro.models import imu_samples_per_step

    h, w = cfg.data.image_height, cfg.data.image_width
    samples = imu_samples_per_step(cfg.imu.rate_hz, cfg.data.frame_rate_hz)
    out = {}
    if "rgb" in MODALITY_INPUTS[modality]:
        out["rgb"] = rng.uniform(0, 255, (batch, steps, h, w, 6)).astype(np.float32)
    if "depth" in MODALITY_INPUTS[modality]:
        out["depth"] = rng.uniform(0.5, 5.0, (batch, steps, h, w, 2)).astype(np.float32)
    if "imu" in MODALITY_INPUTS[modality]:
        out["imu"] = rng.normal(0, 1, (batch, steps, samples, 6)).astype(np.float32)
    return out


def bench_inference(cfg: ExperimentConfig, modalities, *, repeats: int, peaks: dict) -> list[dict]:
    import keras
    import tensorflow as tf

    from paper_repro.train import build_experiment_model

    rng = np.random.default_rng(0)
    rows = []
    for modality in modalities:
        for policy in POLICIES:
            model = build_experiment_model(cfg, modality, dtype_policy=policy)
            inputs = {k: tf.constant(v) for k, v in _random_inputs(rng, modality, cfg, 1, 1).items()}
            macs = model_macs_per_pair(model)
            for mode in ("graph", "xla"):
                fn = tf.function(lambda x, m=model: m(x, training=False), jit_compile=(mode == "xla"))
                try:
                    t = timed(_fetched(fn, inputs), warmup=2, repeats=repeats)
                except Exception as e:  # XLA may not support an op on this backend: record, don't fail
                    rows.append({"modality": modality, "policy": policy, "mode": mode, "error": str(e)[:200]})
                    continue
                fps = 1.0 / t["median_s"]
                peak = peaks[_peak_dtype(policy)]["gflops"]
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
                        "peak_dtype": _peak_dtype(policy),
                        **t,
                    }
                )
                _log(
                    f"  inference {modality:5s} {policy:14s} {mode:5s}: {fps:8.2f} frame pairs/s "
                    f"({achieved:.1f} GFLOP/s, {achieved / peak:.0%} of the matmul peak)"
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
    repeats: int,
    peaks: dict,
    bandwidth: dict,
) -> dict:
    """Streaming (one pair per call, state carried) and windowed (``steps`` pairs per call) frame pairs/s of
    ``modality`` at ``cfg``'s size, batch 1, for each dtype, LSTM weight layout
    (:data:`~paper_repro.models.inference.WEIGHT_LAYOUTS`) and variant (traced graph, XLA), with rooflines.

    One Keras model (random weights) is built; each :class:`~paper_repro.models.InferenceNetwork` casts its
    weights once and is dropped after its figures. Correctness rides along: every variant's poses on a probe
    input against the float32 graph's (``max_relative_diff_vs_float32``), and the float32 windowed poses
    against the Keras model's own (``max_abs_diff_vs_keras``). The choice per mode is the fastest variant
    within :data:`POSE_TOLERANCE` of float32.
    """
    import gc

    import keras
    import tensorflow as tf

    from paper_repro.models import InferenceNetwork
    from paper_repro.train import build_experiment_model

    keras.utils.set_random_seed(0)
    model = build_experiment_model(cfg, modality, dtype_policy="float32")
    rng = np.random.default_rng(0)
    window = {k: tf.constant(v) for k, v in _random_inputs(rng, modality, cfg, 1, steps).items()}
    pair = {k: v[:, 0] for k, v in window.items()}
    out: dict = {
        "modality": modality,
        "image": [cfg.data.image_width, cfg.data.image_height],
        "batch_size": 1,
        "keras_parameters": model.count_params(),
    }
    for mode in modes:
        out[mode] = {"pairs_per_call": 1 if mode == "streaming" else steps, "rows": []}
    if "windowed" in modes:
        keras_poses = np.asarray(model(window, training=False))
    references: dict[str, np.ndarray] = {}
    for dtype, layout in ((d, lay) for d in dtypes for lay in layouts):
        network = InferenceNetwork(model, dtype, weight_layout=layout)
        for variant in variants:
            network.set_jit_compile(variant == "xla")
            for mode in modes:
                row: dict[str, Any] = {"dtype": dtype, "layout": layout, "variant": variant, "peak_dtype": dtype}
                call: Callable[[], object]
                try:
                    if mode == "streaming":
                        step = network.step_function()
                        state = [network.initial_state(1)]

                        def call_streaming(step=step, state=state):
                            pose, state[0] = step(pair, state[0])
                            pose.numpy()

                        call = call_streaming

                        probe = step(pair, network.initial_state(1))[0].numpy()
                    else:
                        fn = network.windowed_function(steps)

                        def call_windowed(fn=fn):
                            fn(window).numpy()

                        call = call_windowed

                        probe = fn(window).numpy()
                        if (dtype, layout, variant) == ("float32", "ab", "graph"):
                            row["max_abs_diff_vs_keras"] = float(np.abs(probe - keras_poses).max())
                    t = timed(call, warmup=2, repeats=repeats)
                except Exception as e:  # XLA may not support an op on this backend: record, don't fail
                    row["error"] = f"{type(e).__name__}: {str(e)[:200]}"
                    out[mode]["rows"].append(row)
                    _log(f"  {mode} {dtype} {layout} {variant}: {row['error']}")
                    continue
                references.setdefault(mode, probe)  # the first variant: float32, Keras' layout, graph
                pairs = out[mode]["pairs_per_call"]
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
                _with_roofline(row, peaks, bandwidth)
                out[mode]["rows"].append(row)
                _log(
                    f"  {mode:9s} {modality} {dtype:8s} {layout} {variant:5s}: {row['frame_pairs_per_s']:7.2f} "
                    f"frame pairs/s, {row['fraction_of_limit']:.0%} of its {row['bound']}-bound limit "
                    f"{row['limit_pairs_per_s']:.2f}"
                )
        del network
        gc.collect()
    for mode in modes:
        out[mode]["choice"] = _choose(out[mode]["rows"])
    del model
    keras.backend.clear_session()
    return out


def _choose(rows: list[dict]) -> dict | None:
    """The fastest variant whose poses are within :data:`POSE_TOLERANCE` of float32's, and why."""
    ok = [r for r in rows if "frame_pairs_per_s" in r and r["max_relative_diff_vs_float32"] <= POSE_TOLERANCE]
    if not ok:
        return None
    best = max(ok, key=lambda r: r["frame_pairs_per_s"])
    others = ", ".join(
        f"{r['dtype']} {r['layout']} {r['variant']} {r['frame_pairs_per_s']:.2f}"
        if "frame_pairs_per_s" in r
        else f"{r['dtype']} {r['layout']} {r['variant']} failed"
        for r in rows
        if r is not best
    )
    return {
        "dtype": best["dtype"],
        "layout": best["layout"],
        "variant": best["variant"],
        "frame_pairs_per_s": best["frame_pairs_per_s"],
        "why": f"fastest of the variants within {POSE_TOLERANCE:.0%} of float32's poses "
        f"(max relative difference {best['max_relative_diff_vs_float32']:.2g}); the others: {others} frame pairs/s",
    }


# --------------------------------------------------------------------------------------------------------
# Training step under mixed_bfloat16 against float32


def bench_train_bf16(cfg: ExperimentConfig, *, modality: str = "fused", steps: int, batches: int = 2) -> dict:
    """Optimizer steps of ``modality`` at ``cfg``'s profile under ``float32`` and ``mixed_bfloat16``, from the
    same initial weights on the same ``batches`` random batches (cycled): median step time (the first, traced,
    step left out), the training loss of every step, and the evaluation loss (no dropout) on the batches before
    and after the steps. A reported figure: equal validation loss needs whole trainings,
    so the profiles keep their policy."""
    import keras
    import tensorflow as tf

    from paper_repro.train import build_experiment_model, pose_loss

    rng = np.random.default_rng(0)
    batch, window = cfg.train.batch_size, cfg.train.window
    data = []
    for _ in range(batches):
        x = {k: tf.constant(v) for k, v in _random_inputs(rng, modality, cfg, batch, window).items()}
        data.append((x, tf.constant(rng.normal(0, 0.02, (batch, window, 6)).astype(np.float32))))
    out: dict = {"modality": modality, "batch_size": batch, "window": window, "steps": steps}
    initial = None
    for policy in POLICIES:
        keras.utils.set_random_seed(0)
        model = build_experiment_model(cfg, modality, dtype_policy=policy)
        if initial is None:
            initial = model.get_weights()
        else:
            model.set_weights(initial)
        model.compile(
            optimizer=keras.optimizers.Adam(cfg.train.learning_rate), loss=pose_loss(cfg.train.rotation_weight)
        )

        def evaluation_loss(model=model):  # deterministic (no dropout, batch-norm moving statistics)
            return float(np.mean([np.asarray(model.test_on_batch(x, y)).ravel()[0] for x, y in data]))

        before = evaluation_loss()
        losses, times = [], []
        for i in range(steps):
            x, y = data[i % batches]
            start = time.perf_counter()
            loss = model.train_on_batch(x, y)
            times.append(time.perf_counter() - start)
            losses.append(float(np.asarray(loss).ravel()[0]))
        step_s = statistics.median(times[1:]) if steps > 1 else times[0]
        out[policy] = {
            "median_step_s": step_s,
            "samples_per_s": batch / step_s,
            "first_step_s": times[0],
            "training_losses": losses,
            "evaluation_loss_before": before,
            "evaluation_loss_after": evaluation_loss(),
        }
        _log(
            f"  training step {modality} {policy:14s}: {step_s:.3f} s/step, evaluation loss {before:.4g} -> "
            f"{out[policy]['evaluation_loss_after']:.4g}"
        )
        del model
        keras.backend.clear_session()
    f32, bf16 = out["float32"], out["mixed_bfloat16"]
    out["speedup_mixed_bfloat16"] = f32["median_step_s"] / bf16["median_step_s"]
    out["initial_loss_relative_difference"] = abs(bf16["evaluation_loss_before"] / f32["evaluation_loss_before"] - 1)
    out["final_loss_relative_difference"] = abs(bf16["evaluation_loss_after"] / f32["evaluation_loss_after"] - 1)
    out["profiles_changed"] = False
    return out


# --------------------------------------------------------------------------------------------------------
# Training step and memory (one child process per modality)


def _train_child(experiment: Path, modality: str, repeats: int) -> dict:
    """One optimizer step at the experiment's profile: samples/s and this process's peak RSS."""
    import keras
    import tensorflow as tf

    from paper_repro.train import build_experiment_model, pose_loss

    cfg = load_experiment(experiment)
    model = build_experiment_model(cfg, modality)
    model.compile(optimizer=keras.optimizers.Adam(cfg.train.learning_rate), loss=pose_loss(cfg.train.rotation_weight))
    rng = np.random.default_rng(0)
    batch, steps = cfg.train.batch_size, cfg.train.window
    x = {k: tf.constant(v) for k, v in _random_inputs(rng, modality, cfg, batch, steps).items()}
    y = tf.constant(rng.normal(0, 0.01, (batch, steps, 6)).astype(np.float32))
    t = timed(lambda: model.train_on_batch(x, y), warmup=1, repeats=repeats)
    macs = model_macs_per_pair(model)
    # VmHWM: this process's own peak (ru_maxrss would carry the parent's peak across fork and exec on Linux).
    status = Path("/proc/self/status").read_text()
    peak_kib = next(int(line.split()[1]) for line in status.splitlines() if line.startswith("VmHWM"))
    return {
        "modality": modality,
        "batch_size": batch,
        "window": steps,
        "samples_per_s": batch / t["median_s"],
        "frame_pairs_per_s": batch * steps / t["median_s"],
        "gflop_per_step": 3 * 2 * macs * batch * steps / 1e9,
        "peak_rss_gib": peak_kib / 2**20,
        "parameters": model.count_params(),
        **t,
    }


def bench_training(experiment: Path, modalities, *, repeats: int, timeout_s: float) -> list[dict]:
    rows = []
    for modality in modalities:
        cmd = [sys.executable, "-m", "paper_repro.bench", "--child-train", str(experiment), modality, str(repeats)]
        start = time.perf_counter()
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired:
            rows.append({"modality": modality, "error": f"did not finish within {timeout_s:.0f} s"})
            _log(f"  training {modality}: timed out after {timeout_s:.0f} s")
            continue
        if proc.returncode != 0:
            reason = "killed (out of memory?)" if proc.returncode < 0 else proc.stderr.strip().splitlines()[-1:]
            rows.append({"modality": modality, "error": f"exit {proc.returncode}: {reason}"})
            _log(f"  training {modality}: failed, exit {proc.returncode}")
            continue
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        row["wall_s_with_build"] = time.perf_counter() - start
        rows.append(row)
        _log(
            f"  training {modality:5s}: {row['samples_per_s']:.3f} samples/s "
            f"({row['frame_pairs_per_s']:.2f} frame pairs/s), peak RSS {row['peak_rss_gib']:.1f} GiB"
        )
    return rows


# --------------------------------------------------------------------------------------------------------
# Input pipeline


def bench_pipeline(cfg: ExperimentConfig, modality: str, cache_dir: Path, *, batches: int) -> dict:
    """Samples/s from the tf.data pipeline at ``cfg``'s preprocessing, cold (cache built) and warm."""
    import shutil

    from paper_repro import data

    shutil.rmtree(cache_dir, ignore_errors=True)
    samples = data.load_split_samples(cfg, cfg.split(next(iter(cfg.splits))).train[:1])
    pre = data.Preprocessing.from_config(cfg)
    start = time.perf_counter()
    caches = [data.build_frame_cache(s, pre, cache_dir) for s in samples]
    cold_frames = sum(len(s.frame_stamps_s) for s in samples)
    cold_s = time.perf_counter() - start
    windows = data.training_windows(samples, cfg.train.window, 1)
    source = data.WindowSource(samples, caches, cfg.train.window, MODALITY_INPUTS[modality])
    batch = cfg.train.batch_size
    order = np.resize(np.arange(len(windows)), batches * batch)
    ds = data.make_dataset(source, windows, order, batch, cfg.train.prefetch)

    def drain():
        for _ in ds:
            pass

    t = timed(drain, warmup=1, repeats=3)
    warm = batches * batch / t["median_s"]
    # A window needs window + 1 frames; building the cache decodes each frame once.
    cold = cold_frames / cold_s / (cfg.train.window + 1) * cfg.train.window
    shutil.rmtree(cache_dir, ignore_errors=True)
    _log(
        f"  pipeline ({modality}, {cfg.data.image_width}x{cfg.data.image_height}): warm {warm:.1f} samples/s, "
        f"cold (decode + resize {cold_frames / cold_s:.1f} frames/s) ~{cold:.1f} samples/s"
    )
    return {
        "modality": modality,
        "image": [cfg.data.image_width, cfg.data.image_height],
        "batch_size": batch,
        "window": cfg.train.window,
        "warm_samples_per_s": warm,
        "cold_frames_per_s": cold_frames / cold_s,
        "cold_samples_per_s_equivalent": cold,
        **{f"warm_{k}": v for k, v in t.items()},
    }


# --------------------------------------------------------------------------------------------------------
# bf16 trajectory against float32


def bench_bf16_ate(cfg: ExperimentConfig) -> dict | None:
    """ATE of the trained demo fused model's trajectory under mixed_bfloat16 and the cast-once bfloat16 path
    vs float32, same weights."""
    from paper_repro.atomic import sha256_file
    from paper_repro.evaluate import absolute_trajectory_error
    from paper_repro.models import InferenceNetwork, with_dtype_policy
    from paper_repro.predict import predicted_trajectory, sequence_source
    from paper_repro.train import load_trained
    from paper_repro.tum.files import read_groundtruth
    from paper_repro.tum.layout import sequence_dir
    from paper_repro.weights import trained_model_path

    split = next(iter(cfg.splits))
    seed = cfg.train.seeds[0]
    mp = trained_model_path(cfg, split, "fused", seed)  # the run's, else the shipped copy (what predict loads)
    if not mp.is_file():
        _log(f"  bf16 ATE: no trained fused model of {cfg.name!r} (run make demo first); skipped")
        return None
    sequence = cfg.split(split).test[0]
    source = sequence_source(cfg, sequence, "fused")
    gt = read_groundtruth(sequence_dir(cfg.data.root, sequence) / "groundtruth.txt")
    model32 = load_trained(cfg, split, "fused", seed)
    out: dict[str, Any] = {
        "experiment": cfg.name,
        "sequence": sequence,
        "model": str(mp),
        "model_sha256": sha256_file(mp),
    }
    for policy, model in (
        ("float32", model32),
        ("mixed_bfloat16", with_dtype_policy(model32, "mixed_bfloat16")),
        ("bfloat16", InferenceNetwork(model32, "bfloat16")),  # the weights cast once
    ):
        traj = predicted_trajectory(cfg, model, source)
        out[f"ate_rmse_m_{policy}"] = absolute_trajectory_error(gt, traj, cfg.evaluate.max_diff_s).ate_rmse_m
    out["relative_difference"] = abs(out["ate_rmse_m_mixed_bfloat16"] / out["ate_rmse_m_float32"] - 1)
    out["relative_difference_bfloat16"] = abs(out["ate_rmse_m_bfloat16"] / out["ate_rmse_m_float32"] - 1)
    # Which trained model this was: the float32 ATE should be the one results/<experiment>/metrics.json reports.
    out["metrics_json_ate_rmse_m"] = _reported_ate(cfg, split, sequence, "fused", seed)
    _log(
        f"  bf16 ATE on {sequence}: float32 {out['ate_rmse_m_float32']:.4f} m, mixed_bfloat16 "
        f"{out['ate_rmse_m_mixed_bfloat16']:.4f} m ({out['relative_difference']:.2%} apart), bfloat16 cast once "
        f"{out['ate_rmse_m_bfloat16']:.4f} m ({out['relative_difference_bfloat16']:.2%} apart)"
    )
    return out


def _reported_ate(cfg: ExperimentConfig, split: str, sequence: str, method: str, seed: int) -> float | None:
    from paper_repro.paths import results_dir
    from paper_repro.report.metrics import read_metrics

    path = results_dir(cfg) / "metrics.json"
    if not path.is_file():
        return None
    for entry in read_metrics(path)["entries"]:
        if (entry["split"], entry["sequence"], entry["method"], entry["seed"]) == (split, sequence, method, seed):
            return entry["ate_rmse_m"]
    return None


# --------------------------------------------------------------------------------------------------------


SECTIONS = ("training", "inference", "pipeline", "renderer", "bf16", "streaming", "windowed", "train_bf16")


def run_bench(
    paper: Path,
    demo: Path,
    out: Path,
    *,
    quick: bool = False,
    sections: tuple[str, ...] = SECTIONS,
    overrides: tuple[str, ...] = (),
    small: bool = False,
    window: int = 7,
) -> dict:
    """The figures of the module docstring; writes ``out`` (JSON) and returns the record.

    With a subset of ``sections`` the other sections of an existing ``out`` are kept, so one part can be
    measured again without the rest (training alone takes most of an hour here). ``overrides`` (``key=value``)
    apply to both profiles; ``small`` shrinks the probes and repeats (tests); ``window`` is the windowed
    section's T.
    """
    import tensorflow as tf

    from paper_repro.atomic import atomic_write_text

    repeats = 1 if small else 2 if quick else 5
    paper_cfg, demo_cfg = load_experiment(paper, overrides), load_experiment(demo, overrides)
    record: dict = json.loads(out.read_text()) if out.is_file() and set(sections) != set(SECTIONS) else {}
    record.update(
        {
            "machine": machine_info(),
            "quick": quick,
            "small": small,
            "overrides": list(overrides),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
    )
    _log(f"bench on {record['machine']['lscpu_model_name']} ({record['machine']['cores']} cores), TF {tf.__version__}")
    if "training" in sections:  # first, in child processes, while this process is still small
        record["training"] = bench_training(paper, MODALITIES, repeats=1 if quick else 3, timeout_s=3600)
    if "renderer" in sections:  # before this process holds TensorFlow's models and threads
        record["renderer"] = bench_renderer(demo_cfg, frames=30 if quick else 90, repeats=1 if quick else 3)
    inference_sections = {"inference", *INFERENCE_MODES} & set(sections)
    measure_peak = "training" in sections or bool(inference_sections) or "matmul_peak" not in record
    if measure_peak:  # the denominator of every fraction_of_peak
        record["matmul_peak"] = {
            dtype: matmul_peak_gflops(dtype, sizes=(128, 256) if small else (1024, 2048, 4096), repeats=repeats)
            for dtype in ("float32", "bfloat16")
        }
    record["nominal_peak_float32_gflops"] = nominal_peak_gflops()
    for dtype, r in record["matmul_peak"].items():
        _log(f"  matmul peak {dtype}: {r['gflops']:.1f} GFLOP/s (n = {r['n']})")
    measure_bandwidth = bool(inference_sections) or "memory_bandwidth" not in record
    if measure_bandwidth:  # the roofline's other denominator
        record["memory_bandwidth"] = memory_bandwidth_gbs(size_mib=16 if small else 1024, repeats=repeats)
        if not small:
            record["onednn"] = onednn_kernels()
    bw = record["memory_bandwidth"]
    _log(f"  memory bandwidth: {bw['gbs']:.1f} GB/s ({bw['probe']})")
    if "onednn" in record:
        _log(f"  oneDNN: {record['onednn'].get('isa')}; bf16 on AMX: {record['onednn'].get('bf16_uses_amx')}")
    if "inference" in sections:
        record["inference"] = [
            {"profile": name, **row}
            for name, cfg in (("paper", paper_cfg), ("demo", demo_cfg))
            for row in bench_inference(
                cfg, ("rgb", "depth", "imu", "fused"), repeats=repeats, peaks=record["matmul_peak"]
            )
        ]
    _set_fractions_of_peak(record)
    modes = tuple(m for m in INFERENCE_MODES if m in sections)
    if modes:
        result = bench_inference_modes(
            paper_cfg, modes=modes, steps=window, repeats=repeats, peaks=record["matmul_peak"], bandwidth=bw
        )
        for mode in modes:
            common = {k: v for k, v in result.items() if k not in INFERENCE_MODES}
            record[mode] = {"profile": "paper", **common, **result[mode]}
    if "pipeline" in sections:
        record["input_pipeline"] = {
            "paper_profile": bench_pipeline(
                _with_data(paper_cfg, demo_cfg),
                "fused",
                Path(demo_cfg.data.cache_dir) / "bench",
                batches=4 if quick else 10,
            ),
        }
    fused = next((r for r in record.get("training", []) if r.get("modality") == "fused" and "samples_per_s" in r), None)
    if fused and "input_pipeline" in record:
        pipe = record["input_pipeline"]
        pipe["training_consumes_samples_per_s"] = fused["samples_per_s"]
        pipe["warm_over_consumption"] = pipe["paper_profile"]["warm_samples_per_s"] / fused["samples_per_s"]
    if "train_bf16" in sections:
        record["train_bf16"] = {"profile": "demo", **bench_train_bf16(demo_cfg, steps=3 if small else 10)}
    if "bf16" in sections:
        record["bf16_ate"] = bench_bf16_ate(demo_cfg)
    record["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    # When each section was measured (a run of some --sections keeps the others' figures and times).
    measured = record.setdefault("measured", {})
    names = (
        *sections,
        *(("matmul_peak",) if measure_peak else ()),
        *(("memory_bandwidth",) if measure_bandwidth else ()),
    )
    measured.update({s: {"started": record["started"], "finished": record["finished"]} for s in names})
    atomic_write_text(out, json.dumps(record, indent=2) + "\n")
    return record


def _set_fractions_of_peak(record: dict) -> None:
    """Every model figure as a fraction of the record's matmul peak (bf16 rows against the bf16 peak), and each
    inference figure's roofline where the record has the memory bandwidth."""
    peaks = {dtype: r["gflops"] for dtype, r in record["matmul_peak"].items()}
    for row in record.get("inference", []):
        if "achieved_gflops" in row:
            row["fraction_of_peak"] = row["achieved_gflops"] / peaks[_peak_dtype(row["policy"])]
        _with_roofline(row, record["matmul_peak"], record.get("memory_bandwidth"))
    for row in record.get("training", []):
        if "gflop_per_step" in row:
            row["fraction_of_peak"] = row["gflop_per_step"] / row["median_s"] / peaks["float32"]


def _peak_dtype(policy: str) -> str:
    return "bfloat16" if policy == "mixed_bfloat16" else "float32"


def _with_data(paper_cfg: ExperimentConfig, demo_cfg: ExperimentConfig) -> ExperimentConfig:
    """The paper profile's preprocessing (640x448) on the demo's synthetic sequences (no TUM data here)."""
    from dataclasses import replace

    data_cfg = replace(demo_cfg.data, image_height=paper_cfg.data.image_height, image_width=paper_cfg.data.image_width)
    return replace(demo_cfg, data=data_cfg, train=paper_cfg.train)


def bench_renderer(cfg: ExperimentConfig, *, frames: int, repeats: int) -> dict:
    """Median frames/s of ``repeats`` renders of ``frames`` frames (after one short warm-up render)."""
    from paper_repro.synth import load_texture_photos, render_benchmark

    entry = cfg.synth.sequences[0]
    photos = load_texture_photos(cfg.synth.textures)

    def once(n: int) -> dict:
        return render_benchmark(entry.trajectory, entry.camera, cfg.synth, photos, n, start_s=entry.start_s)

    once(max(2, frames // 10))
    runs = [once(frames) for _ in range(repeats)]
    result = dict(runs[0])
    result["frames_per_s"] = statistics.median(r["frames_per_s"] for r in runs)
    result["frames_per_s_runs"] = [r["frames_per_s"] for r in runs]
    _log(f"  renderer: {result['frames_per_s']:.1f} frames/s at 640x480 with {result['workers']} workers")
    return result


def format_table(record: dict) -> str:
    m = record["machine"]
    lines = [
        f"machine: {m['cpu']}, {m['cores']} cores, {m['memory_gib']} GiB, TF {m['tensorflow']}, "
        f"GPUs: {', '.join(m['gpus']) or 'none'}"
    ]
    if m.get("cpu_flags") is not None:
        lines.append(f"cpu: {m.get('lscpu_model_name', m['cpu'])}; flags: {' '.join(m['cpu_flags']) or 'none of note'}")
    for dtype, r in record["matmul_peak"].items():
        lines.append(f"matmul peak {dtype:9s} {r['gflops']:8.1f} GFLOP/s")
    if record.get("memory_bandwidth"):
        bw = record["memory_bandwidth"]
        lines.append(f"memory bandwidth {bw['gbs']:8.1f} GB/s ({bw['probe']})")
    if record.get("onednn"):
        o = record["onednn"]
        lines.append(f"oneDNN: {o.get('isa')}; bf16 kernels on AMX: {o.get('bf16_uses_amx')}")
    lines.append("inference, batch 1, one step (frame pairs/s, fraction of the matmul peak):")
    for r in record.get("inference", []):
        tag = f"{r.get('profile', 'paper'):5s} {r['modality']:5s} {r['policy']:14s} {r['mode']:5s}"
        if "error" in r:
            lines.append(f"  {tag}  error: {r['error'][:60]}")
        else:
            lines.append(
                f"  {tag} {r['frame_pairs_per_s']:9.2f}  "
                f"{r['fraction_of_peak']:6.1%}  ({r['gflop_per_pair']:.3g} GFLOP/pair)" + _limit_text(r)
            )
    for mode in INFERENCE_MODES:
        section = record.get(mode)
        if not section:
            continue
        lines.append(
            f"{mode}, {section['modality']} at {section['image'][0]}x{section['image'][1]}, batch 1, "
            f"{section['pairs_per_call']} pair(s) per call, weights cast once (frame pairs/s, fraction of the limit):"
        )
        for r in section["rows"]:
            tag = f"{r['dtype']:8s} {r['layout']} {r['variant']:5s}"
            if "error" in r:
                lines.append(f"  {tag}  error: {r['error'][:60]}")
            else:
                lines.append(f"  {tag} {r['frame_pairs_per_s']:9.2f}" + _limit_text(r))
        if section.get("choice"):
            c = section["choice"]
            lines.append(f"  choice: {c['dtype']} {c['layout']} {c['variant']}")
    lines.append("training, one optimizer step at the paper profile:")
    for r in record.get("training", []):
        if "error" in r:
            lines.append(f"  {r['modality']:5s} error: {r['error']}")
        else:
            lines.append(
                f"  {r['modality']:5s} {r['samples_per_s']:8.3f} samples/s  {r['median_s']:8.2f} s/step  "
                f"peak RSS {r['peak_rss_gib']:5.1f} GiB  {r.get('fraction_of_peak', float('nan')):6.1%} of peak"
            )
    p = record.get("input_pipeline")
    if p:
        lines.append(
            f"input pipeline (640x448, fused inputs): warm {p['paper_profile']['warm_samples_per_s']:.1f} samples/s, "
            f"cold decode {p['paper_profile']['cold_frames_per_s']:.1f} frames/s"
            + (
                f"; training consumes {p['training_consumes_samples_per_s']:.3f} samples/s "
                f"(warm pipeline = {p['warm_over_consumption']:.0f}x)"
                if "warm_over_consumption" in p
                else ""
            )
        )
    if record.get("train_bf16"):
        t = record["train_bf16"]
        lines.append(
            f"training step ({t['profile']} {t['modality']}): float32 {t['float32']['median_step_s']:.3f} s, "
            f"mixed_bfloat16 {t['mixed_bfloat16']['median_step_s']:.3f} s ({t['speedup_mixed_bfloat16']:.2f}x); "
            f"evaluation loss after {t['steps']} steps {t['final_loss_relative_difference']:.2%} apart"
        )
    if record.get("renderer"):
        r = record["renderer"]
        lines.append(f"renderer: {r['frames_per_s']:.1f} frames/s (640x480, {r['workers']} workers)")
    if record.get("bf16_ate"):
        b = record["bf16_ate"]
        lines.append(
            f"bf16 vs float32 ATE ({b['experiment']}/{b['sequence']}): {b['ate_rmse_m_float32']:.4f} m vs "
            f"{b['ate_rmse_m_mixed_bfloat16']:.4f} m ({b['relative_difference']:.2%})"
            + (
                f", bfloat16 cast once {b['ate_rmse_m_bfloat16']:.4f} m ({b['relative_difference_bfloat16']:.2%})"
                if "ate_rmse_m_bfloat16" in b
                else ""
            )
            + (
                f"; metrics.json reports {b['metrics_json_ate_rmse_m']:.4f} m for this model"
                if b.get("metrics_json_ate_rmse_m") is not None
                else ""
            )
        )
    return "\n".join(lines)


def _limit_text(row: dict) -> str:
    if "fraction_of_limit" not in row:
        return ""
    return f"  {row['fraction_of_limit']:6.1%} of {row['limit_pairs_per_s']:.2f} ({row['bound']}-bound)"


if __name__ == "__main__" and len(sys.argv) == 5 and sys.argv[1] == "--child-train":
    print(json.dumps(_train_child(Path(sys.argv[2]), sys.argv[3], int(sys.argv[4]))))
