from __future__ import annotations

import re

import pytest

from paper_repro.cli import main
from paper_repro.config import load_experiment, write_resolved
from paper_repro.errors import ConfigError

from .conftest import REPO

EXPERIMENTS = REPO / "experiments"


def test_paper_profile_has_the_papers_values():
    cfg = load_experiment(EXPERIMENTS / "paper.toml")
    assert cfg.name == "paper"
    assert (cfg.data.image_width, cfg.data.image_height) == (640, 448)
    assert cfg.data.frame_rate_hz == 10.0 and cfg.imu.rate_hz == 100.0
    assert cfg.imu.sigma_acc == 0.5 and cfg.imu.sigma_gyro == 0.5
    assert cfg.split("fr1").test == ("freiburg1_room",)
    assert "freiburg3_long_office_household" not in cfg.split("fr3").train


@pytest.mark.parametrize("profile", sorted(p.name for p in EXPERIMENTS.glob("*.toml")))
def test_every_profile_loads_and_round_trips(tmp_path, profile):
    cfg = load_experiment(EXPERIMENTS / profile)
    again = load_experiment(write_resolved(cfg, tmp_path / "resolved.toml"))
    assert again == cfg


def _profile(tmp_path, text):
    (tmp_path / "base.toml").write_text((EXPERIMENTS / "base.toml").read_text())
    path = tmp_path / "child.toml"
    path.write_text('base = "base.toml"\n' + text)
    return path


def test_child_overrides_one_key_and_keeps_the_rest(tmp_path):
    cfg = load_experiment(_profile(tmp_path, "[data]\nimage_width = 160\n"), ["imu.sigma_acc=0.1"])
    assert cfg.data.image_width == 160
    assert cfg.data.image_height == 448
    assert cfg.imu.sigma_acc == 0.1
    assert cfg.name == "child"


@pytest.mark.parametrize(
    ("text", "overrides", "expected"),
    [
        ("[data]\nimage_widht = 160\n", [], "unknown key data.'image_widht'; expected one of:"),
        ("[data]\nimage_width = '160'\n", [], "data.image_width must be an integer. Received: '160'"),
        ("[imu]\nsigma_acc = true\n", [], "imu.sigma_acc must be a number"),
        ("", ["train.nope=1"], "unknown key train.'nope'"),
        ("[data\n", [], "not valid TOML"),
        ("", ["splits.fr1.window_stride=-1"], "splits.fr1.window_stride must be >= 0"),
        ("", ["train.augment.frame_steps=[1, 0]"], "train.augment.frame_steps[1] must be >= 1"),
        ("", ["train.augment.frame_steps=[]"], "train.augment.frame_steps must not be empty"),
        ("", ["model.early_depth_scale=0"], "model.early_depth_scale must be > 0"),
        ("[data]\nflow_finest_scale = -1\n", [], "data.flow_finest_scale must be >= 0"),
        ("[data]\nflow_finest_scale = 0.5\n", [], "data.flow_finest_scale must be an integer"),
        ("", ["data.flow_gradient_iterations=0"], "data.flow_gradient_iterations must be >= 1"),
        ("", ["data.flow_refinement_iterations=-1"], "data.flow_refinement_iterations must be >= 0"),
    ],
)
def test_bad_configs_name_the_file_and_key(tmp_path, text, overrides, expected):
    path = _profile(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_experiment(path, overrides)
    assert str(path) in str(info.value) or "base.toml" in str(info.value)
    assert expected in str(info.value)


def test_missing_key_and_cycle(tmp_path):
    (tmp_path / "a.toml").write_text('base = "b.toml"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    with pytest.raises(ConfigError, match="inheritance cycle"):
        load_experiment(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text('description = "x"\n')
    with pytest.raises(ConfigError, match="missing key 'seed'"):
        load_experiment(tmp_path / "c.toml")


def test_unknown_split_is_a_clear_error():
    cfg = load_experiment(EXPERIMENTS / "paper.toml")
    with pytest.raises(ConfigError, match="unknown split 'fr9'; expected one of: fr1, fr2, fr3"):
        cfg.split("fr9")


def test_split_errors_name_the_file_the_config_came_from(tmp_path):
    resolved = write_resolved(load_experiment(EXPERIMENTS / "paper.toml"), tmp_path / "elsewhere.toml")
    cfg = load_experiment(resolved)
    with pytest.raises(ConfigError) as error:
        cfg.split("fr9")
    assert str(error.value).startswith(f"{resolved}: unknown split 'fr9'")


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("train.rotation=quat", "train.rotation must be one of 'rotvec', 'euler'. Received: 'quat'"),
        ("model.feature_reduction=max", "model.feature_reduction must be one of 'flatten', 'avgpool'"),
        ("predict.dtype_policy=float64", "predict.dtype_policy must be one of 'trained', 'float32', "),
        ("train.checkpoint=1", "train.checkpoint must be a string. Received: 1"),
        ("model.rgbd_fusion=mid", "model.rgbd_fusion must be one of 'late', 'early'. Received: 'mid'"),
        ("train.fused_init=rgb", "train.fused_init must be one of 'encoders', 'rgbd'. Received: 'rgb'"),
    ],
)
def test_choices_are_checked_at_load(override, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_experiment(EXPERIMENTS / "smoke.toml", [override])


def test_config_command_prints_resolved_toml(capsys):
    assert main(["config", "--experiment", str(EXPERIMENTS / "paper.toml"), "--set", "data.image_width=320"]) == 0
    out = capsys.readouterr().out
    assert "image_width = 320" in out
    assert main(["config", "--experiment", str(EXPERIMENTS / "missing.toml")]) == 2


def test_sequence_names_lists_each_once():
    cfg = load_experiment(EXPERIMENTS / "paper.toml")
    assert cfg.sequence_names() == (
        "freiburg1_360",
        "freiburg1_room",
        "freiburg2_360_hemisphere",
        "freiburg2_desk",
        "freiburg3_long_office_household",
    )


def test_a_profile_defining_splits_replaces_the_parents(tmp_path):
    cfg = load_experiment(_profile(tmp_path, '[splits.only]\ntrain = ["a"]\ntest = ["b"]\n'))
    assert list(cfg.splits) == ["only"]
    assert load_experiment(EXPERIMENTS / "smoke.toml").sequence_names() == (
        "smoke_fr1_xyz",
        "smoke_fr1_desk_val",
        "smoke_fr2_desk",
    )


def test_a_split_may_set_its_own_window_stride():
    from paper_repro.train import window_stride

    cfg = load_experiment(EXPERIMENTS / "study.toml")
    assert cfg.train.window_stride == 4
    assert window_stride(cfg, "fr1") == 4  # 0: the train section's
    assert window_stride(cfg, "fr3") == 8
    assert window_stride(load_experiment(EXPERIMENTS / "study.toml", ["splits.fr1.window_stride=3"]), "fr1") == 3
