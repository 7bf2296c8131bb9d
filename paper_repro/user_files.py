"""Nothing a user owns is overwritten: an output never replaces the command's inputs or a file the kit did not write.

Every command that writes a file named on its command line calls, before any work:

- :func:`check_output_file`: the name of a file, not a folder;
- :func:`refuse_overwriting_inputs`: not one of the files the command reads (the same file after links, hard
  links too), nor inside a folder it reads (a sequence's ``rgb/`` frames);
- :func:`refuse_foreign_file`: an existing file is replaced only if the kit wrote it (a header or the keys of its
  JSON say so), or with ``--force``.

Each refusal is a :class:`~paper_repro.errors.PaperReproError`: one line naming the path, exit status 2.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path

from paper_repro.errors import PaperReproError

PathLike = str | os.PathLike

# What a TUM sequence folder holds that a command reads: the lists, the trajectories and the frame folders.
SEQUENCE_INPUTS = ("groundtruth.txt", "rgb.txt", "depth.txt", "imu.txt", "accelerometer.txt", "rgb", "depth")


def sequence_inputs(folder: PathLike) -> list[Path]:
    """The files and folders of a TUM-layout sequence folder that the kit's commands read."""
    return [Path(folder) / name for name in SEQUENCE_INPUTS]


def check_output_file(path: PathLike) -> None:
    """Refuse a folder (or a link to one) as the name of a file to write."""
    if Path(path).is_dir():
        raise PaperReproError(f"{path}: is a folder; expected the name of a file to write")


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them is missing (or unreadable): compare the resolved names
        return os.path.realpath(a) == os.path.realpath(b)


def _inside(path: str, folder: str) -> bool:
    real, root = os.path.realpath(path), os.path.realpath(folder)
    return real != root and real.startswith(root.rstrip(os.sep) + os.sep)


def refuse_overwriting_inputs(output: PathLike, inputs: Iterable[PathLike | None]) -> None:
    """Refuse ``output`` if it is one of ``inputs`` or lies inside an input that is a folder.

    Links are resolved and hard links compared by inode, so ``--out`` through a link to ``groundtruth.txt`` is
    refused as well. ``None`` entries (an optional input not given) and missing inputs that no link leads to are
    ignored. Call it before any work.
    """
    out = os.fspath(output)
    for given in inputs:
        if given is None:
            continue
        inp = os.fspath(given)
        if os.path.isdir(inp):
            if _same_file(out, inp) or _inside(out, inp):
                raise PaperReproError(f"{output}: inside {inp}, which this command reads; choose an output outside it")
        elif _same_file(out, inp):
            raise PaperReproError(
                f"{output}: is {inp}, an input of this command; writing it would destroy the input "
                "(choose another output)"
            )


def refuse_replacing_inputs(folder: PathLike, inputs: Iterable[PathLike | None]) -> None:
    """Refuse an output folder that holds one of ``inputs``: replacing the folder would delete the input."""
    out = os.fspath(folder)
    for given in inputs:
        if given is not None and (_same_file(os.fspath(given), out) or _inside(os.fspath(given), out)):
            raise PaperReproError(
                f"{folder}: holds {given}, which this command reads; replacing the folder would delete it "
                "(choose another output folder)"
            )


def refuse_foreign_file(path: PathLike, written_by_kit: Callable[[Path], bool], *, force: bool, what: str) -> None:
    """Refuse an existing ``path`` that ``written_by_kit`` does not recognise, unless ``force``.

    ``what`` says what the kit's own files carry (``"the header of paper-repro odometry"``), for the message.
    """
    path = Path(path)
    if force or not (path.exists() or path.is_symlink()):
        return
    if path.is_file() and written_by_kit(path):
        return
    raise PaperReproError(
        f"{path}: exists and was not written by paper-repro (no {what}); "
        "pass --force to replace it, or choose another output"
    )


def has_header_line(*marks: str, lines: int = 64) -> Callable[[Path], bool]:
    """A test for :func:`refuse_foreign_file`: a ``#`` comment line among the file's first lines holds a mark."""

    def test(path: Path) -> bool:
        try:
            with open(path, encoding="utf-8", errors="replace") as f:
                for _, line in zip(range(lines), f, strict=False):
                    if line.startswith("#") and any(m in line for m in marks):
                        return True
        except OSError:
            return False
        return False

    return test


def has_json_keys(*keys: str, limit: int = 64 << 20) -> Callable[[Path], bool]:
    """A test for :func:`refuse_foreign_file`: a JSON object holding every one of ``keys``."""

    def test(path: Path) -> bool:
        try:
            if path.stat().st_size > limit:
                return False
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False
        return isinstance(record, dict) and all(k in record for k in keys)

    return test


def check_output(
    output: PathLike,
    inputs: Iterable[PathLike | None],
    written_by_kit: Callable[[Path], bool],
    *,
    force: bool,
    what: str,
) -> None:
    """All three checks on one output file: a file name, none of the inputs, not a foreign file (unless ``force``)."""
    check_output_file(output)
    refuse_overwriting_inputs(output, inputs)
    refuse_foreign_file(output, written_by_kit, force=force, what=what)


# --------------------------------------------------------------------------------------------------------
# odometry --out: the trajectory and its coverage sidecar

ODOMETRY_MARK = "estimated trajectory of "  # the first header line of every trajectory run_odometry writes
MODEL_CONFIG = "config.toml"  # the experiment config saved beside a trained model.keras
MODEL_CALIBRATION = "calibration.json"  # the gains fitted for it (paper_repro.scoring.gains)


def coverage_path(trajectory_path: PathLike) -> Path:
    """The sidecar beside a trajectory: ``<method>.coverage.json`` (what was bridged and handed over)."""
    path = Path(trajectory_path)
    return path.with_name(f"{path.stem}.coverage.json")


def check_odometry_output(
    out: PathLike,
    model_file: PathLike,
    sequence_folder: PathLike,
    config_file: PathLike | None = None,
    fallback_model_file: PathLike | None = None,
    *,
    force: bool = False,
) -> None:
    """Refuse an ``odometry --out`` that would replace an input or a file the kit did not write (one line, exit 2).

    The inputs: the model and the config and calibration beside it (and the fallback model's), ``config_file``,
    and the sequence's lists, trajectories and frame folders. Both the trajectory and its sidecar are checked.
    """
    inputs: list[PathLike | None] = [config_file, *sequence_inputs(sequence_folder)]
    for model in (model_file, fallback_model_file):
        if model is not None:
            parent = Path(model).parent
            inputs += [model, parent / MODEL_CONFIG, parent / MODEL_CALIBRATION]
    check_output(
        out, inputs, has_header_line(ODOMETRY_MARK, "model sha256 "), force=force, what="header of paper-repro odometry"
    )
    check_output(
        coverage_path(out),
        inputs,
        has_json_keys("sidecar", "trajectory"),
        force=force,
        what="coverage record of paper-repro odometry",
    )
