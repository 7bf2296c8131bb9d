"""Nothing a user owns is overwritten (issue 40): an output never replaces the command's own inputs, an existing
file the kit did not write is kept unless --force, and a full disk ends in one line naming the path with nothing
half-written left. REPRODUCE.md section 9 lists these."""

from __future__ import annotations

import errno
import os

import pytest

import paper_repro.cli
from paper_repro.cli import main
from paper_repro.errors import PaperReproError
from paper_repro.tum.files import read_groundtruth, write_trajectory
from paper_repro.user_files import check_odometry_output, refuse_overwriting_inputs

from .conftest import REPO


def _one_error_line(capsys, command: str) -> str:
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"paper-repro {command}: error: ")
    return lines[0]


def _last_error_line(capsys, command: str) -> str:
    """download draws its progress on stderr too: the error is its last line, the only one of the kit's errors."""
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("error: ") == 1, err
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"paper-repro {command}: error: ")
    return line


def _snapshot(folder) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def no_tensorflow(monkeypatch):
    """The odometry refusals come before the network loads: no TensorFlow import needed to show them."""
    monkeypatch.setattr(paper_repro.cli, "import_tensorflow_quietly", lambda: None)


@pytest.fixture
def odometry_files(tmp_path):
    """A sequence folder and a run folder as odometry reads them (contents never read: refused before)."""
    seq = tmp_path / "seq"
    (seq / "rgb").mkdir(parents=True)
    (seq / "depth").mkdir()
    for name in ("groundtruth.txt", "rgb.txt", "depth.txt", "imu.txt"):
        (seq / name).write_text(f"# {name} of the user\n1.0 0 0 0 0 0 0 1\n")
    (seq / "rgb" / "1.000000.png").write_bytes(b"\x89PNG frame")
    run = tmp_path / "run"
    run.mkdir()
    (run / "model.keras").write_bytes(b"PK network")
    (run / "config.toml").write_text('name = "x"\n')
    (run / "calibration.json").write_text("{}\n")
    return tmp_path, seq, run


def _odometry(run, seq, out, *extra: str) -> list[str]:
    return ["odometry", "--model", str(run / "model.keras"), "--sequence", str(seq), "--out", str(out), *extra]


# --------------------------------------------------------------------------------------------------------
# Outputs never replace the command's inputs


@pytest.mark.parametrize(
    "target",
    [
        "seq/groundtruth.txt",
        "seq/rgb.txt",
        "seq/depth.txt",
        "seq/imu.txt",
        "seq/rgb/1.000000.png",
        "seq/rgb/new.txt",  # inside a frame folder the command reads
        "run/model.keras",
        "run/config.toml",
        "run/calibration.json",
    ],
)
def test_odometry_out_never_replaces_an_input(odometry_files, capsys, no_tensorflow, target):
    root, seq, run = odometry_files
    before = _snapshot(root)
    assert main(_odometry(run, seq, root / target, "--force")) == 2  # --force or not: an input is never replaced
    line = _one_error_line(capsys, "odometry")
    assert f"{root / target}: " in line and ("an input of this command" in line or "which this command reads" in line)
    assert _snapshot(root) == before


def test_odometry_out_through_a_link_or_hard_link_is_refused(odometry_files, capsys, no_tensorflow):
    root, seq, run = odometry_files
    before = _snapshot(root)
    (root / "gt-link.txt").symlink_to(seq / "groundtruth.txt")
    os.link(run / "model.keras", root / "hard.keras")
    for out in (root / "gt-link.txt", root / "hard.keras"):
        assert main(_odometry(run, seq, out, "--force")) == 2
        assert f"{out}: is " in _one_error_line(capsys, "odometry")
    assert {k: v for k, v in _snapshot(root).items() if k in before} == before


def test_odometry_out_a_folder_or_its_sidecar_an_input_is_refused_up_front(odometry_files, capsys, no_tensorflow):
    root, seq, run = odometry_files
    before = _snapshot(root)
    assert main(_odometry(run, seq, root)) == 2
    assert f"{root}: is a folder; expected the name of a file to write" in _one_error_line(capsys, "odometry")
    # est.txt's sidecar est.coverage.json would be the user's file given as the experiment config
    (root / "est.coverage.json").write_text("{}\n")
    assert main(_odometry(run, seq, root / "est.txt", "--experiment", str(root / "est.coverage.json"))) == 2
    assert f"{root / 'est.coverage.json'}: is " in _one_error_line(capsys, "odometry")
    assert not (root / "est.txt").exists() and _snapshot(root) == {**before, "est.coverage.json": b"{}\n"}


