"""The embedded default's inputs without ../shared: the kit's copy of the TUM trajectories, the lookup order, the
sha256 pins, fetching them from a server on 127.0.0.1, and the synth stage with no local mirror.

Only the test that compares the kit's copy with ../shared/tum reads ../shared (skipped without it).
"""

from __future__ import annotations

import gzip
import hashlib
import re
import shutil
import threading
from http.server import ThreadingHTTPServer
from pathlib import Path

import pytest

from paper_repro.cli import main
from paper_repro.config import load_experiment
from paper_repro.errors import DownloadError, PaperReproError
from paper_repro.tum.files import read_data_lines, read_groundtruth
from paper_repro.tum.trajectories import (
    FETCHED_DIR,
    KIT_COPY_DIR,
    MIRROR_VARIABLE,
    PINS_FILE,
    InputsError,
    TrajectoryLookup,
    fetch_trajectories,
    read_pins,
)

from .conftest import REPO, TUM
from .test_download import ServerState, _Handler

PROFILES = ("base", "demo", "smoke", "study", "paper")


def _profile_refs(name: str) -> list[str]:
    cfg = load_experiment(REPO / "experiments" / f"{name}.toml")
    return [s.trajectory for s in cfg.synth.sequences if s.trajectory.startswith("tum:")]


def _makefile_refs() -> list[str]:
    return re.findall(r"\btum:fr[123]_[a-z0-9_]+", (REPO / "Makefile").read_text())


def _text(id_: str) -> bytes:
    return gzip.decompress((KIT_COPY_DIR / f"{id_}-groundtruth.txt.gz").read_bytes())


@pytest.fixture
def kit_without_data(tmp_path) -> Path:
    """A kit folder that has the pins but none of the compressed trajectories (a clone without the kit copy)."""
    folder = tmp_path / "kit"
    folder.mkdir()
    shutil.copy(KIT_COPY_DIR / PINS_FILE, folder / PINS_FILE)
    return folder


# --------------------------------------------------------------------------------------------------------
# The kit's copy


def test_every_profile_trajectory_comes_with_the_kit():
    """Every tum: trajectory of every profile and of the Makefile is pinned and in the kit's copy, which holds
    nothing else; each file decompresses to the text its pin names."""
    pins = read_pins()
    refs = {r for name in PROFILES for r in _profile_refs(name)} | set(_makefile_refs())
    assert {r.removeprefix("tum:") for r in refs} == set(pins)
    assert {p.name for p in KIT_COPY_DIR.glob("*.gz")} == {f"{i}-groundtruth.txt.gz" for i in pins}
    for id_, pin in pins.items():
        assert hashlib.sha256(_text(id_)).hexdigest() == pin.sha256, id_
    assert (KIT_COPY_DIR / "LICENSE").read_text().startswith("Attribution 4.0 International")
    readme = (KIT_COPY_DIR / "README.md").read_text()
    assert "CC BY 4.0" in readme and "Sturm" in readme
    assert sum(p.stat().st_size for p in KIT_COPY_DIR.iterdir()) < 4e6  # a few MB
    for name in PROFILES:
        assert not any(
            "shared" in s.trajectory for s in load_experiment(REPO / "experiments" / f"{name}.toml").synth.sequences
        )


