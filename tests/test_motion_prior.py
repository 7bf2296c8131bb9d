"""model.motion_prior = "flow_depth" (a deviation): the least-squares motion of each pair from its flow and depth,
which the rgbd and fused networks correct.

The solver is checked against the exact flow of known motions (computed here with scipy, not the kit), its
mirror symmetry (what the flip augmentation relies on), on real TUM frames through the frame cache, and the
networks against it: untrained, a network outputs exactly the prior.
"""

from __future__ import annotations

import dataclasses
import json

import cv2
import keras
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from paper_repro import data, geometry
from paper_repro.config import AugmentConfig, load_experiment
from paper_repro.data.dataset import PRIOR, REVERSE_PRIOR, sequence_priors
from paper_repro.data.flow import flip_flow
from paper_repro.data.prior import check_solver_settings, motion_from_flow, motions_from_flow, solver_settings
from paper_repro.errors import ConfigError, ModelError
from paper_repro.models import (
    InferenceNetwork,
    build_model,
    initialize_from_pretrained,
    initialize_pose_from,
    set_input_statistics,
)
from paper_repro.train.run_folder import scores_start, training_settings
from paper_repro.tum.layout import sequence_camera

from .conftest import FLOW_HW, REPO, TINY, TINY_HW, flow_config

BASE = REPO / "experiments" / "base.toml"
SOLVER = {"min_depth_m": 0.1, "border_px": 3, "reweights": 3, "residual_floor_px": 0.3}
(H, W), (FX, FY, CX, CY) = FLOW_HW, (79.0, 70.0, 46.0, 33.5)
CAMERA = np.array([FX, FY, CX, CY])


def _exact_flow(motion: np.ndarray, depth: np.ndarray, camera=CAMERA) -> np.ndarray:
    """The flow ``(H, W, 2)`` of frame 1's points seen from the second camera ``T_1^-1 T_2 = motion``."""
    fx, fy, cx, cy = camera
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    p1 = np.stack([(u - cx) / fx * depth, (v - cy) / fy * depth, depth], axis=-1)
    rot = Rotation.from_rotvec(motion[3:]).as_matrix()
    p2 = (p1 - motion[:3]) @ rot  # R^T (P - t), row vectors
    return np.stack([fx * p2[..., 0] / p2[..., 2] + cx - u, fy * p2[..., 1] / p2[..., 2] + cy - v], axis=-1)


def _scene(rng) -> np.ndarray:
    depth = rng.uniform(1.0, 3.0, (H, W))
    depth[:5, :5] = 0.0  # a hole: left out
    return depth


MOTION = np.array([0.012, -0.006, 0.02, 0.004, -0.009, 0.003])  # t (m), rotation vector (rad)


def test_motion_from_the_exact_flow_of_a_known_motion(rng):
    depth = _scene(rng)
    flow = _exact_flow(MOTION, depth)
    got = motion_from_flow(flow, depth, CAMERA, **SOLVER)
    # First order in the motion: the second-order terms are ~1e-4 here.
    np.testing.assert_allclose(got[:3], MOTION[:3], atol=5e-4)
    np.testing.assert_allclose(got[3:], MOTION[3:], atol=3e-4)
    # The other direction's flow gives the opposite motion, to first order.
    np.testing.assert_allclose(motion_from_flow(-flow, depth, CAMERA, **SOLVER), -MOTION, atol=2e-3)


def test_outliers_are_reweighted_away_and_pairs_are_solved_alike_in_a_batch(rng):
    depth = _scene(rng)
    flow = _exact_flow(MOTION, depth)
    spoilt = flow.copy()
    spoilt[20:40, 30:60] += 4.0  # a tenth of the pixels, 4 px off (an occlusion, a flow error)
    plain = motion_from_flow(spoilt, depth, CAMERA, **{**SOLVER, "reweights": 0})
    robust = motion_from_flow(spoilt, depth, CAMERA, **SOLVER)
    clean = motion_from_flow(flow, depth, CAMERA, **SOLVER)
    assert np.abs(plain - MOTION).max() > 10 * np.abs(robust - clean).max()
    np.testing.assert_allclose(robust, clean, atol=2e-4)
    # A batch (more pairs than one block of the solver) gives each pair's own solution; a pair without depth: zero.
    motions = [MOTION * s for s in np.linspace(-1.0, 1.0, 70)]
    flows = np.stack([_exact_flow(m, depth) for m in motions])
    depths = np.repeat(depth[None], len(motions), axis=0)
    depths[5] = 0.0
    batch = motions_from_flow(flows, depths, CAMERA, **SOLVER)
    assert batch.shape == (70, 6) and not batch[5].any()
    for k in (0, 37, 69):
        np.testing.assert_allclose(batch[k], motion_from_flow(flows[k], depth, CAMERA, **SOLVER), atol=1e-12)
    with pytest.raises(ValueError, match=r"expected flow \(N, H, W, 2\) and depth \(N, H, W\)"):
        motions_from_flow(flows[:, :, :, :1], depths, CAMERA, **SOLVER)


