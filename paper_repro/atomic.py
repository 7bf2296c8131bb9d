"""File integrity: atomic output (a file or folder appears complete or not at all) and sha256 digests.

Every writer in the kit goes through these helpers so that an interrupted run never leaves a
half-written file that looks finished; every recorded checksum comes from :func:`sha256_file`.

A folder written by :func:`atomic_directory` is built as ``.<name>.XXXXXXXX.partial`` beside it (and an
old one it replaces is moved to ``.<name>.XXXXXXXX.old`` before deletion). Writers of one output hold
:func:`output_lock` (``fcntl.flock`` on ``.<name>.lock`` beside it, there while held), so any such temporary found while
holding the lock was left by a killed run and is removed (:func:`remove_stale_temporaries`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import os
import re
import shutil
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

from paper_repro.errors import InputFileError, PaperReproError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish(tmp: str | os.PathLike, path: Path, mode: int = 0o666) -> None:
    """Give the temporary file the permissions a normally created file would have, then rename it."""
    os.chmod(tmp, mode & ~_umask())  # mkstemp creates 0600 files
    os.replace(tmp, path)


def _named(e: OSError, path: Path, temporary: str | os.PathLike | None) -> OSError:
    """``e`` naming ``path`` where it names nothing (a write that found the disk full) or ``temporary``."""
    if e.errno is None or e.filename2 is not None:
        return e  # a message of its own (it names its path), or a failed rename naming both paths
    if e.filename is not None:
        if temporary is None:
            return e
        name, tmp = os.fspath(e.filename), os.fspath(temporary)
        if name == tmp:
            pass
        elif name.startswith(tmp.rstrip(os.sep) + os.sep):  # a file inside a temporary folder
            path = path / os.path.relpath(name, tmp)
        else:
            return e
    return OSError(e.errno, e.strerror or os.strerror(e.errno), str(path))


@contextlib.contextmanager
def naming_path(path: str | os.PathLike, temporary: str | os.PathLike | None = None) -> Iterator[None]:
    """OSErrors of the block name ``path``: one naming no file (``write`` on a full disk: ``[Errno 28] No space
    left on device``) or the ``temporary`` that stands for ``path`` (or a file inside that temporary folder) is
    raised again as ``OSError(errno, reason, path)``, which the command line prints as ``PATH: reason``."""
    try:
        yield
    except OSError as e:
        named = _named(e, Path(path), temporary)
        if named is e:
            raise
        raise named from e


def free_bytes(path: str | os.PathLike) -> int:
    """Bytes that may still be written on the file system holding ``path`` (or its nearest existing folder), as
    an unprivileged user sees it (``statvfs``'s ``f_bavail``: the blocks reserved for root are not counted)."""
    folder = Path(path)
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    st = os.statvfs(folder)
    return st.f_bavail * st.f_frsize


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 100_000 else f"{n / 1e3:.0f} kB"


def require_free_space(path: str | os.PathLike, needed: int, what: str, hint: str = "") -> None:
    """Raise ``OSError(ENOSPC, reason, path)`` (``PATH: No space left on device (...)`` on the command line) when
    the file system of ``path`` has less than ``needed`` bytes free, before anything of ``what`` is written.

    For writers that cannot fail cleanly half-way: h5py, which Keras writes its weights with, leaves a file it
    cannot flush open in a broken state and crashes the process when it closes it (REPRODUCE.md section 9).
    """
    free = free_bytes(path)
    if free < needed:
        reason = f"{os.strerror(errno.ENOSPC)} ({what} needs about {_mb(needed)}, {_mb(free)} free"
        raise OSError(errno.ENOSPC, reason + (f"; {hint})" if hint else ")"), str(path))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and an atomic rename.

    An OSError (disk full, permission denied) names ``path``; the temporary is removed."""
    path = Path(path)
    if path.is_dir():
        raise InputFileError(path, "is a folder; expected the name of a file to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    with naming_path(path):
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    with naming_path(path, tmp):
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            _publish(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_output_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    For writers that want a file name (``cv2.imwrite``, ``savefig``, ``trimesh.export``). The temporary
    name keeps the suffix so that libraries choosing a format by extension still work.
    """
    path = Path(path)
    if path.is_dir():
        raise InputFileError(path, "is a folder; expected the name of a file to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    with naming_path(path):
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".part{path.suffix}", dir=path.parent)
    os.close(fd)
    with naming_path(path, tmp):
        try:
            yield Path(tmp)
            _publish(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise


def output_path(path: str | os.PathLike) -> Path:
    """``path`` made absolute with links resolved (``.`` gets its real name); refuses the file-system root."""
    resolved = Path(path).resolve()
    if not resolved.name:
        raise PaperReproError(f"{path}: the file-system root cannot be an output folder")
    return resolved


_held = threading.local()  # the output locks this thread holds: output_lock is re-entrant


def lock_file(path: str | os.PathLike) -> Path:
    """The lock file of an output: ``.<name>.lock`` beside it."""
    path = output_path(path)
    return path.parent / f".{path.name}.lock"


@contextlib.contextmanager
def output_lock(
    path: str | os.PathLike, *, wait: bool = True, note: Callable[[str], None] | None = None
) -> Iterator[Path]:
    """Hold the lock of output ``path`` (a file or folder) for the block; yields ``path`` made absolute.

    Another process holding it makes this wait (``note`` is told once) or, with ``wait=False``, raise a
    :class:`PaperReproError` naming the path. Re-entrant within one thread. The lock file
    exists only while held: it is removed on release (a process that was waiting on it then locks a new one).
    """
    path = output_path(path)
    held = _held.__dict__.setdefault("paths", set())
    if path in held:
        yield path
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = lock_file(path)
    fd = _acquire(path, lock, wait, note)
    held.add(path)
    try:
        yield path
    finally:
        held.discard(path)
        # Removed while still held; a process waiting on the removed file sees that and locks a new one
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock)
        os.close(fd)


def _acquire(path: Path, lock: Path, wait: bool, note: Callable[[str], None] | None) -> int:
    noted = False
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                busy = f"{path}: another paper-repro process is writing it (it holds {lock})"
                if not wait:
                    raise PaperReproError(f"{busy}; run again when it has finished") from None
                if note is not None and not noted:
                    note(f"{busy}; waiting for it to finish")
                    noted = True
                fcntl.flock(fd, fcntl.LOCK_EX)
            try:
                current = os.stat(lock)
            except FileNotFoundError:
                current = None
            mine = os.fstat(fd)
            if current is not None and (current.st_dev, current.st_ino) == (mine.st_dev, mine.st_ino):
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)  # the holder removed this lock file on release: lock the one at the path now


