"""The real TUM ground-truth trajectories that synthetic sequences are rendered along: ``tum:<id>`` references,
where they are looked up, their sha256 pins, and fetching them from TUM's server.

A config names such a trajectory by reference, ``trajectory = "tum:fr1_360"`` (TUM's ``freiburg1_360`` ground
truth, which TUM publishes as ``rgbd_dataset_freiburg1_360-groundtruth.txt``), or by the path of any TUM
trajectory file. A :class:`TrajectoryLookup` resolves a reference to a file on this machine; the first source that
holds it wins:

1. the local mirrors: the folders of ``PAPER_REPRO_TUM_MIRROR`` when it is set (``:``-separated; empty: none;
   the CLI reads it, :meth:`TrajectoryLookup.from_environment`), else ``../shared/tum`` (relative to the folder
   the kit runs from, as every path in the configs);
2. the kit's own copy, ``paper_repro/inputs/tum_trajectories/<id>-groundtruth.txt.gz``;
3. the files ``paper-repro inputs --fetch`` (``make fetch-inputs``) fetched from TUM's server into
   ``data/inputs/tum/``.

Every source must give the file TUM publishes: its text's sha256 is checked against the pin in
``paper_repro/inputs/tum_trajectories/SHA256SUMS``, so each reference means the same bytes wherever it was found,
and a file that differs is an error naming it (not a reason to try the next source). A reference nothing holds
is one error that lists where it was looked for and how to get it. A path (not a reference) is read as given,
its sha256 recorded, nothing pinned.

Within a mirror folder a trajectory is found under any of TUM's or the kit's layouts (:meth:`PinnedTrajectory.
mirror_paths`): ``trajectories/<id>-groundtruth.txt`` and ``<id>/groundtruth.txt`` (``../shared/tum``),
``<id>-groundtruth.txt`` (fetched), TUM's own file name flat or under ``freiburg<N>/`` (a copy of TUM's server),
and an extracted archive's ``<sequence>/groundtruth.txt`` (``make download``'s ``data/tum``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TextIO

from paper_repro.atomic import output_lock
from paper_repro.errors import DownloadError, InputFileError, PaperReproError
from paper_repro.tum.download.transfer import fetch
from paper_repro.tum.sequences import archive_name, dataset_url, freiburg_folder, sequence_name
from paper_repro.tum.text import read_text_bytes

REFERENCE_PREFIX = "tum:"
KIT_COPY_DIR = Path(__file__).resolve().parents[1] / "inputs" / "tum_trajectories"
PINS_FILE = "SHA256SUMS"
LOCAL_MIRROR = Path("../shared/tum")
FETCHED_DIR = Path("data/inputs/tum")
MIRROR_VARIABLE = "PAPER_REPRO_TUM_MIRROR"
# The kit's profiles named ../shared/tum files by path before references existed; results recorded then (the
# committed results/*/metrics.json) name them so, and are read through the lookup like the reference they meant.
LEGACY_PREFIX = "../shared/tum/"
HOW_TO_GET = (
    "run `make fetch-inputs` (TUM's server, sha256-pinned) or set PAPER_REPRO_TUM_MIRROR to a folder holding TUM's "
    "ground-truth files (README.md, 'Inputs')"
)
# ../shared/tum keeps the full freiburg1_desk ground truth beside its first nine frames.
SHARED_COPIES: dict[str, tuple[str, ...]] = {"fr1_desk": ("fr1_desk_first9/groundtruth.txt",)}
_ID = re.compile(r"^fr([123])_([a-z0-9_]+)$")
_PIN_LINE = re.compile(r"^([0-9a-f]{64})  (fr[123]_[a-z0-9_]+)-groundtruth\.txt$")


class InputsError(PaperReproError):
    """An input of the embedded default (a TUM trajectory) is unknown, missing everywhere, or not the pinned file."""


def is_reference(text: str | os.PathLike) -> bool:
    """Whether a config's ``trajectory`` value is a ``tum:<id>`` reference (else it is a path)."""
    return isinstance(text, str) and text.startswith(REFERENCE_PREFIX)


