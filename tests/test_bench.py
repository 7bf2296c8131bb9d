"""The bench's roofline and its streaming, windowed and bf16-training sections, run on a tiny network with
small probes (the figures are not the machine's; the keys and the arithmetic are what is tested)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from paper_repro.bench import child, training
from paper_repro.bench.inference import POSE_TOLERANCE
from paper_repro.bench.roofline import parse_onednn_verbose, roofline
from paper_repro.bench.run import run_bench
from paper_repro.bench.table import format_table

from .conftest import REPO

TINY_LAYERS = (
    '[{name="conv1", kernel=5, stride=2, channels=4}, {name="conv2", kernel=3, stride=2, channels=8},'
    ' {name="conv6", kernel=3, stride=2, channels=8}]'
)
TINY = (
    f"model.rgb_layers={TINY_LAYERS}",
    f"model.depth_layers={TINY_LAYERS}",
    "model.pose_lstm_units=8",
    "model.imu_lstm_units=4",
    "model.imu_lstm_layers=1",
    "data.image_height=32",
    "data.image_width=48",
    "train.batch_size=2",
)


def test_roofline_is_the_lower_of_compute_and_weight_reads():
    # 10 GFLOP per pair at 100 GFLOP/s: 10 pairs/s; 1 GB of weights per call at 5 GB/s, 7 pairs per call: 35.
    r = roofline(flop_per_pair=10e9, weight_bytes_per_call=1e9, pairs_per_call=7, peak_gflops=100, bandwidth_gbs=5)
    assert r["limit_pairs_per_s"] == pytest.approx(10) and r["bound"] == "compute"
    assert r["limit_memory_pairs_per_s"] == pytest.approx(35)
    r = roofline(flop_per_pair=10e9, weight_bytes_per_call=1e9, pairs_per_call=1, peak_gflops=100, bandwidth_gbs=5)
    assert r["limit_pairs_per_s"] == pytest.approx(5) and r["bound"] == "memory"


def test_onednn_verbose_says_whether_bf16_runs_on_amx():
    text = "\n".join(
        [
            "onednn_verbose,v1,info,cpu,isa:Intel AVX10.1 and Intel AMX with bfloat16 and 8-bit integer support",
            "onednn_verbose,v1,primitive,exec,cpu,matmul,brg_matmul:avx10_1_512_amx,undef,src:bf16::blocked:ab::f0 "
            "wei:bf16::blocked:ab::f0 dst:bf16::blocked:ab::f0,attr-scratchpad:user,,256x512:512x1024,0.51",
            "onednn_verbose,v1,primitive,exec,cpu,matmul,brg_matmul:avx512_core_bf16,undef,src:bf16::blocked:ab::f0 "
            "wei:bf16::blocked:ab::f0 dst:bf16::blocked:ab::f0,attr-scratchpad:user,,1x512:512x1024,0.09",
            "onednn_verbose,v1,primitive,exec,cpu,reorder,jit:uni,undef,src:bf16::blocked:cdba::f0,,,32x16x3x3,0.1",
        ]
    )
    got = parse_onednn_verbose(text)
    assert got["isa"].startswith("Intel AVX10.1 and Intel AMX") and got["bf16_uses_amx"]
    assert [(k["implementation"], k["problem"]) for k in got["kernels"]] == [
        ("brg_matmul:avx10_1_512_amx", "256x512:512x1024"),
        ("brg_matmul:avx512_core_bf16", "1x512:512x1024"),
    ]
    assert not parse_onednn_verbose(text.replace("amx,", "avx2,").replace("_amx", "_avx2"))["bf16_uses_amx"]


@pytest.mark.slow  # trains a tiny network in a child process and times three sections: ~22 s
def test_streaming_windowed_and_training_sections_run_on_a_tiny_network(tmp_path):
    out = tmp_path / "bench.json"
    out.write_text(json.dumps({"renderer": {"frames_per_s": 1.0, "workers": 2}}))  # kept: other sections
    record = run_bench(
        REPO / "experiments" / "paper.toml",
        REPO / "experiments" / "demo.toml",
        out,
        sections=("streaming", "windowed", "train_bf16", "train_xla"),
        overrides=TINY,
        small=True,
        window=3,
    )
    assert json.loads(out.read_text()) == record
    assert record["renderer"] == {"frames_per_s": 1.0, "workers": 2}
    machine = record["machine"]
    assert machine["lscpu_model_name"] and isinstance(machine["cpu_flags"], list)
    assert isinstance(machine["amx_bf16"], bool) and isinstance(machine["avx512_bf16"], bool)
    assert record["memory_bandwidth"]["gbs"] > 0 and set(record["memory_bandwidth"]["gbs_by_probe"]) == {
        "reduce_sum_float32",
        "matvec_float32",
        "matvec_bfloat16",
    }
    for dtype, peak in record["matmul_peak"].items():  # the better of the peaks before and after the timing
        assert peak["gflops"] == max(peak["gflops_before"], peak["gflops_after"]) > 0, dtype
        # each the faster of the matmul and the convolution probe, which says which
        assert peak["gflops"] == max(peak["matmul_gflops"], peak["conv2d"]["gflops"]), dtype
        assert peak["probe"] == ("conv2d" if peak["conv2d"]["gflops"] > peak["matmul_gflops"] else "matmul")
        assert peak["matmul_gflops"] == max(peak["gflops_by_size"].values()) and peak["conv2d"]["shape"] == [8, 8, 16]
    bw = record["memory_bandwidth"]
    assert bw["gbs"] == max(bw["gbs_before"], bw["gbs_after"]) > 0
    for mode, pairs in (("streaming", 1), ("windowed", 3)):
        section = record[mode]
        for row in section["rows"]:
            if "error" not in row:  # every limit is against the record's (best) peak
                peak = record["matmul_peak"][row["peak_dtype"]]["gflops"]
                assert row["limit_compute_pairs_per_s"] == pytest.approx(peak * 1e9 / row["flop_per_pair"])
        assert (section["modality"], section["image"], section["pairs_per_call"]) == ("fused", [48, 32], pairs)
        pipelined = (False, True) if mode == "streaming" else (None,)  # streaming: plain and pipelined
        assert sorted((r["dtype"], r["layout"], r["variant"], r.get("pipelined")) for r in section["rows"]) == sorted(
            (d, lay, v, p)
            for d in ("float32", "bfloat16")
            for lay in ("ab", "ba")
            for v in ("graph", "xla")
            for p in pipelined
        )
        for row in section["rows"]:
            if "error" in row:  # XLA may refuse an op on some backends: recorded, not raised
                continue
            for key in (
                "frame_pairs_per_s",
                "flop_per_pair",
                "weight_bytes_per_call",
                "limit_pairs_per_s",
                "fraction_of_limit",
                "bound",
                "max_relative_diff_vs_float32",
            ):
                assert key in row, (mode, row["dtype"], row["variant"], key)
            assert row["fraction_of_limit"] == pytest.approx(row["frame_pairs_per_s"] / row["limit_pairs_per_s"])
            assert row["max_relative_diff_vs_float32"] <= POSE_TOLERANCE
        f32 = next(r for r in section["rows"] if (r["dtype"], r["layout"], r["variant"]) == ("float32", "ab", "graph"))
        bf16 = next(
            r for r in section["rows"] if (r["dtype"], r["layout"], r["variant"]) == ("bfloat16", "ba", "graph")
        )
        assert bf16["weight_bytes_per_call"] < 0.6 * f32["weight_bytes_per_call"]  # bf16 variables
        assert section["choice"]["dtype"] in ("float32", "bfloat16") and "fastest" in section["choice"]["why"]
    assert record["windowed"]["rows"][0]["max_abs_diff_vs_keras"] < 1e-5  # float32 graph: the Keras function
    piped = next(r for r in record["streaming"]["rows"] if r["pipelined"] and r["dtype"] == "float32")
    assert piped["max_relative_diff_vs_float32"] < 1e-5  # the plain step's poses, one call later
    training = record["train_bf16"]
    assert training["steps"] == 3 and not training["profiles_changed"]
    for policy in ("float32", "mixed_bfloat16"):
        assert training[policy]["median_step_s"] > 0 and len(training[policy]["training_losses"]) == 3
    assert training["initial_loss_relative_difference"] < 0.05  # the same weights under both policies
    xla = record["train_xla"]
    assert set(xla["modalities"]) == {"rgb", "depth", "rgbd", "fused"} and xla["steps"] == 3
    for row in xla["modalities"].values():
        assert row["xla"]["compiled_with_xla"] and not row["graph"]["compiled_with_xla"]
        assert row["speedup_xla"] == pytest.approx(row["graph"]["median_step_s"] / row["xla"]["median_step_s"])
        # the same function from the same weights, before any step (evaluation: no dropout, whose masks XLA
        # draws otherwise)
        assert row["xla"]["evaluation_loss_before"] == pytest.approx(row["graph"]["evaluation_loss_before"], rel=1e-4)
    text = format_table(record)
    for expected in (
        "memory bandwidth",
        "streaming, fused at 48x32",
        "windowed, fused at 48x32",
        "training step",
        "training step with XLA",
    ):
        assert expected in text, expected


def test_the_training_child_is_a_module_with_its_own_flags():
    assert training.CHILD_COMMAND == (sys.executable, "-m", "paper_repro.bench.child")
    parser = child.build_parser()
    args = parser.parse_args(["--experiment", "experiments/paper.toml", "--modality", "fused", "--repeats", "2"])
    assert (args.experiment, args.modality, args.repeats) == (Path("experiments/paper.toml"), "fused", 2)
    good = ["--experiment", "experiments/paper.toml"]
    for bad in (["--modality", "sonar"], ["--modality", "rgb", "--repeats", "0"], ["--repeats", "2"]):
        with pytest.raises(SystemExit):
            parser.parse_args(good + bad)
    proc = subprocess.run([*training.CHILD_COMMAND, "--help"], capture_output=True, text=True, cwd=REPO, check=False)
    assert proc.returncode == 0 and "--modality" in proc.stdout


def test_the_core_never_imports_the_bench():
    import ast

    package = REPO / "paper_repro"
    for path in package.rglob("*.py"):
        if path.is_relative_to(package / "bench") or path == package / "cli" / "bench.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            assert not any(n == "paper_repro.bench" or n.startswith("paper_repro.bench.") for n in names), path
