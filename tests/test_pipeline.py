"""The learning pipeline end to end on the smoke profile: render -> IMU -> train every modality -> predict.

Also: resuming a killed run gives the same weights as an uninterrupted one, the same seed gives the same
trajectory, the mirrored and multi-worker strategies match the default one, and bad input gives one line.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from paper_repro.config import load_experiment
from paper_repro.errors import PaperReproError

from .conftest import REPO

SMOKE = REPO / "experiments" / "smoke.toml"
pytestmark = pytest.mark.slow


def _overrides(root: Path, **extra) -> list[str]:
    base = {
        "data.root": f'"{root / "data"}"',
        "synth.root": f'"{root / "data"}"',
        "data.cache_dir": f'"{root / "cache"}"',
        "train.runs_root": f'"{root / "runs"}"',
        "predict.results_root": f'"{root / "results"}"',
    }
    base.update(extra)
    return [f"{k}={v}" for k, v in base.items()]


@pytest.fixture(scope="session")
def smoke_root(tmp_path_factory) -> Path:
    """The smoke profile's synthetic sequences with their IMU, rendered once per test session along the kit's own
    copies of the TUM trajectories (no local mirror: ../shared is not read)."""
    from paper_repro.imu import write_sequence_imu
    from paper_repro.synth import load_texture_pools, synthesize_experiment
    from paper_repro.tum.trajectories import TrajectoryLookup

    root = tmp_path_factory.mktemp("smoke")
    cfg = load_experiment(SMOKE, _overrides(root))
    lookup = TrajectoryLookup([])
    synthesize_experiment(cfg.synth, load_texture_pools(cfg.synth), lookup=lookup)
    assert {r.origin for r in lookup.resolve_all(s.trajectory for s in cfg.synth.sequences)} == {"kit copy"}
    for name in cfg.sequence_names():
        write_sequence_imu(root / "data" / name, cfg.imu)
    return root


def _cfg(root: Path, **extra):
    return load_experiment(SMOKE, _overrides(root, **extra))


def _run_cli(root: Path, *args: str, env: dict | None = None, **extra) -> subprocess.CompletedProcess:
    sets = [x for o in _overrides(root, **extra) for x in ("--set", o)]
    return subprocess.run(
        [sys.executable, "-m", "paper_repro", *args, "--experiment", str(SMOKE), *sets],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={**os.environ, **(env or {})},
        check=False,
    )


def _history(run: Path) -> list[float]:
    lines = (run / "history.csv").read_text().splitlines()
    col = lines[0].split(",").index("loss")
    return [float(line.split(",")[col]) for line in lines[1:]]


def _weights(path: Path) -> list[np.ndarray]:
    import keras

    import paper_repro.models  # noqa: F401

    return [np.asarray(w) for w in keras.models.load_model(path, compile=False).get_weights()]


def test_train_and_predict_every_modality(smoke_root, monkeypatch):
    from paper_repro.modalities import MODALITIES
    from paper_repro.predict import predict
    from paper_repro.train import train
    from paper_repro.tum.files import read_trajectory

    cfg = _cfg(smoke_root)
    for modality in MODALITIES:  # fused and rgbd start from the rgb, depth (and imu) runs before them
        result = train(cfg, "smoke", modality, verbose=0)
        losses = _history(result.run_dir)
        assert len(losses) == cfg.train.epochs
        assert losses[-1] < losses[0], f"{modality}: the training loss did not fall: {losses}"
        summary = json.loads((result.run_dir / "summary.json").read_text())
        assert summary["modality"] == modality and summary["epochs"] == cfg.train.epochs
        assert (result.run_dir / "config.toml").is_file() and (result.run_dir / "tensorboard").is_dir()
        out = predict(cfg, "smoke", "smoke_fr2_desk", modality)
        traj = read_trajectory(out.trajectory_path)
        assert len(traj) == out.n_frames > 30
        assert np.all(np.isfinite(traj.positions_xyz_m))
        np.testing.assert_allclose(traj.poses[0], np.eye(4), atol=1e-9)
    # A finished run is not trained again.
    assert train(cfg, "smoke", "imu", verbose=0).skipped
    # The bf16 inference path: the same weights under mixed_bfloat16, said in the header, close to float32.
    assert modality == "fused"  # the last of MODALITIES: out is the fused model's float32 trajectory
    f32 = read_trajectory(out.trajectory_path)
    bf16_cfg = _cfg(
        smoke_root,
        **{"predict.dtype_policy": '"mixed_bfloat16"', "predict.results_root": f'"{smoke_root / "results-bf16"}"'},
    )
    bf16_out = predict(bf16_cfg, "smoke", "smoke_fr2_desk", "fused")
    assert "# inference dtype policy mixed_bfloat16" in bf16_out.trajectory_path.read_text()
    bf16 = read_trajectory(bf16_out.trajectory_path)
    extent = np.ptp(f32.positions_xyz_m, axis=0).max()
    assert 0 < np.abs(bf16.positions_xyz_m - f32.positions_xyz_m).max() < 0.1 * extent
    # The cast-once path: the weights held as bfloat16 variables (models.InferenceNetwork), the same windows.
    cast_cfg = _cfg(
        smoke_root,
        **{"predict.dtype_policy": '"bfloat16"', "predict.results_root": f'"{smoke_root / "results-cast"}"'},
    )
    cast_out = predict(cast_cfg, "smoke", "smoke_fr2_desk", "fused")
    assert "# inference dtype policy bfloat16" in cast_out.trajectory_path.read_text()
    cast = read_trajectory(cast_out.trajectory_path)
    assert 0 < np.abs(cast.positions_xyz_m - f32.positions_xyz_m).max() < 0.1 * extent
    with pytest.raises(PaperReproError, match="predict.dtype_policy"):
        predict(_cfg(smoke_root, **{"predict.dtype_policy": '"float64"'}), "smoke", "smoke_fr2_desk", "imu")
    # make bench's bf16 section on these networks: every one measured, its streamed poses the windowed ones.
    from paper_repro.bench.accuracy import bench_bf16_ate

    record = bench_bf16_ate(cfg)
    assert record is not None and [n["modality"] for n in record["networks"]] == list(MODALITIES)
    for n in record["networks"]:
        assert n["ate_rmse_m_float32"] > 0 and n["relative_difference_bfloat16"] < 0.1, n["modality"]
        diffs = n["streamed_max_abs_diff_vs_windowed"]
        assert set(diffs) == {f"{d}_{m}" for d in ("float32", "bfloat16") for m in ("plain", "pipelined")}
        assert diffs["float32_plain"] < 1e-5 and diffs["float32_pipelined"] < 1e-5, n["modality"]
        assert not n["output_is_prior"]  # the smoke networks have no motion prior and learned heads
    assert record["learned"]["modalities"] == list(MODALITIES)
    # train.fused_init = "rgbd": the fused network starts as the trained rgbd run, the IMU's inputs at zero
    import paper_repro.models

    runs = smoke_root / "runs-fused-init"
    for source in ("rgbd", "imu"):
        shutil.copytree(smoke_root / "runs" / "smoke" / "smoke" / source, runs / "smoke" / "smoke" / source)
    started = []
    original = paper_repro.models.initialize_pose_from

    def recording(model, source):
        started.append((model.name, source.name))
        return original(model, source)

    init_cfg = _cfg(smoke_root, **{"train.fused_init": '"rgbd"', "train.runs_root": f'"{runs}"'})
    monkeypatch.setattr(paper_repro.models, "initialize_pose_from", recording)
    result = train(init_cfg, "smoke", "fused", verbose=0)
    assert started == [("fused_odometry", "rgbd_odometry")]
    assert len(_history(result.run_dir)) == cfg.train.epochs


def test_same_seed_gives_identical_trajectory_files(smoke_root, tmp_path):
    from paper_repro.predict import predict
    from paper_repro.train import train

    texts, models = [], []
    for k in range(2):
        cfg = _cfg(
            smoke_root,
            **{
                "train.runs_root": f'"{tmp_path / f"runs{k}"}"',
                "predict.results_root": f'"{tmp_path / f"results{k}"}"',
            },
        )
        models.append(train(cfg, "smoke", "rgb", verbose=0).model_path.read_bytes())
        texts.append(predict(cfg, "smoke", "smoke_fr2_desk", "rgb").trajectory_path.read_text())
    assert models[0] == models[1]  # model.keras holds no time of its save (paper_repro.reproducible)
    # The headers name their own model paths; the model sha256 in them is the same
    assert texts[0].replace(str(tmp_path / "runs0"), str(tmp_path / "runs1")) == texts[1]


# A real full disk: a tmpfs mounted in a private user and mount namespace (unshare -rm), where the kernel allows it.
_FULL_DISK_DRIVER = """
import hashlib, json, pathlib, subprocess, sys
mount, size, report, command, run = sys.argv[1:6]
cmd = json.loads(pathlib.Path(command).read_text())
folder = pathlib.Path(mount, run)

