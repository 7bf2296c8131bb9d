"""The classical flow-depth baselines' settings: every one from [baseline], none from [model] or the networks'
input size (paper_repro.baselines.flow_depth)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from paper_repro.baselines import FlowDepthSettings
from paper_repro.config import load_experiment

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


@pytest.mark.parametrize("profile", ["base", "demo", "study", "smoke"])
def test_the_flow_depth_settings_are_the_baseline_sections(profile):
    cfg = load_experiment(EXPERIMENTS / f"{profile}.toml")
    b, s = cfg.baseline, FlowDepthSettings.from_config(cfg)
    assert (s.image_height, s.image_width) == (b.flow_depth_image_height, b.flow_depth_image_width)
    assert s.solver() == {
        "border_px": b.prior_border_px,
        "min_depth_m": b.prior_min_depth_m,
        "residual_floor_px": b.prior_residual_floor_px,
        "reweights": b.prior_reweights,
        "iterations": b.prior_iterations,
    }
    assert (s.flow_preset, s.flow_finest_scale, s.warps, s.warp_finest_scale) == (
        b.flow_preset,
        b.flow_finest_scale,
        b.prior_warps,
        b.prior_warp_finest_scale,
    )
    assert s.depth_clip_m == cfg.data.depth_clip_m  # the depth every method reads


def test_the_networks_settings_leave_the_flow_depth_baseline_alone():
    base = load_experiment(EXPERIMENTS / "study.toml")
    other = load_experiment(
        EXPERIMENTS / "study.toml",
        ["data.image_height=32", "data.image_width=48", "model.pose_lstm_units=7", "train.epochs=1"],
    )
    assert FlowDepthSettings.from_config(other) == FlowDepthSettings.from_config(base)
    for key, value in (("prior_iterations", 3), ("prior_warps", 0), ("flow_depth_image_width", 80)):
        changed = dataclasses.replace(base, baseline=dataclasses.replace(base.baseline, **{key: value}))
        assert FlowDepthSettings.from_config(changed) != FlowDepthSettings.from_config(base), key
