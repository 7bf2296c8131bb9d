"""The kit's exceptions. The CLI turns every :class:`PaperReproError` into one line on stderr and exit 2."""

from __future__ import annotations

import os


class PaperReproError(Exception):
    """Base class of every error the kit raises on purpose (bad input, missing runs, bad configs)."""


class InputFileError(PaperReproError):
    """A file the kit reads is missing or malformed.

    The message always names the file, the line where there is one, and what was expected.
    """

    def __init__(self, path: str | os.PathLike, message: str, line: int | None = None):
        self.path = os.fspath(path)
        self.line = line
        self.detail = message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


class TUMFormatError(InputFileError):
    """A TUM RGB-D file (trajectory, frame list, accelerometer, IMU, PNG) does not follow the format."""


class ConfigError(InputFileError):
    """An experiment config is malformed: unknown key, missing key, wrong type."""


class DownloadError(PaperReproError):
    """Fetching, verifying or extracting a dataset archive failed; the message names the URL or the file."""


class ModelError(PaperReproError, ValueError):
    """A network cannot be built or initialised as asked: a bad layer list, an image size the strides do not
    divide, an unknown modality, pretrained weights whose shapes differ."""