def train():
    done = subprocess.run(cmd, capture_output=True, text=True)
    files = sorted(str(p.relative_to(mount)) for p in pathlib.Path(mount).rglob("*") if p.is_file())
    return {"rc": done.returncode, "stderr": done.stderr, "files": files}

subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", mount], check=True)
out = {"full": train()}
meta = folder / "backup" / "training_metadata.json"
out["backup"] = json.loads(meta.read_text()) if meta.is_file() else None
subprocess.run(["mount", "-o", "remount,size=64m", "tmpfs", mount], check=True)  # space freed
out["again"] = train()
model = folder / "model.keras"
out["again"]["sha256"] = hashlib.sha256(model.read_bytes()).hexdigest() if model.is_file() else None
pathlib.Path(report).write_text(json.dumps(out))
"""


def _tmpfs_unavailable(folder: Path) -> str | None:
    import shutil as sh

    if sh.which("unshare") is None:
        return "no unshare command to mount a private tmpfs"
    folder.mkdir(parents=True, exist_ok=True)
    probe = subprocess.run(
        ["unshare", "-rm", "mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)],
        capture_output=True,
        text=True,
        check=False,
    )
    if probe.returncode != 0:
        return f"cannot mount a tmpfs in a user namespace here ({probe.stderr.strip() or probe.returncode})"
    return None


def test_a_full_disk_stops_training_cleanly_and_the_rerun_resumes_to_the_same_bytes(smoke_root, tmp_path):
    """Issue 40: the runs root on a tmpfs that holds the first epoch but not the second. The run stops at the
    epoch's end with one line naming the run folder (exit 1, no traceback, no crash), nothing half-written, the
    backup of epoch 1 kept; with space freed the rerun resumes from it, and its model.keras has the bytes of an
    uninterrupted run's."""
    import hashlib

    import keras

    from paper_repro.train.keras_objects import weights_file_bytes
    from paper_repro.train.networks import build_experiment_model

    disk = tmp_path / "disk"
    why = _tmpfs_unavailable(disk)
    if why:
        pytest.skip(why)
    clean = tmp_path / "clean"
    done = _run_cli(smoke_root, "train", "--modality", "rgb", **{"train.runs_root": f'"{clean}"'})
    assert done.returncode == 0, done.stderr[-2000:]
    run = Path("smoke") / "smoke" / "rgb" / "seed0"
    weights = (clean / run / "best.weights.h5").stat().st_size
    model = build_experiment_model(_cfg(smoke_root), "rgb")
    model.compile(optimizer=keras.optimizers.Adam(1e-3), loss="mse")
    model.optimizer.build(model.trainable_variables)
    needed = weights_file_bytes(model)  # what the check asks for before each backup
    # Room for epoch 1's best weights and backup, not for epoch 2's while epoch 1's are still there
    size = (needed + 3 * weights // 2 + (64 << 10)) // 4096 * 4096

    sets = [x for o in _overrides(smoke_root, **{"train.runs_root": f'"{disk}"'}) for x in ("--set", o)]
    cmd = [sys.executable, "-m", "paper_repro", "train", "--modality", "rgb", "--experiment", str(SMOKE), *sets]
    (tmp_path / "cmd.json").write_text(json.dumps(cmd))
    (tmp_path / "driver.py").write_text(_FULL_DISK_DRIVER)
    report = tmp_path / "report.json"
    subprocess.run(
        ["unshare", "-rm", sys.executable, str(tmp_path / "driver.py"), str(disk), str(size), str(report),
         str(tmp_path / "cmd.json"), str(run)],
        cwd=REPO, check=True, timeout=600,
    )  # fmt: skip
    out = json.loads(report.read_text())
    full = out["full"]
    assert full["rc"] == 1, full["stderr"][-3000:]
    error = [line for line in full["stderr"].splitlines() if "error:" in line]
    assert error == [
        f"paper-repro train: error: {disk / run}: No space left on device (saving epoch 2 needs about "
        + error[0].split("needs about ", 1)[1]
    ]
    assert error[0].endswith("; the backup of epoch 1 is kept: free some space and run again to resume from it)")
    assert "Traceback" not in full["stderr"] and "h5py" not in full["stderr"]
    assert not [f for f in full["files"] if "partial" in f or ".part" in f]
    assert out["backup"] == {"epoch": 1, "batch": 0}
    again = out["again"]
    assert again["rc"] == 0, again["stderr"][-3000:]
    assert "resuming after epoch 1" in again["stderr"]
    assert not [f for f in again["files"] if "partial" in f or ".part" in f or f.startswith(f"{run}/backup")]
    assert again["sha256"] == hashlib.sha256((clean / run / "model.keras").read_bytes()).hexdigest()


def test_a_run_stopped_at_its_final_save_resumes_from_its_backup(smoke_root, tmp_path, monkeypatch):
    """A full disk at the model's save (after the last epoch): the backup stays, and the rerun trains no epoch
    again, saving the same bytes as an uninterrupted run."""
    import errno

    import paper_repro.train.loop as loop

    clean = loop.train(_cfg(smoke_root, **{"train.runs_root": f'"{tmp_path / "clean"}"'}), "smoke", "rgb", verbose=0)
    cfg = _cfg(smoke_root, **{"train.runs_root": f'"{tmp_path / "full"}"'})

    def full(model, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(loop, "save_keras_model", full)
    with pytest.raises(OSError, match="No space left on device"):
        loop.train(cfg, "smoke", "rgb", verbose=0)
    monkeypatch.undo()
    run = tmp_path / "full" / "smoke" / "smoke" / "rgb" / "seed0"
    assert json.loads((run / "backup" / "training_metadata.json").read_text())["epoch"] == cfg.train.epochs
    assert not (run / "model.keras").exists() and not (run / "summary.json").exists()
    again = loop.train(cfg, "smoke", "rgb", verbose=0)
    assert again.resumed_from_epoch == cfg.train.epochs and np.isfinite(again.final_loss)
    assert again.model_path.read_bytes() == clean.model_path.read_bytes()
    assert not (run / "backup").exists()  # removed once the run is complete


@pytest.mark.parametrize("jit_compile", ["false", "true"], ids=["eager", "xla"])
def test_killed_run_resumes_to_the_same_weights(smoke_root, tmp_path, jit_compile):
    # The study trains under XLA (train.jit_compile): a resumed XLA run must land on the same weights too.
    epochs = {"train.epochs": "6", "train.jit_compile": jit_compile}
    full = tmp_path / "full"
    done = _run_cli(smoke_root, "train", "--modality", "rgb", **epochs, **{"train.runs_root": f'"{full}"'})
    assert done.returncode == 0, done.stderr[-2000:]

    resumed = tmp_path / "resumed"
    sets = [x for o in _overrides(smoke_root, **epochs, **{"train.runs_root": f'"{resumed}"'}) for x in ("--set", o)]
    cmd = [sys.executable, "-m", "paper_repro", "train", "--modality", "rgb", "--experiment", str(SMOKE), *sets]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    meta = resumed / "smoke" / "smoke" / "rgb" / "seed0" / "backup" / "training_metadata.json"
    deadline = time.monotonic() + 240
    killed_after = None
    while time.monotonic() < deadline and proc.poll() is None:
        if meta.is_file():
            try:
                killed_after = json.loads(meta.read_text())["epoch"]
            except (json.JSONDecodeError, KeyError):
                killed_after = None
            if killed_after and killed_after >= 2:
                proc.send_signal(signal.SIGKILL)
                break
        time.sleep(0.02)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    run = resumed / "smoke" / "smoke" / "rgb" / "seed0"
    assert not (run / "model.keras").exists() and not (run / "summary.json").exists()

    again = _run_cli(smoke_root, "train", "--modality", "rgb", **epochs, **{"train.runs_root": f'"{resumed}"'})
    assert again.returncode == 0, again.stderr[-2000:]
    assert "resuming after epoch" in again.stderr
    a = _weights(full / "smoke" / "smoke" / "rgb" / "seed0" / "model.keras")
    b = _weights(run / "model.keras")
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_mirrored_strategy_matches_default(smoke_root, tmp_path):
    # Batch normalisation and dropout see each replica's half batch and its own random stream, so they are
    # switched off here: what remains must agree up to the order of floating-point sums.
    same_math = {"model.batch_norm": "false", "model.dropout": "0.0"}
    losses = {}
    for strategy in ("default", "mirrored"):
        runs = tmp_path / strategy
        proc = _run_cli(
            smoke_root,
            "train",
            "--modality",
            "depth",
            **same_math,
            **{"train.strategy": f'"{strategy}"', "train.runs_root": f'"{runs}"'},
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
        run = runs / "smoke" / "smoke" / "depth" / "seed0"
        assert json.loads((run / "summary.json").read_text())["replicas"] == (2 if strategy == "mirrored" else 1)
        losses[strategy] = _history(run)
    np.testing.assert_allclose(losses["mirrored"], losses["default"], rtol=1e-3)


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def test_multi_worker_strategy_on_two_local_workers(smoke_root, tmp_path):
    ports = _free_ports(2)
    cluster = {"worker": [f"127.0.0.1:{p}" for p in ports]}
    runs = tmp_path / "mw"
    same_math = {"model.dropout": "0.0"}  # each worker draws its own dropout masks
    sets = [
        x
        for o in _overrides(
            smoke_root, **same_math, **{"train.strategy": '"multi_worker"', "train.runs_root": f'"{runs}"'}
        )
        for x in ("--set", o)
    ]
    procs = []
    for index in range(2):
        env = {**os.environ, "TF_CONFIG": json.dumps({"cluster": cluster, "task": {"type": "worker", "index": index}})}
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "paper_repro", "train", "--modality", "imu", "--experiment", str(SMOKE), *sets],
                cwd=REPO,
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        )
    outputs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outputs, strict=True):
        assert p.returncode == 0, err[-2000:]
    run = runs / "smoke" / "smoke" / "imu" / "seed0"
    summary = json.loads((run / "summary.json").read_text())
    assert summary["replicas"] == 2 and summary["strategy"] == "multi_worker"
    assert (run / "model.keras").is_file()
    assert (run / ".worker1" / "model.keras").is_file()  # the non-chief writes privately
    default = tmp_path / "default"
    proc = _run_cli(smoke_root, "train", "--modality", "imu", **same_math, **{"train.runs_root": f'"{default}"'})
    assert proc.returncode == 0, proc.stderr[-2000:]
    reference = default / "smoke" / "smoke" / "imu" / "seed0"
    # Gradients are all-reduced over both workers, so the weights follow the single-process run; the logged
    # loss is the chief's own half of each batch (keras-team/keras#20585 workaround), hence the looser bound.
    for x, y in zip(_weights(run / "model.keras"), _weights(reference / "model.keras"), strict=True):
        np.testing.assert_allclose(x, y, atol=1e-4)
    np.testing.assert_allclose(_history(run), _history(reference), rtol=0.1)