@pytest.mark.skipif(not (TUM / "trajectories").is_dir(), reason=f"no local mirror at {TUM}")
def test_kit_copy_is_byte_identical_to_the_local_mirror():
    """What each profile renders along is what ../shared/tum gave before references: the same file, so the same
    rows over every span (and the same sha256 the synth records)."""
    mirror = TrajectoryLookup([TUM])
    kit = TrajectoryLookup([])
    for name in PROFILES:
        cfg = load_experiment(REPO / "experiments" / f"{name}.toml")
        for entry in cfg.synth.sequences:
            if not entry.trajectory.startswith("tum:"):
                continue
            shared, own = mirror.resolve(entry.trajectory), kit.resolve(entry.trajectory)
            assert (shared.origin, own.origin) == ("local mirror", "kit copy")
            assert shared.path.read_bytes() == _text(entry.trajectory.removeprefix("tum:")), entry.name
            t0 = float(read_data_lines(own.path)[0].split()[0]) + entry.start_s
            span = (t0, t0 + entry.duration_s)
            assert read_data_lines(own.path, between_s=span) == read_data_lines(shared.path, between_s=span)
    # The paths the profiles named before are the files these references find in ../shared/tum.
    before = {
        "fr1_xyz": "fr1_xyz/groundtruth.txt",
        "fr2_desk": "fr2_desk/groundtruth.txt",
        "fr1_desk": "fr1_desk_first9/groundtruth.txt",
        "fr1_360": "trajectories/fr1_360-groundtruth.txt",
    }
    for id_, rel in before.items():
        assert mirror.resolve(f"tum:{id_}").path == TUM / rel
        assert kit.reference_for(f"../shared/tum/{rel}") == f"tum:{id_}"


def test_gzip_copy_reads_like_the_text(tmp_path):
    plain = tmp_path / "fr1_xyz.txt"
    plain.write_bytes(_text("fr1_xyz"))
    kit = KIT_COPY_DIR / "fr1_xyz-groundtruth.txt.gz"
    assert read_data_lines(kit) == read_data_lines(plain)
    a, b = read_groundtruth(kit), read_groundtruth(plain)
    assert (a.timestamps_s == b.timestamps_s).all() and (a.poses == b.poses).all()


# --------------------------------------------------------------------------------------------------------
# The lookup order


def _mirror(folder: Path, ids: list[str], layout: str = "trajectories/{id}-groundtruth.txt") -> Path:
    for id_ in ids:
        path = folder / layout.format(id=id_)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(_text(id_))
    return folder


def test_lookup_order_mirror_then_kit_then_fetched(tmp_path, kit_without_data):
    first = _mirror(tmp_path / "first", ["fr1_xyz"])
    second = _mirror(tmp_path / "second", ["fr1_xyz", "fr1_desk"], "{id}/groundtruth.txt")
    fetched = _mirror(tmp_path / "fetched", ["fr1_desk", "fr2_desk"], "{id}-groundtruth.txt")
    lookup = TrajectoryLookup([first, second], fetched_dir=fetched)
    assert lookup.resolve("tum:fr1_xyz").path == first / "trajectories/fr1_xyz-groundtruth.txt"
    assert lookup.resolve("tum:fr1_desk").path == second / "fr1_desk/groundtruth.txt"
    assert lookup.resolve("tum:fr2_desk").origin == "kit copy"  # before the fetched one
    resolved = lookup.resolve("tum:fr2_desk")
    assert resolved.pinned and resolved.path == KIT_COPY_DIR / "fr2_desk-groundtruth.txt.gz"
    assert re.fullmatch(r"trajectory fr2_desk: kit copy \S*paper_repro/inputs/tum_trajectories/fr2_desk-groundtruth"
                        r"\.txt\.gz \(sha256 ok\)", resolved.describe())  # fmt: skip
    without_kit = TrajectoryLookup([], kit_dir=kit_without_data, fetched_dir=fetched)
    assert without_kit.resolve("tum:fr2_desk").origin == "fetched"
    # A path is read as given, its sha256 recorded, nothing pinned.
    path = without_kit.resolve(fetched / "fr2_desk-groundtruth.txt")
    assert (path.origin, path.pinned, path.sha256) == ("file", False, read_pins()["fr2_desk"].sha256)
    assert "not pinned" in path.describe()


