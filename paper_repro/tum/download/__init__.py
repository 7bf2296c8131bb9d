"""Fetching TUM RGB-D archives: stream, resume, verify, and extract atomically into ``<root>/<name>/``.

One sequence goes through these steps, each of which can stop the run with a
:class:`~paper_repro.errors.DownloadError` that names the URL or the file:

1. If ``<root>/<name>/`` (or a hand-extracted ``<root>/rgbd_dataset_<name>/``) is a complete sequence folder,
   nothing is done: the folder only ever appears through an atomic rename, so its presence means complete.
2. The archive is streamed to ``<root>/.downloads/<archive>.tgz.part``. A partial file left by an earlier run
   is resumed with an HTTP ``Range`` request; a server that answers ``200`` instead of ``206`` is downloaded
   from the start. The byte count is checked against ``Content-Length`` (or ``Content-Range``); only a
   complete file is renamed to ``<archive>.tgz``. An archive larger than 1.5x TUM's published size
   (:attr:`SequenceInfo.max_archive_bytes`; announced, or as it arrives) is refused and its partial file deleted.
3. The archive's sha256 is checked against the registry (:attr:`SequenceInfo.sha256`) and against
   ``<root>/SHA256SUMS``; the first good download of an archive records its sum there.
4. Every member is checked before anything is written: regular files and folders only (no links, devices,
   FIFOs), no absolute paths or ``..``, all under the TUM top folder ``rgbd_dataset_<name>/``, with
   ``rgb.txt``, ``depth.txt``, ``groundtruth.txt``, ``rgb/`` and ``depth/`` present, the members' sizes at most
   twice the archive's plus 16 MB (:func:`~.archive.extracted_bound`: TUM's PNGs do not compress). The whole gzip
   stream is read, so truncation and corruption (gzip's CRC) are caught too.
5. Only TUM's layout is extracted (``rgb/*.png``, ``depth/*.png``, ``rgb.txt``, ``depth.txt``, ``groundtruth.txt``,
   ``accelerometer.txt``); other members are dropped, and a note names them. The top folder's contents are
   extracted into a hidden folder beside ``<root>/<name>/`` and renamed into
   place when complete (:func:`paper_repro.atomic.atomic_directory`); the archive is then deleted unless kept.

An archive that fails a check is deleted, so that the next run downloads it afresh.
Only the standard library is used for HTTP (``urllib``); proxies set in the usual environment variables are
honoured by it, and ``file://`` hosts work for local copies.

Modules: :mod:`~.sequence` (the steps above for one sequence), :mod:`~.transfer` (HTTP with resume and
progress), :mod:`~.checksums` (``SHA256SUMS`` and the registry's pins), :mod:`~.archive` (member checks and
atomic extraction).
"""

from paper_repro.tum.download.archive import (
    REQUIRED_DIRS,
    REQUIRED_FILES,
    ArchiveCheck,
    check_archive,
    extract_archive,
    extracted_bound,
)
from paper_repro.tum.download.checksums import CHECKSUMS_FILE, read_checksums, record_checksum
from paper_repro.tum.download.sequence import DOWNLOADS_DIR, DownloadResult, complete_sequence_folder, download_sequence
from paper_repro.tum.download.transfer import CHUNK_BYTES, MB, fetch

__all__ = [
    "ArchiveCheck",
    "CHECKSUMS_FILE",
    "CHUNK_BYTES",
    "DOWNLOADS_DIR",
    "MB",
    "REQUIRED_DIRS",
    "REQUIRED_FILES",
    "DownloadResult",
    "check_archive",
    "complete_sequence_folder",
    "download_sequence",
    "extract_archive",
    "extracted_bound",
    "fetch",
    "read_checksums",
    "record_checksum",
]