@dataclasses.dataclass(frozen=True)
class PinnedTrajectory:
    """A TUM ground-truth file the kit knows: ``id`` (``fr1_360``) and the sha256 of its text as TUM publishes it."""

    id: str
    sha256: str

    @property
    def reference(self) -> str:
        return REFERENCE_PREFIX + self.id

    @property
    def sequence(self) -> str:
        """TUM's sequence name: ``freiburg1_360``."""
        m = _ID.match(self.id)
        assert m is not None, self.id
        return sequence_name(m.group(1), m.group(2))

    @property
    def file_name(self) -> str:
        """The name of the kit's and the fetched copy: ``fr1_360-groundtruth.txt``."""
        return f"{self.id}-groundtruth.txt"

    @property
    def tum_file_name(self) -> str:
        """TUM's name for the file: ``rgbd_dataset_freiburg1_360-groundtruth.txt``."""
        return f"{archive_name(self.sequence)}-groundtruth.txt"

    def url(self, host: str) -> str:
        """Where TUM's server has it: ``<host>/rgbd/dataset/freiburg1/rgbd_dataset_freiburg1_360-groundtruth.txt``."""
        return dataset_url(host, self.sequence, self.tum_file_name)

    def mirror_paths(self) -> tuple[str, ...]:
        """The paths, relative to a mirror folder, where the file is looked for, in order."""
        return (
            f"trajectories/{self.file_name}",  # ../shared/tum
            *SHARED_COPIES.get(self.id, ()),
            f"{self.id}/groundtruth.txt",  # ../shared/tum/fr1_xyz/, fr2_desk/
            self.file_name,  # data/inputs/tum (fetched)
            self.tum_file_name,
            f"{freiburg_folder(self.sequence)}/{self.tum_file_name}",  # a copy of TUM's rgbd/dataset/
            f"{self.sequence}/groundtruth.txt",  # an extracted archive (make download)
            f"{archive_name(self.sequence)}/groundtruth.txt",
        )


def read_pins(kit_dir: str | os.PathLike = KIT_COPY_DIR) -> dict[str, PinnedTrajectory]:
    """The pins of ``<kit_dir>/SHA256SUMS``: ``<sha256 of the text>  <id>-groundtruth.txt`` per line -> {id: pin}."""
    path = Path(kit_dir) / PINS_FILE
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as e:
        raise InputsError(
            f"{path}: the kit's sha256 pins of the TUM trajectories cannot be read ({e.strerror or e}); "
            "restore the kit's copy: git checkout -- paper_repro/inputs"
        ) from None
    pins: dict[str, PinnedTrajectory] = {}
    for number, line in enumerate(lines, start=1):
        if not line.strip() or line.startswith("#"):
            continue
        m = _PIN_LINE.match(line.strip())
        if m is None:
            raise InputFileError(
                path, f"expected '<64 hex digits>  fr<N>_<name>-groundtruth.txt', found {line!r}", number
            )
        pins[m.group(2)] = PinnedTrajectory(m.group(2), m.group(1))
    return pins


def text_sha256(path: str | os.PathLike) -> str:
    """The sha256 of a TUM text file's bytes (a ``.gz`` file's decompressed bytes)."""
    return hashlib.sha256(read_text_bytes(path)).hexdigest()


def _shown(path: Path) -> str:
    """A path as messages show it: as given when relative, relative to the working folder when inside it."""
    if not path.is_absolute():
        return path.as_posix()
    try:
        return path.relative_to(Path.cwd()).as_posix()
    except ValueError:
        return path.as_posix()


@dataclasses.dataclass(frozen=True)
class ResolvedTrajectory:
    """A trajectory found: ``ref`` as the config names it (``tum:fr1_360`` or a path), the ``path`` read (plain
    text, or gzip for the kit's copy), where it came from (``origin``), its text's ``sha256``, and whether that is
    the kit's pin (``pinned``; a path is never pinned)."""

    ref: str
    path: Path
    origin: str
    sha256: str
    pinned: bool

    @property
    def label(self) -> str:
        """The reference and the file, for messages: ``tum:fr1_360 (paper_repro/inputs/...)``."""
        return self.ref if not is_reference(self.ref) else f"{self.ref} ({_shown(self.path)})"

    def describe(self) -> str:
        """The one line the synth stage prints for it."""
        name = self.ref.removeprefix(REFERENCE_PREFIX)
        check = "sha256 ok" if self.pinned else f"sha256 {self.sha256[:16]}..., not pinned"
        return f"trajectory {name}: {self.origin} {_shown(self.path)} ({check})"


