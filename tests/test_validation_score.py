"""tools/validation_score.py: trained runs scored on their split's validation sequences only, never a test one.

No network is trained or loaded: the library calls the tool makes are replaced by autospecced stand-ins (so a call
that no longer matches the library's signature fails here), over a constant-velocity ground truth.
"""

from __future__ import annotations

import json
from unittest import mock

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paper_repro.config import load_experiment
from paper_repro.tum.files import Trajectory

from .conftest import REPO, load_tool

STUDY = REPO / "experiments" / "study.toml"


def _line(n: int, step_m: float) -> Trajectory:
    """``n`` poses 0.1 s apart, each ``step_m`` further along x and turned 0.01 rad more about z."""
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.from_rotvec(np.outer(0.01 * np.arange(n), [0.0, 0.0, 1.0])).as_matrix()
    poses[:, 0, 3] = step_m * np.arange(n)
    return Trajectory.from_poses(np.arange(n) * 0.1, poses)


def test_the_split_and_the_modality_are_required():
    tool = load_tool("validation_score")
    with pytest.raises(SystemExit) as e:
        tool.main(["--experiment", str(STUDY), "--modality", "rgb"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        tool.main(["--experiment", str(STUDY), "--split", "fr2"])
    assert e.value.code == 2


def test_only_the_splits_validation_sequences_are_scored(tmp_path, capsys):
    import paper_repro.scoring.sequence_estimate as sequence
    import paper_repro.scoring.trained_network as networks
    import paper_repro.tum.files as files
    import paper_repro.tum.layout as layout

    cfg = load_experiment(STUDY)
    split = cfg.split("fr2")
    scored: list[str] = []

    def source(cfg, folder, inputs, name):
        scored.append(name)
        return name

    def predict(cfg, model, source, fallback_model=None, fallback_name=""):
        return mock.Mock(trajectory=_line(20, 0.009))  # 90 % of the true step: a shrunk estimate

    model = mock.Mock(input_names=["rgb"])
    with (
        mock.patch.object(networks, "load_trained", autospec=True, return_value=model) as load,
        mock.patch.object(sequence, "prediction_source", autospec=True, side_effect=source),
        mock.patch.object(sequence, "predict_sequence", autospec=True, side_effect=predict),
        mock.patch.object(files, "read_groundtruth", autospec=True, return_value=_line(20, 0.01)),
        mock.patch.object(layout, "sequence_dir", autospec=True, side_effect=lambda root, name: tmp_path / name),
    ):
        out = tmp_path / "scores.json"
        args = ["--experiment", str(STUDY), "--split", "fr2", "--modality", "rgb", "--seed", "0", "--out", str(out)]
        assert load_tool("validation_score").main(args) == 0
    load.assert_called_once_with(mock.ANY, "fr2", "rgb", 0)
    assert scored == list(split.validation)
    assert not set(scored) & set(split.test)
    rows = json.loads(out.read_text())
    assert [r["sequence"] for r in rows] == list(split.validation)
    assert [json.loads(line) for line in capsys.readouterr().out.splitlines()] == rows
    row = rows[0]
    assert {row["split"], row["modality"], row["seed"]} == {"fr2", "rgb", 0}
    assert row["rpe_trans_mm"] == pytest.approx(1.0, abs=0.01)  # 1 mm short of the true 10 mm step
    assert row["rpe_trans_ratio"] == pytest.approx(0.1, abs=0.001)
    assert row["rpe_rot_ratio"] == pytest.approx(0.0, abs=0.001)  # its rotations are the true ones
    assert row["zero_ate_m"] > row["ate_m"] >= 0
