"""Bad input and faults (issue 17): every case ends in exit 2 and one stderr line naming the file, key or flag,
never a traceback, and the user's files are left as they were. REPRODUCE.md's last section lists these."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import threading
import time
import types

import pytest

from paper_repro.atomic import lock_file, output_lock, remove_stale_temporaries
from paper_repro.cli import main
from paper_repro.errors import PaperReproError
from paper_repro.tum.files import read_groundtruth

from .conftest import REPO

FR1_XYZ_GT = "fr1_xyz/groundtruth.txt"
SMOKE = str(REPO / "experiments" / "smoke.toml")


def _one_error_line(capsys, command: str) -> str:
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"paper-repro {command}: error: ")
    return lines[0]


def _usage_error(capsys, argv: list[str]) -> str:
    """argparse refusals exit 2 through SystemExit; the message is one line naming the flag."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    return _one_error_line(capsys, argv[0])


def _synth_args(tum, out, *extra: str) -> list[str]:
    return [
        "synth",
        "--trajectory",
        str(tum / FR1_XYZ_GT),
        "--out",
        str(out),
        "--camera",
        "fr1",
        "--start",
        "11",
        "--duration",
        "0.2",
        "--rate",
        "10",
        "--set",
        "synth.workers=1",
        "--set",
        f"synth.textures={tum.as_posix()}",
        *extra,
    ]


# --------------------------------------------------------------------------------------------------------
# --force deletes only the kit's own outputs


def test_synth_force_refuses_a_folder_that_is_not_a_synthetic_sequence(tmp_path, tum, capsys):
    out = tmp_path / "v"
    out.mkdir()
    (out / "thesis.tex").write_text("x")
    assert main(_synth_args(tum, out, "--force")) == 2
    line = _one_error_line(capsys, "synth")
    assert f"{out} already exists and is not a synthetic sequence" in line
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"] and (out / "thesis.tex").read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v"]  # no temporary, no lock file left


def test_synth_force_replaces_only_clean_synthetic_sequences_and_dot_leaves_nothing(tmp_path, tum, capsys, monkeypatch):
    seq = tmp_path / "seq"
    assert main(_synth_args(tum, seq)) == 0
    capsys.readouterr()
    (seq / "notes.txt").write_text("mine")
    assert main(_synth_args(tum, seq, "--seed", "7", "--force")) == 2
    line = _one_error_line(capsys, "synth")
    assert f"{seq / 'notes.txt'}: not written by paper_repro synth" in line
    assert (seq / "notes.txt").read_text() == "mine"

    (seq / "notes.txt").unlink()
    (seq / "imu.txt").write_text("# imu\n")  # paper-repro imu writes into the sequence: still the kit's
    monkeypatch.chdir(seq)
    assert main(_synth_args(tum, ".", "--seed", "7", "--force")) == 0  # --out . replaces the working folder
    assert '"seed": 7' in (seq / "synth.json").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq"]  # no ..xxxx.old or .partial left behind


def test_stale_temporaries_of_a_killed_run_are_removed_on_the_next(tmp_path, tum, capsys):
    seq = tmp_path / "seq"
    assert main(_synth_args(tum, seq)) == 0
    stale = [tmp_path / ".seq.abcd1234.partial", tmp_path / ".seq.k_9z0000.old"]
    other = tmp_path / ".seq.v2.abcdefgh.partial"  # a temporary of the output "seq.v2", not of "seq"
    for folder in (*stale, other):
        folder.mkdir()
        (folder / "rgb.txt").write_text("half")
    assert main(_synth_args(tum, seq)) == 0  # reused: up to date
    assert "up to date" in capsys.readouterr().out
    assert not any(p.exists() for p in stale) and other.is_dir()


