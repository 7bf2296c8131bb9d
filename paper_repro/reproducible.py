"""Byte-reproducible artifacts: the same inputs and seeds give the same bytes, so a rerun is checked by sha256 alone.

What would differ from one save to the next, and what is fixed here:

- Keras' ``.keras`` file is a zip whose ``model.weights.h5`` entry carries the time of the save (byte 15 of the
  file on: a zip header's date), and whose ``metadata.json`` holds ``date_saved``. :func:`save_keras_model`
  rewrites the archive with every entry dated :data:`FIXED_ZIP_TIME` (zip's epoch, 1980-01-01 00:00:00) and
  ``date_saved`` set to :data:`FIXED_DATE_SAVED`; the weights (HDF5, no time stamps) and the config are copied as
  they are. So a trajectory header's model sha256 and ``metrics.json`` are the same on every rerun too.
- matplotlib writes the time into a PDF (``CreationDate``) and an SVG (``Date``, and ids from a random salt):
  :func:`save_figure` drops the dates and fixes the salt. A PNG holds no time (its ``Software`` text names
  matplotlib's version, the same on every run).

Writes go through :mod:`paper_repro.atomic` (a temporary beside the output, renamed when complete).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import matplotlib

from paper_repro.atomic import atomic_output_path, naming_path

FIXED_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip entry can hold
FIXED_DATE_SAVED = "1980-01-01@00:00:00"  # Keras' "%Y-%m-%d@%H:%M:%S" format, at the same instant
KERAS_METADATA = "metadata.json"


def normalise_zip(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Copy the zip ``src`` to ``dst`` entry by entry, in order, each dated :data:`FIXED_ZIP_TIME` (same names,
    compression and attributes); a Keras ``metadata.json`` gets ``date_saved`` = :data:`FIXED_DATE_SAVED`.
    Entries are streamed, so a multi-GB weights entry is never held in memory."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            out = zipfile.ZipInfo(info.filename, date_time=FIXED_ZIP_TIME)
            out.compress_type = info.compress_type
            out.external_attr = info.external_attr
            out.create_system = info.create_system
            out.file_size = info.file_size  # lets zipfile choose zip64 for a large entry up front
            if info.filename == KERAS_METADATA:
                metadata = json.loads(zin.read(info))
                if isinstance(metadata, dict) and "date_saved" in metadata:
                    metadata["date_saved"] = FIXED_DATE_SAVED
                zout.writestr(out, json.dumps(metadata))
                continue
            with zin.open(info) as f, zout.open(out, "w") as g:
                shutil.copyfileobj(f, g, 1 << 20)


def save_keras_model(model: Any, path: str | os.PathLike) -> Path:
    """``model.save(path)`` with the archive's times fixed (:func:`normalise_zip`), atomically: Keras writes a hidden
    ``.<stem>.XXXX.part.keras`` beside ``path``, its normalised copy is renamed onto ``path``, and both temporaries
    go on any failure (a full disk names ``path``). Needs twice the file's size free while it runs."""
    path = Path(path)
    with atomic_output_path(path) as tmp:
        with naming_path(path):
            fd, raw_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".part.keras", dir=path.parent)
        os.close(fd)
        raw = Path(raw_name)
        try:
            with naming_path(path, raw):
                model.save(raw)
            normalise_zip(raw, tmp)
        finally:
            with contextlib.suppress(FileNotFoundError):
                raw.unlink()
    return path


# matplotlib's metadata keys that hold the time of the save, per format (None drops the key)
_NO_DATES: dict[str, dict[str, None]] = {
    "pdf": {"CreationDate": None},
    "ps": {"CreationDate": None},
    "eps": {"CreationDate": None},
    "svg": {"Date": None},
}
SVG_HASH_SALT = "paper_repro"  # matplotlib's svg.hashsalt: its element ids are random without one


def save_figure(fig: Any, path: str | os.PathLike, *, format: str | None = None, **kwargs: Any) -> Path:
    """``fig.savefig`` to ``path`` atomically, with no time and no random ids in the file: the same figure gives
    the same bytes on every run (PNG, PDF, SVG, PS). ``kwargs`` go to ``savefig`` (``dpi``, ...)."""
    path = Path(path)
    fmt = (format or path.suffix.lstrip(".") or matplotlib.rcParams["savefig.format"]).lower()
    metadata = {**_NO_DATES.get(fmt, {}), **kwargs.pop("metadata", {})}
    with atomic_output_path(path) as tmp, matplotlib.rc_context({"svg.hashsalt": SVG_HASH_SALT}):
        fig.savefig(tmp, format=fmt, metadata=metadata or None, **kwargs)
    return path