def test_odometry_missing_model_is_named_as_the_model(odometry_files, capsys, no_tensorflow):
    root, seq, _ = odometry_files
    assert main(_odometry(root / "nowhere", seq, root / "est.txt")) == 2
    assert f"{root / 'nowhere' / 'model.keras'}: no such model file" in _one_error_line(capsys, "odometry")


def test_evaluate_json_never_replaces_the_trajectories_it_reads(tmp_path, tum, capsys):
    gt, est = tmp_path / "gt.txt", tmp_path / "est.txt"
    gt.write_bytes((tum / "fr1_xyz" / "groundtruth.txt").read_bytes())
    est.write_bytes(gt.read_bytes())
    (tmp_path / "link.json").symlink_to(est)
    before = _snapshot(tmp_path)
    for target in (gt, est, tmp_path / "link.json"):
        assert main(["evaluate", str(gt), str(est), "--json", str(target), "--force"]) == 2
        line = _one_error_line(capsys, "evaluate")
        assert f"{target}: is " in line and "an input of this command" in line
        assert capsys.readouterr().out == ""  # refused before any work: no metric printed
    assert _snapshot(tmp_path) == before


def test_synth_out_holding_its_own_trajectory_is_refused(tmp_path, capsys):
    out = tmp_path / "seq"
    out.mkdir()
    (out / "groundtruth.txt").write_text("# the user's\n")
    argv = ["synth", "--trajectory", str(out / "groundtruth.txt"), "--out", str(out), "--camera", "fr1", "--force"]
    assert main(argv) == 2
    assert f"{out}: holds {out / 'groundtruth.txt'}" in _one_error_line(capsys, "synth")
    assert _snapshot(out) == {"groundtruth.txt": b"# the user's\n"}


def test_refuse_overwriting_inputs_refuses_only_inputs_and_what_is_inside_input_folders(tmp_path):
    frames = tmp_path / "rgb"
    frames.mkdir()
    refuse_overwriting_inputs(tmp_path / "est.txt", [None, tmp_path / "gt.txt", frames])  # neither: no error
    with pytest.raises(PaperReproError, match=r"est\.txt: inside .*rgb, which this command reads"):
        refuse_overwriting_inputs(frames / "sub" / "est.txt", [frames])
    with pytest.raises(PaperReproError, match=r"gt\.txt: is .*gt\.txt, an input of this command"):
        refuse_overwriting_inputs(tmp_path / "x" / ".." / "gt.txt", [tmp_path / "gt.txt"])  # missing: by name


def _unseen(run, seq, out, *extra: str) -> list[str]:
    return ["unseen", "--model", str(run / "model.keras"), "--sequence", str(seq), "--out", str(out), *extra]


def test_unseen_outputs_follow_the_same_rule_before_any_network_runs(odometry_files, capsys, no_tensorflow):
    root, seq, run = odometry_files
    tag = f"{run.parent.parent.name}-{run.parent.name}-{run.name}"  # <split>-<modality>-seed<k> of a real run
    before = _snapshot(root)
    # Into the sequence's frame folder: refused, --force or not
    assert main(_unseen(run, seq, seq / "rgb", "--force")) == 2
    assert "which this command reads" in _one_error_line(capsys, "unseen")
    # A foreign file where the report, zero motion or a trajectory goes: kept unless --force
    out = root / "report"
    for name in ("seq.json", "seq.md", "seq/zero.txt", f"seq/{tag}.txt", f"seq/{tag}.coverage.json"):
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text("the user's\n")
        assert main(_unseen(run, seq, out)) == 2
        line = _one_error_line(capsys, "unseen")
        assert f"{out / name}: exists and was not written by paper-repro" in line and "--force" in line
        assert (out / name).read_text() == "the user's\n"
        (out / name).unlink()
    assert {k: v for k, v in _snapshot(root).items() if not k.startswith("report")} == before


def test_unseen_refuses_two_models_of_one_tag(odometry_files, capsys, no_tensorflow):
    root, seq, run = odometry_files
    twin_run = root / "twin" / root.parent.name / root.name / run.name  # the same <split>/<modality>/seed<k>
    twin_run.mkdir(parents=True)
    (twin_run / "model.keras").write_bytes(b"PK network")
    argv = [*_unseen(run, seq, root / "out"), "--model", str(twin_run / "model.keras")]
    assert main(argv) == 2
    assert "would replace that of" in _one_error_line(capsys, "unseen")
    assert not (root / "out").exists()