def test_train_force_refuses_what_is_not_a_run_folder(tmp_path, capsys):
    runs = tmp_path / "runs"
    run = runs / "smoke" / "smoke" / "imu" / "seed0"
    run.mkdir(parents=True)
    (run / "thesis.tex").write_text("x")
    argv = ["train", "--experiment", SMOKE, "--set", f"train.runs_root={runs.as_posix()}", "--modality", "imu"]
    assert main([*argv, "--force"]) == 2
    assert f"{run}: exists but is not a training run folder" in _one_error_line(capsys, "train")
    (run / "config.toml").write_text("# Resolved config\n")  # a marker, but a foreign file beside it
    assert main([*argv, "--force"]) == 2
    assert f"{run / 'thesis.tex'}: not written by paper-repro train" in _one_error_line(capsys, "train")
    assert (run / "thesis.tex").read_text() == "x"


def test_train_force_removes_a_run_folder_of_its_own(tmp_path):
    from paper_repro.train import remove_run_folder

    run = tmp_path / "seed0"
    (run / "backup").mkdir(parents=True)
    for name in ("config.toml", "history.csv", ".summary.json.abcd.part", "model.keras"):
        (run / name).write_text("")
    remove_run_folder(run)
    assert not run.exists()


# --------------------------------------------------------------------------------------------------------
# Config values: names, numbers, choices, unreadable files


@pytest.mark.parametrize(
    ("override", "key"),
    [
        (
            "synth.sequences=[{name='../victim', trajectory='t', camera='fr1', start_s=0.0, duration_s=1.0, "
            "role='train'}]",
            "synth.sequences[0].name",
        ),
        (
            "synth.sequences=[{name='/abs', trajectory='t', camera='fr1', start_s=0.0, duration_s=1.0, role='train'}]",
            "synth.sequences[0].name",
        ),
        (
            "synth.motions=[{name='a/b', kind='handheld', duration_s=1.0, speed_m_s=0.3, turn_rate_deg_s=10.0, "
            "seed=0}]",
            "synth.motions[0].name",
        ),
        ("splits.smoke.train=['..']", "splits.smoke.train[0]"),
        ("splits.smoke.test=['']", "splits.smoke.test[0]"),
        ("name=../elsewhere", "name"),
        ("train.learning_rate=nan", "train.learning_rate"),
        ("imu.sigma_acc=inf", "imu.sigma_acc"),
        ("imu.sigma_gyro=-0.1", "imu.sigma_gyro"),
        ("train.epochs=0", "train.epochs"),
        ("train.epochs=-1", "train.epochs"),
        ("train.batch_size=0", "train.batch_size"),
        ("train.window=0", "train.window"),
        ("train.learning_rate=0", "train.learning_rate"),
        ("train.seeds=[]", "train.seeds"),
        ("train.seeds=[-1]", "train.seeds[0]"),
        ("train.checkpoint=best", "train.checkpoint"),
        ("train.rotation=quaternion", "train.rotation"),
        ("train.strategy=tpu", "train.strategy"),
        ("train.modality_epochs={ fusion = 3 }", "train.modality_epochs.fusion"),
        ("train.modality_epochs={ fused = 0 }", "train.modality_epochs.fused"),
        ("train.augment.flip_prob=1.5", "train.augment.flip_prob"),
        ("model.dtype_policy=float16", "model.dtype_policy"),
        ("model.dropout=1.0", "model.dropout"),
        ("predict.dtype_policy=bf16", "predict.dtype_policy"),
        ("data.frame_rate_hz=0", "data.frame_rate_hz"),
        ("imu.rate_hz=0", "imu.rate_hz"),
        ("synth.rate_hz=-30", "synth.rate_hz"),
        ("evaluate.max_diff_s=-1", "evaluate.max_diff_s"),
        ("imu.gravity_world=[0.0, -9.81]", "imu.gravity_world"),
        ("synth.scene.photo_tile_m=[1.6, 0.8]", "synth.scene.photo_tile_m"),
        ("synth.sensor.depth_max_m=0.4", "synth.sensor.depth_max_m"),
        ("figure5.method=best", "figure5.method"),
    ],
)
def test_bad_config_values_are_refused_at_load_naming_the_key(capsys, override, key):
    assert main(["config", "--experiment", SMOKE, "--set", override]) == 2
    line = _one_error_line(capsys, "config")
    assert f"smoke.toml: {key} " in line and f"--set {override}" in line


