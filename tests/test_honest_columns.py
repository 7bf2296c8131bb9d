"""Honest columns (issue 38): a learned name only for the paper's network, the classical parts as named baselines.

The flow-depth baselines are the motion prior the networks once corrected (a network variant removed in issue 41);
Table II groups its columns and carries the data source and the deviations in md, csv and tex; ``paper-repro check``
fails a learned column whose network reads a classical input (a run's config.toml written before the variants were
removed may still say so), whose seeds give one trajectory, or whose fused network is its RGB-D one pose for pose.
"""

from __future__ import annotations

import dataclasses
import io
import logging

import numpy as np
import pandas as pd
import pytest

from paper_repro.config import load_experiment
from paper_repro.methods import (
    GROUP_CLASSICAL,
    GROUP_DEVIATION,
    GROUP_LEARNED,
    classical_inputs,
    config_mapping,
    is_pure_network,
    method_title,
    methods_record,
    network_description,
)
from paper_repro.modalities import MODALITIES
from paper_repro.report.check import (
    CheckFailed,
    check_claims,
    identical_learned_trajectories,
    network_purity_problems,
)
from paper_repro.report.table2 import build_rows, render_csv, render_markdown, render_tex
from paper_repro.tum.files import Trajectory, write_trajectory

from .conftest import REPO

EXPERIMENTS = REPO / "experiments"
PROFILES = ("base", "paper", "study", "demo", "smoke")


def _config(name="paper", overrides=()):
    return config_mapping(load_experiment(EXPERIMENTS / f"{name}.toml", list(overrides)))


def _on_prior() -> dict:
    """A network's config.toml as the kit wrote it before issue 41, for networks on the flow, correcting the
    flow-depth motion prior, through the gyro gate (parsed, as the check and Table II read a run's config)."""
    config = _config()
    config["data"] = {**config["data"], "rgb_input": "flow", "flow_preset": "medium"}
    config["model"] = {**config["model"], "motion_prior": "flow_depth", "prior_gyro_gate_deg": 4.0}
    return config


# --------------------------------------------------------------------------------------------------------
# What a network is


@pytest.mark.parametrize("profile", PROFILES)
def test_every_profiles_networks_are_the_papers(profile):
    cfg = load_experiment(EXPERIMENTS / f"{profile}.toml")
    config = config_mapping(cfg)
    assert all(is_pure_network(config, m) for m in MODALITIES) and is_pure_network(config)
    assert cfg.train.fused_init == "encoders" and not cfg.train.checkpoint_start
    assert not hasattr(cfg.data, "rgb_input") and not hasattr(cfg.model, "motion_prior")  # removed in issue 41


def test_classical_inputs_name_each_part_for_the_networks_it_reaches():
    config = _on_prior()
    assert is_pure_network(config, "depth") and is_pure_network(config, "imu")
    assert [p.split(" = ")[0] for p in classical_inputs(config, "rgb")] == ["data.rgb_input"]
    assert [p.split(" = ")[0] for p in classical_inputs(config, "rgbd")] == ["data.rgb_input", "model.motion_prior"]
    assert [p.split(" = ")[0] for p in classical_inputs(config, "fused")] == [
        "data.rgb_input",
        "model.motion_prior",
        "model.prior_gyro_gate_deg",
    ]
    assert method_title("rgbd", config) == "RGB-D on classical input (deviation)"
    assert method_title("rgbd", _config()) == "RGB-D"
    assert method_title("fused_cal", _config()) == "RGB-D + IMU (fused), gains fitted on validation (deviation)"
    assert method_title("fused", None) == "RGB-D + IMU (fused) (network config unknown)"
    assert method_title("flow_depth_gyro", config) == "Flow-depth least squares + gyro gate (classical)"
    assert "a deviation variant, not the paper's network" in network_description("fused", config)
    assert "the paper's fused network" in network_description("fused", _config())
    # an older resolved config without the keys is the paper's
    assert is_pure_network({"data": {}, "model": {}}, "fused")


# --------------------------------------------------------------------------------------------------------
# Table II