# ------------------------------------------------------------------------------------------ bad input


def test_sequence_without_imu_is_a_clear_error(smoke_root, tmp_path):
    import shutil

    from paper_repro.data import load_sequence_samples

    copy = tmp_path / "noimu"
    shutil.copytree(smoke_root / "data" / "smoke_fr2_desk", copy)
    (copy / "imu.txt").unlink()
    with pytest.raises(PaperReproError, match=r"noimu/imu.txt: no IMU file; synthesise it"):
        load_sequence_samples(copy, _cfg(smoke_root))


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ({"splits.smoke.train": '["no_such_sequence"]'}, "sequence 'no_such_sequence' not found"),
        ({"train.window": "500"}, "no training window of 500 consecutive frame pairs"),
        ({"train.windwo": "5"}, "unknown key train.'windwo'"),
    ],
)
def test_bad_input_gives_one_line_and_exit_2(smoke_root, tmp_path, extra, expected):
    proc = _run_cli(smoke_root, "train", "--modality", "imu", **{"train.runs_root": f'"{tmp_path}"'}, **extra)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.startswith("paper-repro")]
    assert len(lines) == 1 and expected in lines[0], proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr


def test_fused_without_its_sources_names_the_missing_run(smoke_root, tmp_path):
    proc = _run_cli(smoke_root, "train", "--modality", "fused", **{"train.runs_root": f'"{tmp_path}"'})
    assert proc.returncode == 2
    assert f"no trained rgb model at {tmp_path}/smoke/smoke/rgb/seed0/model.keras" in proc.stderr
    assert "make train-rgb" in proc.stderr