def test_odometry_cache_never_goes_under_the_current_folder():
    from paper_repro.config import load_experiment
    from paper_repro.predict.run import _with_cache_dir

    relative = load_experiment(REPO / "experiments" / "smoke.toml")  # data.cache_dir = "data/cache"
    assert relative.data.cache_dir == "data/cache"
    assert (
        _with_cache_dir(relative, (), None, "/home/u/.cache/paper-repro").data.cache_dir == "/home/u/.cache/paper-repro"
    )
    assert _with_cache_dir(relative, (), "/x", "/home/u/.cache/paper-repro").data.cache_dir == "/x"  # --cache-dir
    absolute = load_experiment(REPO / "experiments" / "smoke.toml", ['data.cache_dir="/data/cache"'])
    assert _with_cache_dir(absolute, (), None, "/home/u/.cache/paper-repro").data.cache_dir == "/data/cache"
    assert _with_cache_dir(absolute, ('data.cache_dir="/y"',), "/x", "/z") is absolute  # --set wins


def test_user_cache_dir_follows_xdg(monkeypatch, tmp_path):
    from pathlib import Path

    from paper_repro.cli.common import user_cache_dir

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert user_cache_dir() == tmp_path / "paper-repro"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # the XDG spec: a relative value is invalid
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert user_cache_dir() == Path(tmp_path / "home" / ".cache" / "paper-repro")


def test_links_are_resolved_for_outputs_inside_input_folders_and_for_missing_files(tmp_path):
    frames = tmp_path / "rgb"
    frames.mkdir()
    (tmp_path / "alias").symlink_to(frames)  # the frame folder under another name
    with pytest.raises(PaperReproError, match=r"alias/est\.txt: inside .*rgb, which this command reads"):
        refuse_overwriting_inputs(tmp_path / "alias" / "est.txt", [frames])
    with pytest.raises(PaperReproError, match=r"rgb/est\.txt: inside .*alias, which this command reads"):
        refuse_overwriting_inputs(frames / "est.txt", [tmp_path / "alias"])
    # neither file there yet (an optional input, named through a link to its folder): the same file all the same
    with pytest.raises(PaperReproError, match=r"alias/calibration\.json: is .*rgb/calibration\.json, an input"):
        refuse_overwriting_inputs(tmp_path / "alias" / "calibration.json", [frames / "calibration.json"])
    (tmp_path / "rgb2").mkdir()  # a folder whose name starts with the input folder's is not inside it
    refuse_overwriting_inputs(tmp_path / "rgb2" / "est.txt", [frames])


def test_a_foreign_output_is_any_existing_entry_the_kit_did_not_write(tmp_path):
    from paper_repro.user_files import has_header_line, refuse_foreign_file

    ours = has_header_line("estimated trajectory of ", lines=3)
    for name, text, kit in [
        ("a.txt", "# estimated trajectory of seq by the rgb network\n1 0 0 0 0 0 0 1\n", True),
        ("b.txt", "1 0 0 0 0 0 0 1 estimated trajectory of seq\n", False),  # the mark, but not in a comment
        ("c.txt", "# mine\n# notes\n# more\n# estimated trajectory of seq\n", False),  # past the first lines
    ]:
        (tmp_path / name).write_text(text)
        assert ours(tmp_path / name) == kit, name
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")  # writing there would create the file it names
    (tmp_path / "folder").mkdir()
    for path in (tmp_path / "b.txt", tmp_path / "dangling", tmp_path / "folder"):
        with pytest.raises(PaperReproError, match=r"exists and was not written by paper-repro \(no the header\)"):
            refuse_foreign_file(path, lambda p: True if p.is_dir() else ours(p), force=False, what="the header")
        refuse_foreign_file(path, ours, force=True, what="the header")  # --force: replaced
    refuse_foreign_file(tmp_path / "a.txt", ours, force=False, what="the header")  # the kit's own
    refuse_foreign_file(tmp_path / "missing.txt", ours, force=False, what="the header")  # nothing there


# --------------------------------------------------------------------------------------------------------
# An existing file the kit did not write is kept unless --force


def test_evaluate_json_keeps_a_foreign_file_unless_force(tmp_path, tum, capsys):
    gt = str(tum / "fr1_xyz" / "groundtruth.txt")
    mine = tmp_path / "notes.json"
    mine.write_text('{"my": "notes"}\n')
    assert main(["evaluate", gt, gt, "--json", str(mine)]) == 2
    line = _one_error_line(capsys, "evaluate")
    assert f"{mine}: exists and was not written by paper-repro" in line and "--force" in line
    assert mine.read_text() == '{"my": "notes"}\n'
    assert main(["evaluate", gt, gt, "--json", str(mine), "--force"]) == 0
    assert '"ate_rmse_m"' in mine.read_text()
    assert main(["evaluate", gt, gt, "--json", str(mine)]) == 0  # now the kit's: replaced without --force