def test_duplicate_sequence_names_are_refused(tmp_path, capsys):
    seq = "{name='s', trajectory='t', camera='fr1', start_s=0.0, duration_s=1.0, role='train'}"
    assert main(["config", "--experiment", SMOKE, "--set", f"synth.sequences=[{seq}, {seq}]"]) == 2
    assert "synth.sequences[1].name 's' is used twice" in _one_error_line(capsys, "config")


def test_bad_split_name_is_refused(tmp_path, capsys):
    profile = tmp_path / "p.toml"
    profile.write_text(f'base = "{SMOKE}"\n[splits."../up"]\ntrain = ["a"]\ntest = ["b"]\n')
    assert main(["config", "--experiment", str(profile)]) == 2
    assert "splits.../up must be named a single folder name" in _one_error_line(capsys, "config")


@pytest.mark.parametrize("content", [b"\x00\xff\xfe\x89PNG binary", "epochs = 1\n".encode("utf-16")])
def test_binary_experiment_file_is_one_line(tmp_path, capsys, content):
    path = tmp_path / "bin.toml"
    path.write_bytes(content)
    assert main(["config", "--experiment", str(path)]) == 2
    assert f"{path}: not a UTF-8 text file" in _one_error_line(capsys, "config")


def test_folder_as_experiment_file_is_one_line(tmp_path, capsys):
    assert main(["config", "--experiment", str(tmp_path)]) == 2
    assert f"{tmp_path}: expected an experiment config file, found a folder" in _one_error_line(capsys, "config")


def test_every_config_choice_is_its_modules():
    """Every Literal of the config schema is the one list of its choices: the modules above the config take theirs
    from it (the same tuple), the few below it (geometry, tum.sequences, texture_pools, baselines.flow) hold the same
    values. A new Literal needs a row here."""
    import typing

    from paper_repro import geometry, motion, texture_pools
    from paper_repro.baselines import flow
    from paper_repro.config import choices
    from paper_repro.models import base, odometry
    from paper_repro.report import generalisation
    from paper_repro.train import distribute
    from paper_repro.tum.sequences import CAMERAS

    literals = {n: v for n, v in vars(choices).items() if typing.get_origin(v) is typing.Literal}
    taken = {  # Literal -> (the module's tuple, the config's): one object
        "Strategy": (distribute.STRATEGIES, choices.STRATEGIES),
        "FeatureReduction": (odometry.FEATURE_REDUCTIONS, choices.FEATURE_REDUCTIONS),
        "RGBDFusion": (odometry.RGBD_FUSIONS, choices.RGBD_FUSIONS),
        "DTypePolicy": (base.DTYPE_POLICIES, choices.DTYPE_POLICIES),
        "InferencePolicy": (base.INFERENCE_POLICIES, choices.INFERENCE_POLICIES),
        "MotionKind": (motion.MOTION_KINDS, choices.MOTION_KINDS),
        "Role": (generalisation.ROLES, choices.ROLES),
    }
    kept = {  # Literal -> the module's own choices (a module the config may not import)
        "Rotation": geometry.ROTATION_PARAMETERISATIONS,
        "CameraName": tuple(CAMERAS),
        "FlowPreset": tuple(flow.FLOW_PRESET_IDS),
    }
    unchecked = {  # Literal -> why no module holds a list of it
        "Source": "data.source: data/prepare.py branches on the two names",
        "Checkpoint": "train.checkpoint: train/loop.py and train/validation.py branch on the two names",
        "LossScale": "train.loss_scale: train/loop.py branches on the two names",
        "FusedInit": "train.fused_init: train/networks.py branches on the two names",
        "PredictDTypePolicy": '"trained" plus DTypePolicy and InferencePolicy',
    }
    assert set(literals) == set(taken) | set(kept) | set(unchecked)
    for name, (values, own) in taken.items():
        assert values is own and values == typing.get_args(literals[name]), name
    for name, values in kept.items():
        assert set(values) == set(typing.get_args(literals[name])), name
    assert texture_pools.POOL_ROLES == typing.get_args(choices.Role)  # below the config too


