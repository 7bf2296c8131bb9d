"""Messages that native libraries write straight to file descriptor 2, held back or turned into the kit's errors.

TensorFlow 2.22 writes its oneDNN notice, absl's "log messages before absl::InitializeLog()" warning and the
CPU-feature note straight to file descriptor 2 while it is imported before its logging
honours ``TF_CPP_MIN_LOG_LEVEL`` (tensorflow/tensorflow#100442). They would stand before the kit's own progress
and one-line errors. :func:`held_stderr` points descriptor 2 at a temporary file and writes what was held to
stderr only if the block fails; the CLI imports TensorFlow inside it (``paper_repro.cli.import_tensorflow_quietly``).
``TF_CPP_MIN_LOG_LEVEL=0`` in the environment shows the notes. :func:`captured_stderr` does the same around one
call and hands over what was written (libpng's "IDAT: CRC error" becomes part of the kit's one-line error).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading
from collections.abc import Iterator

_LOCK = threading.Lock()  # descriptor 2 is the process's: one redirection at a time


class Captured:
    """What a :func:`captured_stderr` block wrote to descriptor 2 (``text``, set when the block ends)."""

    text: str = ""


@contextlib.contextmanager
def captured_stderr() -> Iterator[Captured]:
    """Point descriptor 2 at a temporary file for the block and keep what it caught in the yielded ``text``."""
    captured = Captured()
    with _LOCK:
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            with tempfile.TemporaryFile() as held:
                os.dup2(held.fileno(), 2)
                try:
                    yield captured
                finally:
                    os.dup2(saved, 2)
                    held.seek(0)
                    captured.text = held.read().decode(errors="replace")
        finally:
            os.close(saved)


@contextlib.contextmanager
def held_stderr() -> Iterator[None]:
    """:func:`captured_stderr`, echoing what it caught to stderr if the block raises."""
    failed = False
    try:
        with captured_stderr() as caught:
            try:
                yield
            except BaseException:
                failed = True
                raise
    finally:
        if failed:
            sys.stderr.write(caught.text)
            sys.stderr.flush()
