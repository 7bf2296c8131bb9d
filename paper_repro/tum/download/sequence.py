"""One sequence: its folder if complete, else fetch, verify and extract (steps 1-5 of the package docstring)."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

from paper_repro.atomic import output_lock, remove_stale_temporaries, sha256_file
from paper_repro.errors import DownloadError, PaperReproError
from paper_repro.tum.download.archive import REQUIRED_DIRS, TUM_LAYOUT, check_archive, extract_archive
from paper_repro.tum.download.checksums import CHECKSUMS_FILE, check_digest, record_checksum
from paper_repro.tum.download.transfer import fetch, note
from paper_repro.tum.layout import sequence_dir
from paper_repro.tum.sequences import TUM_HOST, SequenceInfo

DOWNLOADS_DIR = ".downloads"


@dataclasses.dataclass(frozen=True)
class DownloadResult:
    """What :func:`download_sequence` did for one sequence.

    ``fetched_bytes`` counts bytes received over the network in this run (0 when the folder was already
    complete or a kept archive was reused); ``sha256`` is the archive's digest (None when nothing was read);
    ``dropped`` the archive's members outside TUM's layout, not extracted.
    """

    name: str
    folder: Path
    already_complete: bool
    fetched_bytes: int
    sha256: str | None
    dropped: tuple[str, ...] = ()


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
    with output_lock(root / info.name, note=lambda text: note(progress, text)):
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
        note(progress, f"{info.name}: using the archive kept at {archive}")
    else:
        downloads.mkdir(parents=True, exist_ok=True)
        partial = archive.with_name(archive.name + ".part")
        try:
            fetched = fetch(
                url,
                partial,
                label=info.name,
                timeout_s=timeout_s,
                attempts=attempts,
                progress=progress,
                max_bytes=info.max_archive_bytes,
            )
        except BaseException:
            _remove_if_empty(downloads)
            raise
        os.replace(partial, archive)

    note(progress, f"{info.name}: verifying {archive.name}")
    with _deleted_on_error(archive):
        size = archive.stat().st_size
        if size > info.max_archive_bytes:  # a kept archive (one fetched is bounded as it arrives)
            raise DownloadError(
                f"{archive}: {size / 1e6:.1f} MB, more than the {info.max_archive_bytes / 1e6:.0f} MB accepted for "
                f"{info.name} (TUM publishes about {info.archive_mb} MB)"
            )
        digest = sha256_file(archive)
        check_digest(info, archive, digest, root / CHECKSUMS_FILE)
        contents = check_archive(archive, info)
        record_checksum(root / CHECKSUMS_FILE, archive.name, digest)
    if contents.dropped:
        shown = ", ".join(contents.dropped[:5]) + (
            f" and {len(contents.dropped) - 5} more" if len(contents.dropped) > 5 else ""
        )
        note(
            progress,
            f"{info.name}: not extracting {len(contents.dropped)} member(s) outside TUM's layout "
            f"({TUM_LAYOUT}): {shown}",
        )
    note(progress, f"{info.name}: extracting into {root / info.name}")
    folder = extract_archive(archive, info, root / info.name)
    if not keep_archive:
        archive.unlink()
        _remove_if_empty(downloads)
    return DownloadResult(info.name, folder, False, fetched, digest, contents.dropped)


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
