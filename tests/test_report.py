"""Table II, metrics naming, point clouds and FLOP counts, on constructed inputs."""

from __future__ import annotations

import csv
import hashlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from paper_repro.errors import PaperReproError
from paper_repro.paths import parse_method
from paper_repro.report.metrics import rows_between, rows_sha256
from paper_repro.report.point_cloud import backproject, voxel_downsample, write_ply
from paper_repro.report.table2 import build_rows, render_csv, render_markdown, render_tex, write_table2
from paper_repro.tum.sequences import CAMERAS

from .conftest import REPO


def _entry(split, sequence, method, seed, ate, source="tum"):
    return {
        "split": split,
        "sequence": sequence,
        "method": method,
        "seed": seed,
        "data_source": source,
        "ate_rmse_m": ate,
        "trajectory": f"{sequence}/{method}.txt",
    }


def _paper_networks() -> dict:
    from paper_repro.config import load_experiment
    from paper_repro.methods import config_mapping

    return config_mapping(load_experiment(REPO / "experiments" / "paper.toml"))


def _record(entries, config: dict | None = None):
    """A metrics.json record of ``entries`` whose networks are those of ``config`` (default: the paper's)."""
    from paper_repro.methods import methods_record

    methods = dict.fromkeys(e["method"] for e in entries)
    return {
        "version": 1,
        "experiment": "x",
        "data_source": entries[0]["data_source"],
        "max_diff_s": 0.02,
        "methods": methods_record(methods, _paper_networks() if config is None else config),
        "entries": entries,
    }


def test_table2_medians_over_seeds_and_quoted_columns():
    entries = [
        _entry("fr1", "freiburg1_room", "fused", 0, 0.30),
        _entry("fr1", "freiburg1_room", "fused", 1, 0.10),
        _entry("fr1", "freiburg1_room", "fused", 2, 0.20),
        _entry("fr1", "freiburg1_room", "zero", None, 0.90),
    ]
    record = _record(entries)
    rows = build_rows(record)
    assert len(rows) == 1
    fused = rows[0]["fused"]
    assert (fused["median"], fused["min"], fused["max"], fused["n"]) == (0.20, 0.10, 0.30, 3)
    assert rows[0]["quoted:DVO SLAM"] == 0.043 and rows[0]["quoted:Ours (paper)"] == 0.056
    assert rows[0]["rgb"] is None
    md = render_markdown(record, rows, "results/x/metrics.json")
    assert "| fr1/room (TUM, split fr1) | 0.043 | 0.087 | 0.047 | 0.056 | 0.200 [0.100–0.300] |" in md
    assert "(quoted [q1])" in md and "RGB-D + IMU (fused) (learned)" in md and "0.053 m on fr1/room" in md
    table = list(csv.DictReader(io.StringIO(render_csv(rows))))
    assert table[0]["fused_median_m"] == "0.200000" and table[0]["fused_n"] == "3"
    assert table[0]["quoted_dvo_slam_m"] == "0.043"
    assert r"\begin{tabular}" in render_tex(record, rows) and "0.200 [0.100--0.300]" in render_tex(record, rows)


def test_synthetic_rows_say_so_and_never_get_quoted_numbers():
    record = _record(
        [
            _entry("s", "synth_fr2_desk", "fused", 0, 0.2, "synthetic"),
            _entry("s", "synth_fr2_desk", "zero", None, 0.4, "synthetic"),
        ]
    )
    rows = build_rows(record)
    assert rows[0]["label"] == "synth_fr2_desk (synthetic, split s)"
    assert all(rows[0][f"quoted:{c}"] is None for c in ("DVO SLAM", "RGB-D SLAM", "ORB-SLAM2", "Ours (paper)"))
    assert "synthetic sequences (the embedded default), not TUM" in render_markdown(record, rows, "m.json")