def test_every_profile_still_loads():
    from paper_repro.config import load_experiment

    for path in sorted((REPO / "experiments").glob("*.toml")):
        load_experiment(path)


# --------------------------------------------------------------------------------------------------------
# Command-line flags


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["evaluate", "gt.txt", "est.txt", "--max-diff", "-1"], "--max-diff"),
        (["evaluate", "gt.txt", "est.txt", "--max-diff", "nan"], "--max-diff"),
        (["imu", "seq", "--sigma-acc", "nan"], "--sigma-acc"),
        (["imu", "seq", "--sigma-gyro", "-1"], "--sigma-gyro"),
        (["imu", "seq", "--rate", "0"], "--rate"),
        (["imu", "seq", "--seed", "-3"], "--seed"),
        (["imu-check", "seq", "--bandwidth", "inf"], "--bandwidth"),
        (["synth", "--trajectory", "t", "--out", "o", "--camera", "fr1", "--duration", "nan"], "--duration"),
        (["synth", "--trajectory", "t", "--out", "o", "--camera", "fr1", "--rate", "0"], "--rate"),
        (["synth", "--trajectory", "t", "--out", "o", "--camera", "fr1", "--start", "-1"], "--start"),
        (["download", "fr1/desk", "--timeout", "0"], "--timeout"),
        (["train", "--experiment", "e.toml", "--modality", "imu", "--seed", "x"], "--seed"),
    ],
)
def test_bad_flag_values_are_one_line_naming_the_flag(tmp_path, capsys, monkeypatch, argv, flag):
    monkeypatch.chdir(tmp_path)
    line = _usage_error(capsys, argv)
    assert f"argument {flag}: expected" in line
    assert list(tmp_path.iterdir()) == []


def test_missing_flag_is_one_line_too(capsys):
    assert "the following arguments are required: --modality" in _usage_error(capsys, ["train", "--experiment", "e"])


# --------------------------------------------------------------------------------------------------------
# OSErrors name their path


def test_json_into_a_folder_names_it(tmp_path, tum, capsys):
    gt = str(tum / FR1_XYZ_GT)
    assert main(["evaluate", gt, gt, "--json", str(tmp_path)]) == 2
    assert f"{tmp_path}: is a folder; expected the name of a file to write" in _one_error_line(capsys, "evaluate")
    assert list(tmp_path.iterdir()) == []


def test_os_error_names_its_path(tmp_path, tum, capsys, monkeypatch):
    import paper_repro.atomic

    target = tmp_path / "m.json"

    def full(path, text):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(paper_repro.atomic, "atomic_write_text", full)
    gt = str(tum / FR1_XYZ_GT)
    assert main(["evaluate", gt, gt, "--json", str(target)]) == 1  # a fault of the machine, not of the input
    assert _one_error_line(capsys, "evaluate").endswith(f"{target}: No space left on device")


def test_os_error_line_forms():
    from paper_repro.cli.common import os_error_line

    assert os_error_line(PermissionError(errno.EACCES, "Permission denied", "/a")) == "/a: Permission denied"
    assert os_error_line(OSError(errno.EXDEV, "Invalid cross-device link", "/a", None, "/b")) == (
        "/a -> /b: Invalid cross-device link"
    )


# --------------------------------------------------------------------------------------------------------
# Locks, BOM, frame cache key


def test_output_lock_refuses_or_waits_and_leaves_no_file(tmp_path):
    out = tmp_path / "seq"
    held, release = threading.Event(), threading.Event()

    def holder():
        with output_lock(out):
            held.set()
            release.wait(10)

    thread = threading.Thread(target=holder)
    thread.start()
    assert held.wait(10)
    with pytest.raises(PaperReproError, match=f"{out}: another paper-repro process is writing it"):
        with output_lock(out, wait=False):
            pass
    notes: list[str] = []
    threading.Timer(0.2, release.set).start()
    with output_lock(out, note=notes.append):  # waits for the holder
        with output_lock(out, wait=False):  # re-entrant in one thread
            assert lock_file(out).is_file()
    thread.join(10)
    assert len(notes) == 1 and "waiting for it to finish" in notes[0]
    assert not lock_file(out).exists() and list(tmp_path.iterdir()) == []
    assert remove_stale_temporaries(out) == []


