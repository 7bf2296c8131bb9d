"""tools/validation_probe.py: choices are made on validation sequences, so a test sequence is refused."""

from __future__ import annotations

import pytest

from paper_repro.config import load_experiment, write_resolved
from paper_repro.errors import PaperReproError

from .conftest import REPO, load_tool


def _tool():
    return load_tool("validation_probe")


def test_a_test_sequence_of_the_models_experiment_is_refused_before_anything_runs(tmp_path):
    tool = _tool()
    run = tmp_path / "run"
    run.mkdir()
    write_resolved(load_experiment(REPO / "experiments" / "study.toml"), run / "config.toml")
    model = f"m={run / 'model.keras'}"  # never loaded: the refusal comes first
    with pytest.raises(PaperReproError, match=r"synth_fr2_desk: a test sequence of split 'fr2'"):
        tool.main(["--sequence", str(tmp_path / "synth_fr2_desk"), "--out", str(tmp_path / "out"), model])
    assert not (tmp_path / "out").exists()
    # A validation sequence passes the check and fails only later, on its missing ground truth.
    with pytest.raises(PaperReproError, match="groundtruth.txt"):
        tool.main(["--sequence", str(tmp_path / "val_fr2_coke"), "--out", str(tmp_path / "out"), model])