def test_table2_refuses_mixed_sources():
    record = _record([_entry("s", "a", "fused", 0, 0.2, "synthetic"), _entry("t", "b", "fused", 0, 0.2, "tum")])
    with pytest.raises(PaperReproError, match="mixes data sources"):
        build_rows(record)


def test_method_names():
    assert parse_method("fused-seed3") == ("fused", 3)
    assert parse_method("opencv") == ("opencv", None)
    with pytest.raises(PaperReproError, match="expected <method> or <method>-seed<k>"):
        parse_method("Fused seed")


def test_groundtruth_rows_are_cut_again_exactly(tum, tmp_path):
    from paper_repro.report.check import CheckFailed, _groundtruth_from_provenance
    from paper_repro.report.metrics import groundtruth_provenance
    from paper_repro.tum.files import read_groundtruth

    source = tum / "fr2_desk" / "groundtruth.txt"
    data = [line.strip() for line in source.read_text().splitlines() if line.strip() and not line.startswith("#")]
    inside = [line for line in data if 1311868220.0 <= float(line.split()[0]) <= 1311868221.0]
    assert 250 < len(inside) < 350  # one second of fr2's ~300 Hz mocap
    assert rows_between(source, "1311868220.0", "1311868221.0") == inside  # verbatim, in order, bounds included
    assert rows_between(source, inside[1].split()[0], inside[-2].split()[0]) == inside[1:-1]
    # A synthetic sequence's ground truth: those rows under its own header, its synth.json naming the source.
    seq = tmp_path / "seq"
    seq.mkdir()
    (seq / "groundtruth.txt").write_text("# ground truth trajectory\n# copied\n" + "\n".join(inside) + "\n")
    (seq / "synth.json").write_text(json.dumps({"parameters": {"trajectory": str(source)}}))
    provenance = groundtruth_provenance(seq / "groundtruth.txt")
    assert provenance == {
        "rows": len(inside),
        "rows_sha256": hashlib.sha256("\n".join(inside).encode()).hexdigest(),
        "source": str(source),
        "first_s": inside[0].split()[0],
        "last_s": inside[-1].split()[0],
    }
    # Cut again from the source alone, the rows and their digest are the same; one changed digit is not.
    again = rows_between(source, provenance["first_s"], provenance["last_s"])
    assert again == inside and rows_sha256(again) == provenance["rows_sha256"]
    changed = [*inside[:100], inside[100][:-1] + ("2" if inside[100].endswith("1") else "1"), *inside[101:]]
    assert rows_sha256(changed) != provenance["rows_sha256"]
    cut = _groundtruth_from_provenance({"groundtruth_provenance": provenance}, tmp_path / "scratch.txt")
    theirs = read_groundtruth(seq / "groundtruth.txt")
    np.testing.assert_array_equal(cut.timestamps_s, theirs.timestamps_s)
    np.testing.assert_array_equal(cut.poses, theirs.poses)
    with pytest.raises(CheckFailed, match="its rows differ"):
        _groundtruth_from_provenance(
            {"groundtruth_provenance": {**provenance, "rows_sha256": rows_sha256(changed)}}, tmp_path / "x.txt"
        )


def test_backprojection_of_a_flat_wall_and_voxels(tmp_path):
    camera = CAMERAS["fr1"]
    depth = np.full((48, 64), 2.0, np.float32)
    depth[0, 0] = 0.0  # no measurement: no point
    rgb = np.full((48, 64, 3), 200, np.uint8)
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 2.0, 3.0]
    points, colours = backproject(depth, rgb, camera, pose)
    assert len(points) == 48 * 64 - 1
    np.testing.assert_allclose(points[:, 2], 5.0)  # z = 2 m in front of a camera at z = 3
    u, v = 10, 20
    k = v * 64 + u - 1
    np.testing.assert_allclose(
        points[k, :2], [1.0 + (u - camera.cx) * 2 / camera.fx, 2.0 + (v - camera.cy) * 2 / camera.fy]
    )
    down, down_c = voxel_downsample(points, colours, 0.5)
    assert len(down) < len(points) and np.all(down_c == 200)
    import trimesh

    cloud = trimesh.load(write_ply(tmp_path / "c.ply", down, down_c))
    assert len(cloud.vertices) == len(down)


