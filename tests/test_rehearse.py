"""tools/rehearse.py (make rehearse): a mirror archive rendered along a real trajectory with its real ground-truth
gaps, served over HTTP on 127.0.0.1 and fetched through the kit's own download path, arrives in TUM's layout with
the gaps intact; the rehearsal's measurements and parameter guard work."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from paper_repro.config import load_experiment
from paper_repro.tum.files import read_accelerometer, read_data_lines, read_frame_list, read_groundtruth

from .conftest import REPO

EXPERIMENT = REPO / "experiments" / "paper.toml"
# fr2/desk from 16.2 s for 0.8 s: its real gaps of 0.16 s, 0.19 s and 1.74 s (at 16.16, 16.33, 16.61 s) meet the span.
START_S, SECONDS = 16.2, 0.8


@pytest.fixture(scope="module")
def rehearse():
    spec = importlib.util.spec_from_file_location("rehearse", REPO / "tools" / "rehearse.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["rehearse"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def mirror(rehearse, tmp_path_factory, tum):
    """A one-archive mirror: 8 frames of fr2/desk at 10 Hz, procedural textures (fast)."""
    from paper_repro.synth import TexturePhotos

    root = tmp_path_factory.mktemp("mirror")
    synth = load_experiment(EXPERIMENT).synth
    synth = dataclasses.replace(synth, workers=1, scene=dataclasses.replace(synth.scene, photo_fraction=0.0))
    kwargs = {"seconds": SECONDS, "rate_hz": 10.0, "start_s": START_S, "synth_config": synth}
    record = rehearse.build_archive("freiburg2_desk", root, photos=TexturePhotos((), ()), **kwargs)
    return root, record, kwargs


def test_mirror_archive_downloads_through_the_kit_with_the_real_gaps(rehearse, mirror, tmp_path, tum, capsys):
    from paper_repro.cli import main
    from paper_repro.tum.download import read_checksums

    root, record, _ = mirror
    assert not record["reused"] and record["frames"] == 8
    with rehearse.serve_mirror(root) as url:
        assert url.startswith("http://127.0.0.1:")
        assert main(["download", "fr2/desk", "--root", str(tmp_path), "--mirror", url, "--timeout", "10"]) == 0
    assert "sha256 " + record["sha256"] in capsys.readouterr().out
    assert read_checksums(tmp_path / "SHA256SUMS") == {"rgbd_dataset_freiburg2_desk.tgz": record["sha256"]}

    folder = tmp_path / "freiburg2_desk"
    entries = {p.name for p in folder.iterdir()}
    assert entries == {"rgb", "depth", "rgb.txt", "depth.txt", "groundtruth.txt", "accelerometer.txt"}
    rgb, depth = read_frame_list(folder / "rgb.txt"), read_frame_list(folder / "depth.txt")
    assert len(rgb) == len(depth) == 8
    assert sorted(f"rgb/{p.name}" for p in (folder / "rgb").iterdir()) == sorted(rgb.files)
    # Frames run straight through the ground truth's gaps, as the Kinect kept recording.
    assert np.diff(rgb.timestamps_s).max() < 0.11

    # groundtruth.txt holds the real rows of the span, verbatim: the real gaps are there.
    real = tum / "fr2_desk" / "groundtruth.txt"
    gt = read_groundtruth(folder / "groundtruth.txt")
    rows = read_data_lines(folder / "groundtruth.txt")
    assert rows == read_data_lines(real, between_s=(float(gt.timestamps_s[0]), float(gt.timestamps_s[-1])))
    real_stamps = read_groundtruth(real).timestamps_s
    t0 = float(real_stamps[0])
    gaps = rehearse.groundtruth_gaps(gt.timestamps_s, t0)
    assert gaps == record["groundtruth"]["gaps_from_trajectory_start_s"]
    span = (real_stamps >= gt.timestamps_s[0]) & (real_stamps <= gt.timestamps_s[-1])
    assert gaps == rehearse.groundtruth_gaps(real_stamps[span], t0)
    assert [round(length, 2) for _, length in gaps] == [0.16, 0.19, 1.74]
    assert gt.timestamps_s[0] <= rgb.timestamps_s[0] and gt.timestamps_s[-1] >= rgb.timestamps_s[-1]

    # accelerometer.txt: TUM's format, about gravity's magnitude, 100 Hz straight through the gaps like the Kinect's.
    stamps, accel = read_accelerometer(folder / "accelerometer.txt")
    assert stamps[0] <= rgb.timestamps_s[0] and stamps[-1] >= rgb.timestamps_s[-1]
    assert np.diff(stamps).max() < 0.0101 and np.allclose(np.linalg.norm(accel, axis=1), 9.81, atol=1.5)


def test_server_stops_and_rebuild_is_reused(rehearse, mirror):
    root, record, kwargs = mirror
    with rehearse.serve_mirror(root) as url:
        port = int(url.rsplit(":", 1)[1])
    import socket

    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", port), timeout=2):
        pass
    from paper_repro.synth import TexturePhotos

    again = rehearse.build_archive("freiburg2_desk", root, photos=TexturePhotos((), ()), **kwargs)
    assert again["reused"] and again["sha256"] == record["sha256"]


def test_run_measured_reports_the_child_peak_memory(rehearse):
    # A child's ru_maxrss is at least its parent's RSS when it was forked (Linux counts the pre-exec image). The
    # rehearsal's orchestrator holds ~40 MiB; this test process may hold a GiB (TensorFlow, after other tests), so
    # the measurement runs from a fresh, small interpreter, as the orchestrator does.
    child = "x = bytearray(300 * 2**20); x[::4096] = b'1' * len(x[::4096])"
    script = (
        "import importlib.util, json, sys; "
        f"spec = importlib.util.spec_from_file_location('rehearse', {str(REPO / 'tools' / 'rehearse.py')!r}); "
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m); "
        f"print(json.dumps(m.run_measured([sys.executable, '-c', {child!r}])))"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
    big = json.loads(out.strip().splitlines()[-1])
    assert big["rc"] == 0 and 300 < big["peak_rss_mib"] < 600 and big["wall_s"] > 0
    failed = rehearse.run_measured([sys.executable, "-c", "import sys; print('boom'); sys.exit(3)"])
    assert failed["rc"] == 3 and failed["tail"] == ["boom"]


def test_rehearsal_overrides_keep_the_paper_network(rehearse):
    args = argparse.Namespace(epochs=1, batch=1, stride=60, tiny=False, overrides=[])
    cfg = load_experiment(EXPERIMENT, rehearse.rehearsal_overrides("rehearsal", REPO / "data" / "rehearsal", args))
    paper = load_experiment(EXPERIMENT)
    assert cfg.model == paper.model and (cfg.data.image_width, cfg.data.image_height) == (640, 448)
    assert cfg.name == "rehearsal" and cfg.data.source == "tum" and cfg.splits == paper.splits
    assert (cfg.train.epochs, cfg.train.batch_size, cfg.train.window_stride) == (1, 1, 60)
    for path in (cfg.data.root, cfg.data.cache_dir, cfg.predict.results_root):
        assert str(path).startswith(str(REPO / "data" / "rehearsal"))


def test_other_parameters_on_the_same_work_folder_are_refused(rehearse, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(REPO)  # main() changes to its REPO: restored afterwards
    monkeypatch.setattr(rehearse, "REPO", tmp_path)
    (tmp_path / "experiments").symlink_to(REPO / "experiments")
    (tmp_path / "data" / "r").mkdir(parents=True)
    (tmp_path / "data" / "r" / "params.json").write_text('{"seconds": 99}\n')
    assert rehearse.main(["run", "--name", "r", "--seconds", "3"]) == 2
    err = capsys.readouterr().err
    assert "other parameters" in err and "--fresh" in err and "seconds" in err


def test_gpu_memory_is_polled_where_nvidia_smi_exists(rehearse, tmp_path, monkeypatch):
    fake = tmp_path / "nvidia-smi"  # two GPUs
    fake.write_text("#!/bin/sh\necho 1234\necho 5000\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{tmp_path}:{os.environ['PATH']}")
    result = rehearse.run_measured([sys.executable, "-c", "import time; time.sleep(1.2)"])
    assert result["peak_gpu_mib"] == 6234


def test_a_failed_stage_stops_the_run_and_the_next_run_resumes_from_it(rehearse, tmp_path, monkeypatch, capsys):
    """The orchestration with stand-in commands: train-imu fails once; nothing reaches the report folder until
    the rerun, which skips the stages before it and keeps the failed attempt's record."""
    monkeypatch.chdir(REPO)
    monkeypatch.setattr(rehearse, "REPO", tmp_path)
    (tmp_path / "experiments").symlink_to(REPO / "experiments")
    out = tmp_path / "data" / "r" / "results" / "r"
    marker = tmp_path / "failed-once"
    ran = []

    def commands(stage, *_):
        ran.append(stage)
        if stage == "train-imu":
            code = f"import pathlib, sys; p = pathlib.Path({str(marker)!r}); p.exists() or (p.touch(), sys.exit(5))"
            return [[sys.executable, "-c", code]]
        if stage == "check":
            files = ["metrics.json", "table2.md", "table2.csv", "table2.tex", "figure5.png", "figure5.pdf"]
            code = f"import pathlib; o = pathlib.Path({str(out)!r}); o.mkdir(parents=True, exist_ok=True)\n"
            code += "".join(f"(o / {f!r}).write_text('x')\n" for f in files)
            return [[sys.executable, "-c", code]]
        return [[sys.executable, "-c", "pass"]]

    monkeypatch.setattr(rehearse, "_stage_commands", commands)
    report = tmp_path / "report"
    argv = ["run", "--name", "r", "--seconds", "2", "--results", str(report)]
    assert rehearse.main(argv) == 2
    assert "stage train-imu failed (exit status 5" in capsys.readouterr().err
    assert not report.exists() and ran == ["mirror", "download", "imu", "train-rgb", "train-depth", "train-imu"]

    ran.clear()
    assert rehearse.main(argv) == 0
    assert ran == list(rehearse.STAGES[rehearse.STAGES.index("train-imu") :])
    record = json.loads((report / "rehearsal.json").read_text())
    stages = {s["stage"]: s for s in record["stages"]}
    assert list(stages) == list(rehearse.STAGES) and record["check_passed"] and record["full_size"]
    assert [a["commands"][0]["rc"] for a in stages["train-imu"]["earlier_failed_attempts"]] == [5]
    assert all(s["wall_s"] >= 0 and s["peak_rss_mib"] > 0 for s in stages.values())
    assert {p.name for p in report.iterdir()} >= {"README.md", "rehearsal.log", "table2.md", "figure5.png"}
