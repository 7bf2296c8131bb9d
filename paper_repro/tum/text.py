"""TUM text files as bytes, a ``.gz`` one decompressed: the kit's copies of TUM's trajectories
(``paper_repro/inputs/tum_trajectories/``) are read like the text they hold. Standard library only, so that what
imports it (the trajectory lookup, the config's texture-pool check) stays light."""

from __future__ import annotations

import gzip
import os
import zlib
from pathlib import Path

from paper_repro.errors import TUMFormatError


def read_text_bytes(path: str | os.PathLike) -> bytes:
    """The bytes of a TUM text file; a ``.gz`` file decompressed (the kit's copies of TUM's trajectories). A
    missing, unreadable or damaged file raises :class:`TUMFormatError` naming it."""
    path = Path(path)
    if path.exists() and not path.is_dir() and not path.is_file():
        raise TUMFormatError(path, "expected a regular file (a FIFO, socket or device cannot be read as a TUM file)")
    try:
        if path.suffix != ".gz":
            return path.read_bytes()
        with gzip.open(path, "rb") as f:
            return f.read()
    except FileNotFoundError:
        raise TUMFormatError(path, "file not found") from None
    except IsADirectoryError:
        raise TUMFormatError(path, "expected a file, found a folder") from None
    except (gzip.BadGzipFile, EOFError, zlib.error) as e:
        raise TUMFormatError(
            path, f"not a readable gzip file ({' '.join(str(e).split()) or type(e).__name__})"
        ) from None