def test_multiply_accumulate_count_of_a_tiny_model():
    from paper_repro.bench.roofline import model_macs_per_pair
    from paper_repro.config import ConvLayerConfig, load_experiment
    from paper_repro.models import build_model

    from .conftest import REPO

    cfg = load_experiment(REPO / "experiments" / "smoke.toml")
    layers = (ConvLayerConfig("conv1", 3, 2, 4), ConvLayerConfig("conv6", 3, 2, 8))
    from dataclasses import replace

    model_cfg = replace(
        cfg.model, rgb_layers=layers, pose_lstm_units=5, pose_lstm_layers=1, feature_reduction="avgpool"
    )
    model = build_model(model_cfg, image_height=16, image_width=16, imu_samples=10, modality="rgb")
    conv = 8 * 8 * 4 * 3 * 3 * 6 + 4 * 4 * 8 * 3 * 3 * 4
    lstm = 4 * 5 * (8 + 5)
    head = 5 * 6
    assert model_macs_per_pair(model) == conv + lstm + head


def test_bench_table_shows_every_section():
    from paper_repro.bench.table import format_table

    record = {
        "machine": {"cpu": "Test CPU", "cores": 2, "memory_gib": 23.0, "tensorflow": "2.x", "gpus": []},
        "matmul_peak": {"float32": {"gflops": 150.0}, "bfloat16": {"gflops": 50.0}},
        "inference": [
            {
                "profile": "paper",
                "modality": "fused",
                "policy": "float32",
                "mode": "graph",
                "frame_pairs_per_s": 2.3,
                "fraction_of_peak": 0.84,
                "gflop_per_pair": 55.0,
            },
            {"profile": "paper", "modality": "fused", "policy": "mixed_bfloat16", "mode": "xla", "error": "no kernel"},
        ],
        "training": [
            {"modality": "rgb", "samples_per_s": 0.05, "median_s": 80.0, "peak_rss_gib": 10.4, "fraction_of_peak": 0.6},
            {"modality": "fused", "error": "killed (out of memory?)"},
        ],
        "input_pipeline": {
            "paper_profile": {"warm_samples_per_s": 30.0, "cold_frames_per_s": 40.0},
            "training_consumes_samples_per_s": 0.02,
            "warm_over_consumption": 1500.0,
        },
        "renderer": {"frames_per_s": 30.0, "workers": 2},
        "bf16_ate": {
            "experiment": "demo",
            "sequence": "s",
            "ate_rmse_m_float32": 0.2,
            "ate_rmse_m_mixed_bfloat16": 0.201,
            "relative_difference": 0.005,
        },
    }
    text = format_table(record)
    for expected in (
        "Test CPU",
        "150.0 GFLOP/s",
        "2.30",
        "84.0%",
        "error: no kernel",
        "80.00 s/step",
        "10.4 GiB",
        "killed (out of memory?)",
        "1500x",
        "30.0 frames/s",
        "(0.50%)",
    ):
        assert expected in text, expected
    # Since 2026-12-24 the section has one entry per trained network, each saying whether its output is its prior.
    record["bf16_ate"] = {
        "experiment": "demo",
        "sequence": "s",
        "networks": [
            {
                "modality": modality,
                "ate_rmse_m_float32": 0.2,
                "ate_rmse_m_mixed_bfloat16": 0.2,
                "ate_rmse_m_bfloat16": 0.2 * (1 + diff),
                "relative_difference": 0.0,
                "relative_difference_bfloat16": diff,
                "output_is_prior": prior,
                "streamed_max_abs_diff_vs_windowed": {"float32_pipelined": 2.5e-7},
            }
            for modality, diff, prior in (("rgb", 0.004, False), ("fused", 0.0, True))
        ],
    }
    text = format_table(record)
    for expected in (
        "s, rgb): 0.2000 m",
        "(0.40%)",
        "s, fused)",
        "its output is its prior",
        "float32_pipelined 2.5e-07",
    ):
        assert expected in text, expected
    assert text.count("its output is its prior") == 1
    # A record of some sections only (paper-repro bench --sections bf16 into a new file) shows no empty headings.
    partial = {k: record[k] for k in ("machine", "matmul_peak", "bf16_ate")}
    assert "inference, batch 1" not in format_table(partial) and "training, one" not in format_table(partial)
    assert "inference, batch 1" in text and "training, one" in text


