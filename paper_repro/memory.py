"""Handing a finished network's memory back to the system before the next one is built, in one process.

Training and prediction loop over many networks in one process (every split and seed of a modality). The
networks are unreachable once a run returns, but without this the process grows with each one: make rehearse
measured 7 -> 24 GiB over 7 networks of the paper profile in `predict` (then an OOM kill on a 23.5 GiB machine),
and `train-rgbd` peaking on its third split. Keras' global state is cleared, the garbage collected, and glibc's
malloc arenas trimmed (TensorFlow's many threads leave freed tensors in them).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import sys

import keras


def release_memory() -> None:
    """Clear Keras' session, collect garbage, and return free heap memory to the system (glibc only)."""
    keras.backend.clear_session()
    gc.collect()
    libc = ctypes.util.find_library("c")
    if libc and sys.platform.startswith("linux"):
        ctypes.CDLL(libc).malloc_trim(0)