def test_the_exact_model_recovers_a_fast_step_that_the_first_order_one_misses(rng):
    """model.prior_iterations: Gauss-Newton on the exact model from the first-order solution. A step of fr1's
    fastest hand-held motion (6 cm, 6 degrees) is off by centimetres to first order; refined, it is exact (the flow
    is exactly a rigid motion's), with a hole and outliers reweighted away as before."""
    fast = np.array([0.04, -0.02, 0.05, 0.03, -0.09, 0.02])
    depth = _scene(rng)
    flow = _exact_flow(fast, depth)
    first = motion_from_flow(flow, depth, CAMERA, **SOLVER)
    refined = motion_from_flow(flow, depth, CAMERA, **SOLVER, iterations=4)
    assert np.abs(first - fast).max() > 5e-3
    np.testing.assert_allclose(refined, fast, atol=1e-6)
    spoilt = flow.copy()
    spoilt[20:30, 30:50] += 4.0  # outliers: down-weighted, not ignored (the residual floor)
    np.testing.assert_allclose(motion_from_flow(spoilt, depth, CAMERA, **SOLVER, iterations=4), fast, atol=2e-4)
    # In a batch, each pair refined on its own; a pair without depth stays zero.
    flows = np.stack([flow, _exact_flow(MOTION, depth), flow])
    depths = np.stack([depth, depth, np.zeros_like(depth)])
    batch = motions_from_flow(flows, depths, CAMERA, **SOLVER, iterations=4)
    np.testing.assert_allclose(batch[0], refined, atol=1e-12)
    np.testing.assert_allclose(batch[1], MOTION, atol=1e-6)
    assert not batch[2].any()


def test_solver_settings_are_checked_and_an_older_networks_lack_of_iterations_reads_as_none():
    assert check_solver_settings(SOLVER)["iterations"] == 0  # saved before model.prior_iterations existed
    assert check_solver_settings({**SOLVER, "iterations": 3})["iterations"] == 3
    with pytest.raises(ValueError, match="need the keys border_px, min_depth_m, residual_floor_px, reweights"):
        check_solver_settings({**SOLVER, "sweeps": 2})
    with pytest.raises(ValueError, match="need the keys"):
        check_solver_settings(None)


@pytest.mark.parametrize("iterations", [0, 3])
def test_the_mirrored_pair_has_the_mirrored_prior(rng, iterations):
    """What the flip augmentation relies on: mirroring the frames (flow, depth, principal point) gives the prior
    with the pose's mirror signs, exactly (the problem is the mirrored one), with outliers and all, with or
    without the exact model's refinement."""
    depth = _scene(rng)
    flow = _exact_flow(MOTION, depth) + rng.normal(0.0, 0.2, (H, W, 2))
    flow[10:30, 5:25] -= 3.0
    prior = motion_from_flow(flow, depth, CAMERA, **SOLVER, iterations=iterations)
    mirrored_camera = np.array([FX, FY, W - 1 - CX, CY])
    mirrored = motion_from_flow(flip_flow(flow), depth[:, ::-1], mirrored_camera, **SOLVER, iterations=iterations)
    np.testing.assert_allclose(mirrored, prior * np.array([-1, 1, 1, 1, -1, -1]), atol=1e-10)


def _flow_cfg(tmp, *extra):
    return flow_config(tmp, 'model.motion_prior="flow_depth"', *extra)