def test_unknown_split_and_unknown_test_sequence(smoke_root):
    from paper_repro.predict import predict

    cfg = _cfg(smoke_root)
    with pytest.raises(PaperReproError, match="unknown split 'fr9'"):
        cfg.split("fr9")
    with pytest.raises(PaperReproError, match="'smoke_fr1_xyz' is not a test sequence of split 'smoke'"):
        predict(cfg, "smoke", "smoke_fr1_xyz", "imu")


# ------------------------------------------------------------------------------------------ the study's recipe


def test_validation_loss_is_logged_and_the_best_epoch_kept(smoke_root, tmp_path):
    from paper_repro.train import train

    cfg = _cfg(smoke_root, **{"train.runs_root": f'"{tmp_path}"'})
    result = train(cfg, "smoke", "imu", verbose=0)
    lines = (result.run_dir / "history.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert "val_loss" in header and len(lines) == cfg.train.epochs + 1
    val = [float(line.split(",")[header.index("val_loss")]) for line in lines[1:]]
    summary = json.loads((result.run_dir / "summary.json").read_text())
    assert summary["validation_sequences"] == ["smoke_fr1_desk_val"] and summary["validation_windows"] > 0
    assert summary["best_epoch"] == int(np.argmin(val)) + 1 == summary["kept_epoch"]
    assert summary["best_val_loss"] == pytest.approx(min(val))
    # The kept weights are the best epoch's: the model's validation loss is that epoch's, not the last one's.
    assert (result.run_dir / "best.weights.h5").is_file()


def test_an_rgbd_network_started_from_trained_encoders_keeps_the_start_unless_training_beats_it(smoke_root, tmp_path):
    """train.checkpoint_start: the rgbd network's starting weights (its encoders the trained rgb and depth networks')
    are kept unless the best epoch has a lower validation ATE; predict and odometry give the same trajectory."""
    import keras

    from paper_repro.cli import main
    from paper_repro.predict import predict
    from paper_repro.train import train
    from paper_repro.tum.files import read_trajectory

    start_kept = {
        "train.checkpoint_start": "true",
        "train.augment.flip_prob": "0.5",
        "train.augment.reverse_prob": "0.5",
        "train.runs_root": f'"{tmp_path / "runs"}"',
        "predict.results_root": f'"{tmp_path / "results"}"',
    }
    cfg = _cfg(smoke_root, **start_kept)
    for modality in ("rgb", "depth"):
        train(cfg, "smoke", modality, verbose=0)
    result = train(cfg, "smoke", "rgbd", verbose=0)
    summary = json.loads((result.run_dir / "summary.json").read_text())
    start = json.loads((result.run_dir / "start.json").read_text())
    assert summary["start"]["val_ate_m"] == pytest.approx(start["val_ate_m"]) and np.isfinite(start["val_loss"])
    assert (result.run_dir / "start.weights.h5").is_file()
    # the best epoch by validation loss against the start by validation ATE; the kept model scores what was kept
    kept_start = start["val_ate_m"] <= summary["start"]["kept_epoch_val_ate_m"]
    assert summary["kept_epoch"] == (0 if kept_start else summary["best_epoch"])
    from paper_repro.train.validation import validation_ate_m

    kept_ate = start["val_ate_m"] if kept_start else summary["start"]["kept_epoch_val_ate_m"]
    loaded = keras.models.load_model(result.model_path, compile=False)
    assert validation_ate_m(cfg, cfg.split("smoke"), loaded) == pytest.approx(kept_ate, rel=1e-5)
    model = keras.models.load_model(result.model_path, compile=False)
    assert model.input_names == ("rgb", "depth")
    out = predict(cfg, "smoke", "smoke_fr2_desk", "rgbd")
    traj = read_trajectory(out.trajectory_path)
    assert len(traj) == out.n_frames > 30 and np.all(np.isfinite(traj.positions_xyz_m))
    # odometry on the same folder, from the model file alone, gives the same trajectory
    est = tmp_path / "est.txt"
    sets = [x for o in _overrides(smoke_root, **start_kept) for x in ("--set", o)]
    folder = smoke_root / "data" / "smoke_fr2_desk"
    argv = ["odometry", "--model", str(result.model_path), "--sequence", str(folder), "--out", str(est)]
    assert main([*argv, "--experiment", str(SMOKE), *sets]) == 0
    np.testing.assert_allclose(read_trajectory(est).positions_xyz_m, traj.positions_xyz_m, atol=1e-6)


def test_a_run_started_with_other_settings_is_refused(smoke_root, tmp_path):
    from paper_repro.train import train

    runs = {"train.runs_root": f'"{tmp_path}"'}
    train(_cfg(smoke_root, **runs), "smoke", "imu", verbose=0)
    with pytest.raises(PaperReproError, match=r"trained with other settings \(train.learning_rate differ"):
        train(_cfg(smoke_root, **runs, **{"train.learning_rate": "0.01"}), "smoke", "imu", verbose=0)
    # The seed list and where results go are not training settings.
    assert train(_cfg(smoke_root, **runs, **{"train.seeds": "[0, 5]"}), "smoke", "imu", verbose=0).skipped
    # Nor, for the IMU network, what only other networks read: fused_init, others' epochs.
    unread = {"train.fused_init": '"rgbd"', "train.modality_epochs": "{ fused = 9 }"}
    assert train(_cfg(smoke_root, **runs, **unread), "smoke", "imu", verbose=0).skipped
    with pytest.raises(PaperReproError, match=r"other settings \(train.epochs differ"):
        train(_cfg(smoke_root, **runs, **{"train.modality_epochs": "{ imu = 9 }"}), "smoke", "imu", verbose=0)


def test_odometry_runs_a_model_file_on_any_folder(smoke_root, tmp_path):
    import shutil

    from paper_repro.predict import predict
    from paper_repro.train import train
    from paper_repro.tum.files import read_trajectory

    cfg = _cfg(smoke_root, **{"train.runs_root": f'"{tmp_path / "runs"}"', "predict.results_root": f'"{tmp_path}"'})
    run = train(cfg, "smoke", "rgb", verbose=0)
    expected = read_trajectory(predict(cfg, "smoke", "smoke_fr2_desk", "rgb").trajectory_path)
    folder = tmp_path / "anywhere" / "some_sequence"
    shutil.copytree(smoke_root / "data" / "smoke_fr2_desk", folder)
    out = tmp_path / "est.txt"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "paper_repro",
            "odometry",
            "--model",
            str(run.model_path),
            "--sequence",
            str(folder),
            "--out",
            str(out),
            "--set",
            f'data.cache_dir="{tmp_path / "cache"}"',
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = read_trajectory(out)
    np.testing.assert_array_equal(got.timestamps_s, expected.timestamps_s)
    np.testing.assert_allclose(got.positions_xyz_m, expected.positions_xyz_m, atol=1e-6)


def _odometry(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "paper_repro", "odometry", *args], capture_output=True, text=True, cwd=REPO, check=False
    )