@pytest.mark.parametrize(
    "layout",
    [
        "trajectories/{id}-groundtruth.txt",
        "{id}/groundtruth.txt",
        "{id}-groundtruth.txt",
        "rgbd_dataset_freiburg1_desk-groundtruth.txt",
        "freiburg1/rgbd_dataset_freiburg1_desk-groundtruth.txt",
        "freiburg1_desk/groundtruth.txt",
        "rgbd_dataset_freiburg1_desk/groundtruth.txt",
        "fr1_desk_first9/groundtruth.txt",
    ],
)
def test_mirror_layouts(tmp_path, kit_without_data, layout):
    mirror = _mirror(tmp_path / "m", ["fr1_desk"], layout)
    resolved = TrajectoryLookup([mirror], kit_dir=kit_without_data).resolve("tum:fr1_desk")
    assert resolved.path == mirror / layout.format(id="fr1_desk") and resolved.origin == "local mirror"


def test_environment_variable(tmp_path):
    mirror = _mirror(tmp_path / "m", ["fr1_xyz"])
    default = TrajectoryLookup.from_environment({})
    assert [m.as_posix() for m in default.mirrors] == ["../shared/tum"] and default.mirror_label == "local mirror"
    chosen = TrajectoryLookup.from_environment({MIRROR_VARIABLE: f"{tmp_path / 'none'}:{mirror}"})
    assert chosen.mirrors == (tmp_path / "none", mirror)  # replaces ../shared/tum
    resolved = chosen.resolve("tum:fr1_xyz")
    assert resolved.origin == MIRROR_VARIABLE and resolved.describe().startswith(
        f"trajectory fr1_xyz: {MIRROR_VARIABLE} {mirror.as_posix()}/trajectories/"
    )
    assert TrajectoryLookup.from_environment({MIRROR_VARIABLE: ""}).mirrors == ()  # no mirror at all
    assert TrajectoryLookup.from_environment({MIRROR_VARIABLE: str(tmp_path)}).resolve("tum:fr1_xyz").origin == (
        "kit copy"
    )


def test_each_reference_is_resolved_and_hashed_once(tmp_path):
    lookup = TrajectoryLookup([])
    first = lookup.resolve("tum:fr2_xyz")
    assert lookup.resolve("tum:fr2_xyz") is first
    assert lookup.resolve_all(["tum:fr2_xyz", "tum:fr1_xyz", "tum:fr2_xyz"])[0] is first


# --------------------------------------------------------------------------------------------------------
# The pins


def test_tampered_kit_copy_is_a_clear_error(tmp_path):
    kit = tmp_path / "kit"
    shutil.copytree(KIT_COPY_DIR, kit)
    text = _text("fr1_xyz")
    lines = text.split(b"\n")
    lines[10] = lines[10][:-1] + (b"1" if lines[10].endswith(b"0") else b"0")  # one digit of one pose
    changed = b"\n".join(lines)
    assert changed != text and len(changed) == len(text)
    (kit / "fr1_xyz-groundtruth.txt.gz").write_bytes(gzip.compress(changed, mtime=0))
    with pytest.raises(InputsError, match=r"kit copy, for tum:fr1_xyz\): its text has sha256 [0-9a-f]{64}, not "):
        TrajectoryLookup([], kit_dir=kit).resolve("tum:fr1_xyz")
    with pytest.raises(InputsError, match="git checkout -- paper_repro/inputs"):
        TrajectoryLookup([], kit_dir=kit).resolve("tum:fr1_xyz")
    (kit / "fr1_desk-groundtruth.txt.gz").write_bytes((kit / "fr1_desk-groundtruth.txt.gz").read_bytes()[:1000])
    with pytest.raises(PaperReproError, match="fr1_desk-groundtruth.txt.gz: not a readable gzip file"):
        TrajectoryLookup([], kit_dir=kit).resolve("tum:fr1_desk")
    (kit / PINS_FILE).write_text("not a sum\n")
    with pytest.raises(PaperReproError, match=r"SHA256SUMS:1: expected '<64 hex digits>"):
        TrajectoryLookup([], kit_dir=kit).resolve("tum:fr2_desk")