def test_windows_hand_out_each_pairs_prior_and_augmentation_transforms_it(desk, tmp_path):
    """On real TUM frames (fr1/desk): the prior of each window pair is the solver's on the cached flow and depth,
    with fr1's camera; reversed, the reverse flow's with the second frame's depth; mirrored, the mirror signs."""
    cfg = _flow_cfg(tmp_path)
    s = data.load_sequence_samples(desk, cfg, name="freiburg1_desk")  # a real TUM folder: its camera by name
    cache = data.build_frame_cache(s, data.Preprocessing.from_config(cfg), cfg.data.cache_dir)
    inputs = ("rgb", "depth", PRIOR)
    with pytest.raises(ValueError, match="hold a motion prior: the prior's solver settings need the keys"):
        data.WindowSource([s], [cache], 2, inputs)
    source = data.WindowSource([s], [cache], 2, inputs, prior_solver=solver_settings(cfg.model))
    camera = sequence_camera(desk, "freiburg1_desk").resized(H, W)
    vector = np.array([camera.fx, camera.fy, camera.cx, camera.cy])
    depth = np.asarray(cache.depth_units, np.float64) / 5000.0
    w = source.window_arrays(0, 0)
    first = s.pair_first[:2]
    assert w[PRIOR].shape == (2, 6) and w[PRIOR].dtype == np.float32
    for j, k in enumerate(first):
        forward = motion_from_flow(np.asarray(cache.flow[k], np.float64), depth[k], vector, **SOLVER)
        backward = motion_from_flow(np.asarray(cache.flow_reverse[k], np.float64), depth[k + 1], vector, **SOLVER)
        np.testing.assert_allclose(w[PRIOR][j], forward, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(w[REVERSE_PRIOR][j], backward, rtol=1e-5, atol=1e-7)
    # The prior follows the true motion (fr1/desk moves ~1-2 cm and ~1 deg per 10 Hz pair here).
    assert np.abs(w[PRIOR] - w["pose"]).max() < 0.5 * np.abs(w["pose"]).max()
    assert REVERSE_PRIOR not in source.window_arrays(0, 0, reverse_flow=False)
    rev = data.augment_window(w, np.random.default_rng(0), AugmentConfig(reverse_prob=1.0), "rotvec")
    np.testing.assert_array_equal(rev[PRIOR], w[REVERSE_PRIOR][::-1])
    np.testing.assert_array_equal(rev[REVERSE_PRIOR], w[PRIOR][::-1])
    flip = data.augment_window(w, np.random.default_rng(0), AugmentConfig(flip_prob=1.0), "rotvec")
    np.testing.assert_array_equal(flip[PRIOR], w[PRIOR] * np.array([-1, 1, 1, 1, -1, -1], np.float32))


def test_priors_kept_on_disk_are_read_back_and_keyed_by_the_solver(desk, tmp_path):
    """prior_cache_dir (data.cache_dir): a second source with the same flow, depth, camera and settings reads the
    kept priors (the file is not rewritten); other settings are solved again into a file of their own."""
    cfg = _flow_cfg(tmp_path)
    s = data.load_sequence_samples(desk, cfg, name="freiburg1_desk")
    cache = data.build_frame_cache(s, data.Preprocessing.from_config(cfg), cfg.data.cache_dir)
    inputs = ("rgb", "depth", PRIOR)
    solver = solver_settings(cfg.model)
    plain = data.WindowSource([s], [cache], 2, inputs, prior_solver=solver).window_arrays(0, 0)
    kept_dir = tmp_path / "kept"
    first = data.WindowSource([s], [cache], 2, inputs, prior_solver=solver, prior_cache_dir=kept_dir)
    (path,) = (kept_dir / "priors").glob("freiburg1_desk-forward-*.npy")
    (back,) = (kept_dir / "priors").glob("freiburg1_desk-reverse-*.npy")
    stamps = path.stat().st_mtime_ns, back.stat().st_mtime_ns
    again = data.WindowSource([s], [cache], 2, inputs, prior_solver=solver, prior_cache_dir=kept_dir)
    assert (path.stat().st_mtime_ns, back.stat().st_mtime_ns) == stamps
    for source in (first, again):
        w = source.window_arrays(0, 0)
        np.testing.assert_array_equal(w[PRIOR], plain[PRIOR])
        np.testing.assert_array_equal(w[REVERSE_PRIOR], plain[REVERSE_PRIOR])
    other = data.WindowSource(
        [s], [cache], 2, inputs, prior_solver={**solver, "iterations": 2}, prior_cache_dir=kept_dir
    )
    assert len(list((kept_dir / "priors").glob("*.npy"))) == 4
    assert not np.array_equal(other.window_arrays(0, 0)[PRIOR], plain[PRIOR])


def test_a_span_of_a_sequence_reads_the_priors_solved_for_the_whole_sequence(desk, tmp_path):
    """Training's frames, a run of prediction's (FrameCache.span): the whole sequence's priors are solved and kept
    once, and the span's are exactly their cut; a cache built without the reverse flow gets no reverse prior, and a
    window that asks for one is a one-line error naming the sequence."""
    cfg = _flow_cfg(tmp_path)
    s = data.load_sequence_samples(desk, cfg, name="freiburg1_desk")
    pre = data.Preprocessing.from_config(cfg)
    whole = data.build_frame_cache(s, pre, cfg.data.cache_dir)
    solver = solver_settings(cfg.model)
    kept = tmp_path / "kept"
    forward, reverse = sequence_priors(s, whole, solver, kept)
    files = sorted((kept / "priors").iterdir())
    assert len(files) == 2 and reverse is not None
    part = whole.span(2, 6)
    assert part.whole is whole and part.offset == 2 and part.span(1, 3).offset == 3
    part_forward, part_reverse = sequence_priors(s, part, solver, kept)
    assert sorted((kept / "priors").iterdir()) == files  # read, not solved again
    np.testing.assert_array_equal(part_forward, forward[2:5])
    assert part_reverse is not None
    np.testing.assert_array_equal(part_reverse, reverse[2:5])
    lean = data.build_frame_cache(s, pre, tmp_path / "lean", reverse=False)
    assert lean.flow is not None and lean.flow_reverse is None
    np.testing.assert_array_equal(lean.flow, whole.flow)
    lean_forward, lean_reverse = sequence_priors(s, lean, solver, kept)
    assert lean_reverse is None
    np.testing.assert_array_equal(lean_forward, forward)
    source = data.WindowSource([s], [lean], 2, ("rgb", "depth", PRIOR), prior_solver=solver)
    assert REVERSE_PRIOR not in source.window_arrays(0, 0, reverse_flow=False)
    with pytest.raises(ValueError, match="freiburg1_desk: the windows ask for the reverse flow"):
        source.window_arrays(0, 0)
    # Asked for later, the reverse flow is computed: the cache is rebuilt with it, the forward flow unchanged.
    full = data.build_frame_cache(s, pre, tmp_path / "lean", reverse=True)
    assert full.flow_reverse is not None
    np.testing.assert_array_equal(full.flow_reverse, whole.flow_reverse)
    np.testing.assert_array_equal(full.flow, whole.flow)


def test_the_prior_needs_flow_and_is_read_only_by_the_networks_it_builds(tmp_path):
    with pytest.raises(ConfigError, match="needs data.rgb_input = \"flow\". Received: data.rgb_input = 'frames'"):
        load_experiment(BASE, ['model.motion_prior="flow_depth"'])
    cfg = _flow_cfg(tmp_path)
    plain = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, motion_prior="none"))
    # A trained rgb / depth / imu run stays valid when the prior is switched on; the rgbd and fused ones do not.
    for modality in ("rgb", "depth", "imu"):
        assert training_settings(cfg, "fr1", modality) == training_settings(plain, "fr1", modality)
    for modality in ("rgbd", "fused"):
        assert training_settings(cfg, "fr1", modality) != training_settings(plain, "fr1", modality)
    # train.checkpoint_start: read by the networks that have a start worth keeping (trained sources or a prior).
    keep = load_experiment(REPO / "experiments" / "study.toml", ["train.checkpoint_start=false"])
    score = dataclasses.replace(keep, train=dataclasses.replace(keep.train, checkpoint_start=True))
    for modality in ("rgb", "depth", "imu"):
        assert not scores_start(score, modality)
        assert training_settings(keep, "fr1", modality) == training_settings(score, "fr1", modality)
    for modality in ("rgbd", "fused"):
        assert scores_start(score, modality) and not scores_start(keep, modality)