def test_odometry_bad_input_is_one_line(smoke_root, tmp_path):
    import shutil

    import cv2

    from paper_repro.train import train

    cfg = _cfg(smoke_root, **{"train.runs_root": f'"{tmp_path / "runs"}"'})
    rgb_model = train(cfg, "smoke", "rgb", verbose=0).model_path
    imu_model = train(cfg, "smoke", "imu", verbose=0).model_path
    folder = tmp_path / "seq"
    shutil.copytree(smoke_root / "data" / "smoke_fr2_desk", folder)
    cache = ["--set", f'data.cache_dir="{tmp_path / "cache"}"']

    def one_line(proc, expected):
        lines = [line for line in proc.stderr.splitlines() if line.startswith("paper-repro")]
        assert proc.returncode == 2 and len(lines) == 1 and expected in lines[0], proc.stderr[-2000:]
        assert "Traceback" not in proc.stderr

    (folder / "imu.txt").rename(folder / "imu.moved")
    one_line(
        _odometry("--model", str(imu_model), "--sequence", str(folder), "--out", str(tmp_path / "a.txt"), *cache),
        "imu.txt: missing; the imu network reads the IMU",
    )
    (folder / "imu.moved").rename(folder / "imu.txt")
    not_a_model = tmp_path / "model.keras"
    not_a_model.write_bytes(b"not a zip")
    one_line(
        _odometry(
            "--model",
            str(not_a_model),
            "--sequence",
            str(folder),
            "--out",
            str(tmp_path / "b.txt"),
            "--experiment",
            str(rgb_model.parent / "config.toml"),
        ),
        "not a Keras model saved by paper_repro",
    )
    one_line(
        _odometry(
            "--model",
            str(rgb_model),
            "--sequence",
            str(folder),
            "--out",
            str(tmp_path / "c.txt"),
            "--set",
            "data.image_height=32",
            *cache,
        ),
        "built for 80x64 frames",
    )
    first = sorted((folder / "rgb").glob("*.png"))[10]  # one inside the kept span (the edges lack IMU)
    cv2.imwrite(str(first), cv2.resize(cv2.imread(str(first)), (320, 240)))
    one_line(
        _odometry("--model", str(rgb_model), "--sequence", str(folder), "--out", str(tmp_path / "d.txt"), *cache),
        "colour frame of 320x240 pixels; expected 640x480",
    )
    assert not any((tmp_path / f"{k}.txt").exists() for k in "abcd")