def _entry(method, seed, ate, sequence="synth_fr2_desk"):
    name = method if seed is None else f"{method}-seed{seed}"
    return {
        "split": "s",
        "sequence": sequence,
        "method": method,
        "seed": seed,
        "data_source": "synthetic",
        "ate_rmse_m": ate,
        "trajectory": f"t/{name}.txt",
    }


ENTRIES = [
    _entry("fused", 0, 0.30),
    _entry("fused", 1, 0.20),
    _entry("rgbd", 0, 0.40),
    _entry("rgb", 0, 0.50),
    _entry("opencv", None, 0.01),
    _entry("flow_depth", None, 0.02),
    _entry("flow_depth_gyro", None, 0.015),
    _entry("zero", None, 0.90),
]


def _record(config, entries=ENTRIES, deviations=()):
    return {
        "version": 1,
        "experiment": "x",
        "data_source": "synthetic",
        "max_diff_s": 0.02,
        "deviations": list(deviations),
        "methods": methods_record(dict.fromkeys(e["method"] for e in entries), config),
        "entries": entries,
    }


def _header(md):
    head = next(line for line in md.splitlines() if line.startswith("| Sequence"))
    return [c.strip() for c in head.strip("|").split("|")]


def test_table2_groups_the_papers_networks_apart_from_the_classical_baselines():
    from paper_repro.config import method_deviations

    deviations = method_deviations(load_experiment(EXPERIMENTS / "study.toml"))
    record = _record(_config(), deviations=deviations)
    rows = build_rows(record)
    assert [g for _, _, g in rows[0]["columns"]] == [GROUP_LEARNED] * 3 + [GROUP_CLASSICAL] * 4
    md = render_markdown(record, rows, "m.json")
    titles = _header(md)
    assert titles[5:] == [
        "RGB-D + IMU (fused) (learned)",
        "RGB only (learned)",
        "RGB-D (learned)",
        "OpenCV RGB-D odometry (classical)",
        "Flow-depth least squares (classical)",
        "Flow-depth least squares + gyro gate (classical)",
        "Zero motion (no estimate)",
    ]
    assert "**learned (the paper's networks, this kit's size)**: RGB-D + IMU (fused), RGB only, RGB-D" in md
    assert "**classical baselines**: OpenCV" in md and "**quoted from the paper**: DVO SLAM" in md
    assert "- `train.epochs = 8`: training epochs, not the paper's 200" in md
    # the ranking of learned networks never names a baseline
    ranking = md[md.index("Which learned network") : md.index("Notes:")]
    assert "RGB-D + IMU (fused) (0.250 m)" in ranking and "Flow-depth" not in ranking
    # csv: the numbers as before, under "#" notes with the data source, the groups and every deviation
    csv_text = render_csv(rows, record)
    notes = [line for line in csv_text.splitlines() if line.startswith("#")]
    assert notes[0] == "# data source: synthetic (synthetic sequences (the embedded default), not TUM)"
    assert "# group classical baselines: opencv, flow_depth, flow_depth_gyro, zero" in notes
    assert sum("deviation of the learned columns" in n for n in notes) == len(deviations)
    table = pd.read_csv(io.StringIO(csv_text), comment="#")
    assert table.loc[0, "flow_depth_gyro_median_m"] == 0.015 and table.loc[0, "fused_n"] == 2
    # tex: the groups over the columns, the data source and the deviations under the tabular
    tex = render_tex(record, rows)
    assert r"\multicolumn{3}{c}{learned (the paper's networks, this kit's size)}" in tex
    assert r"\multicolumn{4}{c}{classical baselines}" in tex
    assert "Data: synthetic sequences" in tex and r"\texttt{train.epochs = 8}" in tex


