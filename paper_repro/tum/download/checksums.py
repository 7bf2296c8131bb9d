"""Archive checksums: the registry's pinned sha256 and the ``<root>/SHA256SUMS`` file of first good downloads."""

from __future__ import annotations

import os
import re
from pathlib import Path

from paper_repro.atomic import atomic_write_text, output_lock
from paper_repro.errors import DownloadError, InputFileError
from paper_repro.tum.sequences import SequenceInfo

CHECKSUMS_FILE = "SHA256SUMS"
_SHA256_LINE = re.compile(r"^([0-9a-fA-F]{64}) [ *](.+)$")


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


def check_digest(info: SequenceInfo, archive: Path, digest: str, checksums: Path) -> None:
    """Raise :class:`DownloadError` when ``digest`` differs from the registry's pin or from ``checksums``."""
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
