"""Build (or verify) the kit's copy of the TUM ground-truth trajectories: paper_repro/inputs/tum_trajectories/.

Every ``tum:<id>`` trajectory the profiles (experiments/*.toml) and the Makefile name is copied whole, byte for
byte, from a local mirror (default ../shared/tum, found as paper_repro.tum.trajectories looks things up) and
gzip-compressed (level 9, no name or time stamp in the header, so the same text gives the same bytes) into
``<id>-groundtruth.txt.gz``; ``SHA256SUMS`` lists the sha256 of each file's text (what the lookup checks,
whichever source gives it). Nothing is trimmed: the files are TUM's as published.

Usage, from the repository root:
    python tools/bundle_tum_trajectories.py [--mirror ../shared/tum] [--check]
``--check`` writes nothing: it verifies that the kit's copy holds exactly those files, each decompressing to the
mirror's bytes.
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # this checkout's paper_repro, whatever an editable install points to
    sys.path.insert(0, str(REPO))

from paper_repro.tum.trajectories import (  # noqa: E402
    KIT_COPY_DIR,
    PINS_FILE,
    REFERENCE_PREFIX,
    PinnedTrajectory,
)

_REF = re.compile(r"tum:(fr[123]_[a-z0-9_]+)")


def referenced_ids() -> list[str]:
    """Every trajectory id the profiles' ``trajectory = "tum:..."`` lines and the Makefile name, sorted."""
    ids = set()
    for path in [*sorted((REPO / "experiments").glob("*.toml")), REPO / "Makefile"]:
        for line in path.read_text().splitlines():
            if path.suffix == ".toml" and not line.strip().startswith("trajectory"):
                continue  # texture-pool ids (tum:<glob>) are not trajectories
            ids.update(_REF.findall(line.split("#", 1)[0] if path.suffix == ".toml" else line))
    return sorted(ids)


def mirror_file(mirror: Path, pin: PinnedTrajectory) -> Path:
    for rel in pin.mirror_paths():
        if (mirror / rel).is_file():
            return mirror / rel
    raise SystemExit(
        f"{mirror}: no ground truth of {REFERENCE_PREFIX}{pin.id} (looked for {', '.join(pin.mirror_paths())})"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mirror", type=Path, default=REPO.parent / "shared" / "tum")
    parser.add_argument("--check", action="store_true", help="verify the kit's copy against the mirror; write nothing")
    args = parser.parse_args()
    lines, total = [], 0
    for id_ in referenced_ids():
        source = mirror_file(args.mirror, PinnedTrajectory(id_, "0" * 64))
        data = source.read_bytes()
        digest = hashlib.sha256(data).hexdigest()
        target = KIT_COPY_DIR / f"{id_}-groundtruth.txt.gz"
        if args.check:
            if gzip.decompress(target.read_bytes()) != data:
                raise SystemExit(f"{target}: does not decompress to {source}")
        else:
            target.write_bytes(gzip.compress(data, compresslevel=9, mtime=0))
        total += target.stat().st_size
        lines.append(f"{digest}  {id_}-groundtruth.txt")
        print(f"{id_}: {source} ({len(data)} bytes) -> {target.name} ({target.stat().st_size} bytes), sha256 {digest}")
    pins = "\n".join(lines) + "\n"
    if args.check:
        if (KIT_COPY_DIR / PINS_FILE).read_text() != pins:
            raise SystemExit(f"{KIT_COPY_DIR / PINS_FILE}: differs from the mirror's sha256 sums")
        extra = {p.name for p in KIT_COPY_DIR.glob("*.gz")} - {f"{i}-groundtruth.txt.gz" for i in referenced_ids()}
        if extra:
            raise SystemExit(f"{KIT_COPY_DIR}: holds files no profile names: {', '.join(sorted(extra))}")
    else:
        (KIT_COPY_DIR / PINS_FILE).write_text(pins)
    print(f"{len(lines)} trajectories, {total / 1e6:.2f} MB compressed{' (checked)' if args.check else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