class TrajectoryLookup:
    """Resolves ``tum:<id>`` references (and paths) to files, in the order of the module docstring; each reference
    is resolved (and its file hashed) once per lookup.

    ``mirrors``: local mirror folders searched first (default ``../shared/tum``), shown as ``mirror_label``;
    ``kit_dir``: the kit's copy and its pins; ``fetched_dir``: where :func:`fetch_trajectories` writes. A folder
    that does not exist is skipped.
    """

    def __init__(
        self,
        mirrors: Sequence[str | os.PathLike] = (LOCAL_MIRROR,),
        *,
        mirror_label: str = "local mirror",
        kit_dir: str | os.PathLike = KIT_COPY_DIR,
        fetched_dir: str | os.PathLike = FETCHED_DIR,
    ):
        self.mirrors = tuple(Path(m) for m in mirrors)
        self.mirror_label = mirror_label
        self.kit_dir = Path(kit_dir)
        self.fetched_dir = Path(fetched_dir)
        self._pins: dict[str, PinnedTrajectory] | None = None
        self._resolved: dict[str, ResolvedTrajectory] = {}

    @classmethod
    def from_environment(cls, environ: Mapping[str, str], **kwargs) -> TrajectoryLookup:
        """The lookup ``PAPER_REPRO_TUM_MIRROR`` asks for: when set, its folders (``:``-separated, in order; an empty
        value: none) replace ``../shared/tum`` as the local mirrors."""
        value = environ.get(MIRROR_VARIABLE)
        if value is None:
            return cls(**kwargs)
        return cls([p for p in value.split(os.pathsep) if p], mirror_label=MIRROR_VARIABLE, **kwargs)

    @property
    def pins(self) -> dict[str, PinnedTrajectory]:
        if self._pins is None:
            self._pins = read_pins(self.kit_dir)
        return self._pins

    def pin(self, ref: str) -> PinnedTrajectory:
        """The pin of reference ``ref`` (``tum:fr1_360``); an unknown one is an :class:`InputsError`."""
        key = ref.removeprefix(REFERENCE_PREFIX)
        if key not in self.pins:
            known = ", ".join(REFERENCE_PREFIX + k for k in self.pins)
            raise InputsError(
                f"unknown TUM trajectory {ref!r}; expected one of: {known} (the kit's pins, "
                f"{_shown(self.kit_dir / PINS_FILE)}), or the path of a TUM trajectory file"
            )
        return self.pins[key]

    def sources(self) -> list[tuple[str, Path]]:
        """(label, folder) of every place a reference is looked for, in order."""
        return [
            *((self.mirror_label, m) for m in self.mirrors),
            ("kit copy", self.kit_dir),
            ("fetched", self.fetched_dir),
        ]

    def resolve(self, ref: str | os.PathLike) -> ResolvedTrajectory:
        """The file of ``ref``: a reference through the sources in order, verified against its pin; a path as is."""
        key = os.fspath(ref)
        if key not in self._resolved:
            self._resolved[key] = self._resolve(key)
        return self._resolved[key]

    def resolve_all(self, refs: Iterable[str | os.PathLike]) -> list[ResolvedTrajectory]:
        """Each distinct reference of ``refs`` resolved, in first-mention order (all checked before any is used)."""
        return [self.resolve(r) for r in dict.fromkeys(os.fspath(r) for r in refs)]

    def _resolve(self, ref: str) -> ResolvedTrajectory:
        if not is_reference(ref):
            path = Path(ref)
            return ResolvedTrajectory(path.as_posix(), path, "file", text_sha256(path), pinned=False)
        pin = self.pin(ref)
        for origin, folder in self.sources():
            for rel in [f"{pin.file_name}.gz"] if origin == "kit copy" else pin.mirror_paths():
                path = folder / rel
                if path.is_file():
                    return self._verified(ref, pin, origin, path)
        looked = "; ".join(
            f"{origin} {_shown(folder)}" + ("" if folder.is_dir() else " (no such folder)")
            for origin, folder in self.sources()
        )
        raise InputsError(f"{ref}: TUM's {pin.sequence} ground truth was not found (looked in: {looked}); {HOW_TO_GET}")

    def _verified(self, ref: str, pin: PinnedTrajectory, origin: str, path: Path) -> ResolvedTrajectory:
        digest = text_sha256(path)
        if digest != pin.sha256:
            if origin == "kit copy":
                fix = "the kit's copy was changed or damaged: git checkout -- paper_repro/inputs"
            elif origin == "fetched":
                fix = "delete it and fetch it again (make fetch-inputs)"
            else:
                fix = f"it is not the file TUM publishes; remove it, or point {MIRROR_VARIABLE} elsewhere"
            raise InputsError(
                f"{_shown(path)} ({origin}, for {ref}): its text has sha256 {digest}, not {pin.sha256} pinned in "
                f"{_shown(self.kit_dir / PINS_FILE)}; {fix}"
            )
        return ResolvedTrajectory(ref, path, origin, digest, pinned=True)

    def reference_for(self, source: str) -> str | None:
        """The reference a recorded ground-truth source means (metrics.json's ``groundtruth_provenance.source``):
        itself for a reference, the pinned trajectory a ``../shared/tum/...`` path names (as the kit's profiles
        named them before references), None for any other path."""
        if is_reference(source):
            return source
        if source.startswith(LEGACY_PREFIX):
            rel = source.removeprefix(LEGACY_PREFIX)
            for pin in self.pins.values():
                if rel in pin.mirror_paths():
                    return pin.reference
        return None


