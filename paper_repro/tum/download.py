"""Fetching TUM RGB-D archives: stream, resume, verify, and extract atomically into ``<root>/<name>/``.

One sequence goes through these steps, each of which can stop the run with a
:class:`~paper_repro.errors.DownloadError` that names the URL or the file:

1. If ``<root>/<name>/`` (or a hand-extracted ``<root>/rgbd_dataset_<name>/``) is a complete sequence folder,
   nothing is done: the folder only ever appears through an atomic rename, so its presence means complete.
2. The archive is streamed to ``<root>/.downloads/<archive>.tgz.part``. A partial file left by an earlier run
   is resumed with an HTTP ``Range`` request; a server that answers ``200`` instead of ``206`` is downloaded
   from the start. The byte count is checked against ``Content-Length`` (or ``Content-Range``); only a
   complete file is renamed to ``<archive>.tgz``.
3. The archive's sha256 is checked against the registry (:attr:`SequenceInfo.sha256`) and against
   ``<root>/SHA256SUMS``; the first good download of an archive records its sum there.
4. Every member is checked before anything is written: regular files and folders only (no links, devices,
   FIFOs), no absolute paths or ``..``, all under the TUM top folder ``rgbd_dataset_<name>/``, with
   ``rgb.txt``, ``depth.txt``, ``groundtruth.txt``, ``rgb/`` and ``depth/`` present. The whole gzip stream is
   read, so truncation and corruption (gzip's CRC) are caught too.
5. The top folder's contents are extracted into a hidden folder beside ``<root>/<name>/`` and renamed into
   place when complete (:func:`paper_repro.atomic.atomic_directory`); the archive is then deleted unless kept.

An archive that fails a check is deleted, so that the next run downloads it afresh.
Only the standard library is used for HTTP (``urllib``); proxies set in the usual environment variables are
honoured by it, and ``file://`` hosts work for local copies.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gzip
import http.client
import os
import re
import shutil
import tarfile
import time
import urllib.error
import urllib.request
import zlib
from collections.abc import Iterator
from pathlib import Path, PurePosixPath
from typing import IO, TextIO, cast

from paper_repro import __version__
from paper_repro.atomic import atomic_directory, atomic_write_text, output_lock, remove_stale_temporaries, sha256_file
from paper_repro.errors import DownloadError, InputFileError, PaperReproError
from paper_repro.tum.layout import sequence_dir
from paper_repro.tum.sequences import TUM_HOST, SequenceInfo

CHECKSUMS_FILE = "SHA256SUMS"
DOWNLOADS_DIR = ".downloads"
REQUIRED_FILES = ("rgb.txt", "depth.txt", "groundtruth.txt")
REQUIRED_DIRS = ("rgb", "depth")
CHUNK_BYTES = 1 << 20
MB = 1e6  # decimal megabytes, as in the registry's archive_mb
_SHA256_LINE = re.compile(r"^([0-9a-fA-F]{64}) [ *](.+)$")


@dataclasses.dataclass(frozen=True)
class DownloadResult:
    """What :func:`download_sequence` did for one sequence.

    ``fetched_bytes`` counts bytes received over the network in this run (0 when the folder was already
    complete or a kept archive was reused); ``sha256`` is the archive's digest (None when nothing was read).
    """

    name: str
    folder: Path
    already_complete: bool
    fetched_bytes: int
    sha256: str | None


# --------------------------------------------------------------------------------------------------------
# The whole sequence


def download_sequence(
    info: SequenceInfo,
    root: str | os.PathLike,
    *,
    host: str = TUM_HOST,
    keep_archive: bool = False,
    timeout_s: float = 30.0,
    attempts: int = 3,
    progress: TextIO | None = None,
) -> DownloadResult:
    """Download, verify and extract sequence ``info`` into ``root/<info.name>/``; a no-op when it is complete.

    ``host`` replaces TUM's host in the archive URL (a mirror, a proxy, a local server or ``file://`` copy).
    ``timeout_s`` bounds every socket operation. A connection lost after some bytes arrived is resumed up
    to ``attempts`` times in this run; a partial file always stays for the next run to resume. Progress and
    notes go to ``progress`` (usually stderr), nothing when it is None.
    """
    if attempts < 1:
        raise ValueError(f"attempts must be at least 1, got {attempts}")
    root = Path(root)
    url = info.archive_url(host)
    if not re.match(r"^(https?|file)://", url):
        raise DownloadError(f"{info.name}: mirror {host!r} is not a URL; expected e.g. https://cvg.cit.tum.de")
    # One process at a time per sequence (its partial archive and its folder): a second one waits, then finds
    # the sequence complete.
    with output_lock(root / info.name, note=lambda text: _note(progress, text)):
        remove_stale_temporaries(root / info.name)  # of an extraction that was killed
        return _download_locked(info, root, url, keep_archive, timeout_s, attempts, progress)


def _download_locked(
    info: SequenceInfo,
    root: Path,
    url: str,
    keep_archive: bool,
    timeout_s: float,
    attempts: int,
    progress: TextIO | None,
) -> DownloadResult:
    done = complete_sequence_folder(root, info)
    if done is not None:
        return DownloadResult(info.name, done, True, 0, None)

    downloads = root / DOWNLOADS_DIR
    archive = downloads / f"{info.archive_folder}.tgz"
    fetched = 0
    if archive.is_file():
        _note(progress, f"{info.name}: using the archive kept at {archive}")
    else:
        downloads.mkdir(parents=True, exist_ok=True)
        partial = archive.with_name(archive.name + ".part")
        try:
            fetched = fetch(url, partial, label=info.name, timeout_s=timeout_s, attempts=attempts, progress=progress)
        except BaseException:
            _remove_if_empty(downloads)
            raise
        os.replace(partial, archive)

    _note(progress, f"{info.name}: verifying {archive.name}")
    with _deleted_on_error(archive):
        digest = sha256_file(archive)
        _check_digest(info, archive, digest, root / CHECKSUMS_FILE)
        check_archive(archive, info)
        record_checksum(root / CHECKSUMS_FILE, archive.name, digest)
    _note(progress, f"{info.name}: extracting into {root / info.name}")
    folder = extract_archive(archive, info, root / info.name)
    if not keep_archive:
        archive.unlink()
        _remove_if_empty(downloads)
    return DownloadResult(info.name, folder, False, fetched, digest)


def _remove_if_empty(folder: Path) -> None:
    with contextlib.suppress(OSError):
        folder.rmdir()  # fails when not empty: other sequences' partial files stay


def complete_sequence_folder(root: str | os.PathLike, info: SequenceInfo) -> Path | None:
    """The finished folder of ``info`` under ``root``, None when there is none.

    Raises when a folder of that name exists but is not a complete sequence: it was not made by this module
    (whose folders appear complete or not at all), so it is left for the user to move away.
    """
    root = Path(root)
    if not any((root / n).exists() for n in (info.name, info.archive_folder)):
        return None
    try:
        folder = sequence_dir(root, info.name)
    except PaperReproError as e:
        raise DownloadError(f"{e}; move it away to download {info.name} afresh") from None
    missing = [f"{d}/" for d in REQUIRED_DIRS if not (folder / d).is_dir()]
    if missing:
        raise DownloadError(
            f"{folder}: not a complete TUM sequence folder (missing {', '.join(missing)}); "
            f"move it away to download {info.name} afresh"
        )
    return folder


@contextlib.contextmanager
def _deleted_on_error(path: Path) -> Iterator[None]:
    try:
        yield
    except DownloadError as e:
        path.unlink(missing_ok=True)
        _remove_if_empty(path.parent)
        raise DownloadError(f"{e} (the archive was deleted; run again to download it afresh)") from None


def _note(progress: TextIO | None, text: str) -> None:
    if progress is not None:
        progress.write(text + "\n")
        progress.flush()


# --------------------------------------------------------------------------------------------------------
# HTTP


class _ConnectionLost(Exception):
    def __init__(self, message: str, received: int):
        super().__init__(message)
        self.received = received


class _StartOver(Exception):
    pass


def fetch(
    url: str,
    partial: str | os.PathLike,
    *,
    label: str,
    timeout_s: float = 30.0,
    attempts: int = 3,
    progress: TextIO | None = None,
) -> int:
    """Stream ``url`` into the file ``partial``, resuming what it already holds. Returns the bytes received.

    On return ``partial`` holds the complete resource (as far as ``Content-Length`` tells). On error it
    keeps what arrived, for the next call to resume, and a :class:`DownloadError` names the URL.
    """
    partial = Path(partial)
    received = 0
    attempt = 1
    while True:
        try:
            return received + _fetch_once(url, partial, label, timeout_s, progress)
        except _StartOver:
            partial.unlink(missing_ok=True)
            continue
        except _ConnectionLost as e:
            received += e.received
            if e.received == 0 or attempt >= attempts:
                raise DownloadError(f"{label}: {e}; run again to resume from {partial}") from None
            attempt += 1
            _note(progress, f"{label}: {e}; resuming (attempt {attempt} of {attempts})")


def _fetch_once(url: str, partial: Path, label: str, timeout_s: float, progress: TextIO | None) -> int:
    offset = partial.stat().st_size if partial.is_file() else 0
    headers = {"User-Agent": f"paper-repro/{__version__}"}
    if offset:
        headers["Range"] = f"bytes={offset}-"
    try:
        response = urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=timeout_s)
    except urllib.error.HTTPError as e:
        with e:
            if e.code == 416 and offset:
                # The partial file may already be whole (a run stopped between the last byte and the rename).
                total = _content_range(e.headers.get("Content-Range"))[2]
                if total == offset:
                    return 0
                _note(progress, f"{label}: the server refused to resume at {offset / MB:.1f} MB; starting over")
                raise _StartOver from None
            raise DownloadError(f"{label}: {url}: the server answered HTTP {e.code} {e.reason}") from None
    except (urllib.error.URLError, OSError, http.client.HTTPException, ValueError) as e:
        raise DownloadError(f"{label}: cannot reach {url}: {_reason(e)}") from None

    with response:
        status = getattr(response, "status", None)
        length = _int_header(response.headers.get("Content-Length"), url, "Content-Length")
        if offset and status == 206:
            start, _, total = _content_range(response.headers.get("Content-Range"))
            if start != offset:
                raise DownloadError(f"{label}: {url}: asked to resume at byte {offset}, the server sent {start}")
            if total is None and length is not None:
                total = offset + length
            mode = "ab"
            _note(progress, f"{label}: resuming at {offset / MB:.1f} MB")
        elif status in (200, None):  # None: file:// URLs, which have no status
            if offset:
                _note(
                    progress, f"{label}: the server does not resume (HTTP {status} to a Range request); starting over"
                )
            offset, total, mode = 0, length, "wb"
        else:
            raise DownloadError(f"{label}: {url}: unexpected HTTP {status} {response.reason}")

        done = offset
        lost: BaseException | None = None
        bar = _Progress(progress, label, total, offset)
        with open(partial, mode) as f:
            try:
                while chunk := response.read(CHUNK_BYTES):
                    f.write(chunk)
                    done += len(chunk)
                    bar.update(done)
            except (OSError, http.client.HTTPException) as e:
                lost = e
            finally:
                bar.close(done)
    received = done - offset
    if total is not None and done > total:
        partial.unlink(missing_ok=True)
        raise DownloadError(f"{label}: {url}: received {done} bytes, more than the {total} announced")
    if total is not None and done < total:
        why = f" ({_reason(lost)})" if lost is not None else ""
        raise _ConnectionLost(f"connection to {url} lost after {done} of {total} bytes{why}", received)
    if lost is not None:
        raise _ConnectionLost(f"connection to {url} lost after {done} bytes ({_reason(lost)})", received)
    return received


def _content_range(value: str | None) -> tuple[int | None, int | None, int | None]:
    """``bytes START-END/TOTAL`` or ``bytes */TOTAL`` -> (start, end, total); a missing part is None."""
    m = re.fullmatch(r"\s*bytes\s+(?:(\d+)-(\d+)|\*)/(\d+|\*)\s*", value or "")
    if m is None:
        return None, None, None
    start, end, total = (int(g) if g not in (None, "*") else None for g in m.groups())
    return start, end, total


def _int_header(value: str | None, url: str, name: str) -> int | None:
    if value is None:
        return None
    try:
        return int(value)
    except ValueError:
        raise DownloadError(f"{url}: header {name} is {value!r}, expected a byte count") from None


def _reason(e: BaseException) -> str:
    if isinstance(e, urllib.error.URLError) and not isinstance(e, urllib.error.HTTPError):
        if not isinstance(e.reason, BaseException):
            return " ".join(str(e.reason).split())
        e = e.reason
    if isinstance(e, TimeoutError):
        return "timed out"
    text = getattr(e, "strerror", None) or str(e) or type(e).__name__
    return " ".join(str(text).split())


class _Progress:
    """A one-line progress bar: bytes, rate and ETA; redrawn in place on a terminal, a line now and then otherwise."""

    def __init__(self, stream: TextIO | None, label: str, total: int | None, start: int):
        self.stream = stream
        self.label = label
        self.total = total
        self.start = start
        self.t0 = self.last = time.monotonic()
        try:
            self.tty = bool(stream is not None and stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self.interval_s = 0.2 if self.tty else 10.0
        self.width = 0

    def update(self, done: int) -> None:
        now = time.monotonic()
        if self.stream is not None and now - self.last >= self.interval_s:
            self.last = now
            self._draw(self.stream, done, now)

    def close(self, done: int) -> None:
        if self.stream is not None:
            self._draw(self.stream, done, time.monotonic())
            if self.tty:
                self.stream.write("\n")
                self.stream.flush()

    def _draw(self, stream: TextIO, done: int, now: float) -> None:
        elapsed = max(now - self.t0, 1e-6)
        rate = (done - self.start) / elapsed
        parts = [self.label]
        if self.total:
            frac = min(done / self.total, 1.0)
            filled = int(frac * 20)
            parts.append(f"[{'#' * filled}{'.' * (20 - filled)}] {100 * frac:3.0f}%")
            parts.append(f"{done / MB:.1f}/{self.total / MB:.1f} MB")
        else:
            parts.append(f"{done / MB:.1f} MB")
        parts.append(f"{rate / MB:.1f} MB/s")
        if self.total and rate > 0:
            parts.append(f"ETA {_clock(max(self.total - done, 0) / rate)}")
        line = "  ".join(parts)
        if self.tty:
            stream.write("\r" + line.ljust(self.width))
            self.width = len(line)
        else:
            stream.write(line + "\n")
        stream.flush()


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


# --------------------------------------------------------------------------------------------------------
# Checksums


def read_checksums(path: str | os.PathLike) -> dict[str, str]:
    """Parse a ``sha256sum``-style file (``<64 hex digits>  <file name>`` per line) -> {file name: hex digest}.

    Blank lines and ``#`` comments are skipped; a missing file is empty; any other line is an error naming it.
    """
    path = Path(path)
    if not path.is_file():
        return {}
    sums: dict[str, str] = {}
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        m = _SHA256_LINE.match(line.strip())
        if m is None:
            raise InputFileError(path, f"expected '<64 hex digits>  <archive name>', found {line.strip()!r}", number)
        sums[m.group(2)] = m.group(1).lower()
    return sums


def record_checksum(path: str | os.PathLike, name: str, digest: str) -> bool:
    """Append ``digest  name`` to the checksum file unless ``name`` is listed; True when a line was added."""
    path = Path(path)
    with output_lock(path):  # downloads of other sequences into the same root append too
        if name in read_checksums(path):
            return False
        text = path.read_text(encoding="utf-8") if path.is_file() else ""
        if text and not text.endswith("\n"):
            text += "\n"
        atomic_write_text(path, f"{text}{digest}  {name}\n")
    return True


def _check_digest(info: SequenceInfo, archive: Path, digest: str, checksums: Path) -> None:
    if info.sha256 and digest != info.sha256.lower():
        raise DownloadError(
            f"{archive}: sha256 {digest} does not match {info.sha256.lower()} pinned in the registry "
            f"(paper_repro/tum/sequences.py, {info.name})"
        )
    recorded = read_checksums(checksums).get(archive.name)
    if recorded is not None and digest != recorded:
        raise DownloadError(
            f"{archive}: sha256 {digest} does not match {recorded} recorded in {checksums} "
            "(the archive changed since it was first downloaded; remove that line if the new one is wanted)"
        )


# --------------------------------------------------------------------------------------------------------
# Archive members


def _member_path(member: tarfile.TarInfo, archive: Path, top: str) -> PurePosixPath:
    """The member's path below the top folder (empty for the top folder itself); raises on anything unsafe."""
    name = member.name
    where = f"{archive}: member {name!r}"
    if name.startswith("/") or re.match(r"^[A-Za-z]:", name):
        raise DownloadError(f"{where} has an absolute path; refusing to extract")
    parts = [p for p in PurePosixPath(name).parts if p != "."]
    if ".." in parts:
        raise DownloadError(f"{where} has a '..' component; refusing to extract")
    if member.issym() or member.islnk():
        raise DownloadError(f"{where} is a link (to {member.linkname!r}); refusing to extract")
    if member.ischr() or member.isblk() or member.isfifo():
        raise DownloadError(f"{where} is a device or FIFO; refusing to extract")
    if not (member.isreg() or member.isdir()):
        raise DownloadError(f"{where} is neither a file nor a folder; refusing to extract")
    if not parts or parts[0] != top:
        raise DownloadError(f"{where} is outside the expected top folder {top}/; refusing to extract")
    if len(parts) == 1 and not member.isdir():
        raise DownloadError(f"{where} should be the top folder {top}/, found a file")
    return PurePosixPath(*parts[1:])