@pytest.fixture(scope="module")
def tiny():
    return load_experiment(BASE, [*TINY, 'data.rgb_input="flow"', 'model.motion_prior="flow_depth"'])


def _net(cfg, modality, **changes):
    return build_model(
        dataclasses.replace(cfg.model, **changes),
        image_height=TINY_HW[0],
        image_width=TINY_HW[1],
        imu_samples=10,
        modality=modality,
        rgb_input="flow",
    )


def _x(rng, modality_inputs, batch=2, steps=3):
    h, w = TINY_HW
    every = {
        "rgb": rng.normal(0, 2, (batch, steps, h, w, 2)),
        "depth": rng.uniform(0.5, 4, (batch, steps, h, w, 2)),
        "imu": rng.normal(0, 1, (batch, steps, 10, 6)),
        "prior": rng.normal(0, 0.02, (batch, steps, 6)),
    }
    return {k: every[k].astype(np.float32) for k in modality_inputs}


def _randomise(model, rng, skip=()):
    for v in model.weights:
        if any(s in v.path for s in skip):
            continue
        value = rng.normal(0, 0.1, v.shape)
        if "variance" in v.path or v.path.endswith("/std"):
            value = np.abs(value) + 0.5
        v.assign(value.astype(np.float32))


def test_an_untrained_network_outputs_the_prior_and_a_trained_one_corrects_it(tiny, rng, tmp_path):
    rgb, rgbd, fused = (_net(tiny, m) for m in ("rgb", "rgbd", "fused"))
    assert rgb.input_names == ("rgb",) and rgb.motion_prior == "none"  # the prior needs depth too
    assert rgbd.input_names == ("rgb", "depth", "prior") and fused.input_names == ("rgb", "depth", "imu", "prior")
    pose_mean, pose_std = np.full(6, 0.01), np.full(6, 0.02)
    set_input_statistics(fused, pose_mean=pose_mean, pose_std=pose_std)
    # The head's correction has mean zero; the prior enters the pose LSTM standardised by the motion's statistics.
    np.testing.assert_array_equal(fused.get_layer("pose").mean.numpy(), np.zeros(6))
    np.testing.assert_allclose(fused.get_layer("prior_normalization").mean.numpy(), pose_mean)
    x = _x(rng, fused.input_names)
    out = keras.ops.convert_to_numpy(fused(x, training=False))
    np.testing.assert_array_equal(out, x["prior"])  # the head starts at zero: the prior, exactly
    _randomise(fused, rng)
    out = keras.ops.convert_to_numpy(fused(x, training=False))
    shifted = keras.ops.convert_to_numpy(fused({**x, "prior": x["prior"] + 0.01}, training=False))
    assert not np.allclose(out, x["prior"]) and not np.allclose(shifted - out, 0.01)  # the LSTM reads the prior
    fused.save(tmp_path / "fused.keras")
    loaded = keras.models.load_model(tmp_path / "fused.keras", compile=False)
    assert loaded.motion_prior == "flow_depth" and loaded.prior_solver == solver_settings(tiny.model)
    np.testing.assert_array_equal(keras.ops.convert_to_numpy(loaded(x, training=False)), out)
    # The inference path of REPRODUCE.md section 8 takes the prior as an input too (tests/test_inference.py).
    fast = InferenceNetwork(fused, "float32").windowed(x)
    np.testing.assert_allclose(keras.ops.convert_to_numpy(fast), out, rtol=1e-4, atol=1e-6)


