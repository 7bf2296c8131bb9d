"""Render the selection set the gyro gate (``model.prior_gyro_gate_deg``) is chosen on: fast generated motion.

    python tools/gate_selection_sequences.py --experiment experiments/study.toml

The study's validation sequences hold no pair whose motion prior fails, so they cannot say where a gate on the
gyro's disagreement should sit. Failures come with fast motion (on training sequences they sit on the fastest
generated motions, ``results/study/selection/prior_gyro``). This writes :data:`SELECTION` — generated hand-held
motion as fast as TUM's fastest, each with new seeds and so in a room of its own — under ``synth.root`` (the
ground truth under ``motions/``, the frames by ``paper-repro synth``, the IMU by ``paper-repro imu``). They are
never trained on and never tested: only ``tools/prior_gyro_probe.py --gates`` reads them.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from paper_repro.config import load_experiment
from paper_repro.config.schema import MotionConfig
from paper_repro.motion import motion_path, motion_trajectory
from paper_repro.tum.files import write_trajectory

# (name, camera, median speed m/s, median turn rate deg/s, seed): seeds far from the study's 1-16 and 9101-9102.
SELECTION = [
    ("sel_fr1_fast1", "fr1", 0.35, 40.0, 9201),
    ("sel_fr1_fast2", "fr1", 0.45, 55.0, 9202),
    ("sel_fr1_fast3", "fr1", 0.40, 50.0, 9203),
    ("sel_fr2_fast1", "fr2", 0.35, 40.0, 9204),
    ("sel_fr2_fast2", "fr2", 0.45, 55.0, 9205),
    ("sel_fr3_fast1", "fr3", 0.40, 50.0, 9206),
]
DURATION_S = 30.0


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, required=True)
    args = parser.parse_args(argv)
    cfg = load_experiment(args.experiment)
    for name, camera, speed, turn, seed in SELECTION:
        motion = MotionConfig(name, "handheld", DURATION_S, speed, turn, seed)
        path = motion_path(cfg.synth.root, name)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = [f"generated handheld motion {name} (gate selection): {DURATION_S} s, {speed} m/s, {turn} deg/s"]
        write_trajectory(path, motion_trajectory(motion), header=header)
        out = Path(cfg.synth.root) / name
        cli = [sys.executable, "-m", "paper_repro"]
        common = ["--experiment", str(args.experiment)]
        subprocess.run(
            [*cli, "synth", *common, "--trajectory", str(path), "--out", str(out), "--camera", camera,
             "--seed", str(seed)],
            check=True,
        )  # fmt: skip
        subprocess.run([*cli, "imu", *common, str(out)], check=True)
        print(f"{name}: {out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