# ------------------------------------------------------------------------------------------ issue 14: gaps


def test_imu_network_estimates_every_frame_of_a_gapped_copy(smoke_root, tmp_path):
    import shutil

    from paper_repro.data import load_prediction_samples
    from paper_repro.imu import write_sequence_imu
    from paper_repro.predict import run_odometry
    from paper_repro.scoring.sequence_estimate import coverage_path
    from paper_repro.train import train
    from paper_repro.tum.files import read_trajectory

    from .test_gaps import cut_groundtruth

    cfg = _cfg(smoke_root)
    models = {m: train(cfg, "smoke", m, verbose=0).model_path for m in ("rgb", "depth", "rgbd", "imu")}
    original = smoke_root / "data" / "smoke_fr2_desk"
    folder = tmp_path / "gapped_desk"
    shutil.copytree(original, folder)
    frames = load_prediction_samples(original, cfg).frame_stamps_s
    t0 = frames[0]
    # 0.5 s (bridged, under imu.bridge_max_gap_s = 1 s) and 1.2 s (handed to the rgbd network).
    cut_groundtruth(
        original / "groundtruth.txt", folder / "groundtruth.txt", [(t0 + 1.0, t0 + 1.5), (t0 + 2.5, t0 + 3.7)]
    )
    write_sequence_imu(folder, cfg.imu)
    cache = (f'data.cache_dir="{tmp_path / "cache"}"',)
    with pytest.raises(PaperReproError, match=r"frame pairs in 1 spans .* have no IMU, even with ground-truth gaps"):
        run_odometry(models["imu"], folder, tmp_path / "refused.txt", overrides=cache)
    assert not (tmp_path / "refused.txt").exists()
    out = tmp_path / "imu.txt"
    run_odometry(models["imu"], folder, out, overrides=cache, fallback_model_file=models["rgbd"])
    traj = read_trajectory(out)
    np.testing.assert_array_equal(traj.timestamps_s, frames)  # every 10 Hz frame, none dropped
    assert np.all(np.isfinite(traj.positions_xyz_m))
    moved = np.linalg.norm(np.diff(traj.positions_xyz_m, axis=0), axis=1)
    assert np.all(moved > 0)  # no pose held still, neither in the bridged gap nor in the handed-over one
    coverage = json.loads(coverage_path(out).read_text())
    imu = coverage["imu"]
    assert len(imu["bridged_gaps_s"]) == 1 and 0.45 < np.diff(imu["bridged_gaps_s"][0])[0] < 0.55
    assert len(imu["long_gaps_s"]) == 1 and 10 <= imu["pairs_handed_over"] <= 14 and imu["pairs_bridged"] >= 5
    assert str(models["rgbd"]) in imu["handed_to"] and len(imu["handed_over_spans_s"]) == 1
    a, b = imu["handed_over_spans_s"][0]
    assert a <= t0 + 2.6 and b >= t0 + 3.6
    assert coverage["frames"] == len(frames) and coverage["frames_without_groundtruth"] >= 15
    assert "IMU bridged over 1 ground-truth gaps up to 1 s" in out.read_text()