def test_a_network_on_classical_input_never_takes_a_learned_name():
    record = _record(_on_prior())
    rows = build_rows(record)
    groups = {m: g for m, _, g in rows[0]["columns"]}
    assert groups["fused"] == groups["rgbd"] == groups["rgb"] == GROUP_DEVIATION
    md = render_markdown(record, rows, "m.json")
    titles = _header(md)
    assert "RGB-D on classical input (deviation)" in titles and "RGB-D (learned)" not in titles
    assert not any(t.endswith("(learned)") for t in titles)
    assert "Which learned network" not in md  # no learned column to rank
    assert 'model.motion_prior = "flow_depth": the network corrects a least-squares motion' in md
    tex = render_tex(record, rows)
    assert r"\multicolumn{3}{c}{deviation variants (not the paper's networks)}" in tex
    # a record without ``methods`` and without a readable config calls no network learned
    legacy = {k: v for k, v in record.items() if k != "methods"}
    assert {g for m, _, g in build_rows(legacy)[0]["columns"] if m in ("fused", "rgbd", "rgb")} == {GROUP_DEVIATION}


# --------------------------------------------------------------------------------------------------------
# The check


def _configs(config, entries=ENTRIES):
    return {(e["split"], e["method"], e["seed"]): ("config.toml", config) for e in entries if e["seed"] is not None}


def test_purity_check_fails_a_learned_column_whose_network_reads_classical_motion():
    record = _record(_config())  # Table II calls them learned
    assert network_purity_problems(record, _configs(_config())) == []
    problems = network_purity_problems(record, _configs(_on_prior()))
    assert len(problems) == 4 and all("shown as learned" in p for p in problems)
    assert any('model.motion_prior = "flow_depth"' in p for p in problems)
    assert "cannot be read" in network_purity_problems(record, _configs(None))[0]
    # shown honestly as deviation variants, the same networks pass (and are reported, not failed)
    honest = _record(_on_prior())
    assert network_purity_problems(honest, _configs(_on_prior())) == []


def _traj(seed_offset: float) -> Trajectory:
    stamps = np.arange(20) * 0.1 + 100.0
    positions = np.stack([np.linspace(0, 1, 20) + seed_offset * np.sin(np.arange(20)), np.zeros(20), np.zeros(20)], 1)
    return Trajectory(stamps, positions, np.tile([0.0, 0.0, 0.0, 1.0], (20, 1)))


def test_identical_seed_or_fused_and_rgbd_trajectories_fail_the_check(tmp_path):
    entries = [_entry("fused", 0, 0.3), _entry("fused", 1, 0.2), _entry("rgbd", 0, 0.4), _entry("rgbd", 1, 0.4)]
    for e in entries:
        e["trajectory"] = str(tmp_path / f"{e['method']}-seed{e['seed']}.txt")
    offsets = {("fused", 0): 0.01, ("fused", 1): 0.02, ("rgbd", 0): 0.03, ("rgbd", 1): 0.04}

    def write(offsets):
        for e in entries:
            write_trajectory(e["trajectory"], _traj(offsets[(e["method"], e["seed"])]))

    write(offsets)
    record = _record(_config(), entries)
    assert identical_learned_trajectories(record) == []
    write({**offsets, ("fused", 1): 0.01})  # two seeds, one estimate
    (problem,) = identical_learned_trajectories(record)
    assert "fused seeds 0 and 1 give the same trajectory" in problem
    write({**offsets, ("rgbd", 1): 0.02})  # the fused network of seed 1 is its RGB-D one
    (problem,) = identical_learned_trajectories(record)
    assert "the fused and the RGB-D network of seed 1 give the same trajectory" in problem
    # deviation variants are not held to it
    assert identical_learned_trajectories(_record(_on_prior(), entries)) == []