@pytest.mark.parametrize("experiment", ["demo", "study"])
def test_table2_of_the_committed_results_regenerates_byte_for_byte(tmp_path, monkeypatch, experiment):
    results = REPO / "results" / experiment  # committed: a missing or stale metrics.json is a defect, not a skip
    assert (results / "metrics.json").is_file(), f"no committed results/{experiment}/metrics.json"
    assert "methods" in json.loads((results / "metrics.json").read_text()), (
        f"results/{experiment} predates the honest columns (metrics.json without 'methods'): regenerate"
    )
    monkeypatch.chdir(REPO)  # the committed tables name metrics.json by its path relative to the repository
    for path in write_table2(Path("results") / experiment / "metrics.json", tmp_path):
        assert path.read_bytes() == (results / path.name).read_bytes(), path.name


def test_table2_names_the_experiments_deviations_from_the_paper():
    import dataclasses

    from paper_repro.config import load_experiment, method_deviations
    from paper_repro.config.deviations import all_deviations, paper_profile

    paper = load_experiment(REPO / "experiments" / "paper.toml")
    assert method_deviations(paper) == [] and method_deviations(paper_profile()) == []
    other = dataclasses.replace(
        paper,
        model=dataclasses.replace(paper.model, rgbd_fusion="early"),
        train=dataclasses.replace(paper.train, fused_init="rgbd"),
    )
    deviations = method_deviations(other)
    assert [d.split(" = ")[0] for d in deviations] == ["model.rgbd_fusion", "train.fused_init"]
    assert deviations[0].startswith('model.rgbd_fusion = "early": ') and "one CNN" in deviations[0]
    # The study's learned networks: the scale and the training recipe, every one named; no classical input left
    study = load_experiment(REPO / "experiments" / "study.toml")
    keys = [d.split(" = ")[0] for d in method_deviations(study)]
    for key in (
        "data.image_height x data.image_width",
        "model.rgb_layers",
        "train.epochs",
        "train.checkpoint",
        "train.augment",
        "train.window_stride",
        "train.pretrained_encoders",
    ):
        assert key in keys, key
    assert "train.fused_init" not in keys
    lines = dict(d.split(": ", 1) for d in method_deviations(study))
    assert "not the paper's 448x640" in lines["data.image_height x data.image_width = 64x96"]
    assert "not the paper's 200" in lines["train.epochs = 8"]
    assert "train.window_stride = 4, fr3 = 8" in lines
    # every entry names its setting once; a pretrained encoder is one of them
    every = all_deviations()
    assert len({d.key for d in every}) == len(every) and "train.pretrained_encoders" in {d.key for d in every}
    entries = [_entry("s", "synth_fr2_desk", "fused", 0, 0.2, "synthetic")]
    rows = build_rows(_record(entries))
    plain = render_markdown(_record(entries), rows, "m.json")
    assert "Deviations" not in plain  # a record written before the key existed, or an experiment without any
    md = render_markdown({**_record(entries), "deviations": deviations}, rows, "m.json")
    assert '- `model.rgbd_fusion = "early"`: RGB and depth are stacked into one CNN' in md
    assert md.index("Deviations") < md.index("| Sequence")
