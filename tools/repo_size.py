"""``make size``: how big the repository is: git's pack, the tracked files, and results/ with its largest items.

    python tools/repo_size.py [--top 10] [--json FILE]

Prints ``git count-objects -vH`` (the pack is what a clone downloads: every version of every file), the number
and bytes of the tracked files (as staged: the index's blobs), the same for ``results/``, its largest folders and
files, and whether ``results/`` keeps within :data:`RESULTS_BUDGET_BYTES` and :data:`RESULTS_BUDGET_FILES` and
holds weights only under :data:`WEIGHTS_FOLDERS`. Exit status 1 where it does not (``tests/test_repo_size.py``
fails then too). Weights are committed once per study result, not per intermediate run: each recommit of a
``model.keras`` stays in the pack for good.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# The budget of tracked results/: after issue 41's clean-up (the selection runs left to a tag) results/ held 481
# files and 45.4 MB, 32.7 MB of them the study's weights; about 25 % headroom over both. A change that needs more
# says why in its commit, and raises these there.
RESULTS_BUDGET_BYTES = 57_000_000
RESULTS_BUDGET_FILES = 600

# The only folders of results/ that may hold network weights: the study's shipped networks
# (`make export-weights`) and its pretrained encoders (`make pretrain`). One copy per study result.
WEIGHTS_FOLDERS = ("results/study/weights/", "results/study/pretrained/")
WEIGHTS_SUFFIXES = (".keras", ".h5", ".hdf5", ".npz", ".pt", ".pth", ".ckpt", ".tflite", ".onnx", ".safetensors")


def _git(*args: str, repo: Path = REPO, stdin: str | None = None) -> str:
    return subprocess.run(["git", *args], cwd=repo, input=stdin, capture_output=True, text=True, check=True).stdout


def tracked_files(repo: Path = REPO) -> dict[str, int]:
    """Every tracked path and its size in bytes, as staged (the index's blob; the working tree is not read)."""
    entries = [line.split("\t", 1) for line in _git("ls-files", "-s", "-z", repo=repo).split("\0") if line]
    blobs = [(meta.split()[1], path) for meta, path in entries]
    sizes = _git("cat-file", "--batch-check=%(objectsize)", repo=repo, stdin="".join(f"{b}\n" for b, _ in blobs))
    return {path: int(size) for (_, path), size in zip(blobs, sizes.split(), strict=True)}


def pack_stats(repo: Path = REPO) -> dict[str, str]:
    """``git count-objects -vH`` as a dictionary (count, size, in-pack, packs, size-pack, ...)."""
    return dict(line.split(": ", 1) for line in _git("count-objects", "-vH", repo=repo).splitlines() if ": " in line)


def is_weights(path: str) -> bool:
    return path.lower().endswith(WEIGHTS_SUFFIXES)


def misplaced_weights(paths) -> list[str]:
    """The weight files of ``paths`` under results/ that lie outside :data:`WEIGHTS_FOLDERS`."""
    return sorted(p for p in paths if p.startswith("results/") and is_weights(p) and not p.startswith(WEIGHTS_FOLDERS))


def largest_folders(files: dict[str, int], depth: int = 3, top: int = 10) -> list[tuple[str, int, int]]:
    """(folder, files, bytes) of the ``top`` largest folders ``depth`` components deep (e.g. results/study/weights)."""
    sums: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for path, size in files.items():
        folder = "/".join(path.split("/")[:depth]) if path.count("/") >= depth else str(Path(path).parent)
        sums[folder][0] += 1
        sums[folder][1] += size
    return sorted(((f, n, b) for f, (n, b) in sums.items()), key=lambda r: -r[2])[:top]


def report(repo: Path = REPO, top: int = 10) -> dict:
    files = tracked_files(repo)
    results = {p: s for p, s in files.items() if p.startswith("results/")}
    return {
        "pack": pack_stats(repo),
        "tracked": {"files": len(files), "bytes": sum(files.values())},
        "results": {"files": len(results), "bytes": sum(results.values())},
        "results_budget": {"files": RESULTS_BUDGET_FILES, "bytes": RESULTS_BUDGET_BYTES},
        "results_weights": {
            "files": sum(map(is_weights, results)),
            "bytes": sum(s for p, s in results.items() if is_weights(p)),
        },
        "misplaced_weights": misplaced_weights(results),
        "largest_results_folders": largest_folders(results, top=top),
        "largest_results_files": sorted(results.items(), key=lambda kv: -kv[1])[:top],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=10, help="how many of results/'s largest items to list")
    parser.add_argument("--json", type=Path, help="also write the figures as JSON")
    args = parser.parse_args(argv)
    r = report(top=args.top)
    mb = 1e6
    pack = r["pack"]
    print(
        f"git pack: {pack.get('size-pack', '?')} in {pack.get('packs', '?')} pack(s),"
        f" {pack.get('in-pack', '?')} objects; loose: {pack.get('count', '?')} objects, {pack.get('size', '?')}"
    )
    print(f"tracked: {r['tracked']['files']} files, {r['tracked']['bytes'] / mb:.1f} MB")
    res, budget = r["results"], r["results_budget"]
    print(
        f"results/: {res['files']} files, {res['bytes'] / mb:.1f} MB (budget {budget['files']} files,"
        f" {budget['bytes'] / mb:.1f} MB); weights {r['results_weights']['files']} files,"
        f" {r['results_weights']['bytes'] / mb:.1f} MB"
    )
    print(f"largest results/ folders ({len(r['largest_results_folders'])}):")
    for folder, n, size in r["largest_results_folders"]:
        print(f"  {size / mb:8.2f} MB  {n:4d} files  {folder}")
    print(f"largest results/ files ({len(r['largest_results_files'])}):")
    for path, size in r["largest_results_files"]:
        print(f"  {size / mb:8.2f} MB  {path}")
    problems = []
    if res["bytes"] > budget["bytes"] or res["files"] > budget["files"]:
        problems.append("results/ is over its budget (tools/repo_size.py, RESULTS_BUDGET_*)")
    if r["misplaced_weights"]:
        problems.append(f"weights outside {', '.join(WEIGHTS_FOLDERS)}: {', '.join(r['misplaced_weights'])}")
    for p in problems:
        print(f"repo_size: {p}", file=sys.stderr)
    if args.json:
        args.json.write_text(json.dumps(r, indent=1) + "\n")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
