"""Archive members: every one checked before anything is written, then extracted atomically.

Only TUM's layout is extracted (:func:`tum_member`): ``rgb.txt``, ``depth.txt``, ``groundtruth.txt``,
``accelerometer.txt`` and the PNGs directly in ``rgb/`` and ``depth/``; any other member is dropped, and the
download says which. The archive's members may hold at most :func:`extracted_bound` bytes in all (TUM's PNGs do
not compress: its archives extract to about their own size), so a small gzip that inflates to gigabytes is refused
before anything is written.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gzip
import os
import re
import shutil
import tarfile
import zlib
from collections.abc import Iterator
from pathlib import Path, PurePosixPath
from typing import IO, cast

from paper_repro.atomic import atomic_directory
from paper_repro.errors import DownloadError
from paper_repro.tum.download.transfer import CHUNK_BYTES, error_reason
from paper_repro.tum.sequences import SequenceInfo

REQUIRED_FILES = ("rgb.txt", "depth.txt", "groundtruth.txt")
REQUIRED_DIRS = ("rgb", "depth")
OPTIONAL_FILES = ("accelerometer.txt",)  # TUM's Kinect accelerometer; the kit synthesises its own imu.txt
TUM_LAYOUT = "rgb/*.png, depth/*.png, " + ", ".join((*REQUIRED_FILES, *OPTIONAL_FILES))

# The members' total size may be this many times the archive's plus EXTRACTED_ALLOWANCE_BYTES (the text files,
# which do compress: a sequence's groundtruth.txt and accelerometer.txt are a few MB).
EXTRACTED_PER_ARCHIVE_BYTE = 2
EXTRACTED_ALLOWANCE_BYTES = 16 << 20
MAX_MEMBERS = 200_000  # TUM's longest sequences hold fewer than 30,000 frames


def extracted_bound(archive_bytes: int) -> int:
    """The most bytes an archive of ``archive_bytes`` may extract to."""
    return EXTRACTED_PER_ARCHIVE_BYTE * archive_bytes + EXTRACTED_ALLOWANCE_BYTES


def tum_member(rel: PurePosixPath, member: tarfile.TarInfo) -> bool:
    """Whether a member (its path below the top folder) belongs to TUM's layout and is extracted."""
    parts = rel.parts
    if not parts:
        return True  # the top folder itself
    if len(parts) == 1:
        return (member.isreg() and parts[0] in (*REQUIRED_FILES, *OPTIONAL_FILES)) or (
            member.isdir() and parts[0] in REQUIRED_DIRS
        )
    return len(parts) == 2 and parts[0] in REQUIRED_DIRS and member.isreg() and parts[1].endswith(".png")


@dataclasses.dataclass(frozen=True)
class ArchiveCheck:
    """What :func:`check_archive` found: every member, those outside TUM's layout (not extracted), their bytes."""

    members: int
    dropped: tuple[str, ...]
    member_bytes: int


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
        raise DownloadError(f"{archive}: not a complete gzip tar archive ({error_reason(e)})") from None


def check_archive(archive: str | os.PathLike, info: SequenceInfo) -> ArchiveCheck:
    """Check every member of a TUM archive without extracting.

    Raises :class:`DownloadError` for an unreadable, truncated or corrupt gzip tar, an unsafe member
    (absolute path, ``..``, link, device), a member outside ``rgbd_dataset_<name>/``, missing
    ``rgb.txt``, ``depth.txt``, ``groundtruth.txt``, ``rgb/``, ``depth/``, members that would extract to more than
    :func:`extracted_bound` bytes (told by their headers, before their data is inflated), or more than
    :data:`MAX_MEMBERS` of them. Members outside TUM's layout are listed in ``dropped``.
    """
    archive = Path(archive)
    top = info.archive_folder
    bound = extracted_bound(archive.stat().st_size)
    files: set[str] = set()
    dirs: set[str] = set()
    dropped: list[str] = []
    count = total = 0
    with _members(archive) as (_, members):
        for member in members:
            rel = _member_path(member, archive, top)
            count += 1
            total += member.size if member.isreg() else 0
            if total > bound:
                raise DownloadError(
                    f"{archive}: its members hold more than {bound / 1e6:.0f} MB (at member {member.name!r}), "
                    f"over {EXTRACTED_PER_ARCHIVE_BYTE}x the archive's size; not a TUM archive, refusing to extract"
                )
            if count > MAX_MEMBERS:
                raise DownloadError(f"{archive}: more than {MAX_MEMBERS} members; not a TUM archive")
            if not tum_member(rel, member):
                dropped.append(f"{rel}/" if member.isdir() else str(rel))
                continue
            if member.isreg():
                files.add(str(rel))
            elif rel.parts:
                dirs.add(str(rel))
            if len(rel.parts) > 1:
                dirs.add(rel.parts[0])
    missing = [f for f in REQUIRED_FILES if f not in files] + [f"{d}/" for d in REQUIRED_DIRS if d not in dirs]
    if missing:
        raise DownloadError(f"{archive}: the archive lacks {top}/{{{', '.join(missing)}}}; not a TUM sequence")
    return ArchiveCheck(count, tuple(dropped), total)


def extract_archive(archive: str | os.PathLike, info: SequenceInfo, target: str | os.PathLike) -> Path:
    """Extract the contents of the archive's top folder into ``target`` atomically; returns ``target``.

    Members are checked again as they are written (the archive is expected to have passed
    :func:`check_archive`); any failure removes the temporary folder, so ``target`` never exists half-filled.
    Members outside TUM's layout (:func:`tum_member`) are skipped. File modes, owners and times from the archive
    are not applied.
    """
    archive, target = Path(archive), Path(target)
    top = info.archive_folder
    try:
        with atomic_directory(target) as tmp, _members(archive) as (tar, members):
            for member in members:
                rel = _member_path(member, archive, top)
                if not tum_member(rel, member):
                    continue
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
