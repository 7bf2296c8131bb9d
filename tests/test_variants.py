"""The method variants' registry (issue 41, "a home per variant"): each variant's module declares its settings, its
Table II line and its hooks, and the core asks the registry. A toy variant registered here (not in the library)
shows that a new variant reaches Table II and the training through the hooks without an edit to a core file."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from paper_repro.config import load_experiment, method_deviations
from paper_repro.config.deviations import DEVIATIONS, all_deviations, paper_profile
from paper_repro.variants import Deviation, Shown, Variant, active_variants, register, unregister, variants

from .conftest import REPO

TOY_TEXT = "a toy variant of a test, not the paper's {paper}"


class Toy(Variant):
    """Selected by the experiment's name; applies to the imu and rgbd networks."""

    name = "toy"
    config_keys = ("toy.strength",)
    deviation = Deviation("toy.strength", lambda c: Shown("on" if c.name == "toy" else "off"), TOY_TEXT, "train.epochs")

    def __init__(self):
        self.started: list[str] = []

    def active(self, cfg) -> bool:
        return cfg.name == "toy"

    def networks(self, cfg) -> tuple[str, ...]:
        return ("imu", "rgbd")

    def training_key(self, cfg, modality, settings, resolved) -> None:
        if modality is None or modality in self.networks(cfg):
            settings["toy"] = {"strength": 1 if self.active(cfg) else 0}

    def frame_step(self, cfg, seed):
        return lambda key: 1 + (seed + int(key)) % 2

    def start_network(self, cfg, model, modality):
        self.started.append(modality)
        return f"toy started {modality}"

    def encoder_sources(self, cfg, modality, sources):
        return {e: m for e, m in sources.items() if e != "depth"}  # the rgbd network's depth encoder from scratch

    def loss_options(self, cfg, stats):
        return {"component_std": [2.0] * 6}


@pytest.fixture
def toy():
    variant = register(Toy())
    try:
        yield variant
    finally:
        unregister("toy")


@pytest.fixture(scope="module")
def study():
    return load_experiment(REPO / "experiments" / "study.toml")


def test_every_variant_owns_its_settings_and_brings_its_table2_line():
    names = [v.name for v in variants()]
    assert names == [
        "loss_scale",
        "frame_steps",
        "pretrained_encoders",
        "calibrated_gains",
        "rgbd_fusion",
        "fused_init",
    ]
    paper = paper_profile()
    for v in variants():
        assert v.config_keys and v.deviation in all_deviations() and v.deviation not in DEVIATIONS
        assert not v.active(paper)  # the paper's profile selects no variant
        for key in v.config_keys:  # each setting is one of the config's
            node = paper
            for part in key.split("."):
                node = getattr(node, part)
    keys = [d.key for d in all_deviations()]
    assert keys.index("train.loss_scale") == 1 + keys.index("train.rotation_weight")  # placed by its ``after``


def test_the_study_selects_its_variants(study):
    assert [v.name for v in active_variants(study)] == ["loss_scale", "pretrained_encoders"]
    assert [v.name for v in active_variants(study, "imu")] == ["loss_scale"]


def test_a_toy_variant_reaches_table2_and_the_training_key_through_the_registry(toy, study):
    from paper_repro.train import encoder_sources, pretrained_sources, training_settings
    from paper_repro.variants import registry

    cfg = dataclasses.replace(study, name="toy")
    lines = method_deviations(cfg)
    keys = [line.split(" = ")[0] for line in lines]
    assert keys[keys.index("train.epochs") + 1] == "toy.strength"
    assert "toy.strength = on: a toy variant of a test, not the paper's off" in lines
    assert "toy.strength" not in [line.split(" = ")[0] for line in method_deviations(study)]
    split = next(iter(cfg.splits))
    assert training_settings(cfg, split, "imu")["toy"] == {"strength": 1}
    assert training_settings(study, split, "imu")["toy"] == {"strength": 0}  # a run's key changes with the setting
    assert "toy" not in training_settings(cfg, split, "rgb")
    assert encoder_sources(cfg, "rgbd") == {"rgb": "rgb"} and pretrained_sources(cfg, "rgbd") == ("rgb",)
    assert encoder_sources(study, "rgbd") == {"rgb": "rgb", "depth": "depth"}
    step = registry.frame_step(cfg, 3)
    assert step is not None and [step(k) for k in range(3)] == [2, 1, 2]
    assert registry.frame_step(study, 3) is None
    assert registry.loss_options(cfg, "rgb", {"pose_std": np.ones(6)}) == {"component_std": list(np.ones(6))}
    assert registry.loss_options(cfg, "imu", {"pose_std": np.ones(6)}) == {"component_std": [2.0] * 6}


def test_a_toy_variant_starts_the_network_and_sets_its_loss(toy, study, caplog):
    import tensorflow as tf

    from paper_repro.train import loop

    # no XLA: an earlier test of this process may have turned TensorFlow's op determinism on
    cfg = dataclasses.replace(study, name="toy", train=dataclasses.replace(study.train, jit_compile=False))
    stats = {"imu_mean": np.zeros(6), "imu_std": np.ones(6), "pose_mean": np.zeros(6), "pose_std": np.ones(6)}
    with caplog.at_level(logging.INFO, logger="paper_repro.train.loop"):
        model = loop._compiled_model(cfg, next(iter(cfg.splits)), "imu", 0, tf.distribute.get_strategy(), stats)
    assert toy.started == ["imu"] and "toy started imu" in caplog.messages
    assert model.loss.component_std == [2.0] * 6  # the toy's options, after loss_scale's