def test_odometry_keeps_a_foreign_file_and_replaces_its_own(odometry_files, capsys, no_tensorflow):
    root, seq, run = odometry_files
    mine = root / "existing.txt"
    mine.write_text("1.0 0 0 0 0 0 0 1\n")
    assert main(_odometry(run, seq, mine)) == 2
    assert f"{mine}: exists and was not written by paper-repro" in _one_error_line(capsys, "odometry")
    assert mine.read_text() == "1.0 0 0 0 0 0 0 1\n"
    check_odometry_output(mine, run / "model.keras", seq, force=True)  # --force: replaced (not an input)
    ours = root / "ours.txt"
    ours.write_text(f"# estimated trajectory of {seq} by the rgbd network x\n1.0 0 0 0 0 0 0 1\n")
    check_odometry_output(ours, run / "model.keras", seq)  # the kit's own: replaced without --force
    (root / "ours.coverage.json").write_text("[1, 2]\n")  # but its sidecar is someone else's
    with pytest.raises(PaperReproError, match=r"ours\.coverage\.json: exists and was not written"):
        check_odometry_output(ours, run / "model.keras", seq)


def _short_sequence(tum, folder):
    gt = read_groundtruth(tum / "fr1_xyz" / "groundtruth.txt")
    folder.mkdir()
    write_trajectory(folder / "groundtruth.txt", gt.slice(slice(0, 300)))
    return folder


def test_imu_keeps_a_real_recording_unless_force(tmp_path, tum, capsys):
    seq = _short_sequence(tum, tmp_path / "seq")
    recording = "# my phone's IMU\n1.0 0 0 9.81 0 0 0\n"
    (seq / "imu.txt").write_text(recording)
    assert main(["imu", str(seq)]) == 2
    line = _one_error_line(capsys, "imu")
    assert f"{seq / 'imu.txt'}: exists and was not written by paper-repro" in line and "--force" in line
    assert (seq / "imu.txt").read_text() == recording
    assert main(["imu", str(seq), "--force"]) == 0
    ours = (seq / "imu.txt").read_text()
    assert ours.startswith("# IMU synthesised by paper_repro")
    assert main(["imu", str(seq), "--seed", "3"]) == 0  # the kit's own: replaced without --force
    assert (seq / "imu.txt").read_text() != ours


def test_imu_checks_every_folder_before_writing_any(tmp_path, tum, capsys):
    first = _short_sequence(tum, tmp_path / "a")
    second = _short_sequence(tum, tmp_path / "b")
    (second / "imu.txt").write_text("1.0 0 0 9.81 0 0 0\n")
    assert main(["imu", str(first), str(second)]) == 2
    assert str(second / "imu.txt") in _one_error_line(capsys, "imu")
    assert not (first / "imu.txt").exists()


def test_imu_txt_linked_to_the_ground_truth_is_refused_even_with_force(tmp_path, tum, capsys):
    seq = _short_sequence(tum, tmp_path / "seq")
    before = (seq / "groundtruth.txt").read_bytes()
    (seq / "imu.txt").symlink_to(seq / "groundtruth.txt")
    assert main(["imu", str(seq), "--force"]) == 2
    assert "an input of this command" in _one_error_line(capsys, "imu")
    assert (seq / "groundtruth.txt").read_bytes() == before