def test_two_processes_training_one_run_do_not_mix(smoke_root, tmp_path):
    sets = [x for o in _overrides(smoke_root, **{"train.runs_root": f'"{tmp_path}"'}) for x in ("--set", o)]
    cmd = [sys.executable, "-m", "paper_repro", "train", "--modality", "imu", "--experiment", str(SMOKE), *sets]
    procs = [subprocess.Popen(cmd, cwd=REPO, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    errs = [p.communicate(timeout=600)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errs
    joined = "\n".join(errs)
    assert joined.count("final loss") == 1 and "already trained" in joined
    run = tmp_path / "smoke" / "smoke" / "imu" / "seed0"
    lines = (run / "history.csv").read_text().splitlines()
    assert len(lines) == 1 + 4  # one run's epochs, logged once
    assert not (run.parent / ".seed0.lock").exists()


def test_xla_training_is_deterministic_on_cpu(smoke_root, tmp_path):
    # train.jit_compile leaves TensorFlow's op determinism off (Keras drops XLA under it); XLA's CPU code is
    # deterministic by itself: two runs give the same weights bit for bit.
    xla = {"train.jit_compile": "true", "train.epochs": "2"}
    weights = []
    for k in range(2):
        done = _run_cli(
            smoke_root, "train", "--modality", "rgb", **xla, **{"train.runs_root": f'"{tmp_path / str(k)}"'}
        )
        assert done.returncode == 0, done.stderr[-2000:]
        assert "step compiled with XLA" in done.stderr
        weights.append(_weights(tmp_path / str(k) / "smoke" / "smoke" / "rgb" / "seed0" / "model.keras"))
    for x, y in zip(*weights, strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.filterwarnings("ignore:Model doesn't support `jit_compile=True`")
def test_xla_refused_where_op_determinism_is_already_on(smoke_root, tmp_path):
    import tensorflow as tf
    from tensorflow.python.framework import config as tf_config

    from paper_repro.errors import PaperReproError
    from paper_repro.train import train

    was_on = tf_config.is_op_determinism_enabled()
    tf.config.experimental.enable_op_determinism()
    try:
        cfg = _cfg(smoke_root, **{"train.jit_compile": "true", "train.runs_root": f'"{tmp_path / "runs"}"'})
        with pytest.raises(PaperReproError, match="without XLA"):
            train(cfg, "smoke", "rgb", verbose=0)
    finally:
        if not was_on:
            tf_config.disable_op_determinism()
    assert not (tmp_path / "runs" / "smoke" / "smoke" / "rgb" / "seed0" / "model.keras").exists()