def test_a_fused_network_with_a_prior_starts_as_the_rgbd_one(tiny, rng):
    rgbd, imu, fused = (_net(tiny, m) for m in ("rgbd", "imu", "fused"))
    _randomise(rgbd, rng)
    _randomise(imu, rng)
    initialize_from_pretrained(fused, {"rgb": rgbd, "depth": rgbd, "imu": imu})
    copied = initialize_pose_from(fused, rgbd)
    assert "prior_normalization/std" in copied
    x = _x(rng, fused.input_names)
    expected = keras.ops.convert_to_numpy(rgbd({k: x[k] for k in rgbd.input_names}, training=False))
    for scale in (1.0, 30.0):  # whatever the IMU holds
        out = keras.ops.convert_to_numpy(fused({**x, "imu": x["imu"] * scale}, training=False))
        np.testing.assert_allclose(out, expected, rtol=1e-4, atol=1e-6)
    without = _net(tiny, "rgbd", motion_prior="none")
    with pytest.raises(ModelError, match="motion_prior 'flow_depth' against 'none'"):
        initialize_pose_from(fused, without)


@pytest.mark.parametrize(
    ("modality", "changes", "rgb_input", "expected"),
    [
        ("rgbd", {"motion_prior": "ransac"}, "flow", "motion_prior must be one of none, flow_depth"),
        ("rgbd", {}, "frames", "needs a modality with both .* and rgb_input='flow'"),
        ("rgbd", {"prior_reweights": None}, "flow", None),
    ],
)
def test_bad_prior_arguments_are_clear_errors(tiny, modality, changes, rgb_input, expected):
    if expected is None:  # a solver without one of its settings
        from paper_repro.models import OdometryModel

        config = _net(tiny, "rgbd").get_config()
        del config["prior_solver"]["reweights"]
        with pytest.raises(ModelError, match="solver settings need the keys border_px, min_depth_m"):
            OdometryModel.from_config(config)
        return
    with pytest.raises(ModelError, match=expected):
        build_model(
            dataclasses.replace(tiny.model, **changes),
            image_height=TINY_HW[0],
            image_width=TINY_HW[1],
            imu_samples=10,
            modality=modality,
            rgb_input=rgb_input,
        )