def test_check_network_columns_reads_each_networks_own_config_and_its_trajectories(tmp_path):
    """The whole check 5 on files: each network's config.toml beside it (shipped first, else trained), not the
    experiment's; every learned seed; and the trajectories. Each fault alone fails it."""
    from paper_repro.config import write_resolved
    from paper_repro.paths import run_dir, shipped_run_dir
    from paper_repro.report.check import check_network_columns

    roots = [f'train.runs_root="{tmp_path / "runs"}"', f'predict.results_root="{tmp_path / "results"}"']
    cfg = load_experiment(EXPERIMENTS / "smoke.toml", roots)

    def write_on_prior(path):  # a config.toml as the kit wrote it before issue 41, for a network on the prior
        write_resolved(cfg, path)
        text = path.read_text().replace("\n[data]\n", '\n[data]\nrgb_input = "flow"\n', 1)
        text = text.replace("\n[model]\n", '\n[model]\nmotion_prior = "flow_depth"\nprior_gyro_gate_deg = 4.0\n', 1)
        assert text.count("motion_prior = ") == 1 and text.count("rgb_input = ") == 1
        path.write_text(text)

    runs = [("fused", 0), ("fused", 1), ("rgbd", 0), ("rgbd", 1)]
    entries = [{**_entry(m, k, 0.3), "split": "smoke"} for m, k in runs]
    for e, offset in zip(entries, (0.01, 0.02, 0.03, 0.04), strict=True):
        e["trajectory"] = str(tmp_path / f"{e['method']}-seed{e['seed']}.txt")
        write_trajectory(e["trajectory"], _traj(offset))
    record = {**_record(config_mapping(cfg), entries), "config": str(tmp_path / "experiment.toml")}
    write_resolved(cfg, tmp_path / "experiment.toml")  # the experiment's config: the paper's networks

    def networks(configs):
        for (method, seed), network_cfg in configs.items():
            folder = run_dir(cfg, "smoke", method, seed)
            folder.mkdir(parents=True, exist_ok=True)
            (write_on_prior if network_cfg == "on_prior" else lambda p: write_resolved(cfg, p))(folder / "config.toml")

    networks(dict.fromkeys(runs, "paper"))
    check_network_columns(cfg, record)
    networks({("fused", 1): "on_prior"})  # one seed's network corrects the classical prior
    with pytest.raises(CheckFailed, match=r"smoke/synth_fr2_desk/fused-seed1: shown as learned .*classical part"):
        check_network_columns(cfg, record)
    networks({("fused", 1): "paper"})
    shipped = shipped_run_dir(cfg, "smoke", "rgbd", 0)  # shipped weights: their config is the one that counts
    shipped.mkdir(parents=True)
    write_on_prior(shipped / "config.toml")
    with pytest.raises(CheckFailed, match=r"smoke/synth_fr2_desk/rgbd-seed0: shown as learned .*classical part"):
        check_network_columns(cfg, record)
    write_resolved(cfg, shipped / "config.toml")
    check_network_columns(cfg, record)
    write_trajectory(entries[1]["trajectory"], _traj(0.01))  # fused seed 1 = seed 0, pose for pose
    with pytest.raises(CheckFailed, match=r"fused seeds 0 and 1 give the same trajectory"):
        check_network_columns(cfg, record)


def test_fused_below_zero_is_a_report_unless_the_config_requires_it(caplog):
    cfg = load_experiment(EXPERIMENTS / "smoke.toml")
    record = _record(
        _config("smoke"), [_entry("fused", 0, 0.5), _entry("opencv", None, 0.01), _entry("zero", None, 0.4)]
    )
    with caplog.at_level(logging.INFO, logger="paper_repro.report.check"):
        check_claims(cfg, record)
    assert "fused ATE 0.5000 m is not below zero motion's 0.4000 m (not required" in caplog.text
    strict = dataclasses.replace(cfg, check=dataclasses.replace(cfg.check, require_fused_below_zero=True))
    with pytest.raises(CheckFailed, match="is not below zero motion's"):
        check_claims(strict, record)


# --------------------------------------------------------------------------------------------------------
# The flow-depth baselines on a rendered sequence


@pytest.fixture(scope="module")
def short_sequence(tmp_path_factory, tum):
    """A 3 s sequence rendered at 10 Hz along fr1/xyz with imu.txt, and the base profile over it (test split)."""
    from paper_repro.imu import write_sequence_imu
    from paper_repro.synth import load_texture_photos, synthesize_sequence

    root = tmp_path_factory.mktemp("flow_depth")
    cfg = load_experiment(
        EXPERIMENTS / "base.toml",
        [
            f'data.root="{root}"',
            f'data.cache_dir="{root / "cache"}"',
            f'predict.results_root="{root / "results"}"',
            'splits.t.train=["other"]',
            'splits.t.test=["seq"]',
        ],
    )
    synth = dataclasses.replace(cfg.synth, workers=1)
    synthesize_sequence(
        tum / "fr1_xyz" / "groundtruth.txt",
        root / "seq",
        "fr1",
        synth,
        load_texture_photos(tum),
        start_s=12.0,
        duration_s=3.0,
        rate_hz=10.0,
    )
    write_sequence_imu(root / "seq", cfg.imu)
    return cfg


