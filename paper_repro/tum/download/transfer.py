"""HTTP (and ``file://``) transfer of one archive: streamed, resumed with ``Range`` requests, with progress."""

from __future__ import annotations

import http.client
import os
import re
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import TextIO

from paper_repro import __version__
from paper_repro.atomic import naming_path
from paper_repro.errors import DownloadError

CHUNK_BYTES = 1 << 20
MB = 1e6  # decimal megabytes, as in the registry's archive_mb


def note(progress: TextIO | None, text: str) -> None:
    """Write one line of progress or a note to ``progress`` (nothing when it is None)."""
    if progress is not None:
        progress.write(text + "\n")
        progress.flush()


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
    max_bytes: int | None = None,
) -> int:
    """Stream ``url`` into the file ``partial``, resuming what it already holds. Returns the bytes received.

    On return ``partial`` holds the complete resource (as far as ``Content-Length`` tells). On error it
    keeps what arrived, for the next call to resume, and a :class:`DownloadError` names the URL. A resource
    larger than ``max_bytes`` (announced, or as it arrives) is refused and ``partial`` deleted.
    """
    partial = Path(partial)
    received = 0
    attempt = 1
    while True:
        try:
            return received + _fetch_once(url, partial, label, timeout_s, progress, max_bytes)
        except _StartOver:
            partial.unlink(missing_ok=True)
            continue
        except _ConnectionLost as e:
            received += e.received
            if e.received == 0 or attempt >= attempts:
                raise DownloadError(f"{label}: {e}; run again to resume from {partial}") from None
            attempt += 1
            note(progress, f"{label}: {e}; resuming (attempt {attempt} of {attempts})")


def _too_large(label: str, url: str, size: int, max_bytes: int, partial: Path) -> DownloadError:
    partial.unlink(missing_ok=True)
    return DownloadError(
        f"{label}: {url}: {size / MB:.1f} MB, more than the {max_bytes / MB:.0f} MB accepted for it; "
        "refusing it (nothing kept)"
    )


def _fetch_once(
    url: str, partial: Path, label: str, timeout_s: float, progress: TextIO | None, max_bytes: int | None = None
) -> int:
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
                note(progress, f"{label}: the server refused to resume at {offset / MB:.1f} MB; starting over")
                raise _StartOver from None
            raise DownloadError(f"{label}: {url}: the server answered HTTP {e.code} {e.reason}") from None
    except (urllib.error.URLError, OSError, http.client.HTTPException, ValueError) as e:
        raise DownloadError(f"{label}: cannot reach {url}: {error_reason(e)}") from None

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
            note(progress, f"{label}: resuming at {offset / MB:.1f} MB")
        elif status in (200, None):  # None: file:// URLs, which have no status
            if offset:
                note(progress, f"{label}: the server does not resume (HTTP {status} to a Range request); starting over")
            offset, total, mode = 0, length, "wb"
        else:
            raise DownloadError(f"{label}: {url}: unexpected HTTP {status} {response.reason}")

        if max_bytes is not None and total is not None and total > max_bytes:
            raise _too_large(label, url, total, max_bytes, partial)
        done = offset
        lost: BaseException | None = None
        bar = _Progress(progress, label, total, offset)
        # A failed write (a full disk) is a fault of this machine, raised naming the file; a failed read is a lost
        # connection, resumed by the caller.
        with naming_path(partial), open(partial, mode) as f:
            try:
                while True:
                    try:
                        chunk = response.read(CHUNK_BYTES)
                    except (OSError, http.client.HTTPException) as e:
                        lost = e
                        break
                    if not chunk:
                        break
                    f.write(chunk)
                    done += len(chunk)
                    if max_bytes is not None and done > max_bytes:  # no length announced, or a server past it
                        break
                    bar.update(done)
            finally:
                bar.close(done)
    received = done - offset
    if max_bytes is not None and done > max_bytes:
        raise _too_large(label, url, done, max_bytes, partial)
    if total is not None and done > total:
        partial.unlink(missing_ok=True)
        raise DownloadError(f"{label}: {url}: received {done} bytes, more than the {total} announced")
    if total is not None and done < total:
        why = f" ({error_reason(lost)})" if lost is not None else ""
        raise _ConnectionLost(f"connection to {url} lost after {done} of {total} bytes{why}", received)
    if lost is not None:
        raise _ConnectionLost(f"connection to {url} lost after {done} bytes ({error_reason(lost)})", received)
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


def error_reason(e: BaseException) -> str:
    """A short one-line reason for a network, OS or archive error, for messages."""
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