def test_a_mirror_file_that_differs_is_an_error_not_a_fallback(tmp_path):
    mirror = tmp_path / "m"
    (mirror / "fr2_desk").mkdir(parents=True)
    (mirror / "fr2_desk" / "groundtruth.txt").write_bytes(_text("fr2_desk")[:-200])  # trimmed
    with pytest.raises(InputsError, match=r"m/fr2_desk/groundtruth.txt \(local mirror, for tum:fr2_desk\)"):
        TrajectoryLookup([mirror]).resolve("tum:fr2_desk")


def test_missing_everywhere_and_unknown_references(tmp_path, kit_without_data):
    lookup = TrajectoryLookup([tmp_path / "empty"], kit_dir=kit_without_data, fetched_dir=tmp_path / "fetched")
    with pytest.raises(InputsError) as info:
        lookup.resolve("tum:fr1_room")
    message = str(info.value)
    assert message.startswith("tum:fr1_room: TUM's freiburg1_room ground truth was not found (looked in: local mirror")
    assert "make fetch-inputs" in message and MIRROR_VARIABLE in message and "\n" not in message
    with pytest.raises(InputsError, match=r"unknown TUM trajectory 'tum:fr9_moon'; expected one of: tum:fr1_360, "):
        lookup.resolve("tum:fr9_moon")


# --------------------------------------------------------------------------------------------------------
# The synth stage with no local mirror


def _tiny_profile(tmp_path: Path) -> Path:
    """The smoke profile with three 0.6 s sequences along its three real trajectories (6 frames each)."""
    smoke = load_experiment(REPO / "experiments" / "smoke.toml")
    lines = [
        f'base = "{(REPO / "experiments" / "smoke.toml").as_posix()}"',
        "[data]",
        f'root = "{(tmp_path / "data").as_posix()}"',
        "[synth]",
        f'root = "{(tmp_path / "data").as_posix()}"',
        "workers = 1",
    ]
    for s in smoke.synth.sequences:
        lines += [
            "[[synth.sequences]]",
            f'name = "{s.name}"',
            f'trajectory = "{s.trajectory}"',
            f'camera = "{s.camera}"',
            f"start_s = {s.start_s}",
            "duration_s = 0.6",
            f'role = "{s.role}"',
        ]
    profile = tmp_path / "tiny.toml"
    profile.write_text("\n".join(lines) + "\n")
    return profile


def test_smoke_synth_stage_with_shared_hidden(tmp_path, monkeypatch, capsys):
    """paper-repro prepare on the smoke profile's trajectories with PAPER_REPRO_TUM_MIRROR an empty folder: one
    line per input names the kit's copy, and the sequences carry the reference, not a path."""
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.setenv(MIRROR_VARIABLE, str(empty))
    monkeypatch.chdir(tmp_path)  # no ../shared from here either
    profile = _tiny_profile(tmp_path)
    assert main(["prepare", "--experiment", str(profile)]) == 0
    out = capsys.readouterr().out.splitlines()
    inputs = [line for line in out if line.startswith("trajectory ")]
    assert [line.split(":")[0] for line in inputs] == [
        "trajectory fr1_xyz",
        "trajectory fr1_desk",
        "trajectory fr2_desk",
    ]
    assert all(" kit copy " in line and line.endswith("-groundtruth.txt.gz (sha256 ok)") for line in inputs)
    assert out.index(inputs[-1]) < min(i for i, line in enumerate(out) if "frames in" in line)  # inputs first
    gt = (tmp_path / "data" / "smoke_fr2_desk" / "groundtruth.txt").read_text().splitlines()
    assert gt[1] == "# file: 'tum:fr2_desk' (its rows over the span rendered by paper_repro synth)"
    rows = read_data_lines(KIT_COPY_DIR / "fr2_desk-groundtruth.txt.gz")
    assert set(gt[3:]) <= set(rows) and len(gt[3:]) > 50  # the real rows, verbatim
    assert (tmp_path / "data" / "smoke_fr2_desk" / "imu.txt").is_file()


