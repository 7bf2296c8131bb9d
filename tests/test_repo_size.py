"""tools/repo_size.py (``make size``): tracked results/ keeps within its budget and holds weights only where the
study's shipped networks and pretrained encoders live."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from .conftest import REPO, load_tool


def _tool():
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout: nothing is tracked to measure")
    return load_tool("repo_size")


def test_tracked_results_keep_within_the_budget():
    tool = _tool()
    results = {p: s for p, s in tool.tracked_files().items() if p.startswith("results/")}
    assert results, "no tracked file under results/"
    assert len(results) <= tool.RESULTS_BUDGET_FILES, f"{len(results)} tracked files under results/"
    assert sum(results.values()) <= tool.RESULTS_BUDGET_BYTES, f"{sum(results.values())} bytes under results/"


def test_results_hold_weights_only_under_the_weights_folders():
    tool = _tool()
    assert tool.misplaced_weights(tool.tracked_files()) == []


def test_a_weights_file_is_known_by_its_suffix_and_its_folder():
    tool = load_tool("repo_size")
    paths = [
        "results/study/weights/fr1/rgb/seed0/model.keras",
        "results/study/pretrained/rgb_encoder.weights.h5",
        "results/study/selection/levers/run/model.keras",
        "results/demo/checkpoint.H5",
        "results/study/weights_old/model.keras",
        "results/study/selection/levers/history.csv",
        "runs/study/fr1/rgb/seed0/model.keras",
    ]
    assert tool.misplaced_weights(paths) == [
        "results/demo/checkpoint.H5",
        "results/study/selection/levers/run/model.keras",
        "results/study/weights_old/model.keras",
    ]


def test_the_sizes_are_the_index_blobs_and_the_report_prints(tmp_path):
    tool = _tool()
    files = tool.tracked_files()
    assert files["Makefile"] == len(
        subprocess.run(["git", "show", ":Makefile"], cwd=REPO, capture_output=True, check=True).stdout
    )
    assert tool.main(["--top", "3", "--json", str(tmp_path / "size.json")]) == 0
    assert (tmp_path / "size.json").is_file()
