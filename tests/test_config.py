from __future__ import annotations

import dataclasses
import re
import tomllib

import pytest
import tomli_w

from paper_repro.cli import main
from paper_repro.config import load_experiment, schema, synth_schema, write_resolved
from paper_repro.config.added import ADDED_KEYS
from paper_repro.config.dump import RESOLVED_MARK, dump_experiment
from paper_repro.config.schema import INTERNAL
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
        ("[baseline]\nflow_finest_scale = -1\n", [], "baseline.flow_finest_scale must be >= 0"),
        ("[baseline]\nflow_finest_scale = 0.5\n", [], "baseline.flow_finest_scale must be an integer"),
        ("", ["baseline.flow_gradient_iterations=0"], "baseline.flow_gradient_iterations must be >= 1"),
        ("", ["baseline.flow_refinement_iterations=-1"], "baseline.flow_refinement_iterations must be >= 0"),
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


# --------------------------------------------------------------------------------------------------------
# Keys of the network variants removed in issue 41 (paper_repro.config.removed)

REMOVED = [
    ('[model]\nmotion_prior = "flow_depth"\n', [], "model.motion_prior was removed", "baseline flow_depth`"),
    ('[model]\nmotion_prior = "none"\n', [], "model.motion_prior was removed", "baseline flow_depth`"),
    ("[model]\nprior_iterations = 16\n", [], "model.prior_iterations configured model.motion_prior", "[baseline]"),
    ("[model]\nprior_gyro_gate_deg = 4.0\n", [], "model.prior_gyro_gate_deg was removed", "flow_depth_gyro`"),
    ('[data]\nrgb_input = "flow"\n', [], "data.rgb_input was removed", "the two frames"),
    ("[data]\nflow_finest_scale = 0\n", [], "data.flow_finest_scale configured data.rgb_input", "[baseline] flow_*"),
    ("", ['data.rgb_input="frames"'], "data.rgb_input was removed", "(given by --set"),
    ("", ["model.prior_warps=1"], "model.prior_warps configured model.motion_prior", "(given by --set"),
]


