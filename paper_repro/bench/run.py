"""The bench's sections in order (:func:`run_bench`), written to one JSON record."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import tensorflow as tf

from paper_repro.atomic import atomic_write_text
from paper_repro.bench import SECTIONS
from paper_repro.bench.accuracy import bench_bf16_ate
from paper_repro.bench.inference import INFERENCE_MODES, bench_inference, bench_inference_modes
from paper_repro.bench.machine import machine_info
from paper_repro.bench.pipeline import bench_pipeline, bench_renderer, with_data
from paper_repro.bench.roofline import (
    compute_peak_gflops,
    memory_bandwidth_gbs,
    nominal_peak_gflops,
    onednn_kernels,
    with_roofline,
)
from paper_repro.bench.timing import log, peak_dtype
from paper_repro.bench.training import bench_train_bf16, bench_train_xla, bench_training
from paper_repro.config import ExperimentConfig, load_experiment
from paper_repro.modalities import MODALITIES
from paper_repro.tum.trajectories import TrajectoryLookup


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
    lookup: TrajectoryLookup | None = None,
) -> dict:
    """The figures of the module docstring; writes ``out`` (JSON) and returns the record.

    With a subset of ``sections`` the other sections of an existing ``out`` are kept, so one part can be
    measured again without the rest (training alone takes most of an hour here). ``overrides`` (``key=value``)
    apply to both profiles; ``small`` shrinks the probes and repeats (tests); ``window`` is the windowed
    section's T. ``lookup`` finds the renderer section's ``tum:<id>`` trajectory.
    """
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
    log(f"bench on {record['machine']['lscpu_model_name']} ({record['machine']['cores']} cores), TF {tf.__version__}")
    if "training" in sections:  # first, in child processes, while this process is still small
        record["training"] = bench_training(paper, MODALITIES, repeats=1 if quick else 3, timeout_s=3600)
    if "renderer" in sections:  # before this process holds TensorFlow's models and threads
        record["renderer"] = bench_renderer(
            demo_cfg, frames=30 if quick else 90, repeats=1 if quick else 3, lookup=lookup
        )
    inference_sections = {"inference", *INFERENCE_MODES} & set(sections)
    measure_peak = "training" in sections or bool(inference_sections) or "matmul_peak" not in record
    measure_bandwidth = bool(inference_sections) or "memory_bandwidth" not in record
    limits = _Limits(small, repeats)
    limits.before(record, peak=measure_peak, bandwidth=measure_bandwidth)
    modes = _inference_sections(record, sections, paper_cfg, demo_cfg, repeats=repeats, window=window)
    limits.after(record, peak=measure_peak, bandwidth=measure_bandwidth and bool(inference_sections))
    if measure_peak:
        _set_fractions_of_peak(record, {"inference", "training", *modes} & set(sections))
    _later_sections(record, sections, paper_cfg, demo_cfg, quick=quick, small=small)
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


@dataclasses.dataclass(frozen=True)
class _Limits:
    """The probes of the machine's limits, the denominators of every fraction of peak and roofline: the compute
    peak per dtype and the memory bandwidth, at the sizes of a ``small`` bench or a full one."""

    small: bool
    repeats: int

    def peak(self, dtype: str) -> dict:
        sizes = (128, 256) if self.small else (1024, 2048, 4096)
        conv_shape = (8, 8, 16) if self.small else (56, 80, 256)  # the paper's conv3_2 at 640x448
        return compute_peak_gflops(dtype, sizes=sizes, conv_shape=conv_shape, repeats=self.repeats)

    def bandwidth(self) -> dict:
        return memory_bandwidth_gbs(size_mib=16 if self.small else 1024, repeats=self.repeats)

    def before(self, record: dict, *, peak: bool, bandwidth: bool) -> None:
        """Measures the limits asked for before the timed sections (kept from ``record`` otherwise), and logs them."""
        if peak:  # the denominator of every fraction_of_peak; measured again after the timed sections
            record["matmul_peak"] = {dtype: self.peak(dtype) for dtype in ("float32", "bfloat16")}
        record["nominal_peak_float32_gflops"] = nominal_peak_gflops()
        for dtype, r in record["matmul_peak"].items():
            log(f"  compute peak {dtype}: {r['gflops']:.1f} GFLOP/s ({_peak_text(r)})")
        if bandwidth:  # the roofline's other denominator
            record["memory_bandwidth"] = self.bandwidth()
            if not self.small:
                record["onednn"] = onednn_kernels()
        bw = record["memory_bandwidth"]
        log(f"  memory bandwidth: {bw['gbs']:.1f} GB/s ({bw['probe']})")
        if "onednn" in record:
            log(f"  oneDNN: {record['onednn'].get('isa')}; bf16 on AMX: {record['onednn'].get('bf16_uses_amx')}")

    def after(self, record: dict, *, peak: bool, bandwidth: bool) -> None:
        """A shared host's speed drifts (up to 2x here): each limit is the better of its measurements before and
        after the timed sections, so no figure is judged against a moment when the host was slow."""
        if peak:
            for dtype, first in record["matmul_peak"].items():
                last = self.peak(dtype)
                record["matmul_peak"][dtype] = _better(first, last, "gflops", f"compute peak {dtype}")
        if bandwidth:
            last = self.bandwidth()
            record["memory_bandwidth"] = _better(record["memory_bandwidth"], last, "gbs", "memory bandwidth")


def _inference_sections(
    record: dict,
    sections: tuple[str, ...],
    paper_cfg: ExperimentConfig,
    demo_cfg: ExperimentConfig,
    *,
    repeats: int,
    window: int,
) -> tuple[str, ...]:
    """The inference section and those of :data:`INFERENCE_MODES` asked for, into ``record``; returns those modes."""
    if "inference" in sections:
        record["inference"] = [
            {"profile": name, **row}
            for name, cfg in (("paper", paper_cfg), (demo_cfg.name, demo_cfg))
            for row in bench_inference(
                cfg, ("rgb", "depth", "imu", "fused"), repeats=repeats, peaks=record["matmul_peak"]
            )
        ]
    modes = tuple(m for m in INFERENCE_MODES if m in sections)
    if modes:
        result = bench_inference_modes(
            paper_cfg,
            modes=modes,
            steps=window,
            repeats=repeats,
            peaks=record["matmul_peak"],
            bandwidth=record["memory_bandwidth"],
        )
        for mode in modes:
            common = {k: v for k, v in result.items() if k not in INFERENCE_MODES}
            record[mode] = {"profile": "paper", **common, **result[mode]}
    return modes


def _later_sections(
    record: dict,
    sections: tuple[str, ...],
    paper_cfg: ExperimentConfig,
    demo_cfg: ExperimentConfig,
    *,
    quick: bool,
    small: bool,
) -> None:
    """The sections after the limits' second measurement, into ``record``: the input pipeline (against what the
    fused network's training consumes), the training step in bf16 and with XLA, and the bf16 ATE."""
    if "pipeline" in sections:
        record["input_pipeline"] = {
            "paper_profile": bench_pipeline(
                with_data(paper_cfg, demo_cfg),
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
        record["train_bf16"] = {"profile": demo_cfg.name, **bench_train_bf16(demo_cfg, steps=3 if small else 10)}
    if "train_xla" in sections:
        record["train_xla"] = {
            "profile": demo_cfg.name,
            **bench_train_xla(demo_cfg, modalities=("rgb", "depth", "rgbd", "fused"), steps=3 if small else 30),
        }
    if "bf16" in sections:
        record["bf16_ate"] = bench_bf16_ate(demo_cfg)


def _peak_text(r: dict) -> str:
    if "conv2d" not in r:  # a record from before the convolution probe
        return f"matmul n = {r['n']}"
    return f"matmul n = {r['n']}: {r['matmul_gflops']:.1f}; 3x3 convolution: {r['conv2d']['gflops']:.1f}"


def _better(first: dict, last: dict, key: str, what: str) -> dict:
    """The better of two measurements of a limit (``key`` its figure), with both figures kept beside it."""
    best = max(first, last, key=lambda r: r[key])
    log(f"  {what} after the timed sections: {last[key]:.1f}; limit {best[key]:.1f}")
    return {**best, f"{key}_before": first[key], f"{key}_after": last[key]}


def _set_fractions_of_peak(record: dict, sections: set[str]) -> None:
    """The figures of ``sections`` (measured in this run) as fractions of the record's compute peak (bf16 rows
    against the bf16 peak), and each inference figure's roofline where the record has the memory bandwidth.
    Sections kept from an earlier run keep the fractions of the peak measured with them."""
    peaks = {dtype: r["gflops"] for dtype, r in record["matmul_peak"].items()}
    for row in record.get("inference", []) if "inference" in sections else []:
        if "achieved_gflops" in row:
            row["fraction_of_peak"] = row["achieved_gflops"] / peaks[peak_dtype(row["policy"])]
        with_roofline(row, record["matmul_peak"], record.get("memory_bandwidth"))
    for row in record.get("training", []) if "training" in sections else []:
        if "gflop_per_step" in row:
            row["fraction_of_peak"] = row["gflop_per_step"] / row["median_s"] / peaks["float32"]
    for mode in sorted(set(INFERENCE_MODES) & sections):
        for row in record[mode]["rows"]:
            with_roofline(row, record["matmul_peak"], record.get("memory_bandwidth"))
