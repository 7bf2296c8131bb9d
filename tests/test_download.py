"""Downloads against a real threaded HTTP server on 127.0.0.1 (with Range support) started by the test.

The server serves archives built here, in TUM's layout, from the real files of ../shared/tum/fr1_desk_first9/.
"""

from __future__ import annotations

import dataclasses
import gzip
import hashlib
import io
import re
import socket
import tarfile
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from paper_repro.cli import main
from paper_repro.errors import DownloadError, InputFileError, PaperReproError
from paper_repro.tum.download import check_archive, download_sequence, read_checksums, record_checksum
from paper_repro.tum.files import read_frame_list, read_groundtruth
from paper_repro.tum.images import load_depth, load_rgb
from paper_repro.tum.layout import sequence_dir
from paper_repro.tum.sequences import PAPER_SEQUENCES, get_sequence

INFO = get_sequence("freiburg1_desk")
TOP = INFO.archive_folder
PATH = "/rgbd/dataset/freiburg1/rgbd_dataset_freiburg1_desk.tgz"


# --------------------------------------------------------------------------------------------------------
# Archives


def _tar_gz(add) -> bytes:
    buf = io.BytesIO()
    # compresslevel 1: the PNGs do not compress anyway, and the tests stay fast.
    with gzip.GzipFile(fileobj=buf, mode="wb", compresslevel=1, mtime=0) as gz, tarfile.open(fileobj=gz, mode="w") as t:
        add(t)
    return buf.getvalue()