def test_a_resumed_run_reads_back_its_starts_score(tmp_path):
    """train.checkpoint_start: a run resumed after a kill keeps the start it scored before its first epoch (the
    start's weights are gone from the model by then); scoring again would need a model, and none is given here."""
    from paper_repro.train.loop import START_WEIGHTS, _score_start

    record = {"val_loss": 3.1e-4, "val_ate_m": 0.145}
    (tmp_path / "start.json").write_text(json.dumps(record))
    (tmp_path / START_WEIGHTS).write_bytes(b"weights")
    assert _score_start(None, None, None, None, tmp_path, initial=2) == record
    (tmp_path / START_WEIGHTS).unlink()  # a record without its weights is not a start to keep: scored again
    with pytest.raises(AttributeError):
        _score_start(None, None, None, None, tmp_path, initial=2)


def test_warp_passes_remove_the_flows_shortfall_on_a_known_motion(rng):
    """A textured plane 2 m away, the camera moved 1.6 cm sideways: every pixel moves by the same known amount. A
    flow that falls 10 % short of it (the bias DIS has, exaggerated) is refined by one warp pass to the true motion
    to a fraction of that shortfall: the residual it measures is small, so the same shortfall of it is small."""
    from paper_repro.data.flow import rigid_flow, warp_refined_flow
    from paper_repro.tum.sequences import CAMERAS

    camera = CAMERAS["fr1"]
    depth = np.full((480, 640), 2.0)
    pose = np.eye(4)
    pose[0, 3] = 0.016
    true = rigid_flow(depth, pose, camera)
    assert np.allclose(true[..., 0], -camera.fx * 0.016 / 2.0, atol=1e-3) and np.abs(true[..., 1]).max() < 1e-3
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (480, 640)).astype(np.float32), (0, 0), 2.0)
    v, u = np.mgrid[0:480, 0:640].astype(np.float32)
    gray0 = np.clip(texture, 0, 255).astype(np.uint8)
    gray1 = cv2.remap(texture, u - true[..., 0], v - true[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    gray1 = np.clip(gray1, 0, 255).astype(np.uint8)

    def short_calc(a, b):  # a flow measuring 90 % of the motion between its frames
        return 0.9 * cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a, b, None)

    def solve(flow):  # the plane's motion from the flow's median (the exact model of this scene)
        out = np.eye(4)
        out[0, 3] = -np.median(flow[..., 0]) * 2.0 / camera.fx
        return out

    inner = (slice(40, -40), slice(40, -40))
    first = short_calc(gray0, gray1)
    refined = warp_refined_flow(short_calc, gray0, gray1, first, depth, camera, solve, 1)
    twice = warp_refined_flow(short_calc, gray0, gray1, first, depth, camera, solve, 2)
    error = [abs(np.median(f[inner][..., 0]) - true[0, 0, 0]) for f in (first, refined, twice)]
    assert error[0] > 0.05 * abs(true[0, 0, 0])  # the shortfall is there to remove
    assert error[1] < 0.25 * error[0] and error[2] < error[1]
    assert np.abs(np.median(refined[inner][..., 1])) < 0.05
    # No depth anywhere: the flow so far is the warp, so a pass still measures only what it leaves.
    blind = warp_refined_flow(short_calc, gray0, gray1, first, np.zeros_like(depth), camera, solve, 1)
    assert abs(np.median(blind[inner][..., 0]) - true[0, 0, 0]) < 0.25 * error[0]


def test_the_cache_holds_the_refined_flow_the_prior_is_solved_from(desk, tmp_path):
    """model.prior_warps on real TUM frames (fr1/desk): the cache (its own key) holds the warp-refined flow beside
    the flow, which is unchanged; the prior is solved from it, the reversed pair's prior its inverse; without the
    flow_depth prior or at 0 warps the cache is the one it was before."""
    cfg = _flow_cfg(tmp_path)
    warped = _flow_cfg(tmp_path, "model.prior_warps=1")
    s = data.load_sequence_samples(desk, cfg, name="freiburg1_desk")
    plain_pre, warped_pre = data.Preprocessing.from_config(cfg), data.Preprocessing.from_config(warped)
    assert warped_pre.prior_warps == 1 and dict(warped_pre.prior_solver) == solver_settings(warped.model)
    assert plain_pre.key_fields() == dataclasses.replace(warped_pre, prior_warps=0, prior_solver=()).key_fields()
    assert "prior_warps" not in plain_pre.key_fields() and warped_pre.key_fields()["prior_warps"] == 1
    no_prior = flow_config(tmp_path, "model.prior_warps=1")  # motion_prior "none": nothing to refine for
    assert data.Preprocessing.from_config(no_prior).prior_warps == 0
    full = ("data.flow_finest_scale=0", "model.prior_warps=1")
    half = data.Preprocessing.from_config(_flow_cfg(tmp_path, *full, "model.prior_warp_finest_scale=1"))
    same = data.Preprocessing.from_config(_flow_cfg(tmp_path, *full))
    assert half.key_fields()["prior_warp_finest_scale"] == 1 and half.key_fields() != same.key_fields()
    assert same.warp_flow_computer().dis.getFinestScale() == 0
    assert half.warp_flow_computer().dis.getFinestScale() == 1 and half.flow_computer().dis.getFinestScale() == 0
    for bad in ("model.prior_warps=-1", "model.prior_warp_finest_scale=-1"):
        with pytest.raises(ConfigError, match=bad.split("=")[0].replace(".", r"\.")):
            _flow_cfg(tmp_path, bad)
    plain = data.build_frame_cache(s, plain_pre, cfg.data.cache_dir)
    cache = data.build_frame_cache(s, warped_pre, cfg.data.cache_dir)
    assert plain.flow_prior is None and cache.folder != plain.folder
    assert cache.flow_prior is not None and cache.flow_prior.shape == cache.flow.shape
    np.testing.assert_array_equal(cache.flow, plain.flow)
    moved = np.abs(cache.flow.astype(np.float32)).mean()
    change = np.abs(cache.flow_prior.astype(np.float32) - cache.flow.astype(np.float32)).mean()
    assert 0.0 < change < 0.2 * moved  # a refinement of the flow, not another flow
    solver = solver_settings(warped.model)
    kept = tmp_path / "kept"
    forward, reverse = sequence_priors(s, cache, solver, kept)
    assert [p.name.split("-")[1] for p in (kept / "priors").iterdir()] == ["refined"]
    expected = motions_from_flow(
        np.asarray(cache.flow_prior), cache.depth_units[:-1] / 5000.0, _desk_camera(s, cache), **solver
    )
    np.testing.assert_allclose(forward, expected, atol=1e-6)
    assert reverse is not None
    composed = geometry.vector_to_pose(forward.astype(np.float64)) @ geometry.vector_to_pose(reverse.astype(np.float64))
    np.testing.assert_allclose(composed, np.broadcast_to(np.eye(4), composed.shape), atol=1e-6)
    part_forward, part_reverse = sequence_priors(s, cache.span(2, 6), solver, kept)
    np.testing.assert_array_equal(part_forward, forward[2:5])
    np.testing.assert_array_equal(part_reverse, reverse[2:5])


def _desk_camera(s, cache) -> np.ndarray:
    h, w = cache.depth_units.shape[1:3]
    c = sequence_camera(s.folder, s.name).resized(int(h), int(w))
    return np.array([c.fx, c.fy, c.cx, c.cy])