@pytest.mark.slow  # renders a sequence
def test_flow_depth_baseline_recovers_the_motion_of_every_frame(short_sequence):
    from paper_repro import data
    from paper_repro.baselines import flow_depth_trajectory
    from paper_repro.scoring.trajectory_errors import evaluate_trajectory
    from paper_repro.tum.files import read_groundtruth

    cfg = short_sequence
    folder = cfg.data.root + "/seq"
    traj, flagged = flow_depth_trajectory(cfg, "seq")
    samples = data.load_prediction_samples(folder, cfg, name="seq")
    np.testing.assert_array_equal(traj.timestamps_s, samples.frame_stamps_s)  # every 10 Hz frame
    assert flagged == 0
    gt = read_groundtruth(f"{folder}/groundtruth.txt")
    ate = evaluate_trajectory(gt, traj)["ate_rmse_m"]
    zero = evaluate_trajectory(gt, Trajectory.from_poses(traj.timestamps_s, np.tile(np.eye(4), (len(traj), 1, 1))))
    assert ate < 0.3 * zero["ate_rmse_m"], (ate, zero)
    # Its settings are [baseline]'s alone: the networks' input size and [model] change nothing, its solver's do.
    networks = dataclasses.replace(
        cfg,
        data=dataclasses.replace(cfg.data, image_height=32, image_width=48),
        model=dataclasses.replace(cfg.model, pose_lstm_units=3),
    )
    np.testing.assert_array_equal(flow_depth_trajectory(networks, "seq")[0].positions_xyz_m, traj.positions_xyz_m)
    solver = dataclasses.replace(cfg.baseline, prior_iterations=0, prior_warps=0)  # first order, DIS's own flow
    first_order = dataclasses.replace(cfg, baseline=solver)
    assert np.abs(flow_depth_trajectory(first_order, "seq")[0].positions_xyz_m - traj.positions_xyz_m).max() > 1e-4


@pytest.mark.slow  # renders a sequence
def test_flow_depth_gyro_baseline_goes_through_the_gate_and_says_so(short_sequence):
    from paper_repro.baselines import flow_depth_trajectory, run_baseline
    from paper_repro.paths import parse_method
    from paper_repro.tum.files import read_trajectory

    cfg = short_sequence
    plain, _ = flow_depth_trajectory(cfg, "seq")
    wide = dataclasses.replace(cfg, baseline=dataclasses.replace(cfg.baseline, gyro_gate_deg=180.0))
    gated, flagged = flow_depth_trajectory(wide, "seq", gyro=True)
    assert flagged == 0
    np.testing.assert_allclose(gated.positions_xyz_m, plain.positions_xyz_m, atol=1e-9)  # nothing flagged
    tight = dataclasses.replace(cfg, baseline=dataclasses.replace(cfg.baseline, gyro_gate_deg=1e-6))
    gated, flagged = flow_depth_trajectory(tight, "seq", gyro=True)
    assert flagged >= 0.75 * (len(gated) - 1)  # every pair with IMU (not the trimmed ends) takes the gyro's rotation
    assert np.abs(gated.quats_xyzw - plain.quats_xyzw).max() > 1e-4
    for name, title in (
        ("flow_depth", "Flow-depth least squares (classical)"),
        ("flow_depth_gyro", "Flow-depth least squares + gyro gate (classical)"),
    ):
        path = run_baseline(cfg, name, "t", "seq")
        assert parse_method(path.stem) == (name, None)
        header = path.read_text().split("\n# ")[0] + path.read_text()[:2000]
        assert f"{title} on seq, no learning" in header and "warp passes" in header
        assert len(read_trajectory(path)) == len(plain)
    assert "gyro gate 4 deg (imu.txt)" in (path.parent / "flow_depth_gyro.txt").read_text()