def test_lock_across_processes(tmp_path):
    out = tmp_path / "seq"
    code = (
        "import sys, time; from paper_repro.atomic import output_lock\n"
        f"with output_lock({str(out)!r}):\n    print('held', flush=True); time.sleep(3)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(PaperReproError, match="another paper-repro process is writing it"):
            with output_lock(out, wait=False):
                pass
        started = time.monotonic()
        with output_lock(out):  # waits until the other process has released it
            assert time.monotonic() - started > 1.0
    finally:
        proc.wait(10)


def test_utf8_bom_is_accepted(tmp_path, tum, capsys):
    gt = tmp_path / "gt.txt"
    gt.write_bytes(b"\xef\xbb\xbf" + (tum / FR1_XYZ_GT).read_bytes())
    assert len(read_groundtruth(gt)) == len(read_groundtruth(tum / FR1_XYZ_GT))
    est = tmp_path / "est.txt"  # a BOM right before a data row (the real file above starts with a comment)
    est.write_text("\ufeff1.0 0 0 0 0 0 0 1\n2.0 1 0 0 0 0 0 1\n3.0 1 1 0 0 0 0 1\n", encoding="utf-8")
    assert main(["evaluate", str(est), str(est)]) == 0


def test_frame_cache_key_follows_every_frame_file(tmp_path):
    from paper_repro.data.frame_cache import CACHE_VERSION, Preprocessing, _cache_key

    assert CACHE_VERSION >= 2
    for name in ("rgb.txt", "depth.txt", "a.png", "b.png", "c.png", "d.png"):
        (tmp_path / name).write_bytes(b"1234")
    samples = types.SimpleNamespace(folder=tmp_path, rgb_files=("a.png", "b.png"), depth_files=("c.png", "d.png"))
    pre = Preprocessing(64, 80, 10.0)
    key = _cache_key(samples, pre)
    assert _cache_key(samples, pre) == key
    (tmp_path / "b.png").write_bytes(b"12345")  # a frame replaced under the same name
    assert _cache_key(samples, pre) != key
    key = _cache_key(samples, pre)
    stat = (tmp_path / "d.png").stat()
    os.utime(tmp_path / "d.png", ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))  # same size, new time
    assert _cache_key(samples, pre) != key
    (tmp_path / "c.png").unlink()
    with pytest.raises(PaperReproError, match="c.png: frame file not found"):
        _cache_key(samples, pre)


# ------------------------------------------------------------------------------------------ more samples of the classes


def test_a_fifo_is_refused_not_read(tmp_path):
    import os

    from paper_repro.config import load_experiment
    from paper_repro.errors import ConfigError, TUMFormatError
    from paper_repro.tum.files import read_groundtruth

    fifo = tmp_path / "groundtruth.txt"
    os.mkfifo(fifo)
    with pytest.raises(TUMFormatError, match="expected a regular file"):
        read_groundtruth(fifo)
    with pytest.raises(ConfigError, match="expected a regular file"):
        load_experiment(fifo)


def test_synth_refuses_nanosecond_stamps(tmp_path, tum):
    from paper_repro.tum.files import read_groundtruth, write_trajectory

    gt = read_groundtruth(tum / "fr1_xyz" / "groundtruth.txt")
    ns = type(gt)(gt.timestamps_s * 1e9, gt.positions_xyz_m, gt.quats_xyzw)
    path = write_trajectory(tmp_path / "ns.txt", ns)
    proc = subprocess.run(
        [sys.executable, "-m", "paper_repro", "synth", "--trajectory", str(path), "--out", str(tmp_path / "out"),
         "--camera", "fr1", "--duration", "0.3", "--rate", "10"],
        capture_output=True, text=True, cwd=REPO, check=False,
    )  # fmt: skip
    assert proc.returncode == 2 and "expected seconds" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_frames_of_another_size_are_refused_by_every_image_reader(tmp_path, tum):
    import shutil

    import cv2

    from paper_repro import data
    from paper_repro.errors import PaperReproError

    folder = tmp_path / "seq"
    shutil.copytree(tum / "fr1_desk_first9", folder)
    first = sorted((folder / "rgb").glob("*.png"))[3]
    cv2.imwrite(str(first), cv2.resize(cv2.imread(str(first)), (320, 240)))
    frames = data.load_sequence_frames(folder, load_smoke(), rate_hz=30.0)
    with pytest.raises(PaperReproError, match=r"colour frame of 320x240 pixels; expected 640x480"):
        data.check_frame_size(frames)