def _temporary_pattern(name: str) -> re.Pattern[str]:
    # tempfile.mkdtemp(prefix=".<name>.", suffix=...) adds 8 characters of [a-z0-9_]: matching exactly those keeps
    # ".a.b.XXXXXXXX.partial" (output "a.b") from being taken for a temporary of output "a"
    return re.compile(rf"\.{re.escape(name)}\.[a-z0-9_]{{8}}\.(partial|old)")


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """Delete the ``.<name>.XXXXXXXX.partial`` / ``.old`` folders of output ``path`` that a killed run left.

    Call it while holding :func:`output_lock` of ``path``: every writer of ``path`` holds that lock while its
    temporaries exist, so those found then are stale. Returns what was removed.
    """
    path = output_path(path)
    if not path.parent.is_dir():
        return []
    pattern = _temporary_pattern(path.name)
    removed = []
    for entry in sorted(path.parent.iterdir()):
        if pattern.fullmatch(entry.name) and entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
            removed.append(entry)
    return removed


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike, *, overwrite: bool = False) -> Iterator[Path]:
    """Yield an empty temporary folder beside ``path``; rename it to ``path`` when the block succeeds.

    On failure the temporary folder is removed, so ``path`` never exists half-filled. With
    ``overwrite`` an existing ``path`` is replaced (it is moved aside first, then deleted): callers decide
    whether what is there may be deleted. The block runs holding :func:`output_lock` of ``path``; stale
    temporaries of ``path`` are removed first.
    """
    path = output_path(path)
    with output_lock(path):
        remove_stale_temporaries(path)
        with naming_path(path):
            tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent))
        with naming_path(path, tmp):  # a full disk while filling it names path (or path/<file>), not tmp
            try:
                yield tmp
                os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp creates 0700 folders
                if path.exists() or path.is_symlink():
                    if not overwrite:
                        raise FileExistsError(f"{path} already exists")
                    old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
                    os.replace(path, old / "x")
                    os.replace(tmp, path)
                    shutil.rmtree(old, ignore_errors=True)
                else:
                    os.replace(tmp, path)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file, read in 1 MiB blocks (archives are gigabytes)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
