"""What the texture pools do to the renderer's realism checks: the TUM frames that textured every room before
against each pool (train, validation, test) of ``[synth.texture_pools]``.

For each texture source it renders the same rooms (same seeds, same spans along real fr1/desk motion) and
measures:

- the realism test of ``tests/test_synth.py`` (``test_opencv_odometry_recovers_the_motion_on_synthetic_frames``):
  OpenCV dense RGB-D odometry's median per-pair error on 9 frames at 30 Hz from 4.0 s, seed 3 (bound: 1 cm, 0.5 deg);
- the same odometry on longer 10 Hz spans (6 seeds x 20 frames from 3 to 17.5 s): median and 90th percentile;
- image statistics of the rendered colour frames beside those of the real TUM colour frames in ``../shared/tum``
  (mean gradient magnitude, share of flat pixels, intensity spread, saturation, the slope of the power spectrum).

Usage: ``.venv/bin/python tools/texture_pool_realism.py [--out results/texture_pools/realism.json]``
(about 2 min on 2 cores). A diagnostic: nothing in the pipeline reads its output.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from paper_repro.baselines.opencv_rgbd import OdometryError, RGBDOdometry  # noqa: E402
from paper_repro.config import load_experiment  # noqa: E402
from paper_repro.geometry import interpolate_poses, invert, rotation_angle_rad  # noqa: E402
from paper_repro.synth import load_texture_photos, load_texture_pools, synthesize_sequence  # noqa: E402
from paper_repro.tum.associate import associate  # noqa: E402
from paper_repro.tum.files import read_frame_list, read_groundtruth  # noqa: E402
from paper_repro.tum.images import load_depth, load_rgb  # noqa: E402
from paper_repro.tum.sequences import CAMERAS  # noqa: E402

SHARED_TUM = REPO.parent / "shared" / "tum"
FR1_DESK_GT = SHARED_TUM / "fr1_desk_first9" / "groundtruth.txt"
SPANS = ((3.0, 11), (5.5, 12), (8.0, 13), (10.5, 14), (13.0, 15), (15.5, 16))  # (start_s, seed), 10 Hz spans


def odometry_errors(folder: Path) -> tuple[list[float], list[float], int]:
    """Per-pair translation (m) and rotation (deg) error of OpenCV RGB-D odometry (as tests/test_synth.py), and
    the number of pairs where it did not converge (left out of the errors)."""
    rgb_list = read_frame_list(folder / "rgb.txt")
    depth_list = read_frame_list(folder / "depth.txt")
    groundtruth = read_groundtruth(folder / "groundtruth.txt")
    pairs = associate(rgb_list.timestamps_s, depth_list.timestamps_s, max_difference_s=0.02)
    odometry = RGBDOdometry(CAMERAS["fr1"])
    frames = [
        odometry.prepare(load_rgb(folder / rgb_list.files[i]), load_depth(folder / depth_list.files[j]))
        for i, j in pairs
    ]
    poses = interpolate_poses(rgb_list.timestamps_s[pairs[:, 0]], groundtruth.timestamps_s, groundtruth.poses)
    translation, rotation, failed = [], [], 0
    for k in range(len(frames) - 1):
        try:
            estimate = odometry.relative_pose(frames[k], frames[k + 1])
        except OdometryError:
            failed += 1
            continue
        error = invert(invert(poses[k]) @ poses[k + 1])[0] @ estimate
        translation.append(float(np.linalg.norm(error[:3, 3])))
        rotation.append(float(np.degrees(rotation_angle_rad(error)[0])))
    return translation, rotation, failed


def image_stats(rgb: np.ndarray) -> dict[str, float]:
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0) / 8
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1) / 8
    magnitude = np.hypot(gx, gy)
    saturation = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[..., 1].astype(np.float32)
    # Radially averaged power spectrum, slope of log power against log frequency over 4-128 cycles per image
    spectrum = np.abs(np.fft.fftshift(np.fft.fft2(grey - grey.mean()))) ** 2
    h, w = grey.shape
    yy, xx = np.mgrid[:h, :w]
    radius = np.hypot((yy - h / 2) / h, (xx - w / 2) / w) * min(h, w)
    bins = np.arange(4, 129)
    index = np.digitize(radius.ravel(), bins)
    power = np.bincount(index, spectrum.ravel(), len(bins) + 1)[1:-1] / np.maximum(
        np.bincount(index, minlength=len(bins) + 1)[1:-1], 1
    )
    centres = (bins[:-1] + bins[1:]) / 2
    slope = float(np.polyfit(np.log(centres), np.log(power + 1e-9), 1)[0])
    return {
        "gradient_mean": float(magnitude.mean()),
        "flat_share": float((magnitude < 1.0).mean()),
        "intensity_std": float(grey.std()),
        "saturation_mean": float(saturation.mean()),
        "spectrum_slope": slope,
    }


def summarise(stats: list[dict[str, float]]) -> dict[str, float]:
    return {k: round(float(np.median([s[k] for s in stats])), 4) for k in stats[0]}


def frames_of(folder: Path) -> list[np.ndarray]:
    listing = read_frame_list(folder / "rgb.txt")
    return [load_rgb(folder / f) for f in listing.files]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "results" / "texture_pools" / "realism.json")
    args = parser.parse_args()
    started = time.perf_counter()
    synth = load_experiment(REPO / "experiments" / "base.toml").synth
    synth = dataclasses.replace(synth, workers=2)
    sources = {"tum_frames (before)": load_texture_photos(SHARED_TUM), **load_texture_pools(synth)}
    real = [load_rgb(p) for p in sorted(SHARED_TUM.glob("*/rgb/*.png"))]
    report: dict = {
        "what": __doc__.split("\n\n")[0],
        "real_tum_frames": {"n": len(real), **summarise([image_stats(f) for f in real])},
        "sources": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        for label, photos in sources.items():
            entry: dict = {"images": list(photos.names) if photos.pool else f"{len(photos.names)} TUM frames"}
            out = Path(tmp) / f"{len(report['sources'])}_test"
            synthesize_sequence(FR1_DESK_GT, out, "fr1", synth, photos, start_s=4.0, duration_s=0.3, seed=3)
            t, r, failed = odometry_errors(out)
            entry["test_synth_opencv_30hz"] = {
                "failed_pairs": failed,
                "median_translation_m": round(float(np.median(t)), 5),
                "median_rotation_deg": round(float(np.median(r)), 4),
                "bound": "< 0.01 m and < 0.5 deg",
            }
            translation, rotation, stats, failures = [], [], [], 0
            for start_s, seed in SPANS:
                out = Path(tmp) / f"{len(report['sources'])}_{seed}"
                synthesize_sequence(
                    FR1_DESK_GT, out, "fr1", synth, photos, start_s=start_s, duration_s=2.0, rate_hz=10.0, seed=seed
                )
                t, r, failed = odometry_errors(out)
                failures += failed
                translation += t
                rotation += r
                stats += [image_stats(f) for f in frames_of(out)]
            entry["opencv_10hz"] = {
                "pairs": len(translation) + failures,
                "failed_pairs": failures,
                "median_translation_m": round(float(np.median(translation)), 5),
                "p90_translation_m": round(float(np.percentile(translation, 90)), 5),
                "median_rotation_deg": round(float(np.median(rotation)), 4),
                "p90_rotation_deg": round(float(np.percentile(rotation, 90)), 4),
            }
            entry["rendered_frames"] = {"n": len(stats), **summarise(stats)}
            report["sources"][label] = entry
            print(label, json.dumps({k: v for k, v in entry.items() if k != "images"}), flush=True)
    report["seconds"] = round(time.perf_counter() - started, 1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"-> {args.out} ({report['seconds']} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
