"""tools/bundle_tum_trajectories.py: the kit's copy of the TUM trajectories regenerates from the mirror."""

from __future__ import annotations

import gzip
import hashlib
import subprocess
import sys

from .conftest import REPO, load_tool


def test_the_committed_copy_and_its_sha256sums_regenerate_byte_for_byte(tum):
    tool = load_tool("bundle_tum_trajectories")
    ids = tool.referenced_ids()
    assert ids, "no tum:<id> trajectory named by the profiles or the Makefile"
    lines = []
    for id_ in ids:
        data = tool.mirror_file(tum, tool.PinnedTrajectory(id_, "0" * 64)).read_bytes()
        committed = (tool.KIT_COPY_DIR / f"{id_}-groundtruth.txt.gz").read_bytes()
        assert gzip.compress(data, compresslevel=9, mtime=0) == committed, id_  # what the tool writes
        lines.append(f"{hashlib.sha256(data).hexdigest()}  {id_}-groundtruth.txt")
    assert (tool.KIT_COPY_DIR / tool.PINS_FILE).read_text() == "\n".join(lines) + "\n"


def test_check_passes_on_the_committed_copy_and_writes_nothing(tum):
    before = {p.name: p.read_bytes() for p in (REPO / "paper_repro" / "inputs" / "tum_trajectories").iterdir()}
    proc = subprocess.run(
        [sys.executable, str(REPO / "tools" / "bundle_tum_trajectories.py"), "--mirror", str(tum), "--check"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "(checked)" in proc.stdout
    after = {p.name: p.read_bytes() for p in (REPO / "paper_repro" / "inputs" / "tum_trajectories").iterdir()}
    assert after == before