def test_a_refused_depth_png_leaves_no_cache_folder(tmp_path, tum):
    import shutil

    import cv2

    from paper_repro import data
    from paper_repro.config import load_experiment
    from paper_repro.errors import TUMFormatError

    folder = tmp_path / "seq"
    shutil.copytree(tum / "fr1_desk_first9", folder)
    depth = sorted((folder / "depth").glob("*.png"))[4]
    cv2.imwrite(str(depth), (cv2.imread(str(depth), cv2.IMREAD_UNCHANGED) // 256).astype("uint8"))  # 8-bit
    cache = tmp_path / "cache"
    cfg = load_experiment(REPO / "experiments" / "smoke.toml", [f'data.cache_dir="{cache}"', "data.cache_workers=1"])
    frames = data.load_sequence_frames(folder, cfg, rate_hz=30.0)
    with pytest.raises(TUMFormatError, match="expected a 16-bit single-channel depth PNG"):
        data.frame_cache_of(frames, cfg)
    assert not cache.exists()  # no empty cache folder left behind


def load_smoke():
    from paper_repro.config import load_experiment

    return load_experiment(REPO / "experiments" / "smoke.toml")


# --------------------------------------------------------------------------------------------------------
# Stamps, --set values, inheritance depth (issue 40)


@pytest.mark.parametrize(
    ("scale", "shift", "expected"),
    [(1e9, 0.0, "expected seconds (TUM's Unix time, ~1.3e9)"), (1.0, -2e9, "negative timestamp")],
)
def test_evaluate_refuses_stamps_not_in_seconds(tmp_path, tum, capsys, scale, shift, expected):
    from paper_repro.tum.files import write_trajectory

    gt = read_groundtruth(tum / FR1_XYZ_GT)
    bad = write_trajectory(
        tmp_path / "bad.txt", type(gt)(gt.timestamps_s * scale + shift, gt.positions_xyz_m, gt.quats_xyzw)
    )
    for argv in (["evaluate", str(bad), str(tum / FR1_XYZ_GT)], ["evaluate", str(tum / FR1_XYZ_GT), str(bad)]):
        assert main(argv) == 2
        line = _one_error_line(capsys, "evaluate")
        assert f"{bad}:2: " in line and expected in line  # line 1 is the layout comment


def test_set_value_with_a_line_break_is_refused(capsys):
    for value in ["train.epochs=2\nname = 'x'", "data.root=a\nb"]:
        assert main(["config", "--experiment", SMOKE, "--set", value]) == 2
        assert "expected one value after" in _one_error_line(capsys, "config")
    assert main(["config", "--experiment", SMOKE, "--set", "train.seeds=[\n0,\n1]"]) == 0  # one TOML value
    assert "seeds = [\n    0,\n    1,\n]" in capsys.readouterr().out


def test_a_deep_inheritance_chain_is_one_line(tmp_path, capsys):
    (tmp_path / "c0.toml").write_text(f'base = "{(REPO / "experiments" / "smoke.toml").as_posix()}"\n')
    for k in range(1, 1200):
        (tmp_path / f"c{k}.toml").write_text(f'base = "c{k - 1}.toml"\n')
    assert main(["config", "--experiment", str(tmp_path / "c1199.toml")]) == 2
    line = _one_error_line(capsys, "config")
    assert f"{tmp_path / 'c1199.toml'}: inheritance chain deeper than" in line
    assert main(["config", "--experiment", str(tmp_path / "c20.toml")]) == 0  # a chain of 22: still read
