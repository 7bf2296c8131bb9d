"""FLOP counts, the measured compute peaks (matmul and convolution) and memory bandwidth, oneDNN's kernels, and
the roofline limit of a figure (``min(peak / FLOPs per pair, bandwidth / weight bytes per pair)``, and the bound
of the two phases run one after the other)."""

from __future__ import annotations

import os
import subprocess
import sys

import keras
import numpy as np
import tensorflow as tf

from paper_repro.bench.machine import cpuinfo
from paper_repro.bench.timing import fetched, timed
from paper_repro.models import ConvEncoder, IMUEncoder

# --------------------------------------------------------------------------------------------------------
# FLOP counts


def model_macs_per_pair(model) -> int:
    """Multiply-accumulates of one frame pair through ``model``: convolutions, LSTMs and the head."""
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
    """Measured GFLOP/s of n x n x n matmuls in ``dtype``; the best size's fastest run is the machine's practical
    peak (a limit: what the hardware showed it can do; the median run is kept beside it)."""
    by_size, median_by_size = {}, {}
    for n in sizes:
        a = tf.cast(tf.random.stateless_normal((n, n), seed=(1, 2)), dtype)
        b = tf.cast(tf.random.stateless_normal((n, n), seed=(3, 4)), dtype)
        step = tf.function(lambda a=a, b=b: tf.matmul(a, b)[0, 0])
        t = timed(fetched(step), warmup=2, repeats=repeats)
        by_size[str(n)] = 2 * n**3 / t["min_s"] / 1e9
        median_by_size[str(n)] = 2 * n**3 / t["median_s"] / 1e9
    best = max(by_size, key=by_size.__getitem__)
    return {"gflops": by_size[best], "n": int(best), "gflops_by_size": by_size, "median_gflops_by_size": median_by_size}


def conv_peak_gflops(dtype: str, *, shape: tuple[int, int, int], repeats: int) -> dict:
    """Measured GFLOP/s of a 3x3 "same" convolution, ``shape`` = (height, width, channels) in and out, batch 1, in
    ``dtype`` (the fastest run; the median beside it). The paper's conv3_2 at 640x448 is (56, 80, 256)."""
    h, w, c = shape
    x = tf.cast(tf.random.stateless_normal((1, h, w, c), seed=(11, 12)), dtype)
    k = tf.cast(tf.random.stateless_normal((3, 3, c, c), seed=(13, 14)), dtype)
    step = tf.function(lambda x=x, k=k: tf.nn.conv2d(x, k, 1, "SAME")[0, 0, 0, 0])
    t = timed(fetched(step), warmup=2, repeats=repeats)
    flop = 2 * h * w * c * c * 9
    return {"gflops": flop / t["min_s"] / 1e9, "median_gflops": flop / t["median_s"] / 1e9, "shape": [h, w, c]}


def compute_peak_gflops(dtype: str, *, sizes: tuple[int, ...], conv_shape: tuple[int, int, int], repeats: int) -> dict:
    """The machine's practical compute peak in ``dtype``: the faster of :func:`matmul_peak_gflops` and
    :func:`conv_peak_gflops` (``probe`` says which). On the 2-core AVX2 EPYC oneDNN's convolutions ran faster than
    its n x n matmuls (the fused network at 131 GFLOP/s against a 125 GFLOP/s matmul peak), so a matmul-only
    peak put figures above their limit."""
    peak = matmul_peak_gflops(dtype, sizes=sizes, repeats=repeats)
    conv = conv_peak_gflops(dtype, shape=conv_shape, repeats=repeats)
    matmul = peak["gflops"]
    return {
        **peak,
        "gflops": max(matmul, conv["gflops"]),
        "matmul_gflops": matmul,
        "conv2d": conv,
        "probe": "conv2d" if conv["gflops"] > matmul else "matmul",
    }


def nominal_peak_gflops() -> float | None:
    """Cores x clock x 32 float32 FLOP per cycle (two 256-bit FMA units, AVX2), from /proc/cpuinfo.

    The clock is BogoMIPS / 2 (the nominal base clock on x86); turbo clocks make the real peak higher.
    """
    text = cpuinfo()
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
    probes: dict[str, float] = {}
    n_values = size_mib * 2**20 // 4
    x = tf.random.stateless_uniform((n_values,), seed=(5, 6))
    reduce = tf.function(lambda x=x: tf.reduce_sum(x))
    t = timed(lambda: reduce().numpy(), warmup=2, repeats=repeats)
    probes["reduce_sum_float32"] = n_values * 4 / t["min_s"] / 1e9  # the fastest run: a limit
    del x
    for dtype in ("float32", "bfloat16"):
        itemsize = tf.as_dtype(dtype).size
        cols = 4096
        rows = max(1, size_mib * 2**20 // itemsize // cols)
        w = tf.cast(tf.random.stateless_uniform((rows, cols), seed=(7, 8), minval=-1, maxval=1), dtype)
        v = tf.cast(tf.random.stateless_uniform((1, rows), seed=(9, 10)), dtype)
        matvec = tf.function(lambda w=w, v=v: tf.matmul(v, w)[0, 0])
        t = timed(fetched(matvec), warmup=2, repeats=repeats)
        probes[f"matvec_{dtype}"] = rows * cols * itemsize / t["min_s"] / 1e9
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
    """The frame pairs per second the machine allows: compute at the compute peak, weight reads at the bandwidth.

    ``limit = min(peak / FLOPs per pair, bandwidth / weight bytes per pair)`` with weight bytes per pair =
    weight bytes per call / pairs per call (each call reads every weight once). Activations are not counted.

    ``limit_phases_pairs_per_s`` is the bound when the two run one after the other,
    ``1 / (FLOPs / peak + weight bytes / bandwidth)``: one call of the streaming mode, whose pose LSTM
    (memory-bound, its input projection is a matrix-vector product) waits for the convolutions
    (compute-bound). ``min`` assumes they overlap perfectly, which a single stream can only approach by
    pipelining consecutive pairs (``StreamingOdometry(pipelined=True)``; on 2 cores the two phases share them,
    so a pipelined call still sits between the two bounds).
    """
    compute = peak_gflops * 1e9 / flop_per_pair
    memory = bandwidth_gbs * 1e9 * pairs_per_call / weight_bytes_per_call if weight_bytes_per_call else float("inf")
    return {
        "limit_pairs_per_s": min(compute, memory),
        "limit_compute_pairs_per_s": compute,
        "limit_memory_pairs_per_s": memory,
        "limit_phases_pairs_per_s": 1.0 / (1.0 / compute + 1.0 / memory),
        "bound": "compute" if compute <= memory else "memory",
    }


def with_roofline(row: dict, peaks: dict, bandwidth: dict | None) -> dict:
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
    row["fraction_of_phases_limit"] = row["frame_pairs_per_s"] / limit["limit_phases_pairs_per_s"]
    return row