# --------------------------------------------------------------------------------------------------------
# Fetching from TUM's server


@dataclasses.dataclass(frozen=True)
class FetchResult:
    id: str
    path: Path
    fetched_bytes: int  # 0 when a verified copy was already there


def fetch_trajectories(
    pins: Iterable[PinnedTrajectory],
    root: str | os.PathLike = FETCHED_DIR,
    *,
    host: str,
    timeout_s: float = 30.0,
    attempts: int = 3,
    progress: TextIO | None = sys.stderr,
) -> list[FetchResult]:
    """Fetch each pinned trajectory from ``host`` (TUM's server, a mirror, ``file://``) into ``root/<id>-
    groundtruth.txt``: streamed to ``root/.downloads/`` with resume (:func:`paper_repro.tum.download.fetch`),
    checked against its pin, then renamed into place, so ``root`` holds only verified files. A verified file
    already there is kept; one that fails its pin is deleted and a :class:`~paper_repro.errors.DownloadError`
    names it."""
    if not re.match(r"^(https?|file)://", host):
        raise DownloadError(f"mirror {host!r} is not a URL; expected e.g. https://cvg.cit.tum.de")
    root = Path(root)
    results = []
    for pin in pins:
        target = root / pin.file_name
        with output_lock(target):
            if target.is_file() and text_sha256(target) == pin.sha256:
                results.append(FetchResult(pin.id, target, 0))
                continue
            partial = root / ".downloads" / f"{pin.file_name}.part"
            partial.parent.mkdir(parents=True, exist_ok=True)
            url = pin.url(host)
            try:
                received = fetch(url, partial, label=pin.id, timeout_s=timeout_s, attempts=attempts, progress=progress)
            finally:
                with contextlib.suppress(OSError):
                    partial.parent.rmdir()  # nothing arrived (a partial file stays for the next run to resume)
            digest = text_sha256(partial)
            if digest != pin.sha256:
                partial.unlink()
                with contextlib.suppress(OSError):
                    partial.parent.rmdir()
                raise DownloadError(
                    f"{pin.id}: {url} has sha256 {digest}, not {pin.sha256} pinned by the kit ({PINS_FILE} of "
                    "paper_repro/inputs/tum_trajectories); nothing was kept"
                )
            os.replace(partial, target)
            with contextlib.suppress(OSError):
                partial.parent.rmdir()  # other partial files stay for their next run
            results.append(FetchResult(pin.id, target, received))
    return results