def test_demo_and_study_inputs_with_shared_hidden(tmp_path, monkeypatch, capsys):
    """The demo's and study's first step, their inputs, resolve from the kit's copy alone."""
    monkeypatch.setenv(MIRROR_VARIABLE, "")
    for name in ("demo", "study"):
        assert main(["inputs", "--experiment", str(REPO / "experiments" / f"{name}.toml")]) == 0
        lines = capsys.readouterr().out.splitlines()
        assert len(lines) == len(set(_profile_refs(name))) and all(" kit copy " in line for line in lines)


def test_offline_without_the_inputs_one_error_exit_2_nothing_written(tmp_path, monkeypatch, capsys, kit_without_data):
    monkeypatch.setenv(MIRROR_VARIABLE, str(tmp_path / "empty"))
    monkeypatch.chdir(tmp_path)
    import paper_repro.cli.data as cli_data

    monkeypatch.setattr(
        cli_data, "trajectory_lookup", lambda: TrajectoryLookup([tmp_path / "empty"], kit_dir=kit_without_data)
    )
    profile = _tiny_profile(tmp_path)
    for command in ("prepare", "synth"):
        assert main([command, "--experiment", str(profile)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"paper-repro {command}: error: tum:fr1_xyz: ")
        assert "make fetch-inputs" in err[0]
        assert not (tmp_path / "data").exists() and not (tmp_path / FETCHED_DIR).exists()
    args = ["synth", "--trajectory", "tum:fr1_room", "--out", str(tmp_path / "one"), "--camera", "fr1"]
    assert main(args) == 2
    assert "tum:fr1_room: TUM's freiburg1_room ground truth was not found" in capsys.readouterr().err
    assert not (tmp_path / "one").exists()


def test_committed_demo_check_with_shared_hidden(monkeypatch, capsys):
    """The committed results name ../shared/tum paths (recorded before references): read through the lookup, the
    kit's copy gives the same rows."""
    monkeypatch.setenv(MIRROR_VARIABLE, "")
    monkeypatch.chdir(REPO)
    assert main(["check", "--experiment", "experiments/demo.toml", "--committed"]) == 0
    assert "passed" in capsys.readouterr().out


# --------------------------------------------------------------------------------------------------------
# Fetching from a server on 127.0.0.1


@pytest.fixture
def tum_server():
    """TUM's server as it serves ground truth: /rgbd/dataset/freiburgN/rgbd_dataset_<sequence>-groundtruth.txt."""
    pins = read_pins()
    files = {
        f"/rgbd/dataset/{p.sequence.split('_', 1)[0]}/{p.tum_file_name}": _text(p.id)
        for p in (pins["fr1_xyz"], pins["fr2_desk"])
    }
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    httpd.daemon_threads = True
    httpd.state = ServerState(files=files)
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    thread.start()
    httpd.state.url = f"http://127.0.0.1:{httpd.server_address[1]}"
    yield httpd.state
    httpd.shutdown()
    httpd.server_close()


def test_fetch_verifies_resumes_and_feeds_the_lookup(tum_server, tmp_path, kit_without_data):
    pins = read_pins()
    root = tmp_path / "fetched"
    tum_server.drops = 1  # the first response stops half-way: resumed with a Range request
    results = fetch_trajectories([pins["fr2_desk"]], root, host=tum_server.url, timeout_s=5, progress=None)
    assert results[0].fetched_bytes == len(_text("fr2_desk"))
    assert any(r is not None and r.startswith("bytes=") for _, r in tum_server.requests)
    assert (root / "fr2_desk-groundtruth.txt").read_bytes() == _text("fr2_desk")
    assert not (root / ".downloads").exists()
    n = len(tum_server.requests)
    assert fetch_trajectories([pins["fr2_desk"]], root, host=tum_server.url, progress=None)[0].fetched_bytes == 0
    assert len(tum_server.requests) == n  # a verified copy is kept, not fetched again
    resolved = TrajectoryLookup([], kit_dir=kit_without_data, fetched_dir=root).resolve("tum:fr2_desk")
    assert resolved.origin == "fetched" and resolved.pinned


def test_fetch_refuses_what_differs_from_the_pin(tum_server, tmp_path):
    pins = read_pins()
    path = next(p for p in tum_server.files if "freiburg1_xyz" in p)
    tum_server.files[path] = tum_server.files[path].replace(b"1.3563", b"1.3564", 1)
    with pytest.raises(DownloadError, match=r"fr1_xyz: http://127\.0\.0\.1:\d+/rgbd/dataset/freiburg1/rgbd_dataset_"):
        fetch_trajectories([pins["fr1_xyz"]], tmp_path / "f", host=tum_server.url, timeout_s=5, progress=None)
    assert not (tmp_path / "f" / "fr1_xyz-groundtruth.txt").exists()
    assert not list((tmp_path / "f").rglob("*.part"))
    with pytest.raises(DownloadError, match="HTTP 404"):
        fetch_trajectories([pins["fr1_room"]], tmp_path / "f", host=tum_server.url, timeout_s=5, progress=None)


def test_make_fetch_inputs_command(tum_server, tmp_path, monkeypatch, capsys):
    """paper-repro inputs --fetch (make fetch-inputs) for one experiment, then where each input comes from."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(MIRROR_VARIABLE, "")
    profile = tmp_path / "two.toml"
    profile.write_text(
        f'base = "{(REPO / "experiments" / "smoke.toml").as_posix()}"\n'
        '[[synth.sequences]]\nname = "a"\ntrajectory = "tum:fr1_xyz"\ncamera = "fr1"\nstart_s = 11.0\n'
        'duration_s = 1.0\nrole = "train"\n'
        '[[synth.sequences]]\nname = "b"\ntrajectory = "tum:fr2_desk"\ncamera = "fr2"\nstart_s = 52.0\n'
        'duration_s = 1.0\nrole = "test"\n'
    )
    args = ["inputs", "--fetch", "--mirror", tum_server.url, "--timeout", "5", "--experiment", str(profile)]
    assert main(args) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("fr1_xyz: fetched 0.20 MB, sha256 ok -> data/inputs/tum/fr1_xyz-groundtruth.txt")
    assert out[2:] == [
        f"trajectory fr1_xyz: kit copy {(KIT_COPY_DIR / 'fr1_xyz-groundtruth.txt.gz').as_posix()} (sha256 ok)",
        f"trajectory fr2_desk: kit copy {(KIT_COPY_DIR / 'fr2_desk-groundtruth.txt.gz').as_posix()} (sha256 ok)",
    ]
    assert (tmp_path / FETCHED_DIR / "fr2_desk-groundtruth.txt").read_bytes() == _text("fr2_desk")
    assert main(["inputs", "--fetch", "--mirror", "http://127.0.0.1:9/", "--timeout", "1"]) == 2  # all pins
    assert "cannot reach" in capsys.readouterr().err


def test_ci_runs_the_reproduction_check_with_shared_hidden():
    """.ci/run: the smoke pipeline and the committed checks with PAPER_REPRO_TUM_MIRROR an empty folder (no
    ../shared), after the demo's and study's inputs (make reproduce-check's first step)."""
    ci = (REPO / ".ci" / "run").read_text()
    assert re.search(r"^no_mirror=\$\(mktemp -d\)$", ci, re.M)
    assert re.search(r'^PAPER_REPRO_TUM_MIRROR="\$no_mirror" make reproduce-check$', ci, re.M)
    makefile = (REPO / "Makefile").read_text()
    target = makefile[makefile.index("\nreproduce-check:") :].split("\n\n")[0]
    assert "inputs --experiment experiments/demo.toml --experiment experiments/study.toml" in target
    assert target.index("inputs --experiment") < target.index("pipeline EXP=smoke")