@pytest.mark.parametrize(("text", "overrides", "message", "where"), REMOVED)
def test_a_profile_setting_a_removed_variant_is_told_where_it_went(tmp_path, text, overrides, message, where):
    """A profile or --set naming a removed key is refused, even at its old neutral value: the key, that it was
    removed, and where the classical part lives now."""
    path = _profile(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_experiment(path, overrides)
    detail = str(info.value)
    assert message in detail and "issue 41" in detail and where in detail and "git history" in detail
    assert str(path) in detail


def _resolved_with(tmp_path, data: str, model: str):
    """The smoke profile's resolved config as a run wrote it before issue 41: the removed keys in [data] and
    [model] (the values a shipped run's config.toml holds, unless told otherwise)."""
    text = write_resolved(load_experiment(EXPERIMENTS / "smoke.toml"), tmp_path / "run.toml").read_text()
    text = text.replace("[data]\n", f"[data]\n{data}", 1).replace("[model]\n", f"[model]\n{model}", 1)
    path = tmp_path / "old.toml"
    path.write_text(text)
    return path


NEUTRAL_DATA = 'rgb_input = "frames"\nflow_preset = "medium"\n'
NEUTRAL_MODEL = (
    'motion_prior = "none"\nprior_min_depth_m = 0.1\nprior_border_px = 3\nprior_reweights = 3\n'
    "prior_residual_floor_px = 0.3\nprior_iterations = 0\nprior_warps = 0\nprior_gyro_gate_deg = 0.0\n"
)


def test_a_resolved_config_of_before_the_removal_loads_where_the_variants_were_off(tmp_path):
    smoke = load_experiment(EXPERIMENTS / "smoke.toml")
    old = load_experiment(_resolved_with(tmp_path, NEUTRAL_DATA, NEUTRAL_MODEL))
    assert dataclasses.replace(old, name=smoke.name) == smoke
    for data, model, key in (
        ('rgb_input = "flow"\n', NEUTRAL_MODEL, "data.rgb_input"),
        (NEUTRAL_DATA, NEUTRAL_MODEL.replace('"none"', '"flow_depth"'), "model.motion_prior"),
        (NEUTRAL_DATA, NEUTRAL_MODEL.replace("gate_deg = 0.0", "gate_deg = 4.0"), "model.prior_gyro_gate_deg"),
    ):
        with pytest.raises(ConfigError, match=rf"{re.escape(key)} was removed \(issue 41"):
            load_experiment(_resolved_with(tmp_path, data, model))
    # Without the header the kit writes, it is a profile: the neutral values are refused too.
    path = _resolved_with(tmp_path, NEUTRAL_DATA, NEUTRAL_MODEL)
    path.write_text(path.read_text().split("\n", 1)[1])
    with pytest.raises(ConfigError, match="data.rgb_input was removed"):
        load_experiment(path)


def test_every_shipped_runs_config_still_loads():
    """The committed runs load: the study's weights and pretrained encoders and its results were written before
    issue 41, with the removed keys at their neutral values; the demo's results since."""
    shipped = [
        *sorted((REPO / "results" / "study" / "weights").glob("*/*/seed*/config.toml")),
        REPO / "results" / "study" / "pretrained" / "config.toml",
        REPO / "results" / "study" / "config.toml",
        REPO / "results" / "demo" / "config.toml",
    ]
    assert len(shipped) == 45 + 3
    written_before = [p for p in shipped if 'motion_prior = "none"' in p.read_text()]
    assert len(written_before) >= 45, "the old keys' path is exercised by the study's weights"
    for path in shipped:
        load_experiment(path)


# --------------------------------------------------------------------------------------------------------
# No hyperparameter defaults in code (issue 41): every value from experiments/base.toml

# The only config fields with a default in code, each with why it is structural, not a hyperparameter.
CODE_DEFAULTS_ALLOWED: dict[str, str] = {
    "SplitConfig.validation": "a split without validation sequences ([splits.*] entries omit it)",
    "SplitConfig.window_stride": "0: the split takes train.window_stride (a per-split override, usually absent)",
    "SynthSequenceConfig.follows": "a [[synth.sequences]] entry that follows no TUM sequence omits it",
    "BaselineConfig.flow_finest_scale": "None, DIS's preset's own: TOML has no null, an absent key leaves it unset",
    "BaselineConfig.flow_gradient_iterations": "None, as flow_finest_scale",
    "BaselineConfig.flow_refinement_iterations": "None, as flow_finest_scale",
    "BaselineConfig.prior_warp_finest_scale": "None: flow_finest_scale's, as flow_finest_scale",
}


def _config_dataclasses() -> list[type]:
    return [
        cls
        for module in (schema, synth_schema)
        for cls in vars(module).values()
        if isinstance(cls, type) and dataclasses.is_dataclass(cls) and cls.__module__ == module.__name__
    ]


def test_no_config_field_has_a_code_default_outside_the_allowed_list():
    with_default = {
        f"{cls.__name__}.{f.name}"
        for cls in _config_dataclasses()
        for f in dataclasses.fields(cls)
        if not f.metadata.get(INTERNAL)
        and (f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING)
    }
    assert with_default == set(CODE_DEFAULTS_ALLOWED)


@pytest.mark.parametrize(
    ("section", "key"),
    [("data", "cache_workers"), ("train", "pretrained_encoders"), ("synth", "motions"), ("budget", None)],
)
def test_a_profile_without_a_key_is_refused_naming_the_file_and_key(tmp_path, section, key):
    text = (EXPERIMENTS / "base.toml").read_text()
    if key is None:  # the whole table
        start = text.index(f"\n[{section}]\n") + 1
        text = text[:start] + text[text.index("\n[", start + 1) + 1 :]
        missing = section
    else:
        start = text.index(f"\n{key} = ", text.index(f"\n[{section}]\n")) + 1
        text = text[:start] + text[text.index("\n", start) + 1 :]
        missing = f"{section}.{key}"
    path = tmp_path / "nobase.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_experiment(path)
    assert str(info.value).startswith(f"{path}: missing key {missing!r}")


def test_added_keys_name_schema_fields():
    resolved = tomllib.loads(dump_experiment(load_experiment(EXPERIMENTS / "base.toml")))
    for dotted in ADDED_KEYS:
        node = resolved
        for name in dotted.split("."):
            assert isinstance(node, dict) and name in node, dotted
            node = node[name]


def test_a_resolved_config_of_before_the_added_keys_loads_with_what_its_run_had(tmp_path):
    smoke = load_experiment(EXPERIMENTS / "smoke.toml")
    tables = tomllib.loads(dump_experiment(smoke))
    for dotted in ADDED_KEYS:  # every key added since the first runs, gone
        *parents, key = dotted.split(".")
        node = tables
        for name in parents:
            node = node.get(name, {})
        node.pop(key, None)
    path = tmp_path / "old.toml"
    path.write_text(f"{RESOLVED_MARK}'smoke', written by paper_repro.\n" + tomli_w.dumps(tables))
    old = load_experiment(path)
    assert old.data.cache_workers == 1 and old.imu.bridge_max_gap_s == 0.0 and old.synth.motions == ()
    assert old.synth.texture_pools.train == ("tum:*/rgb/*.png",)
    assert old.train.augment.frame_steps == (1,) and old.train.augment.flip_prob == 0.0
    assert (old.train.loss_scale, old.train.checkpoint, old.train.pretrained_encoders) == ("physical", "last", ())
    assert old.budget.goal_ate_m == {} and old.calibrate.modalities == () and old.pretrain.modalities == ()
    assert (old.model.rgbd_fusion, old.baseline.flow_preset) == ("late", "medium")
    assert old.check.require_fused_below_zero is False
    # Without the header the kit writes, it is a profile: the first key missing is refused.
    path.write_text(path.read_text().split("\n", 1)[1])
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(path))}: missing key 'data.cache_workers'"):
        load_experiment(path)