@contextlib.contextmanager
def _members(archive: Path) -> Iterator[tuple[tarfile.TarFile, Iterator[tarfile.TarInfo]]]:
    """Stream the members of a gzip tar, then read the gzip stream to its end so its CRC and length are checked."""
    try:
        # cast: older typeshed (mypy 1.10's) does not see a GzipFile as an IO[bytes]
        with gzip.open(archive, "rb") as gz, tarfile.open(fileobj=cast(IO[bytes], gz), mode="r|") as tar:
            yield tar, iter(tar)
            while gz.read(CHUNK_BYTES):
                pass
    except (tarfile.TarError, EOFError, zlib.error, gzip.BadGzipFile) as e:
        raise DownloadError(f"{archive}: not a complete gzip tar archive ({_reason(e)})") from None


def check_archive(archive: str | os.PathLike, info: SequenceInfo) -> int:
    """Check every member of a TUM archive without extracting; returns the number of members.

    Raises :class:`DownloadError` for an unreadable, truncated or corrupt gzip tar, an unsafe member
    (absolute path, ``..``, link, device), a member outside ``rgbd_dataset_<name>/``, or missing
    ``rgb.txt``, ``depth.txt``, ``groundtruth.txt``, ``rgb/``, ``depth/``.
    """
    archive = Path(archive)
    top = info.archive_folder
    files: set[str] = set()
    dirs: set[str] = set()
    count = 0
    with _members(archive) as (_, members):
        for member in members:
            rel = _member_path(member, archive, top)
            count += 1
            if member.isreg():
                files.add(str(rel))
            elif rel.parts:
                dirs.add(str(rel))
            if len(rel.parts) > 1:
                dirs.add(rel.parts[0])
    missing = [f for f in REQUIRED_FILES if f not in files] + [f"{d}/" for d in REQUIRED_DIRS if d not in dirs]
    if missing:
        raise DownloadError(f"{archive}: the archive lacks {top}/{{{', '.join(missing)}}}; not a TUM sequence")
    return count


def extract_archive(archive: str | os.PathLike, info: SequenceInfo, target: str | os.PathLike) -> Path:
    """Extract the contents of the archive's top folder into ``target`` atomically; returns ``target``.

    Members are checked again as they are written (the archive is expected to have passed
    :func:`check_archive`); any failure removes the temporary folder, so ``target`` never exists half-filled.
    File modes, owners and times from the archive are not applied.
    """
    archive, target = Path(archive), Path(target)
    top = info.archive_folder
    try:
        with atomic_directory(target) as tmp, _members(archive) as (tar, members):
            for member in members:
                rel = _member_path(member, archive, top)
                dest = tmp.joinpath(*rel.parts)
                if member.isdir():
                    dest.mkdir(parents=True, exist_ok=True)
                    continue
                dest.parent.mkdir(parents=True, exist_ok=True)
                source = tar.extractfile(member)
                assert source is not None  # regular files always have data
                with source, open(dest, "wb") as out:
                    shutil.copyfileobj(source, out, CHUNK_BYTES)
    except FileExistsError:
        raise DownloadError(f"{target}: appeared while extracting (another run?); left as it is") from None
    return target