def test_model_summary_json_is_refused_before_building(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(paper_repro.cli, "import_tensorflow_quietly", lambda: None)
    experiment = tmp_path / "e.toml"
    experiment.write_text(f'base = "{(REPO / "experiments" / "smoke.toml").as_posix()}"\n')
    before = experiment.read_bytes()
    assert main(["model-summary", "--experiment", str(experiment), "--json", str(experiment), "--force"]) == 2
    assert f"{experiment}: is " in _one_error_line(capsys, "model-summary")
    assert experiment.read_bytes() == before


# --------------------------------------------------------------------------------------------------------
# A full disk: one line naming the path, exit 1, nothing half-written


class _FullDisk:
    """A file whose writes store half the data, then fail as a full disk does (no file name in the error)."""

    def __init__(self, f):
        self.f = f

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.f.close()

    def write(self, data):
        self.f.write(data[: len(data) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.fixture
def fill_disk(monkeypatch):
    """Call it to make every atomic_write_* find the disk full from then on."""
    import paper_repro.atomic

    real_fdopen = os.fdopen

    def fill() -> None:
        monkeypatch.setattr(paper_repro.atomic.os, "fdopen", lambda fd, mode: _FullDisk(real_fdopen(fd, mode)))

    return fill


def test_disk_full_evaluate_json_names_the_file_and_leaves_nothing(tmp_path, tum, capsys, fill_disk):
    gt = str(tum / "fr1_xyz" / "groundtruth.txt")
    fill_disk()
    target = tmp_path / "m.json"
    assert main(["evaluate", gt, gt, "--json", str(target)]) == 1
    assert _one_error_line(capsys, "evaluate").endswith(f"error: {target}: No space left on device")
    assert list(tmp_path.iterdir()) == []  # no temporary, no half file


def test_disk_full_imu_names_the_file_and_leaves_nothing(tmp_path, tum, capsys, fill_disk):
    seq = _short_sequence(tum, tmp_path / "seq")
    fill_disk()
    assert main(["imu", str(seq)]) == 1
    assert _one_error_line(capsys, "imu").endswith(f"error: {seq / 'imu.txt'}: No space left on device")
    assert sorted(p.name for p in seq.iterdir()) == ["groundtruth.txt"]


def test_disk_full_synth_names_the_frame_in_the_output_and_leaves_nothing(tmp_path, tum, capsys, monkeypatch):
    import pathlib

    def full(self, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(pathlib.Path, "write_bytes", full)
    out = tmp_path / "seq"
    argv = ["synth", "--trajectory", str(tum / "fr1_xyz" / "groundtruth.txt"), "--out", str(out), "--camera", "fr1",
            "--start", "11", "--duration", "0.2", "--rate", "10", "--set", "synth.workers=1",
            "--set", f"synth.textures={tum.as_posix()}"]  # fmt: skip
    assert main(argv) == 1
    line = _one_error_line(capsys, "synth")
    assert f"error: {out / 'rgb'}" in line and line.endswith(".png: No space left on device")
    assert list(tmp_path.iterdir()) == []  # no sequence, no .partial, no lock


def test_disk_full_download_names_the_file_and_leaves_no_sequence(tmp_path, tum, capsys, monkeypatch):
    import io
    import tarfile

    import paper_repro.tum.download.archive
    import paper_repro.tum.download.transfer
    from paper_repro.tum.sequences import get_sequence

    info = get_sequence("freiburg1_desk")
    remote = "rgbd/dataset/freiburg1/rgbd_dataset_freiburg1_desk.tgz"
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as t:
        t.add(tum / "fr1_desk_first9", arcname=info.archive_folder)
    mirror = tmp_path / "mirror"
    (mirror / remote).parent.mkdir(parents=True)
    (mirror / remote).write_bytes(buf.getvalue())
    root = tmp_path / "tum"
    argv = ["download", "fr1/desk", "--root", str(root), "--mirror", mirror.as_uri()]

    # Full while fetching: the archive's .part file is named (kept for the resume, hidden under .downloads)
    monkeypatch.setattr(paper_repro.tum.download.transfer, "open", lambda p, m: _FullDisk(open(p, m)), raising=False)
    assert main(argv) == 1
    line = _last_error_line(capsys, "download")
    assert f"error: {root / '.downloads'}" in line and line.endswith(".part: No space left on device")
    assert not (root / info.name).exists()
    monkeypatch.undo()

    # Full while extracting: the sequence folder is named, and no half-extracted folder is left
    def full(src, dst, length=0):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(paper_repro.tum.download.archive.shutil, "copyfileobj", full)
    assert main(argv) == 1
    line = _last_error_line(capsys, "download")
    assert line.endswith(f"error: {root / info.name}: No space left on device"), line
    assert not (root / info.name).exists() and not list(root.glob(".*.partial"))


def test_naming_path_keeps_what_already_names_its_path(tmp_path):
    from paper_repro.atomic import naming_path

    rename = OSError(errno.EXDEV, "Invalid cross-device link", "/a", None, "/b")
    for error, expected in [
        (OSError(errno.ENOSPC, "No space left on device"), (str(tmp_path / "out"), None)),
        (PermissionError(errno.EACCES, "Permission denied", str(tmp_path / ".tmp" / "rgb" / "1.png")),
         (str(tmp_path / "out" / "rgb" / "1.png"), None)),  # inside the temporary: the path it stands for
        (PermissionError(errno.EACCES, "Permission denied", "/elsewhere"), ("/elsewhere", None)),
        (rename, ("/a", "/b")),
        (OSError("could not write x.png"), (None, None)),  # a message of its own
    ]:  # fmt: skip
        with pytest.raises(OSError) as info, naming_path(tmp_path / "out", tmp_path / ".tmp"):
            raise error
        assert (info.value.filename, info.value.filename2) == expected
        assert type(info.value) is type(error)
