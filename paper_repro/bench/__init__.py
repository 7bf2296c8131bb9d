"""``make bench``: measured speed and memory figures -> ``results/bench.json`` and a printed table.

Every figure is the median of several timed runs after a warm-up, recorded with the machine it came from:

1. inference: frame pairs per second of each model at the paper's 640x448, batch 1, one step, under the
   ``float32`` and ``mixed_bfloat16`` policies, as a traced graph and with XLA;
2. training: samples (windows) per second of one optimizer step per modality at the paper profile;
3. the input pipeline: samples per second from the tf.data pipeline with the frame cache cold (decoding and
   resizing PNGs) and warm, against what a training step consumes;
4. peak resident memory of training each modality at the paper profile and batch size (one child process
   per modality, so each peak is its own);
5. the machine's measured compute peak in float32 and bfloat16 (the faster of n x n matmuls and a 3x3
   convolution of the paper's conv3_2 size; kept under the key ``matmul_peak``), and each model figure as a
   fraction of it (achieved FLOP/s from the layers' multiply-accumulate counts);
6. the synthetic renderer's frames per second;
7. streaming and windowed inference (:class:`paper_repro.models.InferenceNetwork`, weights cast once) of the
   fused network at the paper profile, batch 1, in float32 and bfloat16, graph and XLA: one frame pair per call
   with the LSTM state carried (plain, and pipelined: pair ``t``'s encoders beside pair ``t - 1``'s pose LSTM),
   and a window of ``T`` pairs per call; the fastest variant whose poses are within 5 % of float32's
   (``POSE_TOLERANCE``) is recorded as the choice, with why;
8. a roofline for every inference figure: the measured memory bandwidth (GB/s) beside the compute peaks; per
   figure the FLOPs per pair, the weight bytes read per call, the limit ``min(peak / FLOPs per pair,
   bandwidth / weight bytes per pair)`` and the figure as a fraction of it; which oneDNN kernels TensorFlow
   runs for bf16 (AMX or not) and the CPU's model name and flags;
9. a training step under ``mixed_bfloat16`` against ``float32`` at the demo profile, from the same weights on
   the same batches: step time and loss (reported; the profiles are not changed by it);
10. a training step of each modality at the demo profile (``--demo``) without and with XLA
    (``train.jit_compile``), from the same weights on the same batches: step times and the speedup;

plus, where a trained demo model exists, the ATE of its trajectory under ``mixed_bfloat16`` and the cast-once
``bfloat16`` path against ``float32`` with the same weights.

``--small`` (tests) shrinks the probes (matmul and convolution sizes, bandwidth array) and the repeats; ``--set``
overrides values of both profiles (a tiny network for the tests).

The package sits outside the core (no module of ``paper_repro`` imports it); ``paper-repro bench`` runs it.
:mod:`~paper_repro.bench.run` orders the sections and writes the record; :mod:`~paper_repro.bench.machine` (CPU
and versions), :mod:`~paper_repro.bench.roofline` (FLOP counts, compute peaks, bandwidth, oneDNN, limits),
:mod:`~paper_repro.bench.inference` (1, 7, 8), :mod:`~paper_repro.bench.training` (2, 4, 9) with its child
process :mod:`~paper_repro.bench.child`, :mod:`~paper_repro.bench.pipeline` (3, 6),
:mod:`~paper_repro.bench.accuracy` (the bf16 ATE) and :mod:`~paper_repro.bench.table` (the printed table)
measure and show them; :mod:`~paper_repro.bench.timing` has what they share.

The package itself holds only :data:`SECTIONS`, so that ``paper-repro --help`` lists them without loading
TensorFlow; import the module you need (the functions live where the paragraph above says).
"""

# The sections of bench.json, in the order run_bench measures them.
SECTIONS = (
    "training",
    "inference",
    "pipeline",
    "renderer",
    "bf16",
    "streaming",
    "windowed",
    "train_bf16",
    "train_xla",
)
