"""TensorFlow's C++ start-up notes, held back at the CLI edge.

TensorFlow 2.22 writes its oneDNN notice, absl's "log messages before absl::InitializeLog()" warning and the
CPU-feature note straight to file descriptor 2 while it is imported and its devices start, before its logging
honours ``TF_CPP_MIN_LOG_LEVEL`` (tensorflow/tensorflow#100442). They would stand before the kit's own progress
and one-line errors. :func:`import_tensorflow_quietly` imports TensorFlow and starts its CPU device with
descriptor 2 pointed at a temporary file, and writes what was held to stderr only if the import fails.
``TF_CPP_MIN_LOG_LEVEL=0`` in the environment shows the notes.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator


@contextlib.contextmanager
def held_stderr() -> Iterator[None]:
    """Point file descriptor 2 at a temporary file for the block; echo what it caught if the block raises."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as held:
            os.dup2(held.fileno(), 2)
            try:
                yield
            except BaseException:
                os.dup2(saved, 2)
                held.seek(0)
                sys.stderr.write(held.read().decode(errors="replace"))
                raise
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)


def import_tensorflow_quietly() -> None:
    """Import TensorFlow and start its CPU device without its C++ notes (a no-op once imported)."""
    if "tensorflow" in sys.modules or os.environ.get("TF_CPP_MIN_LOG_LEVEL") == "0":
        return
    with held_stderr():
        import tensorflow as tf

        tf.config.list_logical_devices("CPU")