def _add_bytes(t: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size = len(data)
    t.addfile(info, io.BytesIO(data))


def _source_files(source: Path) -> dict[str, bytes]:
    return {p.relative_to(source).as_posix(): p.read_bytes() for p in sorted(source.rglob("*")) if p.is_file()}


@pytest.fixture(scope="session")
def source(tum) -> Path:
    return tum / "fr1_desk_first9"


@pytest.fixture(scope="session")
def archive(source) -> bytes:
    """rgbd_dataset_freiburg1_desk.tgz as TUM packs it: one top folder holding the sequence."""
    return _tar_gz(lambda t: t.add(source, arcname=TOP))


def _tiny_archive(extra=None, top: str = TOP, skip: str = "") -> bytes:
    """A small archive with the required entries (dummy contents) plus whatever ``extra`` adds."""

    def add(t):
        for name in ("rgb.txt", "depth.txt", "groundtruth.txt", "rgb/a.png", "depth/a.png"):
            if name != skip:
                _add_bytes(t, f"{top}/{name}", b"x\n")
        if extra is not None:
            extra(t)

    return _tar_gz(add)


# --------------------------------------------------------------------------------------------------------
# The server


@dataclasses.dataclass
class ServerState:
    files: dict[str, bytes]
    requests: list[tuple[str, str | None]] = dataclasses.field(default_factory=list)
    drops: int = 0  # drop this many responses half-way through the file
    ignore_range: bool = False  # answer 200 with the whole file to a Range request
    stall: threading.Event | None = None  # hold every request until this is set
    no_length: bool = False  # send no Content-Length (the body ends when the connection closes)
    gate: threading.Event | None = None  # hold every request until this is set, then answer it


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"

    def log_message(self, *args) -> None:  # keep pytest's output clean
        pass

    def do_GET(self) -> None:
        state: ServerState = self.server.state
        rng = self.headers.get("Range")
        state.requests.append((self.path, rng))
        if state.stall is not None:
            state.stall.wait(10)
            return
        if state.gate is not None:
            state.gate.wait(20)
        data = state.files.get(self.path)
        if data is None:
            self.send_error(404, "Not Found")
            return
        start = 0
        if rng is not None and not state.ignore_range:
            m = re.fullmatch(r"bytes=(\d+)-", rng)
            assert m, rng
            start = int(m.group(1))
            if start >= len(data):
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{len(data)}")
                self.send_header("Content-Length", "0")
                self.send_header("Connection", "close")
                self.end_headers()
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        if not state.no_length:
            self.send_header("Content-Length", str(len(data) - start))
        self.send_header("Content-Type", "application/x-gzip")
        self.send_header("Connection", "close")
        self.end_headers()
        end = len(data)
        if state.drops > 0:
            state.drops -= 1
            end = max(len(data) // 2, start + 1)
        self.wfile.write(data[start:end])
        self.wfile.flush()
        self.close_connection = True


@pytest.fixture
def server(archive):
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    httpd.daemon_threads = True
    httpd.state = ServerState(files={PATH: archive})
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    thread.start()
    httpd.state.url = f"http://127.0.0.1:{httpd.server_address[1]}"
    yield httpd.state
    for event in (httpd.state.stall, httpd.state.gate):
        if event is not None:
            event.set()
    httpd.shutdown()
    httpd.server_close()


def _download(server, root, **kwargs):
    kwargs.setdefault("timeout_s", 5.0)
    kwargs.setdefault("progress", io.StringIO())
    return download_sequence(kwargs.pop("info", INFO), root, host=server.url, **kwargs)


def _assert_identical(folder: Path, source: Path) -> None:
    assert _source_files(folder) == _source_files(source)


def _assert_nothing_extracted(root: Path) -> None:
    """No sequence folder, no half-extracted folder, no archive that looks complete."""
    assert not (root / INFO.name).exists()
    assert not [p.name for p in root.glob(".*.partial")]
    assert not list(root.glob(f"{DOWNLOADS}/*.tgz"))
    with pytest.raises(PaperReproError, match="not found"):
        sequence_dir(root, INFO.name)


DOWNLOADS = ".downloads"


# --------------------------------------------------------------------------------------------------------
# Must show


def test_full_download_loads_and_is_byte_identical(server, source, archive, tmp_path):
    root = tmp_path / "tum"
    progress = io.StringIO()
    result = _download(server, root, progress=progress)

    folder = sequence_dir(root, INFO.name)
    assert result.folder == folder == root / INFO.name
    assert not result.already_complete
    assert result.fetched_bytes == len(archive)
    _assert_identical(folder, source)

    rgb = read_frame_list(folder / "rgb.txt")
    depth = read_frame_list(folder / "depth.txt")
    assert len(rgb) == len(depth) == 9
    assert load_rgb(folder / rgb.files[0]).shape == (480, 640, 3)
    depth_m = load_depth(folder / depth.files[-1])
    assert depth_m.shape == (480, 640) and 0.1 < float(np.median(depth_m[depth_m > 0])) < 10.0
    assert len(read_groundtruth(folder / "groundtruth.txt")) > 2000

    digest = hashlib.sha256(archive).hexdigest()
    assert result.sha256 == digest
    assert (root / "SHA256SUMS").read_text() == f"{digest}  {TOP}.tgz\n"
    assert not (root / DOWNLOADS).exists()  # archive deleted, empty folder removed
    assert server.requests == [(PATH, None)]
    # Not a terminal: plain lines, the last one at 100 % with a rate.
    bar = [line for line in progress.getvalue().splitlines() if "%" in line]
    assert bar and "100%" in bar[-1] and "MB/s" in bar[-1] and "\r" not in progress.getvalue()


def test_dropped_connection_resumes_on_the_next_run(server, source, archive, tmp_path):
    root = tmp_path / "tum"
    server.drops = 1
    with pytest.raises(
        DownloadError, match=rf"connection to .*{PATH} lost after {len(archive) // 2} of {len(archive)}"
    ):
        _download(server, root, attempts=1)
    partial = root / DOWNLOADS / f"{TOP}.tgz.part"
    assert partial.stat().st_size == len(archive) // 2
    _assert_nothing_extracted(root)

    result = _download(server, root)
    assert server.requests == [(PATH, None), (PATH, f"bytes={len(archive) // 2}-")]
    assert result.fetched_bytes == len(archive) - len(archive) // 2
    assert result.sha256 == hashlib.sha256(archive).hexdigest()
    _assert_identical(sequence_dir(root, INFO.name), source)
    assert not partial.exists()


def test_dropped_connection_resumes_within_one_run(server, source, archive, tmp_path):
    server.drops = 1
    progress = io.StringIO()
    _download(server, tmp_path, progress=progress)
    assert [r for _, r in server.requests] == [None, f"bytes={len(archive) // 2}-"]
    assert "resuming" in progress.getvalue()
    _assert_identical(tmp_path / INFO.name, source)


def test_server_answering_200_to_a_range_request_restarts(server, source, archive, tmp_path):
    server.drops, server.ignore_range = 1, True
    with pytest.raises(DownloadError, match="run again to resume"):
        _download(server, tmp_path, attempts=1)
    progress = io.StringIO()
    result = _download(server, tmp_path, progress=progress)
    assert server.requests[1] == (PATH, f"bytes={len(archive) // 2}-")
    assert "starting over" in progress.getvalue()
    assert result.fetched_bytes == len(archive)
    _assert_identical(tmp_path / INFO.name, source)


def test_partial_file_already_whole_is_not_downloaded_again(server, source, archive, tmp_path):
    (tmp_path / DOWNLOADS).mkdir()
    (tmp_path / DOWNLOADS / f"{TOP}.tgz.part").write_bytes(archive)
    result = _download(server, tmp_path)  # the server answers 416 to a range past the end
    assert result.fetched_bytes == 0 and server.requests == [(PATH, f"bytes={len(archive)}-")]
    _assert_identical(tmp_path / INFO.name, source)


def _corrupted(data: bytes) -> bytes:
    # The PNGs are stored, not compressed, so flipped bytes inflate fine: only gzip's CRC catches them.
    b = bytearray(data)
    for i in range(len(b) // 2, len(b) // 2 + 16):
        b[i] ^= 0xFF
    return bytes(b)


def _add_link(t):
    info = tarfile.TarInfo(f"{TOP}/rgb/b.png")
    info.type, info.linkname = tarfile.SYMTYPE, "/etc/passwd"
    t.addfile(info)


def _add_device(t):
    info = tarfile.TarInfo(f"{TOP}/depth/null")
    info.type, info.devmajor, info.devminor = tarfile.CHRTYPE, 1, 3
    t.addfile(info)


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (_corrupted, r"not a complete gzip tar archive \(CRC check failed"),
        (lambda a: a[: len(a) * 2 // 3], r"not a complete gzip tar archive \(Compressed file ended"),
        (lambda a: b"<html>moved</html>\n", r"not a complete gzip tar archive \(Not a gzipped file"),
        (
            lambda a: _tiny_archive(lambda t: _add_bytes(t, f"{TOP}/../evil.txt", b"x")),
            rf"member '{TOP}/../evil.txt' has a '\.\.' component; refusing to extract",
        ),
        (
            lambda a: _tiny_archive(lambda t: _add_bytes(t, "/tmp/evil.txt", b"x")),
            r"member '/tmp/evil.txt' has an absolute path",
        ),
        (lambda a: _tiny_archive(_add_link), r"member '.*/rgb/b.png' is a link \(to '/etc/passwd'\)"),
        (lambda a: _tiny_archive(_add_device), r"member '.*/depth/null' is a device or FIFO"),
        (lambda a: _tiny_archive(top="rgbd_dataset_freiburg1_xyz"), rf"outside the expected top folder {TOP}/"),
        (lambda a: _tiny_archive(skip="groundtruth.txt"), r"lacks rgbd_dataset_freiburg1_desk/\{groundtruth.txt\}"),
    ],
    ids=["corrupted", "truncated", "not-gzip", "dotdot", "absolute", "symlink", "device", "wrong-top", "no-gt"],
)
def test_bad_archive_is_refused_and_nothing_is_extracted(server, archive, tmp_path, make, expected):
    root = tmp_path / "data" / "tum"
    server.files[PATH] = make(archive)
    with pytest.raises(DownloadError, match=expected) as e:
        _download(server, root)
    assert str(e.value).startswith(str(root / DOWNLOADS / f"{TOP}.tgz"))
    assert "the archive was deleted; run again" in str(e.value)
    _assert_nothing_extracted(root)
    assert not (root / "SHA256SUMS").exists()  # a bad archive's sum is never recorded
    assert not list(tmp_path.rglob("evil.txt"))


def test_unreachable_host_one_line_per_sequence_exit_2(tmp_path, capsys):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    root = tmp_path / "tum"
    host = f"http://127.0.0.1:{port}"
    code = main(["download", "fr1/desk", "freiburg1_room", "--root", str(root), "--mirror", host, "--timeout", "2"])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 2
    for line, info in zip(lines, [INFO, get_sequence("fr1/room")], strict=True):
        assert (
            line
            == f"paper-repro download: error: {info.name}: cannot reach {info.archive_url(host)}: Connection refused"
        )
    assert not root.exists() or not list(root.iterdir())  # .downloads/ is not left behind empty


def test_second_run_is_a_no_op(server, source, tmp_path, capsys):
    args = ["download", "fr1/desk", "--root", str(tmp_path), "--mirror", server.url, "--timeout", "5"]
    assert main(args) == 0
    first = capsys.readouterr()
    assert "freiburg1_desk: downloaded" in first.out and "100%" in first.err
    assert len(server.requests) == 1
    assert main(args) == 0
    second = capsys.readouterr()
    assert len(server.requests) == 1  # nothing asked of the server
    assert second.out == f"freiburg1_desk: already complete in {tmp_path / INFO.name}; nothing downloaded\n"
    assert second.err == ""
    _assert_identical(tmp_path / INFO.name, source)


def test_sha256sums_mismatch_is_refused(server, archive, tmp_path):
    sums = tmp_path / "SHA256SUMS"
    sums.write_text(f"# pinned by hand\n{'0' * 64}  {TOP}.tgz\n")
    with pytest.raises(
        DownloadError, match=rf"sha256 {hashlib.sha256(archive).hexdigest()} does not match 0+ recorded"
    ):
        _download(server, tmp_path)
    _assert_nothing_extracted(tmp_path)
    assert sums.read_text() == f"# pinned by hand\n{'0' * 64}  {TOP}.tgz\n"


def test_sha256sums_match_is_accepted_and_kept(server, archive, tmp_path):
    digest = hashlib.sha256(archive).hexdigest()
    other = f"{'1' * 64}  rgbd_dataset_freiburg1_room.tgz\n"
    (tmp_path / "SHA256SUMS").write_text(other + f"{digest} *{TOP}.tgz")
    _download(server, tmp_path)
    assert read_checksums(tmp_path / "SHA256SUMS") == {
        "rgbd_dataset_freiburg1_room.tgz": "1" * 64,
        f"{TOP}.tgz": digest,
    }
    assert (tmp_path / "SHA256SUMS").read_text() == other + f"{digest} *{TOP}.tgz"  # unchanged


def test_registry_checksum_is_verified_before_extraction(server, archive, tmp_path):
    wrong = dataclasses.replace(INFO, sha256="f" * 64)
    with pytest.raises(DownloadError, match="does not match f+ pinned in the registry"):
        _download(server, tmp_path, info=wrong)
    _assert_nothing_extracted(tmp_path)
    pinned = dataclasses.replace(INFO, sha256=hashlib.sha256(archive).hexdigest().upper())
    assert _download(server, tmp_path, info=pinned).folder == tmp_path / INFO.name


# --------------------------------------------------------------------------------------------------------
# Edges


def test_keep_archive_then_reuse_it_without_the_network(server, source, tmp_path):
    _download(server, tmp_path, keep_archive=True)
    kept = tmp_path / DOWNLOADS / f"{TOP}.tgz"
    assert kept.is_file()
    import shutil

    shutil.rmtree(tmp_path / INFO.name)
    result = _download(server, tmp_path)
    assert result.fetched_bytes == 0 and len(server.requests) == 1
    assert not kept.exists()
    _assert_identical(tmp_path / INFO.name, source)


def _stored_archive(marker: bytes) -> bytes:
    """A valid TUM archive, gzip without compression, whose length does not depend on ``marker`` (4 bytes)."""
    buf = io.BytesIO()
    with gzip.GzipFile(fileobj=buf, mode="wb", compresslevel=0, mtime=0) as gz, tarfile.open(fileobj=gz, mode="w") as t:
        for name in ("rgb.txt", "depth.txt", "groundtruth.txt", "rgb/a.png", "depth/a.png"):
            _add_bytes(t, f"{TOP}/{name}", b"# " + marker + b"\n")
    return buf.getvalue()


@pytest.mark.parametrize("pinned", ["SHA256SUMS", "registry"])
def test_an_archive_already_in_place_is_verified_before_it_is_used(server, source, archive, tmp_path, pinned):
    """A kept archive that changed since its first download (another valid TUM archive: only its sha256 tells) is
    refused, deleted and nothing extracted; the next run fetches and extracts the real one."""
    info = INFO
    if pinned == "registry":
        info = dataclasses.replace(INFO, sha256=hashlib.sha256(archive).hexdigest())
    _download(server, tmp_path, info=info, keep_archive=True)
    if pinned == "registry":
        (tmp_path / "SHA256SUMS").unlink()
    import shutil

    shutil.rmtree(tmp_path / INFO.name)
    kept = tmp_path / DOWNLOADS / f"{TOP}.tgz"
    kept.write_bytes(_tiny_archive())
    with pytest.raises(
        DownloadError, match=rf"{re.escape(str(kept))}: sha256 {hashlib.sha256(_tiny_archive()).hexdigest()} does not"
    ):
        _download(server, tmp_path, info=info)
    _assert_nothing_extracted(tmp_path)
    assert len(server.requests) == 1
    result = _download(server, tmp_path, info=info)
    assert result.fetched_bytes == len(archive) and len(server.requests) == 2
    _assert_identical(tmp_path / INFO.name, source)


def test_a_whole_partial_file_of_other_bytes_is_refused_on_resume(server, tmp_path):
    """A ``.part`` file as long as the archive (the server answers 416 to its resume) but of other bytes: refused by
    the recorded sha256, deleted, and the next run downloads the archive afresh."""
    good, other = _stored_archive(b"good"), _stored_archive(b"evil")
    assert len(good) == len(other) and good != other
    server.files[PATH] = good
    (tmp_path / "SHA256SUMS").write_text(f"{hashlib.sha256(good).hexdigest()}  {TOP}.tgz\n")
    (tmp_path / DOWNLOADS).mkdir()
    (tmp_path / DOWNLOADS / f"{TOP}.tgz.part").write_bytes(other)
    with pytest.raises(DownloadError, match=rf"sha256 {hashlib.sha256(other).hexdigest()} does not match"):
        _download(server, tmp_path)
    assert server.requests == [(PATH, f"bytes={len(good)}-")]  # nothing came: the file was taken as whole
    _assert_nothing_extracted(tmp_path)
    result = _download(server, tmp_path)
    assert result.fetched_bytes == len(good) and server.requests[-1] == (PATH, None)
    assert (tmp_path / INFO.name / "rgb.txt").read_bytes() == b"# good\n"


def test_incomplete_existing_folder_is_left_alone(server, tmp_path):
    (tmp_path / INFO.name / "rgb").mkdir(parents=True)
    for f in ("rgb.txt", "depth.txt", "groundtruth.txt"):
        (tmp_path / INFO.name / f).write_text("")
    with pytest.raises(DownloadError, match=r"missing depth/\); move it away to download freiburg1_desk afresh"):
        _download(server, tmp_path)
    assert server.requests == []


def test_http_error_names_the_url(server, tmp_path):
    with pytest.raises(DownloadError, match=rf"freiburg1_room: {server.url}/\S+room.tgz: the server answered HTTP 404"):
        _download(server, tmp_path, info=get_sequence("fr1/room"))


def test_stalled_server_times_out(server, tmp_path):
    server.stall = threading.Event()
    with pytest.raises(DownloadError, match=rf"cannot reach {server.url}\S+: timed out"):
        _download(server, tmp_path, timeout_s=0.3)
    _assert_nothing_extracted(tmp_path)


def test_file_mirror_for_a_local_copy(archive, source, tmp_path):
    mirror = tmp_path / "mirror"
    (mirror / PATH.lstrip("/")).parent.mkdir(parents=True)
    (mirror / PATH.lstrip("/")).write_bytes(archive)
    result = download_sequence(INFO, tmp_path / "tum", host=mirror.as_uri())
    _assert_identical(result.folder, source)


def test_progress_redraws_in_place_on_a_terminal(server, tmp_path):
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    term = Terminal()
    _download(server, tmp_path, progress=term)
    text = term.getvalue()
    assert "\r" in text and re.search(r"\r\S+  \[#{20}\] 100%  [\d.]+/[\d.]+ MB  [\d.]+ MB/s  ETA 0:00:00 *\n", text)


def test_checksums_file_errors_name_the_line(tmp_path):
    sums = tmp_path / "SHA256SUMS"
    sums.write_text(f"{'a' * 64}  x.tgz\nnot a checksum\n")
    with pytest.raises(InputFileError, match=r"SHA256SUMS:2: expected '<64 hex digits>  <archive name>'"):
        read_checksums(sums)
    sums.write_text(f"{'a' * 64}  x.tgz")
    assert record_checksum(sums, "y.tgz", "b" * 64) and not record_checksum(sums, "x.tgz", "c" * 64)
    assert read_checksums(sums) == {"x.tgz": "a" * 64, "y.tgz": "b" * 64}


def test_check_archive_counts_members(archive, source, tmp_path):
    path = tmp_path / "a.tgz"
    path.write_bytes(archive)
    checked = check_archive(path, INFO)
    assert checked.members == 3 + 3 + 9 + 9  # folders, text files, RGB and depth PNGs
    assert checked.dropped == () and checked.member_bytes == sum(len(b) for b in _source_files(source).values())


def test_cli_names_and_paper_group(tmp_path, capsys):
    assert main(["download", "fr9/nothing", "--root", str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("paper-repro download: error: unknown TUM sequence 'fr9/nothing'")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert main(["download", "paper", "--root", str(tmp_path), "--mirror", f"http://127.0.0.1:{port}"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert [line.split(": ")[2] for line in lines] == list(PAPER_SEQUENCES)
    assert main(["download", "fr1/desk", "--root", str(tmp_path), "--mirror", "ftp.example.org"]) == 2
    assert "is not a URL" in capsys.readouterr().err


def test_two_concurrent_downloads_into_one_root(server, source, tmp_path):
    """Two processes downloading one sequence: the second waits on the first's lock, then finds it complete."""
    import subprocess
    import sys
    import time

    from .conftest import REPO

    server.gate = threading.Event()
    root = tmp_path / "tum"
    argv = [sys.executable, "-m", "paper_repro", "download", "fr1/desk", "--root", str(root)]
    argv += ["--mirror", server.url, "--timeout", "20"]
    logs = [tmp_path / "first.err", tmp_path / "second.err"]
    first = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=logs[0].open("w"), text=True)
    second = None
    try:
        deadline = time.monotonic() + 20
        while not server.requests and time.monotonic() < deadline:  # the first one holds the lock and fetches
            time.sleep(0.05)
        assert server.requests
        second = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=logs[1].open("w"), text=True)
        while "waiting for it to finish" not in logs[1].read_text() and time.monotonic() < deadline:
            time.sleep(0.05)
        server.gate.set()
        out_first, _ = first.communicate(timeout=30)
        out_second, _ = second.communicate(timeout=30)
    finally:
        server.gate.set()
        for proc in (first, second):
            if proc is not None and proc.poll() is None:
                proc.kill()
    waiting = logs[1].read_text()
    assert first.returncode == 0 and second.returncode == 0, (logs[0].read_text(), waiting)
    assert f"{(root / INFO.name).resolve()}: another paper-repro process is writing it" in waiting
    assert "downloaded" in out_first and "already complete" in out_second
    assert len(server.requests) == 1  # fetched once
    _assert_identical(root / INFO.name, source)
    assert sorted(p.name for p in root.iterdir()) == sorted([INFO.name, "SHA256SUMS"])  # no lock or temporary left


# --------------------------------------------------------------------------------------------------------
# Bounds: the archive's size, the extracted size, TUM's layout only (issue 40)


@pytest.mark.parametrize("no_length", [False, True], ids=["announced", "as-it-arrives"])
def test_an_archive_larger_than_expected_is_refused_and_not_kept(server, archive, tmp_path, no_length):
    root = tmp_path / "tum"
    server.no_length = no_length
    small = dataclasses.replace(INFO, archive_mb=0)  # accepts nothing: this archive is larger than expected
    assert small.max_archive_bytes < len(archive) <= INFO.max_archive_bytes
    with pytest.raises(DownloadError, match=r"MB, more than the 0 MB accepted for it; refusing it \(nothing kept\)"):
        _download(server, root, info=small)
    _assert_nothing_extracted(root)
    assert not (root / DOWNLOADS).exists()  # no .part left to resume from

    # An archive kept from an earlier run (--keep-archive) is held to the same bound
    (root / DOWNLOADS).mkdir(parents=True)
    (root / DOWNLOADS / f"{TOP}.tgz").write_bytes(archive)
    with pytest.raises(DownloadError, match=r"more than the 0 MB accepted for freiburg1_desk \(TUM publishes"):
        _download(server, root, info=small)
    _assert_nothing_extracted(root)


def test_the_registry_bounds_every_paper_archive_above_its_published_size():
    for name in PAPER_SEQUENCES:
        info = get_sequence(name)
        assert info.archive_mb * 1e6 * 1.4 < info.max_archive_bytes < info.archive_mb * 1e6 * 2


def test_an_archive_that_inflates_far_beyond_its_size_is_refused_before_extracting(server, tmp_path):
    root = tmp_path / "tum"
    bomb = b"\0" * (24 << 20)  # 24 MB of zeros: about 110 kB of gzip at compresslevel 1
    server.files[PATH] = _tiny_archive(lambda t: _add_bytes(t, f"{TOP}/rgb/bomb.png", bomb))
    assert len(server.files[PATH]) < 200_000
    with pytest.raises(DownloadError, match=r"its members hold more than 17 MB \(at member .*bomb\.png'\), over 2x"):
        _download(server, root)
    _assert_nothing_extracted(root)


def test_only_the_tum_layout_is_extracted_and_the_note_says_what_was_dropped(server, tmp_path):
    root = tmp_path / "tum"

    def extra(t):
        for name in ("accelerometer.txt", "notes.txt", "imu.txt", "extra/a.bin", "rgb/sub/b.png", "depth/c.txt"):
            _add_bytes(t, f"{TOP}/{name}", b"extra\n")

    server.files[PATH] = _tiny_archive(extra)
    progress = io.StringIO()
    result = _download(server, root, progress=progress)
    kept = sorted(p.relative_to(result.folder).as_posix() for p in result.folder.rglob("*") if p.is_file())
    assert kept == ["accelerometer.txt", "depth.txt", "depth/a.png", "groundtruth.txt", "rgb.txt", "rgb/a.png"]
    assert result.dropped == ("notes.txt", "imu.txt", "extra/a.bin", "rgb/sub/b.png", "depth/c.txt")
    line = next(x for x in progress.getvalue().splitlines() if "outside TUM's layout" in x)
    assert line.startswith("freiburg1_desk: not extracting 5 member(s) outside TUM's layout (rgb/*.png")
    assert line.endswith("): notes.txt, imu.txt, extra/a.bin, rgb/sub/b.png, depth/c.txt")
